"""The upper bound: the initial FIB (or QMDP) bound, lowered by values at sampled beliefs.

Between the sampled beliefs ("points") the bound is the sawtooth interpolation: at a
belief x, the corners' plane ``x . corner`` lowered by each point's gap below that plane,
scaled by ``min_s x(s) / b_i(s)`` (0 unless the point's support lies inside x's); the
bound is the smaller of that and the initial bound. A value at a corner belief e_s
lowers ``corner[s]`` instead of adding a point. Values only fall, so the bound stays valid
whatever is added.

- :class:`DenseSawtooth`: numpy over dense beliefs;
- :class:`Hull1D`: two-state models, the exact lower convex hull of the (b[1], value)
  points instead (a tighter, equally cheap bound in one dimension);
- :class:`SparseSawtooth`: sparse points for the compiled kernels, chained by the first
  state of their support (a point can only lower the bound at a belief that holds its
  first state), with a log of the points touched so that a cached bound is brought up
  to date against those only.

Each takes a tree node (its belief ``node.b``; ``node.point``, the point it owns) in
:meth:`add`.
"""

from __future__ import annotations

import numpy as np

from ..jit import kernels
from .arrays import GrowableRows

__all__ = ["DenseSawtooth", "Hull1D", "SparseSawtooth"]

CORNER = 1.0 - 1e-12  # a belief with this much mass on one state is that corner


class DenseSawtooth:
    """Points as dense rows; the bound at many beliefs in a few numpy products."""

    def __init__(self, Q: np.ndarray, corner: np.ndarray):
        S = len(corner)
        self.Q = Q  # (S, A): the initial bound is max_a x . Q[:, a]
        self.corner = corner.copy()
        self.points = GrowableRows(S)
        self.inv = GrowableRows(S)  # 1 / b_i(s) on the support, else 0
        self.pen = GrowableRows(S)  # 0 on the support, else inf
        self.mask = GrowableRows(S, dtype=np.float32)  # 1 on the support
        self.values = np.zeros(64)  # the value at each point
        self.depth: np.ndarray | None = None  # each point's gap below the plane (cached)

    def at(self, X: np.ndarray, total: np.ndarray | None = None) -> np.ndarray:
        """The bound at the (unnormalised) rows of X (the bound is homogeneous)."""
        fib = (X @ self.Q).max(axis=1)
        base = X @ self.corner
        n = self.points.n
        if n == 0:
            return np.minimum(fib, base)
        if self.depth is None or len(self.depth) != n:
            self.depth = self.values[:n] - self.points.view @ self.corner
        inv, pen = self.inv.view, self.pen.view
        if len(self.corner) <= 16:
            ratio = (X[:, None, :] * inv[None] + pen[None]).min(axis=2)  # (M, N)
        else:
            # The ratio is 0 unless the point's support lies inside the row's support.
            outside = (X == 0).astype(np.float32) @ self.mask.view.T > 0.5  # (M, N)
            ratio = np.zeros((len(X), n))
            m_idx, i_idx = np.nonzero(~outside)
            if len(m_idx):
                ratio[m_idx, i_idx] = (X[m_idx] * inv[i_idx] + pen[i_idx]).min(axis=1)
        saw = base + np.minimum((ratio * self.depth[None]).min(axis=1), 0.0)
        return np.minimum(fib, saw)

    def at_belief(self, b: np.ndarray) -> float:
        """The bound at one belief."""
        return float(self.at(b[None])[0])

    def add(self, node, value: float) -> None:
        b = node.b
        top = int(np.argmax(b))
        if b[top] >= CORNER:
            if value < self.corner[top]:
                self.corner[top] = value
                self.depth = None
            return
        self.depth = None
        if node.point >= 0:
            self.values[node.point] = min(self.values[node.point], value)
            return
        node.point = self.points.append(b)
        pos = b > 0
        self.inv.append(np.where(pos, 1.0 / np.where(pos, b, 1.0), 0.0))
        self.pen.append(np.where(pos, 0.0, np.inf))
        self.mask.append(pos.astype(np.float32))
        if node.point >= len(self.values):
            self.values = np.concatenate([self.values, np.zeros_like(self.values)])
        self.values[node.point] = value

    @property
    def nbytes(self) -> int:
        return sum(g.data.nbytes for g in (self.points, self.inv, self.pen, self.mask))


class Hull1D:
    """Two-state models: the lower convex hull of the (x = b[1], value) points, the two
    corners included; the bound at x is the hull's value there (and at most FIB's)."""

    def __init__(self, Q: np.ndarray, corner: np.ndarray):
        self.Q = Q
        self.x = np.array([0.0, 1.0])
        self.v = corner.copy()

    def at(self, X: np.ndarray, total: np.ndarray | None = None) -> np.ndarray:
        """The bound at the (unnormalised) rows of X; ``total``, their sums if known."""
        fib = (X @ self.Q).max(axis=1)
        tot = np.add.reduce(X, axis=1) if total is None else total
        x = X[:, 1] / np.maximum(tot, 1e-300)  # 0 where the row is 0
        return np.minimum(fib, tot * np.interp(x, self.x, self.v))

    def at_belief(self, b: np.ndarray) -> float:
        """The bound at one belief."""
        tot = b[0] + b[1]
        x = b[1] / tot if tot > 0 else 0.0
        return min(float((b @ self.Q).max()), float(tot * np.interp(x, self.x, self.v)))

    def add(self, node, value: float) -> None:
        b = node.b
        top = int(np.argmax(b))
        self.insert(float(top) if b[top] >= CORNER else float(b[1]), value)

    def insert(self, x: float, v: float) -> None:
        hx, hv = self.x, self.v
        if v >= np.interp(x, hx, hv) - 1e-15:
            return  # already implied by the hull
        i = int(hx.searchsorted(x))
        if i < len(hx) and hx[i] == x:
            hv = hv.copy()
            hv[i] = v
        else:
            hx = np.concatenate((hx[:i], (x,), hx[i:]))
            hv = np.concatenate((hv[:i], (v,), hv[i:]))
        # Restore convexity: drop neighbours that now lie above the chord through x.
        j = i + 1
        while j + 1 < len(hx) and _cross(hx[i], hv[i], hx[j], hv[j], hx[j + 1], hv[j + 1]) <= 0:
            j += 1
        k = i - 1
        while k - 1 >= 0 and _cross(hx[k - 1], hv[k - 1], hx[k], hv[k], hx[i], hv[i]) <= 0:
            k -= 1
        keep = np.ones(len(hx), dtype=bool)
        keep[i + 1:j] = False
        keep[k + 1:i] = False
        self.x, self.v = hx[keep], hv[keep]

    @property
    def nbytes(self) -> int:
        return self.x.nbytes + self.v.nbytes


