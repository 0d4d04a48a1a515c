"""Compiled kernels of the policy networks and of whole training episodes (numba, cached).

* :func:`tanh` and :func:`team_forward`: the stacked networks of one team,
  ``n_in -> H (tanh) -> 2 (tanh)`` (n_in 8, the paper's state, or 12 with the obstacle
  sensor), as :meth:`rover_mj.learning.TeamWeights.__call__` computes
  them for all teams (the reference).
* :func:`input_transform_team`: the optional fixed transform of the 8-number state inside
  the network (kinds in :data:`TRANSFORMS`).
* :func:`episode_batch`: B teams' whole episodes in one call, each team in its own world:
  state (:func:`rover_mj.domain.kernels.quadrant_state_team`, and the obstacle sensor,
  :func:`rover_mj.domain.kernels.obstacle_state_team`) -> transform -> networks ->
  kinematic step (:func:`rover_mj.domain.kernels.move_team`: each rover's speed, a
  faulted rover's cap, the obstacles), with each rover's
  running closest approach to each POI, which is all that G, G-hat and D need. The
  Python front end is :func:`rover_mj.learning.rollout.rollout_batch`.

Why a tanh of our own: the C library's ``tanh`` is a function call (about 20 ns here) that
does not vectorise, and the hidden layer needs 32 of them per rover per step: half a
million per training epoch. :func:`tanh` is ``-expm1(-2|x|) / (2 + expm1(-2|x|))`` with
``expm1`` by range reduction (``2^k`` from the bits of k, no table) and a degree-13 Taylor
polynomial on |r| <= ln 2 / 2; branch-free, so LLVM vectorises the hidden layer's loop
(about 3 ns a value), and within 3 units in the last place of numpy's ``tanh`` (tested).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.extending import intrinsic

from rover_mj.domain.kernels import (
    JIT,
    bounded_sqrt_inplace,
    closest_sq_update,
    move_team,
    obstacle_state_team,
    quadrant_state_team,
)

__all__ = [
    "TRANSFORMS",
    "episode_batch",
    "input_transform_team",
    "tanh",
    "tanh_inplace",
    "team_forward",
    "unpack_team",
]

#: The networks' fixed input transforms (:data:`rover_mj.learning.policy.INPUT_TRANSFORMS`)
#: as the kernels' codes: 0 none, 1 ``log1p(s / scale)`` entry by entry.
TRANSFORMS = {"none": 0, "log": 1}

_LN2_HI = 6.93147180369123816490e-01  # ln 2 split so that k * _LN2_HI is exact
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
# 1 / n! for n = 2..13, the Taylor coefficients of expm1 after r.
_C2, _C3, _C4, _C5 = 1 / 2, 1 / 6, 1 / 24, 1 / 120
_C6, _C7, _C8, _C9 = 1 / 720, 1 / 5040, 1 / 40320, 1 / 362880
_C10, _C11, _C12, _C13 = 1 / 3628800, 1 / 39916800, 1 / 479001600, 1 / 6227020800


@intrinsic
def _bits_as_float64(typingctx, bits):
    """The float64 whose IEEE-754 bits are the int64 ``bits`` (a bit cast, vectorisable)."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())
    return types.float64(types.int64), codegen


@njit(inline="always", **JIT)
def tanh(x: float) -> float:
    """Returns tanh(x) to within 3 ulp of numpy's, branch-free (see the module doc)."""
    # tanh(20) rounds to 1 in float64, so clamping there changes nothing.
    y = -2.0 * min(abs(x), 20.0)
    k = math.floor(y * _INV_LN2 + 0.5)  # y = k ln 2 + r, |r| <= ln 2 / 2, k in -58..0
    r = (y - k * _LN2_HI) - k * _LN2_LO
    q = _C12 + r * _C13
    q = _C11 + r * q
    q = _C10 + r * q
    q = _C9 + r * q
    q = _C8 + r * q
    q = _C7 + r * q
    q = _C6 + r * q
    q = _C5 + r * q
    q = _C4 + r * q
    q = _C3 + r * q
    q = _C2 + r * q
    q = 1.0 + r * q
    p = r * q  # expm1(r)
    two = _bits_as_float64((np.int64(k) + 1023) << 52)  # 2^k, exact
    e = two * p + (two - 1.0)  # expm1(y) = 2^k expm1(r) + 2^k - 1
    t = -e / (2.0 + e)
    return t if x >= 0.0 else -t


