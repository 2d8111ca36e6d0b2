"""Formation graphs: which drone follows whom, at which offset, through which impedance link.

A :class:`Formation` is a set of named drones and a set of :class:`Link` s. Each link joins a
drone (the child) to one parent, the operator's hand (:data:`HAND`) or another drone, with a base
offset [m; world] from parent to child and its own :class:`~swarmtouch.controller.impedance.ImpedanceParams`.
A drone with several parents (the rhombus's drone 4) gets the mean over its links, as in eq. (5)
of the paper. Every drone must reach the hand through its parents without loops.

Built-ins (drones named ``cf1`` .. ``cfN``; the formation trails the hand along world -x, at the
hand's height):

- :func:`rhombus` -- the paper's four drones, side 0.5 m: drone 1 follows the hand, drones 2 and 3
  follow drone 1, drone 4 follows drones 2 and 3;
- :func:`triangle` -- the journal version's three drones, side 0.4 m (drone 3 follows 1 and 2);
- :func:`line` -- ``n`` drones, each following the previous one;
- :func:`grid` -- ``rows x cols``: the middle of the first row follows the hand, the rest of the
  first row follows towards the middle, every other drone follows the drone in front of it and
  its neighbour towards the middle column.

Config (TOML), either a built-in with its arguments or an explicit graph::

    [formation]
    builtin = "grid"          # rhombus | triangle | line | grid
    rows = 3
    cols = 4
    spacing_m = 0.5
    [formation.impedance]     # defaults for every link (optional)
    limit_m = 0.2

    [formation]
    name = "pair"
    drones = ["cf1", "cf2"]
    [[formation.links]]
    child = "cf1"
    parent = "hand"
    offset_m = [-0.5, 0.0, 0.0]
    [[formation.links]]
    child = "cf2"
    parent = "cf1"
    offset_m = [-0.5, 0.0, 0.0]
    impedance = { stiffness_n_per_m = 30.0 }   # this link's own overrides
"""

from __future__ import annotations

import collections
import functools
import math
from dataclasses import dataclass, field

import numpy as np

from swarmtouch.controller.impedance import ImpedanceParams
from swarmtouch.paramsets import check_vector

HAND = "hand"
"""Parent name of the links that follow the operator's hand."""


@dataclass(frozen=True)
class Link:
    """One impedance link: ``child`` follows ``parent`` at ``offset_m``.

    Attributes
    ----------
    child : str
        Name of the drone whose goal this link sets.
    parent : str
        :data:`HAND` or the name of another drone.
    offset_m : tuple of 3 floats
        Base offset from parent to child [m; world] (``L_i`` of the paper, as a vector).
    impedance : ImpedanceParams
        The link's mass-spring-damper and limit.
    """

    child: str
    parent: str
    offset_m: tuple[float, float, float]
    impedance: ImpedanceParams = field(default_factory=ImpedanceParams)

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset_m", check_vector("offset_m", self.offset_m))


@dataclass(frozen=True)
class Formation:
    """A validated formation graph.

    Attributes
    ----------
    name : str
        Human-readable name (shown in logs).
    drones : tuple of str
        Drone names; their order is the row order of every ``(n_drones, 3)`` array.
    links : tuple of Link
        The impedance links.

    Raises
    ------
    ValueError
        On duplicate or reserved names, unknown children or parents, self-links, duplicate links,
        drones without a link, or cycles; the message names the drone and the fix.
    """

    name: str
    drones: tuple[str, ...]
    links: tuple[Link, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "drones", tuple(self.drones))
        object.__setattr__(self, "links", tuple(self.links))
        _validate_graph(self.drones, self.links)

    @property
    def n_drones(self) -> int:
        """Number of drones."""
        return len(self.drones)

    @property
    def n_links(self) -> int:
        """Number of links."""
        return len(self.links)

    @functools.cached_property
    def index(self) -> dict[str, int]:
        """Row index of each drone name."""
        return {name: i for i, name in enumerate(self.drones)}

    @functools.cached_property
    def child_index(self) -> np.ndarray:
        """Row of each link's child, shape ``(n_links,)``."""
        return np.array([self.index[link.child] for link in self.links], dtype=np.intp)

    @functools.cached_property
    def parent_index(self) -> np.ndarray:
        """Row of each link's parent, shape ``(n_links,)``; the hand is row ``n_drones``."""
        rows = {**self.index, HAND: self.n_drones}
        return np.array([rows[link.parent] for link in self.links], dtype=np.intp)

    @functools.cached_property
    def offsets_m(self) -> np.ndarray:
        """Base offsets [m; world], shape ``(n_links, 3)``."""
        return np.array([link.offset_m for link in self.links], dtype=float).reshape(-1, 3)

    def parents_of(self, drone: str) -> tuple[str, ...]:
        """Names of the parents of ``drone`` (``"hand"`` for the root link)."""
        return tuple(self.links[i].parent for i in self._links_of[self.index[drone]])

    @functools.cached_property
    def _links_of(self) -> tuple[tuple[int, ...], ...]:
        """Link rows of each drone (as child)."""
        rows: list[list[int]] = [[] for _ in self.drones]
        for i, link in enumerate(self.links):
            rows[self.index[link.child]].append(i)
        return tuple(tuple(r) for r in rows)

    @functools.cached_property
    def order(self) -> tuple[int, ...]:
        """Drone rows in an order where every parent comes before its children."""
        return _topological_order(self.drones, self.links)

    @functools.cached_property
    def depth(self) -> np.ndarray:
        """Links on the longest path from the hand to each drone, shape ``(n_drones,)``."""
        depth = np.zeros(self.n_drones + 1, dtype=int)
        parent = self.parent_index
        for row in self.order:
            depth[row] = 1 + max(depth[parent[i]] for i in self._links_of[row])
        return depth[:-1]

    @functools.cached_property
    def nominal_m(self) -> np.ndarray:
        """Nominal drone positions relative to the hand [m; world], shape ``(n_drones, 3)``."""
        # Plain Python: one small mean per drone, far cheaper than a numpy call each.
        nominal = [(0.0, 0.0, 0.0)] * (self.n_drones + 1)
        parent = self.parent_index.tolist()
        for row in self.order:
            mine = self._links_of[row]
            terms = [(nominal[parent[i]], self.links[i].offset_m) for i in mine]
            nominal[row] = tuple(sum(p[a] + o[a] for p, o in terms) / len(mine) for a in range(3))
        return np.array(nominal[:-1])


