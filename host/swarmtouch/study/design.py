"""The order of a session's trials: every pattern exactly ``repeats`` times, randomised from a
seed, never the same pattern twice in a row unless nothing else is left.

Two designs:

- ``"shuffled"``: one random sequence over the whole session (the paper's "random order").
  Each position is drawn among the patterns still owed, in proportion to how many times each is
  owed, and only where the rest can still be arranged without an immediate repeat.
- ``"blocked"``: ``repeats`` blocks, each a random permutation of the patterns (balanced over
  time as well, so fatigue and learning spread evenly across patterns), with no repeat across a
  block boundary.

- ``"latin"``: ``repeats`` blocks, each a row of a balanced Latin square (Williams design: every
  pattern takes every position once, and follows every other pattern equally often, so order
  and carry-over effects cancel across participants). The participant's counterbalancing
  number picks the first row; later blocks take the rows after it. The seed is not used.

The same seed always gives the same order (it uses only :class:`random.Random` draws whose
algorithm Python keeps stable), and the order is also stored with the session, so a resumed
session continues the very same sequence.
"""

from __future__ import annotations

import random
from collections.abc import Mapping, Sequence

ORDER_MODES = ("shuffled", "blocked", "latin")


def can_follow(counts: Mapping[str, int], previous: str | None) -> bool:
    """Whether ``counts`` (pattern -> times still owed) can be arranged with no immediate repeat
    and without starting with ``previous``.

    With ``n`` trials left, a pattern can take at most every other position: ``(n + 1) // 2``,
    or ``n // 2`` for the pattern just played (it cannot take the first position).
    """
    left = sum(counts.values())
    for name, count in counts.items():
        most = left // 2 if name == previous else (left + 1) // 2
        if count > most:
            return False
    return True


def _shuffled(names: Sequence[str], repeats: int, rng: random.Random) -> list[str]:
    owed = {name: repeats for name in names}
    order: list[str] = []
    previous: str | None = None
    for _ in range(repeats * len(names)):
        candidates = []
        for name, count in owed.items():
            if count == 0 or name == previous:
                continue
            owed[name] -= 1
            if can_follow(owed, name):
                candidates.append(name)
            owed[name] += 1
        if not candidates:  # only the pattern just played is left: a repeat is unavoidable
            candidates = [name for name, count in owed.items() if count]
        weights = [owed[name] for name in candidates]
        draw = rng.random() * sum(weights)
        chosen = candidates[-1]
        for name, weight in zip(candidates, weights):
            if draw < weight:
                chosen = name
                break
            draw -= weight
        owed[chosen] -= 1
        order.append(chosen)
        previous = chosen
    return order


def _blocked(names: Sequence[str], repeats: int, rng: random.Random) -> list[str]:
    order: list[str] = []
    for _ in range(repeats):
        block = list(names)
        rng.shuffle(block)
        if order and len(block) > 1 and block[0] == order[-1]:
            swap = rng.randrange(1, len(block))  # any other position; the block stays a permutation
            block[0], block[swap] = block[swap], block[0]
        order.extend(block)
    return order


def williams_square(n: int) -> list[list[int]]:
    """A balanced Latin square of ``n`` conditions (Williams 1949), as rows of indices.

    ``n`` rows for even ``n``; for odd ``n`` no single square is balanced, so the ``2n`` rows of a
    square and its mirror image. Every index is at every position equally often, and every
    ordered pair of neighbours occurs equally often.
    """
    if n < 1:
        raise ValueError("a Latin square needs at least one condition")
    first, low, high = [0], 1, n - 1
    while len(first) < n:  # 0, 1, n-1, 2, n-2, ...
        first.append(low)
        low += 1
        if len(first) < n:
            first.append(high)
            high -= 1
    rows = [[(c + r) % n for c in first] for r in range(n)]
    return rows if n % 2 == 0 else rows + [row[::-1] for row in rows]


def _latin(names: Sequence[str], repeats: int, row: int) -> list[str]:
    square = williams_square(len(names))
    order: list[str] = []
    index = row % len(square)
    for _ in range(repeats):
        for step in range(len(square)):  # the next row that does not repeat the last pattern
            candidate = square[(index + step) % len(square)]
            if not order or len(names) < 3 or names[candidate[0]] != order[-1]:
                break
        order.extend(names[i] for i in candidate)
        index = (index + step + 1) % len(square)
    return order


def trial_order(names: Sequence[str], repeats: int, seed: int, mode: str = "shuffled",
                row: int = 0) -> tuple[str, ...]:
    """The session's pattern for every trial, in order.

    Parameters
    ----------
    names : sequence of str
        The patterns, each presented ``repeats`` times.
    repeats : int
        Presentations of each pattern (the paper: 10).
    seed : int
        Seeds :class:`random.Random`; record it to reproduce the order.
    mode : {"shuffled", "blocked", "latin"}
        See the module docstring.
    row : int
        For ``"latin"``: the first row of the Latin square (the participant's counterbalancing
        number minus one).

    Returns
    -------
    tuple of str
        ``len(names) * repeats`` names.

    Raises
    ------
    ValueError
        For no patterns, a repeated name, ``repeats < 1`` or an unknown mode.
    """
    if not names or len(set(names)) != len(names):
        raise ValueError(f"patterns: must name at least one pattern, each once, got {list(names)!r}")
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"repeats: must be a whole number >= 1, got {repeats!r}")
    rng = random.Random(seed)
    if mode == "shuffled":
        return tuple(_shuffled(names, repeats, rng))
    if mode == "blocked":
        return tuple(_blocked(names, repeats, rng))
    if mode == "latin":
        return tuple(_latin(names, repeats, row))
    raise ValueError(f"order: must be one of {', '.join(ORDER_MODES)}, got {mode!r}")