@njit(fastmath={"contract"}, **JIT)
def tanh_inplace(x, bias):
    """Sets x = tanh(x + bias) for contiguous 1-D arrays, in place.

    Its own function (not inlined by numba) so that it alone may fuse a multiply and an add
    into one FMA (``contract``): the polynomial costs half the instructions, and the state
    and step kernels keep numpy's rounding.
    """
    for i in range(x.size):
        x[i] = tanh(x[i] + bias[i])


@njit(fastmath={"contract"}, **JIT)
def tanh_rows_inplace(x, bias):
    """Sets x = tanh(x + bias) for C-contiguous 2-D arrays of one shape, in place, as
    :func:`tanh_inplace` does (a reshape inside a kernel would compile numba's shape-error
    machinery, which costs more to compile than the rest of the training's kernels)."""
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            x[i, j] = tanh(x[i, j] + bias[i, j])


@njit(inline="always", **JIT)
def input_transform_team(state, kind, scale):
    """Applies the fixed input transform of ``kind`` (see :data:`TRANSFORMS`) to one team's
    states (R, n_in) in place, with the transform's ``scale`` (a number)."""
    if kind == 0:
        return
    for i in range(state.shape[0]):
        for j in range(state.shape[1]):
            state[i, j] = math.log1p(state[i, j] / scale)


@njit(inline="always", **JIT)
def team_forward(state, w1, b1, w2, b2, hidden, out):
    """Writes one team's displacements (R, 2) in [-1, 1] into ``out``.

    state (R, n_in); w1 (R, n_in, H), b1 (R, H), w2 (R, 2, H), b2 (R, 2): the layers as
    :class:`rover_mj.learning.TeamWeights` holds them (hidden weights transposed, output
    weights as in the genome); hidden (R, H) is work space. The hidden layer sums the 8
    inputs in order, in loops over the H units of one or two arrays each (so that LLVM
    vectorises them; with more arrays in one loop its aliasing checks give up); its tanh
    runs over all R x H units at once. The output layer sums in four interleaved partial
    sums (BLAS's order differs from both in any case), and its tanh runs over all R x 2.
    """
    n_rovers, n_in, n_hidden = w1.shape[0], w1.shape[1], w1.shape[2]
    for i in range(n_rovers):
        s0 = state[i, 0]
        for j in range(n_hidden):
            hidden[i, j] = s0 * w1[i, 0, j]
        for k in range(1, n_in):
            sk = state[i, k]
            for j in range(n_hidden):
                hidden[i, j] += sk * w1[i, k, j]
    tanh_rows_inplace(hidden, b1)
    for i in range(n_rovers):
        for o in range(2):
            p0 = p1 = p2 = p3 = 0.0
            j = 0
            while j + 4 <= n_hidden:
                p0 += hidden[i, j] * w2[i, o, j]
                p1 += hidden[i, j + 1] * w2[i, o, j + 1]
                p2 += hidden[i, j + 2] * w2[i, o, j + 2]
                p3 += hidden[i, j + 3] * w2[i, o, j + 3]
                j += 4
            while j < n_hidden:
                p0 += hidden[i, j] * w2[i, o, j]
                j += 1
            out[i, o] = (p0 + p1) + (p2 + p3)
    tanh_rows_inplace(out, b2)


@njit(inline="always", **JIT)
def unpack_team(pool, members, w1, b1, w2, b2):
    """Writes one team's layers from the genomes ``pool[r, members[r]]``; pool (R, M,
    n_params), members (R,) int; w1 (R, n_in, H), b1 (R, H), w2 (R, 2, H), b2 (R, 2) out.

    The genome layout is :mod:`rover_mj.learning.policy`'s: hidden.weight (H, n_in),
    hidden.bias (H,), out.weight (2, H), out.bias (2,), concatenated.
    """
    n_in, n_hidden = w1.shape[1], w1.shape[2]
    for i in range(w1.shape[0]):
        m = members[i]
        for j in range(n_hidden):
            for k in range(n_in):
                w1[i, k, j] = pool[i, m, j * n_in + k]
            b1[i, j] = pool[i, m, n_in * n_hidden + j]
        for o in range(2):
            for j in range(n_hidden):
                w2[i, o, j] = pool[i, m, (n_in + 1) * n_hidden + o * n_hidden + j]
            b2[i, o] = pool[i, m, (n_in + 3) * n_hidden + o]


