"""Goals from the formation graph (eq. 5 for any graph), and THE sign convention.

Sign convention (the one place it is defined)
---------------------------------------------
For every link from a parent (the hand or a drone) to a child drone, on each world axis::

    M x'' + D x' + K x = F,      F = Kv * v_hand                      (eq. 1, 3)
    goal_child = mean over the child's links of (parent + offset + x)  (eq. 5)

``x`` (``x_imp``) is *added* to the goal. With the paper's ``Kv < 0`` the force, and so ``x``,
points against the hand velocity: every drone lags its parent along the hand's motion, and the
lags add up along the chain, so displacement grows with the distance from the hand (Fig. 7).
When the hand moves away from the formation (pulling it), every link lengthens and the formation
stretches along the motion (Fig. 5-6); pushing it shortens the links. When the hand stops, every
``x`` decays to zero and the formation returns to its nominal shape. The paper's eq. (5) prints
the opposite sign on the hand link; this convention is the one its text and figures describe. A
positive ``Kv`` would make drones lead their parents instead.

Parent positions are the parents' *measured* positions (the paper: each robot relies on its
neighbours' local positions), or, with ``parent_positions = "goals"``, the parents' goals of the
same tick (a rigid chain of goals that ignores tracking errors). Root links use the hand position.
"""

from __future__ import annotations

import numpy as np

from swarmtouch.controller.formation import Formation
from swarmtouch.linear_map import LinearMap


class GoalComposer:
    """Computes eq. (5) for every drone of a formation, vectorised over links.

    Parameters
    ----------
    formation : Formation
        The graph.
    parent_positions : str
        ``"measured"`` or ``"goals"`` (see the module docs).
    """

    def __init__(self, formation: Formation, parent_positions: str = "measured") -> None:
        n, n_links = formation.n_drones, formation.n_links
        child, parent = formation.child_index, formation.parent_index
        weight = 1.0 / np.bincount(child, minlength=n)[child]
        self._n = n
        # Work rows: the drones, the hand (row n), then the links' corrections (rows n+1 ...).
        self._work = np.zeros((n + 1 + n_links, 3))
        if parent_positions == "measured":
            levels = [np.arange(n_links)]
        else:
            depth = formation.depth[child]
            levels = [np.flatnonzero(depth == d) for d in range(1, int(depth.max()) + 1)]
        self._steps = []
        for links in levels:
            targets, out_row = np.unique(child[links], return_inverse=True)
            both = np.concatenate([out_row, out_row])
            cols = np.concatenate([parent[links], n + 1 + links])
            weights = np.concatenate([weight[links], weight[links]])
            gather = LinearMap(both, cols, weights, (len(targets), len(self._work)))
            offsets = LinearMap(out_row, links, weight[links], (len(targets), n_links))(formation.offsets_m)
            self._steps.append((targets, gather, offsets))
        self._one_step = len(self._steps) == 1

    def compose(self, drone_pos_m: np.ndarray, hand_pos_m: np.ndarray, x_imp_m: np.ndarray,
                rotation: np.ndarray | None = None) -> np.ndarray:
        """Raw goals for every drone.

        Parameters
        ----------
        drone_pos_m : ndarray, shape (n_drones, 3)
            Parent positions of the drones [m; world] (finite: stand in for untracked drones).
        hand_pos_m : ndarray, shape (3,)
            Hand position [m; world] (finite).
        x_imp_m : ndarray, shape (n_links, 3)
            Impedance corrections per link [m].
        rotation : ndarray, shape (3, 3), optional
            Rotation applied to the base offsets (formation yaw).

        Returns
        -------
        ndarray, shape (n_drones, 3)
            Goals [m; world], a fresh array.
        """
        work, n = self._work, self._n
        work[:n] = drone_pos_m
        work[n] = hand_pos_m
        work[n + 1:] = x_imp_m
        for targets, gather, offsets in self._steps:
            if rotation is not None:
                offsets = offsets @ rotation.T
            goals = gather.apply(work) + offsets
            if self._one_step:
                # Every drone has a link, so the single pass yields all drones in row order.
                return goals
            work[targets] = goals
        return work[:n].copy()

