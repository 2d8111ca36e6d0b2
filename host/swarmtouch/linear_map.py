"""A fixed sparse linear map over rows of points, fast for a few drones and for thousands.

The controller's gathers (a goal is a weighted sum of parent positions, a link length needs the
difference of two positions) are all ``y = M x`` for a fixed sparse ``M`` applied to an
``(n, 3)`` array. For a small swarm a dense ``M.dot(x)`` is one C call, far cheaper than numpy
fancy indexing followed by a reduction; for a large one a CSR product keeps the cost linear.

Caution for callers: a dense product spreads a NaN in any row of ``x`` to every output row
(``0 * NaN = NaN``); give it finite input.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse

DENSE_MAX_ENTRIES = 4096
"""Maps with at most this many entries (rows x columns) are applied densely."""


class LinearMap:
    """``y = M x`` for a fixed sparse ``M`` given by its entries.

    Parameters
    ----------
    rows, cols : array_like of int
        Positions of the entries (repeated positions add up).
    weights : array_like of float
        Values of the entries.
    shape : tuple of 2 int
        ``(n_out, n_in)``.
    """

    def __init__(self, rows, cols, weights, shape: tuple[int, int]) -> None:
        rows = np.asarray(rows, dtype=np.intp)
        cols = np.asarray(cols, dtype=np.intp)
        weights = np.broadcast_to(np.asarray(weights, dtype=float), rows.shape)
        self.shape = shape
        if shape[0] * shape[1] <= DENSE_MAX_ENTRIES:
            dense = np.zeros(shape)
            np.add.at(dense, (rows, cols), weights)
            self.matrix = dense
        else:
            self.matrix = scipy.sparse.csr_array((weights, (rows, cols)), shape=shape)
        self.apply = self.matrix.dot
        """``apply(x)``: the product ``M x`` for ``x`` of shape ``(n_in, k)``, a fresh array."""

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.apply(x)


def differences(first, second, n_in: int) -> LinearMap:
    """The map ``x -> x[first] - x[second]`` (one output row per pair)."""
    first = np.asarray(first, dtype=np.intp)
    second = np.asarray(second, dtype=np.intp)
    rows = np.arange(len(first))
    return LinearMap(np.concatenate([rows, rows]), np.concatenate([first, second]),
                     np.concatenate([np.ones(len(first)), -np.ones(len(second))]), (len(first), n_in))


_ONES3 = np.ones(3)


def row_norms_sq(a: np.ndarray) -> np.ndarray:
    """Squared norm of each row of an ``(m, 3)`` array.

    One elementwise product and one matrix-vector product: for the few rows of a small swarm this
    is cheaper than a reduction along an axis.
    """
    return (a * a).dot(_ONES3)