def _validate_graph(drones: tuple[str, ...], links: tuple[Link, ...]) -> None:
    if not drones:
        raise ValueError("formation: has no drones; list at least one drone and a link from the hand")
    seen: set[str] = set()
    for name in drones:
        if not isinstance(name, str) or not name:
            raise ValueError(f"formation: drone names must be non-empty strings, got {name!r}")
        if name == HAND:
            raise ValueError(f"formation: {HAND!r} is the operator's hand; give the drone another name")
        if name in seen:
            raise ValueError(f"formation: drone {name!r} is listed twice; drone names must be unique")
        seen.add(name)
    pairs: set[tuple[str, str]] = set()
    for i, link in enumerate(links):
        where = f"formation: link {i} ({link.parent} -> {link.child})"
        if link.child not in seen:
            raise ValueError(f"{where}: unknown child {link.child!r}; add it to the drones or fix the name")
        if link.parent != HAND and link.parent not in seen:
            raise ValueError(f"{where}: unknown parent {link.parent!r}; use {HAND!r} or one of the drones: "
                             f"{', '.join(drones)}")
        if link.parent == link.child:
            raise ValueError(f"{where}: a drone cannot follow itself; give it another parent")
        if (link.child, link.parent) in pairs:
            raise ValueError(f"{where}: duplicate link; each child-parent pair may appear once")
        pairs.add((link.child, link.parent))
    children = {link.child for link in links}
    orphans = [name for name in drones if name not in children]
    if orphans:
        raise ValueError(f"formation: drone(s) {', '.join(orphans)} have no link; give each a parent "
                         f"({HAND!r} or another drone) and an offset_m")
    _topological_order(drones, links)


def _topological_order(drones: tuple[str, ...], links: tuple[Link, ...]) -> tuple[int, ...]:
    """Kahn's algorithm over the parent relation; a leftover means a cycle, which is named."""
    index = {name: i for i, name in enumerate(drones)}
    parents: list[set[int]] = [set() for _ in drones]
    children: list[list[int]] = [[] for _ in drones]
    for link in links:
        if link.parent != HAND:
            parents[index[link.child]].add(index[link.parent])
            children[index[link.parent]].append(index[link.child])
    waiting = [len(p) for p in parents]
    ready = collections.deque(i for i, n in enumerate(waiting) if n == 0)
    order: list[int] = []
    while ready:
        row = ready.popleft()
        order.append(row)
        for child in children[row]:
            waiting[child] -= 1
            if waiting[child] == 0:
                ready.append(child)
    if len(order) < len(drones):
        raise ValueError(f"formation: cycle {_find_cycle(drones, parents, set(order))}; every drone must "
                         f"reach the {HAND!r} through its parents without loops")
    return tuple(order)


def _find_cycle(drones: tuple[str, ...], parents: list[set[int]], done: set[int]) -> str:
    """Walk parents from a drone left over by the sort until a drone repeats; name the loop."""
    row = next(i for i in range(len(drones)) if i not in done)
    path: list[int] = []
    while row not in path:
        path.append(row)
        row = min(p for p in parents[row] if p not in done)
    loop = path[path.index(row):] + [row]
    return " -> ".join(drones[i] for i in reversed(loop))


def _names(n: int) -> tuple[str, ...]:
    return tuple(f"cf{i + 1}" for i in range(n))


def _check_positive_length(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name}: must be a positive length in metres, got {value!r}")
    return value


