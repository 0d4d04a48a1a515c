"""Compiled inner loops of SARSOP on sparse models (numba, cached; imported at first use,
:class:`.jit.Compiled`).

Beliefs are sparse: sorted state indices and their probabilities (or, for the successors
of a belief, the unnormalised products p(o | b, a) b'). A batch of Q beliefs is one
CSR-like triple ``(idx, val, ptr)``: belief q is ``idx[ptr[q]:ptr[q+1]]`` with
``val[ptr[q]:ptr[q+1]]``.

The model's transitions are one stacked CSR ``(t_ptr (A, S+1), t_ind, t_dat)``: the row
of (a, s) is ``t_ind[t_ptr[a, s]:t_ptr[a, s+1]]``. ``Z`` is dense (A, S, O).

The lower bound's vectors are stored by state, ``GT[s, i]`` (S, capacity): the value of a
sparse belief against every vector is then a sum of contiguous rows.

The upper bound's sawtooth points are sparse beliefs too, chained by the first state of
their support (``head[s]`` -> point -> ``chain[point]`` -> ...): a point can only lower
the bound at a belief whose support holds its whole support, hence its first state, so a
query only visits the points chained from the states it holds.

Every kernel takes a ``scratch`` (S,) float array that is all zeros on entry and on exit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .jit import JIT

__all__ = ["backup_vector", "expand", "keep_columns", "lower_values", "point_offsets",
           "points_saw", "restride", "set_column", "upper_parts"]


@njit(**JIT)
def expand(idx, val, t_ptr, t_ind, t_dat, Z, scratch, mark):
    """Returns the successors of the sparse belief (idx, val): a batch (out_idx, out_val,
    out_ptr) of A*O unnormalised beliefs (row a*O + o, support sorted, zeros dropped) and
    p (A, O) = their totals. ``mark`` (S,) int64 must be all -1 on entry (restored)."""
    A, _, O = Z.shape
    cap = 0
    for a in range(A):
        for j in range(len(idx)):
            s = idx[j]
            cap += t_ptr[a, s + 1] - t_ptr[a, s]
    out_idx = np.empty(cap * O, dtype=np.int64)
    out_val = np.empty(cap * O)
    out_ptr = np.zeros(A * O + 1, dtype=np.int64)
    p = np.zeros((A, O))
    touched = np.empty(cap, dtype=np.int64)
    n = 0
    for a in range(A):
        m = 0
        for j in range(len(idx)):
            s = idx[j]
            w = val[j]
            for k in range(t_ptr[a, s], t_ptr[a, s + 1]):
                s2 = t_ind[k]
                if mark[s2] < 0:
                    mark[s2] = 1
                    touched[m] = s2
                    m += 1
                scratch[s2] += w * t_dat[k]
        support = np.sort(touched[:m])
        for o in range(O):
            total = 0.0
            for j in range(m):
                s2 = support[j]
                v = scratch[s2] * Z[a, s2, o]
                if v > 0.0:
                    out_idx[n] = s2
                    out_val[n] = v
                    total += v
                    n += 1
            out_ptr[a * O + o + 1] = n
            p[a, o] = total
        for j in range(m):
            scratch[support[j]] = 0.0
            mark[support[j]] = -1
    return out_idx[:n], out_val[:n], out_ptr, p


@njit(**JIT)
def _by_state(idx, ptr):
    # The batch's entries in state order, and the belief each belongs to.
    Q = len(ptr) - 1
    m = ptr[Q]
    owner = np.empty(m, dtype=np.int64)
    for q in range(Q):
        owner[ptr[q]:ptr[q + 1]] = q
    return np.argsort(idx[:m], kind="mergesort"), owner


@njit(inline="always", **JIT)
def _accumulate(idx, val, order, owner, GT, first, c0, c1, acc):
    # acc[q, c0:c1] += belief q . GT[:, first + c0 : first + c1], each GT row read once.
    m = len(order)
    j = 0
    while j < m:
        s = idx[order[j]]
        row = GT[s]
        while j < m and idx[order[j]] == s:
            e = order[j]
            w = val[e]
            out = acc[owner[e]]
            for i in range(c0, c1):
                out[i] += w * row[first + i]
            j += 1


@njit(**JIT)
def _best(acc, first):
    Q, width = acc.shape
    lo = np.full(Q, -np.inf)
    best = np.full(Q, first, dtype=np.int64)
    if width == 0:
        return lo, best
    for q in range(Q):
        b = 0
        for i in range(1, width):
            if acc[q, i] > acc[q, b]:
                b = i
        lo[q] = acc[q, b]
        best[q] = first + b
    return lo, best


@njit(**JIT)
def lower_values(idx, val, ptr, GT, first, n):
    """Returns, for each belief of the batch, the largest value over the vectors
    ``first .. n-1`` of GT and that vector's index (-inf and ``first`` when there are
    none). The batch's entries are visited by state, so each row of GT is read from
    memory once for all the beliefs that hold its state."""
    order, owner = _by_state(idx, ptr)
    width = max(n - first, 0)
    acc = np.zeros((len(ptr) - 1, width))
    _accumulate(idx, val, order, owner, GT, first, 0, width, acc)
    return _best(acc, first)


@njit(**JIT)
def _point_drop(i, p_idx, p_val, p_ptr, p_gap, scratch):
    # The sawtooth's drop below the corners' plane that point i makes at the belief held
    # in scratch: min_s x(s) / b_i(s) times the point's gap (0 unless supp b_i <= supp x).
    ratio = np.inf
    for k in range(p_ptr[i], p_ptr[i + 1]):
        x = scratch[p_idx[k]]
        if x == 0.0:
            return 0.0
        r = x / p_val[k]
        if r < ratio:
            ratio = r
    return ratio * p_gap[i]


@njit(**JIT)
def upper_parts(idx, val, ptr, Qfib, corner, p_idx, p_val, p_ptr, p_gap, head, chain,
                scratch):
    """Returns, for each belief x of the batch, the parts of its upper bound: the fast
    informed bound ``max_a x . Qfib[:, a]`` and the sawtooth value: the corners' plane
    ``x . corner`` plus its drop (<= 0) over all points (sparse beliefs ``p_idx/p_val``
    by ``p_ptr``, each ``p_gap`` = its value minus the corners' plane there). The bound
    is the smaller of the two."""
    Q = len(ptr) - 1
    A = Qfib.shape[1]
    fib = np.empty(Q)
    plane = np.zeros(Q)
    drop = np.zeros(Q)
    acc = np.empty(A)
    for q in range(Q):
        acc[:] = 0.0
        for j in range(ptr[q], ptr[q + 1]):
            s = idx[j]
            w = val[j]
            scratch[s] = w
            plane[q] += w * corner[s]
            for a in range(A):
                acc[a] += w * Qfib[s, a]
        fib[q] = acc.max()
        for j in range(ptr[q], ptr[q + 1]):
            i = head[idx[j]]
            while i >= 0:
                d = _point_drop(i, p_idx, p_val, p_ptr, p_gap, scratch)
                if d < drop[q]:
                    drop[q] = d
                i = chain[i]
        for j in range(ptr[q], ptr[q + 1]):
            scratch[idx[j]] = 0.0
    return fib, plane + drop


@njit(**JIT)
def points_saw(idx, val, ptr, points, corner, p_idx, p_val, p_ptr, p_gap, saw, scratch):
    """Lowers ``saw`` (an earlier sawtooth value ``plane + drop`` at each belief of the
    batch) by the corners' plane now and by the given points only: those added or
    lowered since. Corner values only fall, and every term of the sawtooth falls with
    them, so an earlier value stays a valid (if looser) upper bound."""
    Q = len(ptr) - 1
    for q in range(Q):
        plane = 0.0
        for j in range(ptr[q], ptr[q + 1]):
            scratch[idx[j]] = val[j]
            plane += val[j] * corner[idx[j]]
        best = min(saw[q], plane)
        for i in points:
            d = _point_drop(i, p_idx, p_val, p_ptr, p_gap, scratch)
            if plane + d < best:
                best = plane + d
        saw[q] = best
        for j in range(ptr[q], ptr[q + 1]):
            scratch[idx[j]] = 0.0


@njit(**JIT)
def point_offsets(p_idx, p_val, p_ptr, n, corner, values, out):
    """Writes into out[:n] each point's value minus the corners' plane at it."""
    for i in range(n):
        plane = 0.0
        for k in range(p_ptr[i], p_ptr[i + 1]):
            plane += p_val[k] * corner[p_idx[k]]
        out[i] = values[i] - plane


@njit(**JIT)
def backup_vector(a, best, GT, t_ptr, t_ind, t_dat, Z, R, gamma, terminal, scratch):
    """Returns the backed-up vector of action a whose successor after observation o is
    the vector ``best[o]``: R[a] + gamma * T[a] (sum_o Z[a, :, o] * GT[:, best[o]])."""
    S = GT.shape[0]
    O = Z.shape[2]
    for s2 in range(S):
        w = 0.0
        for o in range(O):
            w += Z[a, s2, o] * GT[s2, best[o]]
        scratch[s2] = w
    alpha = np.empty(S)
    for s in range(S):
        acc = 0.0
        for k in range(t_ptr[a, s], t_ptr[a, s + 1]):
            acc += t_dat[k] * scratch[t_ind[k]]
        alpha[s] = 0.0 if terminal[s] else R[a, s] + gamma * acc
    scratch[:] = 0.0
    return alpha


@njit(**JIT)
def keep_columns(GT, kept):
    """Moves the columns ``kept`` (increasing) of GT to its front, in place."""
    for s in range(GT.shape[0]):
        row = GT[s]
        for j in range(len(kept)):
            row[j] = row[kept[j]]


@njit(**JIT)
def set_column(GT, j, alpha):
    for s in range(GT.shape[0]):
        GT[s, j] = alpha[s]


@njit(**JIT)
def restride(buf, S, old_cap, new_cap, n):
    """Moves the first n entries of each of the S rows of ``buf`` (flat, laid out as
    (S, old_cap)) to the layout (S, new_cap), in place: a vector store grows or shrinks
    in its own buffer (resized around this call) instead of in a copy. Rows move away
    from their overlap: back to front when growing, front to back when shrinking."""
    if new_cap > old_cap:
        for s in range(S - 1, -1, -1):
            for i in range(n - 1, -1, -1):
                buf[s * new_cap + i] = buf[s * old_cap + i]
    else:
        for s in range(S):
            for i in range(n):
                buf[s * new_cap + i] = buf[s * old_cap + i]