def _cross(x0, v0, x1, v1, x2, v2) -> float:
    # > 0 when (x1, v1) lies strictly below the chord from (x0, v0) to (x2, v2).
    return (x1 - x0) * (v2 - v0) - (v1 - v0) * (x2 - x0)


class SparseSawtooth:
    """Points as one CSR (``p_idx``, ``p_val`` by ``p_ptr``), chained by first state
    (``head[s]`` -> point -> ``chain[point]`` -> ...); see :mod:`rover_mj.pomdp.kernels`."""

    def __init__(self, Q: np.ndarray, corner: np.ndarray, cap: int = 64):
        S = len(corner)
        self.Q = np.ascontiguousarray(Q)
        self.corner = corner.copy()
        self.p_idx = np.zeros(cap, dtype=np.int64)
        self.p_val = np.zeros(cap)
        self.p_ptr = np.zeros(cap + 1, dtype=np.int64)
        self.p_gap = np.zeros(cap)  # each point's value minus the corners' plane there
        self.p_values = np.zeros(cap)
        self.head = np.full(S, -1, dtype=np.int64)
        self.chain = np.full(cap, -1, dtype=np.int64)
        self.n_points = 0
        self.gaps_stale = False  # a corner fell: p_gap must be recomputed
        self.touched = np.zeros(256, dtype=np.int64)  # points added or lowered, in order
        self.n_touched = 0

    def refresh(self) -> None:
        """Recomputes the points' gaps after corners fell."""
        if self.gaps_stale:
            kernels.point_offsets(self.p_idx, self.p_val, self.p_ptr, self.n_points,
                                  self.corner, self.p_values, self.p_gap)
            self.gaps_stale = False

    def parts(self, idx, val, ptr, scratch) -> tuple[np.ndarray, np.ndarray]:
        """The initial bound and the sawtooth at each belief of the batch (the bound is
        the smaller)."""
        return kernels.upper_parts(idx, val, ptr, self.Q, self.corner, self.p_idx,
                                   self.p_val, self.p_ptr, self.p_gap, self.head,
                                   self.chain, scratch)

    def lower_saw(self, idx, val, ptr, since: int, saw: np.ndarray, scratch) -> None:
        """Lowers ``saw``, the sawtooth at the batch when ``n_touched`` was ``since``, by
        the points touched after and the corners now."""
        kernels.points_saw(idx, val, ptr, self.touched[since:self.n_touched], self.corner,
                           self.p_idx, self.p_val, self.p_ptr, self.p_gap, saw, scratch)

    def touch(self, point: int) -> None:
        if self.n_touched == len(self.touched):
            self.touched = np.concatenate([self.touched, np.empty_like(self.touched)])
        self.touched[self.n_touched] = point
        self.n_touched += 1

    def add(self, node, value: float) -> None:
        idx, val = node.b
        if len(idx) == 1:
            s = int(idx[0])
            if value < self.corner[s]:
                self.corner[s] = value
                self.gaps_stale = True
            return
        if node.point >= 0:
            i = node.point
            if value < self.p_values[i]:
                self.p_values[i] = value
                self.p_gap[i] = value - float(val @ self.corner[idx])
                self.touch(i)
            return
        i = self.n_points
        start = self.p_ptr[i]
        if i + 1 >= len(self.p_values):
            self.p_gap = _doubled(self.p_gap, 0)
            self.p_values = _doubled(self.p_values, 0)
            self.chain = _doubled(self.chain, -1)
            self.p_ptr = np.concatenate([self.p_ptr, np.zeros(len(self.p_ptr) - 1,
                                                              dtype=np.int64)])
        if start + len(idx) > len(self.p_idx):
            grow = max(len(self.p_idx), len(idx))
            self.p_idx = np.concatenate([self.p_idx, np.zeros(grow, dtype=np.int64)])
            self.p_val = np.concatenate([self.p_val, np.zeros(grow)])
        self.p_idx[start:start + len(idx)] = idx
        self.p_val[start:start + len(idx)] = val
        self.p_ptr[i + 1] = start + len(idx)
        self.p_values[i] = value
        self.p_gap[i] = value - float(val @ self.corner[idx])
        first = int(idx[0])
        self.chain[i] = self.head[first]
        self.head[first] = i
        self.n_points += 1
        node.point = i
        self.touch(i)

    @property
    def nbytes(self) -> int:
        return sum(x.nbytes for x in (self.p_idx, self.p_val, self.p_ptr, self.p_gap,
                                      self.p_values, self.chain))


def _doubled(arr: np.ndarray, fill) -> np.ndarray:
    return np.concatenate([arr, np.full_like(arr, fill)])