def rhombus(side_m: float = 0.5, impedance: ImpedanceParams = ImpedanceParams(),
            hand_distance_m: float | None = None) -> Formation:
    """The paper's four-drone rhombus (Fig. 2, eq. 5).

    Parameters
    ----------
    side_m : float
        Side ``L`` [m] (paper 0.5).
    impedance : ImpedanceParams
        Parameters shared by the five links (paper defaults).
    hand_distance_m : float, optional
        Distance from the hand to drone 1 [m]; ``side_m`` if not given.
    """
    side = _check_positive_length("side_m", side_m)
    reach = side if hand_distance_m is None else _check_positive_length("hand_distance_m", hand_distance_m)
    d = side / math.sqrt(2.0)
    links = (
        Link("cf1", HAND, (-reach, 0.0, 0.0), impedance),
        Link("cf2", "cf1", (-d, d, 0.0), impedance),
        Link("cf3", "cf1", (-d, -d, 0.0), impedance),
        Link("cf4", "cf2", (-d, -d, 0.0), impedance),
        Link("cf4", "cf3", (-d, d, 0.0), impedance),
    )
    return Formation("rhombus", _names(4), links)


def triangle(side_m: float = 0.4, impedance: ImpedanceParams = ImpedanceParams(),
             hand_distance_m: float | None = None) -> Formation:
    """The journal version's three-drone equilateral triangle.

    Drone 1 follows the hand, drone 2 follows drone 1, drone 3 follows drones 1 and 2, so every
    side of the triangle is an impedance link.

    Parameters
    ----------
    side_m : float
        Side [m] (journal 0.4).
    impedance : ImpedanceParams
        Parameters shared by the links.
    hand_distance_m : float, optional
        Distance from the hand to drone 1 [m]; ``side_m`` if not given.
    """
    side = _check_positive_length("side_m", side_m)
    reach = side if hand_distance_m is None else _check_positive_length("hand_distance_m", hand_distance_m)
    back = side * math.sqrt(3.0) / 2.0
    links = (
        Link("cf1", HAND, (-reach, 0.0, 0.0), impedance),
        Link("cf2", "cf1", (-back, side / 2.0, 0.0), impedance),
        Link("cf3", "cf1", (-back, -side / 2.0, 0.0), impedance),
        Link("cf3", "cf2", (0.0, -side, 0.0), impedance),
    )
    return Formation("triangle", _names(3), links)


def line(n: int, spacing_m: float = 0.5, impedance: ImpedanceParams = ImpedanceParams()) -> Formation:
    """``n`` drones in a line behind the hand, each following the one in front.

    Parameters
    ----------
    n : int
        Number of drones (>= 1).
    spacing_m : float
        Distance between neighbours and from the hand to drone 1 [m].
    impedance : ImpedanceParams
        Parameters shared by the links.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n: must be a whole number >= 1, got {n!r}")
    spacing = _check_positive_length("spacing_m", spacing_m)
    names = _names(n)
    links = tuple(Link(names[i], HAND if i == 0 else names[i - 1], (-spacing, 0.0, 0.0), impedance)
                  for i in range(n))
    return Formation(f"line{n}", names, links)


def grid(rows: int, cols: int, spacing_m: float = 0.5,
         impedance: ImpedanceParams = ImpedanceParams()) -> Formation:
    """A ``rows x cols`` grid behind the hand (rows along -x, columns along y, centred).

    The middle drone of the first row follows the hand; the first row spreads out from it; every
    later drone follows the drone in front of it and, off the middle column, its neighbour
    towards the middle (two parents, like the rhombus's drone 4).

    Parameters
    ----------
    rows, cols : int
        Grid size (>= 1 each).
    spacing_m : float
        Distance between neighbours and from the hand to the first row [m].
    impedance : ImpedanceParams
        Parameters shared by the links.
    """
    for label, value in (("rows", rows), ("cols", cols)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{label}: must be a whole number >= 1, got {value!r}")
    s = _check_positive_length("spacing_m", spacing_m)
    names = _names(rows * cols)
    mid = (cols - 1) // 2

    def name(r: int, c: int) -> str:
        return names[r * cols + c]

    links: list[Link] = []
    for r in range(rows):
        for c in range(cols):
            toward_mid = c + 1 if c < mid else c - 1
            side_offset = (0.0, s if c > mid else -s, 0.0)
            if r == 0 and c == mid:
                links.append(Link(name(0, c), HAND, (-s, (mid - (cols - 1) / 2.0) * s, 0.0), impedance))
            elif r == 0:
                links.append(Link(name(0, c), name(0, toward_mid), side_offset, impedance))
            else:
                links.append(Link(name(r, c), name(r - 1, c), (-s, 0.0, 0.0), impedance))
                if c != mid:
                    links.append(Link(name(r, c), name(r, toward_mid), side_offset, impedance))
    return Formation(f"grid{rows}x{cols}", names, tuple(links))
