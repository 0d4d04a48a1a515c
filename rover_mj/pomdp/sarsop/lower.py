"""The lower bound: a set of alpha vectors, each the value of a conditional plan.

Vector i is the plan "do ``actions[i]``, then after observation o follow vector
``successors[i][o]``". The first A vectors are the blind policies (their successors are
themselves). The bound at a belief is the best vector's value there.

Two stores of the same set: :class:`DenseVectors` (rows, numpy products) and
:class:`SparseVectors` (by state, ``GT[s, i]``, for the compiled kernels, where the value
of a sparse belief against every vector is a sum of contiguous rows).
"""

from __future__ import annotations

import numpy as np

from ..jit import kernels
from .arrays import GrowableRows

__all__ = ["DenseVectors", "Plans", "SparseVectors", "surface_1d"]


# A line best on less of [0, 1] than this is dropped: it lifts the set's value by at most
# this times the difference of two vectors' slopes.
SLIVER = 1e-12


def surface_1d(G: np.ndarray) -> np.ndarray:
    """The vectors of a two-state model that are best at some belief: those on the upper
    surface of the lines ``G[i, 0] + (G[i, 1] - G[i, 0]) x`` over x = b[1] in [0, 1]
    (sorted indices; of equal vectors the first). Keeping these keeps the set's value at
    every belief, so no successor needs keeping (:meth:`Plans.closure`): the policy that
    acts by the best vector earns at least the set's value wherever the full set's did.

    The convex-hull trick: by slope, then intercept, each line pops the lines it and the
    one before leave nowhere best; then the lines best only outside [0, 1], or on less
    than ``SLIVER`` of it (a tie at an end, by rounding), go."""
    c, m = G[:, 0], G[:, 1] - G[:, 0]
    hull: list[int] = []
    for i in np.lexsort((-np.arange(len(G)), c, m)).tolist():
        if hull and m[hull[-1]] == m[i]:
            hull.pop()  # the same slope, an intercept as high (sorted): i replaces it
        while len(hull) >= 2:
            j, k = hull[-2], hull[-1]
            # k is best nowhere once i crosses j at or left of where k crosses j
            if (c[j] - c[i]) * (m[k] - m[j]) <= (c[j] - c[k]) * (m[i] - m[j]):
                hull.pop()
            else:
                break
        hull.append(i)
    h = np.array(hull, dtype=np.int64)
    cross = (c[h[:-1]] - c[h[1:]]) / (m[h[1:]] - m[h[:-1]])  # where line k hands over to k+1
    lo = np.concatenate([[-np.inf], cross])
    hi = np.concatenate([cross, [np.inf]])
    return np.sort(h[np.minimum(hi, 1.0) - np.maximum(lo, 0.0) > SLIVER])


class Plans:
    """Each vector's action and successor vectors, and the pruning rule's closure."""

    def __init__(self, n_actions: int, n_observations: int):
        self.actions: list[int] = list(range(n_actions))
        self.successors: list[np.ndarray] = [np.full(n_observations, a, dtype=np.int64)
                                             for a in range(n_actions)]

    def add(self, a: int, successors: np.ndarray) -> None:
        self.actions.append(int(a))
        self.successors.append(np.array(successors, dtype=np.int64))

    def closure(self, keep: np.ndarray) -> np.ndarray:
        """Returns ``keep`` with every vector's successors, theirs, and so on (sorted).

        The policy that picks the best vector at each belief earns at least the best
        vector's value only while that vector's successors stay in the set: pruning one
        away can leave the set's value at the start belief above what its policy earns.
        So a vector is only dropped when no kept vector leads to it."""
        succ = np.stack(self.successors)
        mask = np.zeros(len(succ), dtype=bool)
        mask[keep] = True
        frontier = np.asarray(keep)
        while len(frontier):
            nxt = np.unique(succ[frontier])
            frontier = nxt[~mask[nxt]]
            mask[frontier] = True
        return np.flatnonzero(mask)

    def keep(self, kept: np.ndarray) -> np.ndarray:
        """Keeps the plans ``kept`` (increasing, closed), renumbered; returns the map
        from old index to new (-1 for a dropped one)."""
        remap = np.full(len(self.actions), -1, dtype=np.int64)
        remap[kept] = np.arange(len(kept))
        self.actions = [self.actions[k] for k in kept]
        self.successors = [remap[self.successors[k]] for k in kept]
        return remap


