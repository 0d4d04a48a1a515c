"""Compiled kernels of the rover domain (numba, cached on disk): state, step, closest approach.

Each kernel does for one team, or for a batch of teams, what a numpy function beside it
does for all of them: :func:`rover_mj.domain.state.quadrant_state_unchecked`,
:meth:`rover_mj.domain.KinematicRovers.step`,
:func:`rover_mj.domain.rewards.closest_unchecked`,
:func:`rover_mj.domain.rewards.difference_from_closest` and (coupling k > 1)
:func:`rover_mj.domain.rewards.coupled_terms`. The numpy functions document the
maths and are the reference; the tests hold the two equal. Arguments are plain contiguous
arrays, never objects, so that a caller can compose the one-team kernels into a larger
compiled loop (the training's episode kernel, :mod:`rover_mj.learning.kernels`).

Layouts: a team's POIs come as ``poi_x``, ``poi_y`` (P,) each rather than (P, 2), so that
the loop over POIs vectorises; a rover's heading as its cosine and sine, which the episode
kernel carries from step to step instead of calling ``cos``, ``sin`` and ``atan2``.

The arithmetic is written in the numpy reference's order (the same offsets, the same
body-frame rotation, the bins summed in index order as ``bincount`` sums them), so that
for the same positions and headings the state and the closest approaches are the same to
the last bit. A step differs by rounding only: the C library's ``atan2`` and numpy's SIMD
``arctan2`` disagree by one unit in the last place for a few per cent of arguments.

``error_model="numpy"``: a division is not checked for a zero divisor (none can occur:
every distance is at least delta_min > 0), which lets the loops vectorise.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .arena import GAP, obstacle_table  # the twin's stopping gap; the obstacles' rows

__all__ = [
    "block_move",
    "block_moves_batch",
    "closest_trajectory",
    "coupled_step_update",
    "coupled_trajectory",
    "difference_from_closest_batch",
    "kinematic_step_batch",
    "move_team",
    "obstacle_state_batch",
    "obstacle_state_team",
    "obstacle_table",
    "quadrant_of",
    "quadrant_state_batch",
    "quadrant_state_team",
    "split_xy",
]

JIT = {"cache": True, "error_model": "numpy", "nogil": True}



@njit(inline="always", **JIT)
def quadrant_of(x_b: float, y_b: float) -> int:
    """Returns the quadrant 0..3 of a body-frame offset, as :func:`quadrant_index` does."""
    if x_b > 0.0:
        return 3 if y_b < 0.0 else 0
    if x_b < 0.0:
        return 1 if y_b > 0.0 else 2
    return 1 if y_b > 0.0 else (3 if y_b < 0.0 else 0)


@njit(**JIT)
def quadrant_state_team(xy, cos_h, sin_h, poi_x, poi_y, poi_weight, see_rovers, delta_min,
                        out, closest_sq, update_closest, scratch_w, scratch_q):
    """Writes one team's state (eqs. 3-4) into ``out`` (R, 8).

    xy (R, 2); cos_h, sin_h (R,) the headings' cosines and sines; poi_x, poi_y (P,);
    poi_weight (P,) a POI's value, or 0 for a POI that is not seen (masked, or padding);
    see_rovers bool; delta_min > 0. With ``update_closest`` the squared distances to the
    POIs also lower closest_sq (R, P) where smaller (the running closest approach).
    scratch_w (P,) float and scratch_q (P,) int64 are work space.
    """
    n_rovers, n_pois = xy.shape[0], poi_x.shape[0]
    rover_weight = 1.0 if see_rovers else 0.0
    for i in range(n_rovers):
        c, s = cos_h[i], sin_h[i]
        x0, y0 = xy[i, 0], xy[i, 1]
        for q in range(8):
            out[i, q] = 0.0
        if rover_weight != 0.0:
            for k in range(n_rovers):
                if k == i:
                    continue
                dx, dy = xy[k, 0] - x0, xy[k, 1] - y0
                d = max(math.sqrt(dx * dx + dy * dy), delta_min)
                out[i, quadrant_of(c * dx + s * dy, c * dy - s * dx)] += rover_weight / d
        for k in range(n_pois):  # vectorised: distances, weights, quadrants
            dx, dy = poi_x[k] - x0, poi_y[k] - y0
            d2 = dx * dx + dy * dy
            if update_closest:
                closest_sq[i, k] = min(closest_sq[i, k], d2)
            scratch_w[k] = poi_weight[k] / max(math.sqrt(d2), delta_min)
            scratch_q[k] = 4 + quadrant_of(c * dx + s * dy, c * dy - s * dx)
        for k in range(n_pois):  # in index order; a zero weight adds +0.0, a no-op here
            out[i, scratch_q[k]] += scratch_w[k]


@njit(**JIT)
def split_xy(points):
    """Returns (x, y) of points (..., 2) as two contiguous arrays (...)."""
    return np.ascontiguousarray(points[..., 0]), np.ascontiguousarray(points[..., 1])


@njit(**JIT)
def quadrant_state_batch(xy, heading, poi_xy, poi_weight, see_rovers, delta_min):
    """Returns the states (B, R, 8) of B teams: xy (B, R, 2), heading (B, R), poi_xy
    (B, P, 2), poi_weight (B, P) (values, 0 where not seen), see_rovers (B,) bool."""
    n_teams, n_rovers, n_pois = xy.shape[0], xy.shape[1], poi_xy.shape[1]
    out = np.empty((n_teams, n_rovers, 8))
    px, py = split_xy(poi_xy)
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    no_closest = np.empty((n_rovers, 0))
    scratch_w, scratch_q = np.empty(n_pois), np.empty(n_pois, dtype=np.int64)
    for b in range(n_teams):
        quadrant_state_team(xy[b], cos_h[b], sin_h[b], px[b], py[b], poi_weight[b],
                            see_rovers[b], delta_min, out[b], no_closest, False,
                            scratch_w, scratch_q)
    return out


@njit(inline="always", **JIT)
def _slab(a, d, h):
    """Returns (t_lo, t_hi) of a segment a + t d entering and leaving the slab |x| < h."""
    if d == 0.0:
        return (-np.inf, np.inf) if abs(a) < h else (np.inf, -np.inf)
    t1, t2 = (-h - a) / d, (h - a) / d
    return min(t1, t2), max(t1, t2)


@njit(inline="always", **JIT)
def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


@njit(inline="always", **JIT)
def _block_one(x0, y0, x1, y1, ob, radius, slide):
    """Returns the end (x, y) of the move (x0, y0) -> (x1, y1) against one obstacle row
    ``ob`` (see :func:`obstacle_table`) grown by ``radius``: one pass of
    :func:`rover_mj.domain.arena.block_moves` for one move, in its arithmetic."""
    cx, cy, c, s = ob[0], ob[1], ob[2], ob[3]
    h0, h1 = ob[4] + radius, ob[5] + radius
    x, y = x0 - cx, y0 - cy
    ax, ay = c * x + s * y, c * y - s * x
    x, y = x1 - cx, y1 - cy
    bx, by = c * x + s * y, c * y - s * x
    inside0 = abs(ax) < h0 and abs(ay) < h1
    if inside0:  # pushed out through the nearest face (the first of equals)
        if h0 - abs(ax) <= h1 - abs(ay):
            ax = _sign(ax + (1.0 if ax == 0.0 else 0.0)) * (h0 + GAP)
        else:
            ay = _sign(ay + (1.0 if ay == 0.0 else 0.0)) * (h1 + GAP)
    dx, dy = bx - ax, by - ay
    lo0, hi0 = _slab(ax, dx, h0)
    lo1, hi1 = _slab(ay, dy, h1)
    enter, leave = max(lo0, lo1), min(hi0, hi1)
    hit = enter < leave and enter >= 0.0 and enter <= 1.0
    ox, oy = bx, by
    if inside0 and not hit and abs(bx) < h0 and abs(by) < h1:
        ox, oy = ax, ay
    if hit:
        px, py = ax + enter * dx, ay + enter * dy
        if lo0 >= lo1:  # the face of axis 0 (the first of equals)
            px = -_sign(dx) * (h0 + GAP)
            if slide:
                py += (1.0 - enter) * dy
        else:
            py = -_sign(dy) * (h1 + GAP)
            if slide:
                px += (1.0 - enter) * dx
        ox, oy = px, py
    return c * ox - s * oy + cx, s * ox + c * oy + cy


@njit(inline="always", **JIT)
def block_move(x0, y0, x1, y1, obstacles, radius):
    """Returns the end (x, y) of the move (x0, y0) -> (x1, y1) kept out of every obstacle
    row of ``obstacles`` (K, 6) grown by ``radius``, as
    :func:`rover_mj.domain.arena.block_moves` computes it: a slide pass, then a stop pass."""
    x, y = x1, y1
    for k in range(obstacles.shape[0]):
        x, y = _block_one(x0, y0, x, y, obstacles[k], radius, True)
    for k in range(obstacles.shape[0]):
        x, y = _block_one(x0, y0, x, y, obstacles[k], radius, False)
    return x, y


@njit(**JIT)
def block_moves_batch(start, end, obstacles, radius):
    """Returns the ends (N, 2) of the moves start -> end (N, 2) by :func:`block_move`."""
    out = np.empty_like(end)
    for i in range(end.shape[0]):
        out[i, 0], out[i, 1] = block_move(start[i, 0], start[i, 1], end[i, 0], end[i, 1],
                                          obstacles, radius)
    return out


@njit(**JIT)
def obstacle_state_team(xy, cos_h, sin_h, obstacles, sensor_range, delta_min, out, first):
    """Writes one team's obstacle sensor into ``out[:, first:first + 4]`` (R, >= first + 4),
    as :func:`rover_mj.domain.state.obstacle_state` does: per body-frame quadrant, the
    largest 1 / max(d, delta_min) over the obstacles whose nearest point is in it at a
    distance d <= sensor_range (0: none)."""
    for i in range(xy.shape[0]):
        hc, hs = cos_h[i], sin_h[i]
        for q in range(4):
            out[i, first + q] = 0.0
        for k in range(obstacles.shape[0]):
            cx, cy, c, s = obstacles[k, 0], obstacles[k, 1], obstacles[k, 2], obstacles[k, 3]
            x, y = xy[i, 0] - cx, xy[i, 1] - cy
            lx, ly = c * x + s * y, c * y - s * x
            ox = min(max(lx, -obstacles[k, 4]), obstacles[k, 4]) - lx
            oy = min(max(ly, -obstacles[k, 5]), obstacles[k, 5]) - ly
            d = math.sqrt(ox * ox + oy * oy)
            if d <= sensor_range:
                wx, wy = c * ox - s * oy, s * ox + c * oy
                q = first + quadrant_of(hc * wx + hs * wy, hc * wy - hs * wx)
                out[i, q] = max(out[i, q], 1.0 / max(d, delta_min))


@njit(**JIT)
def obstacle_state_batch(xy, heading, obstacles, sensor_range, delta_min):
    """Returns the obstacle sensors (B, R, 4) of B teams: xy (B, R, 2), heading (B, R)."""
    out = np.empty((xy.shape[0], xy.shape[1], 4))
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    for b in range(xy.shape[0]):
        obstacle_state_team(xy[b], cos_h[b], sin_h[b], obstacles, sensor_range, delta_min,
                            out[b], 0)
    return out


@njit(inline="always", **JIT)
def move_team(xy, cos_h, sin_h, a, size, last_move, speed, cap, obstacles, radius):
    """Moves one team in place by body-frame displacements a (R, 2); returns nothing.

    As :meth:`KinematicRovers.step`: a is scaled down to norm <= 1, times each rover's top
    speed ``speed`` (R,) and capped at its norm ``cap`` (R,) (a faulted rover's; inf: no
    cap) when ``speed`` is not empty (shape (0,): the paper's 1 m a step), rotated into the
    world frame by the heading (cos_h, sin_h (R,)), the position (xy (R, 2)) clamped to
    [0, size]^2 and the move kept out of ``obstacles`` (K, 6) (:func:`obstacle_table`)
    grown by ``radius`` (:func:`block_move`). The new heading is the direction of the
    commanded motion: its world-frame displacement goes into last_move (R, 2) and cos_h,
    sin_h become its direction, for a non-zero displacement only.
    """
    scaled = speed.shape[0] > 0
    blocked = obstacles.shape[0] > 0
    for i in range(xy.shape[0]):
        a0, a1 = a[i, 0], a[i, 1]
        scale = max(math.sqrt(a0 * a0 + a1 * a1), 1.0)
        a0, a1 = a0 / scale, a1 / scale
        if scaled:
            a0, a1 = a0 * speed[i], a1 * speed[i]
            norm = math.hypot(a0, a1)
            if norm > cap[i]:
                f = cap[i] / max(norm, 1e-300)
                a0, a1 = a0 * f, a1 * f
        c, s = cos_h[i], sin_h[i]
        dx, dy = c * a0 - s * a1, s * a0 + c * a1
        x0, y0 = xy[i, 0], xy[i, 1]
        xy[i, 0] = min(max(x0 + dx, 0.0), size)
        xy[i, 1] = min(max(y0 + dy, 0.0), size)
        if blocked:
            xy[i, 0], xy[i, 1] = block_move(x0, y0, xy[i, 0], xy[i, 1], obstacles, radius)
        if dx != 0.0 or dy != 0.0:
            norm = math.sqrt(dx * dx + dy * dy)
            cos_h[i], sin_h[i] = dx / norm, dy / norm
            last_move[i, 0], last_move[i, 1] = dx, dy


@njit(**JIT)
def kinematic_step_batch(xy, heading, a, size):
    """Moves B teams in place: xy (B, R, 2), heading (B, R), a (B, R, 2), size (B,)."""
    n_rovers = xy.shape[1]
    cos_h, sin_h = np.empty(n_rovers), np.empty(n_rovers)
    last_move = np.zeros((n_rovers, 2))
    none, no_obstacles = np.empty(0), np.empty((0, 6))
    for b in range(xy.shape[0]):
        for i in range(n_rovers):
            cos_h[i], sin_h[i] = math.cos(heading[b, i]), math.sin(heading[b, i])
            last_move[i, 0] = last_move[i, 1] = 0.0
        move_team(xy[b], cos_h, sin_h, a[b], size[b], last_move, none, none, no_obstacles,
                  0.0)
        for i in range(n_rovers):
            if last_move[i, 0] != 0.0 or last_move[i, 1] != 0.0:
                heading[b, i] = math.atan2(last_move[i, 1], last_move[i, 0])


@njit(inline="always", **JIT)
def closest_sq_update(xy, poi_x, poi_y, closest_sq):
    """Lowers closest_sq (R, P) to each rover's squared distance to each POI now, where
    smaller; xy (R, 2), poi_x, poi_y (P,)."""
    for i in range(xy.shape[0]):
        x0, y0 = xy[i, 0], xy[i, 1]
        for k in range(poi_x.shape[0]):
            dx, dy = x0 - poi_x[k], y0 - poi_y[k]
            closest_sq[i, k] = min(closest_sq[i, k], dx * dx + dy * dy)


@njit(inline="always", **JIT)
def bounded_sqrt_inplace(closest_sq, delta_min):
    """Turns squared closest distances (R, P) into bounded distances max(sqrt, delta_min)."""
    for i in range(closest_sq.shape[0]):
        for k in range(closest_sq.shape[1]):
            closest_sq[i, k] = max(math.sqrt(closest_sq[i, k]), delta_min)


@njit(**JIT)
def closest_trajectory(traj, poi_xy, delta_min):
    """Returns each rover's closest bounded distance to each POI over time, (B, R, P), of
    trajectories traj (B, T+1, R, 2) and poi_xy (B, P, 2)."""
    n_teams, n_times, n_rovers = traj.shape[0], traj.shape[1], traj.shape[2]
    px, py = split_xy(poi_xy)
    out = np.full((n_teams, n_rovers, poi_xy.shape[1]), np.inf)
    for b in range(n_teams):
        for t in range(n_times):
            closest_sq_update(traj[b, t], px[b], py[b], out[b])
        bounded_sqrt_inplace(out[b], delta_min)
    return out


@njit(**JIT)
def difference_from_closest_batch(per_rover, poi_value, obs_radius):
    """Returns (G (B,), D (B, R)) from closest approaches per_rover (B, R, P) and values
    poi_value (B, P), as :func:`rover_mj.domain.rewards.difference_from_closest` does.

    For each POI, its closest rover (the first of equals) and the runner-up: removing the
    closest rover changes the POI's term to the runner-up's, removing any other rover
    changes nothing. D_i sums, per POI, term minus term-without; the numpy reference
    subtracts two sums, so the two agree to rounding.
    """
    n_teams, n_rovers, n_pois = per_rover.shape
    g = np.zeros(n_teams)
    d = np.zeros((n_teams, n_rovers))
    for b in range(n_teams):
        total = 0.0
        for k in range(n_pois):
            best, second, first = np.inf, np.inf, 0
            for i in range(n_rovers):
                v = per_rover[b, i, k]
                if v < best:
                    best, second, first = v, best, i
                elif v < second:
                    second = v
            value = poi_value[b, k]
            term = value / best if best <= obs_radius else 0.0
            total += term
            d[b, first] += term - (value / second if second <= obs_radius else 0.0)
        g[b] = total
    return g, d


@njit(inline="always", **JIT)
def coupled_sum(near, m, coupling, skip, extra, extra_count):
    """Returns (the sum of the ``coupling`` smallest distances, the largest of them, how
    many there were, at most ``coupling``) of the ``m`` ascending distances ``near``: all
    but entry ``skip`` (-1: none), entry ``extra`` counted ``extra_count`` times where it
    stands (itself and its copies; -1: none)."""
    total, last, count = 0.0, 0.0, 0
    for j in range(m):
        if count == coupling:
            break
        if j == skip:
            continue
        reps = extra_count if j == extra else 1
        v = near[j]
        while reps > 0 and count < coupling:
            total += v
            last = v
            count += 1
            reps -= 1
    return total, last, count


@njit(inline="always", **JIT)
def coupled_step_update(dist, value, obs_radius, coupling, copies, near, who, rank, best,
                        without, with_copies):
    """Raises the running best step of every POI by one step of one team, as
    :func:`rover_mj.domain.rewards.coupled_terms` computes it: dist (R, P) the rovers'
    bounded distances at the step, value (P,); best (P,), without (R, P) (rover i removed),
    with_copies (C, R, P) (n = 1..C copies of rover i added), in place; near (R,) float,
    who (R,) and rank (R,) int64 work space.

    A POI's term is V over the mean of its k smallest distances when the k-th is within
    obs_radius, so only the rovers within obs_radius (the ``m`` observers) ever enter one:
    they are sorted (stably, R is small) and summed in ascending order, as the reference
    sums its sorted distances. Removing a rover that does not observe the POI, or copying
    it, changes nothing: those terms are the team's. With fewer than k - C observers
    (none, or too few even with C copies) every term is 0 and the POI is skipped.
    """
    n_rovers, n_pois = dist.shape
    k = coupling
    for p in range(n_pois):
        m = 0
        for i in range(n_rovers):  # the observers, by insertion in ascending order
            v = dist[i, p]
            rank[i] = -1
            if v <= obs_radius:
                j = m
                while j > 0 and near[j - 1] > v:
                    near[j] = near[j - 1]
                    who[j] = who[j - 1]
                    j -= 1
                near[j] = v
                who[j] = i
                m += 1
        if m == 0 or m + copies < k:
            continue
        for j in range(m):
            rank[who[j]] = j
        v = value[p]
        team = 0.0
        if m >= k:
            total, last, count = coupled_sum(near, m, k, -1, -1, 1)
            team = v / (total / k)
            best[p] = max(best[p], team)
        for i in range(n_rovers):
            j = rank[i]
            if j < 0:  # not an observer: without it or with its copies, the team's term
                without[i, p] = max(without[i, p], team)
                for n in range(copies):
                    with_copies[n, i, p] = max(with_copies[n, i, p], team)
                continue
            total, last, count = coupled_sum(near, m, k, j, -1, 1)
            if count == k:
                without[i, p] = max(without[i, p], v / (total / k))
            for n in range(1, copies + 1):
                total, last, count = coupled_sum(near, m, k, -1, j, n + 1)
                if count == k:
                    with_copies[n - 1, i, p] = max(with_copies[n - 1, i, p], v / (total / k))


@njit(**JIT)
def coupled_trajectory(traj, poi_xy, poi_value, obs_radius, delta_min, coupling, copies):
    """Returns (best (B, P), without (B, R, P), with_copies (B, C, R, P)), each POI's best
    step as :class:`rover_mj.domain.rewards.CoupledTerms` holds them, of trajectories
    traj (B, T+1, R, 2), poi_xy (B, P, 2) and poi_value (B, P); C = ``copies``. Serial: a
    training epoch's teams take about 2.5 ms on one core, and numba's threads cost several
    times that on a loaded machine (19 ms measured at load 5 on 2 cores).
    A distance is computed as the reference does (bounded square root) only where the
    squared one may be within obs_radius; elsewhere it is inf, which enters no term.
    """
    n_teams, n_times, n_rovers = traj.shape[0], traj.shape[1], traj.shape[2]
    n_pois = poi_xy.shape[1]
    best = np.zeros((n_teams, n_pois))
    without = np.zeros((n_teams, n_rovers, n_pois))
    with_copies = np.zeros((n_teams, copies, n_rovers, n_pois))
    loose = (obs_radius * (1.0 + 1e-9)) ** 2  # above obs_radius^2 and its rounding
    dist = np.empty((n_rovers, n_pois))
    near = np.empty(n_rovers)
    who = np.empty(n_rovers, dtype=np.int64)
    rank = np.empty(n_rovers, dtype=np.int64)
    for b in range(n_teams):
        for t in range(n_times):
            for i in range(n_rovers):
                x0, y0 = traj[b, t, i, 0], traj[b, t, i, 1]
                for p in range(n_pois):
                    dx, dy = x0 - poi_xy[b, p, 0], y0 - poi_xy[b, p, 1]
                    d2 = dx * dx + dy * dy
                    dist[i, p] = max(math.sqrt(d2), delta_min) if d2 <= loose else np.inf
            coupled_step_update(dist, poi_value[b], obs_radius, coupling, copies, near, who,
                                rank, best[b], without[b], with_copies[b])
    return best, without, with_copies