@njit(inline="always", **JIT)
def record_positions(out, xy):
    """Copies one team's positions (R, 2) into ``out`` (R, 2); element by element, since a
    slice assignment compiles numba's shape-error machinery (slow to compile)."""
    for i in range(xy.shape[0]):
        out[i, 0] = xy[i, 0]
        out[i, 1] = xy[i, 1]


@njit(parallel=True, **JIT)
def episode_batch(xy, heading, poi_x, poi_y, poi_weight, size, see_rovers, pool, members,
                  n_hidden, transform, scale, steps, delta_min, traj, closest, speed, cap,
                  obstacles, radius, sensor_range, n_in):
    """Runs B teams' episodes of ``steps`` policy steps; every array is float64 unless said.

    In place: xy (B, R, 2) and heading (B, R) hold the start and come back as the end.
    World per team: poi_x, poi_y (B, P); poi_weight (B, P), the weight of each POI in the
    state (its value, 0 where not seen or padding; the closest approach is kept for every
    POI all the same); size (B,); see_rovers (B,) bool.
    Networks: team b's rover r is the genome ``pool[r, members[b, r]]``, pool (R, M,
    n_params), members (B, R) int64, n_hidden = H.
    transform: the networks' input transform as an int code (see :data:`TRANSFORMS`),
    with its scale.
    The arena (:func:`rover_mj.domain.kernels.move_team`): speed and cap (B, R) each
    rover's top speed and a faulted rover's cap (inf: none), or (B, 0) for the paper's
    1 m a step; obstacles (K, 6) (:func:`rover_mj.domain.kernels.obstacle_table`) grown by
    ``radius`` against moves. n_in: 8, or 12 for networks that read the obstacle sensor
    (entries 8..11, :func:`rover_mj.domain.kernels.obstacle_state_team`) with its
    ``sensor_range``.
    Out: traj (B, T+1, R, 2) the positions at t = 0..T, or an array with a zero first
    axis to record nothing; closest (B, R, P) each rover's closest bounded distance
    max(sqrt(min_t |x - L|^2), delta_min) to each POI over t = 0..T.
    """
    n_teams, n_rovers, n_pois = xy.shape[0], xy.shape[1], poi_x.shape[1]
    record = traj.shape[0] > 0
    # Teams are independent: they run on the cores side by side (numba's prange), each
    # with its own work space, in the same arithmetic as one after the other.
    for b in prange(n_teams):
        state = np.empty((n_rovers, n_in))
        action = np.empty((n_rovers, 2))
        cos_h, sin_h = np.empty(n_rovers), np.empty(n_rovers)
        last_move = np.zeros((n_rovers, 2))
        hidden = np.empty((n_rovers, n_hidden))
        w1, b1 = np.empty((n_rovers, n_in, n_hidden)), np.empty((n_rovers, n_hidden))
        w2, b2 = np.empty((n_rovers, 2, n_hidden)), np.empty((n_rovers, 2))
        scratch_w, scratch_q = np.empty(n_pois), np.empty(n_pois, dtype=np.int64)
        # Views taken once per team: each one costs a reference count.
        x, sq, px, py, pw = xy[b], closest[b], poi_x[b], poi_y[b], poi_weight[b]
        see, side, top, limit = see_rovers[b], size[b], speed[b], cap[b]
        unpack_team(pool, members[b], w1, b1, w2, b2)
        for i in range(n_rovers):
            cos_h[i], sin_h[i] = math.cos(heading[b, i]), math.sin(heading[b, i])
            last_move[i, 0] = last_move[i, 1] = 0.0
        sq[:] = np.inf
        if record:
            record_positions(traj[b, 0], x)
        for t in range(steps):
            # The state at t also lowers the closest approaches by the positions at t.
            quadrant_state_team(x, cos_h, sin_h, px, py, pw, see, delta_min, state, sq, True,
                                scratch_w, scratch_q)
            if n_in > 8:
                obstacle_state_team(x, cos_h, sin_h, obstacles, sensor_range, delta_min,
                                    state, 8)
            input_transform_team(state, transform, scale)
            team_forward(state, w1, b1, w2, b2, hidden, action)
            move_team(x, cos_h, sin_h, action, side, last_move, top, limit, obstacles,
                      radius)
            if record:
                record_positions(traj[b, t + 1], x)
        closest_sq_update(x, px, py, sq)  # the positions at T
        bounded_sqrt_inplace(sq, delta_min)
        for i in range(n_rovers):
            if last_move[i, 0] != 0.0 or last_move[i, 1] != 0.0:
                heading[b, i] = math.atan2(last_move[i, 1], last_move[i, 0])