class DenseVectors:
    """The vectors as rows of a (N, S) array."""

    def __init__(self, blind: np.ndarray, n_observations: int):
        A, S = blind.shape
        self.rows = GrowableRows(S, cap=max(64, 4 * A))
        for alpha in blind:
            self.rows.append(alpha)
        self.plans = Plans(A, n_observations)

    @property
    def n(self) -> int:
        return self.rows.n

    @property
    def view(self) -> np.ndarray:
        return self.rows.view

    @property
    def spare(self) -> int:
        """Vectors the store takes before it must grow."""
        return self.rows.data.shape[0] - self.rows.n

    def add(self, alpha: np.ndarray, a: int, successors: np.ndarray) -> int:
        self.plans.add(a, successors)
        return self.rows.append(alpha)

    def values(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The bound at the (unnormalised) rows of X and the best vector of each."""
        vals = X @ self.rows.view.T
        return vals.max(axis=1), vals.argmax(axis=1)

    def keep(self, kept: np.ndarray) -> np.ndarray:
        rows = GrowableRows(self.rows.data.shape[1], cap=max(64, 2 * len(kept)))
        for k in kept:
            rows.append(self.rows.view[k])
        self.rows = rows
        return self.plans.keep(kept)

    def matrix(self) -> np.ndarray:
        """The vectors, (N, S), a copy."""
        return self.rows.view.copy()

    @property
    def nbytes(self) -> int:
        return self.rows.data.nbytes


class SparseVectors:
    """The vectors by state: ``GT[s, i]``, (S, capacity), a view of one flat buffer that
    grows by a quarter when full, in place (:func:`kernels.restride`: no second copy is
    ever held). The rows' spare columns are resident too, so the growth is kept small: a
    quarter costs a few more moves of the buffer than a half (each one memmove of it) and
    leaves at most a fifth of the store unused, not a third.

    ``epoch`` counts the prunes: an index into the set is only meaningful within one."""

    def __init__(self, blind: np.ndarray, n_observations: int):
        A, S = blind.shape
        self.S = S
        self.cap = max(64, 2 * A)
        self.buf = np.zeros(S * self.cap)
        self.GT = self.buf.reshape(S, self.cap)
        self.GT[:, :A] = blind.T
        self.n = A
        self.plans = Plans(A, n_observations)
        self.epoch = 0

    def resize(self, cap: int) -> None:
        """Sets the capacity to ``cap`` (>= n) in place."""
        S, old = self.S, self.cap
        self.GT = None  # the buffer must have no other view while it is resized
        if cap > old:
            self.buf.resize(S * cap, refcheck=True)
            kernels.restride(self.buf, S, old, cap, self.n)
        else:
            kernels.restride(self.buf, S, old, cap, self.n)
            self.buf.resize(S * cap, refcheck=True)
        self.cap = cap
        self.GT = self.buf.reshape(S, cap)

    @property
    def spare(self) -> int:
        """Vectors the store takes before it must grow."""
        return self.cap - self.n

    def add(self, alpha: np.ndarray, a: int, successors: np.ndarray) -> int:
        if self.n == self.cap:
            self.resize(self.n + max(64, self.n // 4))
        kernels.set_column(self.GT, self.n, alpha)
        self.plans.add(a, successors)
        self.n += 1
        return self.n - 1

    def values(self, idx, val, ptr, first: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """The best value over the vectors ``first..n-1`` at each belief of the batch
        ``(idx, val, ptr)`` and that vector's index (see :func:`kernels.lower_values`)."""
        return kernels.lower_values(idx, val, ptr, self.GT, first, self.n)

    def keep(self, kept: np.ndarray) -> np.ndarray:
        kernels.keep_columns(self.GT, kept)
        self.n = len(kept)
        self.epoch += 1
        return self.plans.keep(kept)

    def matrix(self) -> np.ndarray:
        """The vectors (N, S): a transposed view of the store, shrunk to N first (the
        store stays valid for reading; adding a vector grows it again)."""
        if self.cap != self.n:
            self.resize(self.n)
        return self.GT.T

    @property
    def nbytes(self) -> int:
        return self.buf.nbytes
