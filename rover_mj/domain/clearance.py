"""Rovers under an obstacle that appears (a ``blocked`` change): each is moved out to the
nearest free point, the same way on both backends.

A point is free when a rover's centre may be there: outside every obstacle grown by the
bumper's radius (the kinematic twin's footprint, :func:`rover_mj.domain.arena.block_moves`),
at least a radius inside the walls, and clear of the other rovers' bumpers. The free region
is bounded by straight segments (the grown rectangles' sides and the walls), so its nearest
point to a rover is the rover itself, its projection onto a segment, a segment's end or two
segments' crossing: :func:`nearest_free` tries those and keeps the nearest free one.
"""

from __future__ import annotations

import numpy as np

from .arena import GAP, ROVER_RADIUS, START_GAP, Obstacle

__all__ = ["clear_rovers", "nearest_free"]


def _frames(obstacles, grow: float):
    """Returns the obstacles' centres (K, 2), unit axes (K, 2, 2) and grown half sizes
    (K, 2)."""
    centre = np.array([ob.centre for ob in obstacles], dtype=np.float64).reshape(-1, 2)
    yaw = np.array([ob.yaw for ob in obstacles], dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    axes = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], axis=1)
    half = np.array([ob.size for ob in obstacles], dtype=np.float64).reshape(-1, 2) / 2 + grow
    return centre, axes, half


def _inside(p: np.ndarray, frames) -> np.ndarray:
    """(M,) whether points ``p`` (M, 2) are strictly inside any of the grown rectangles."""
    centre, axes, half = frames
    if not len(centre):
        return np.zeros(len(p), dtype=bool)
    d = p[:, None, :] - centre[None]  # (M, K, 2)
    local = np.einsum("mkj,kij->mki", d, axes)
    return (np.abs(local) < half[None]).all(axis=2).any(axis=1)


def _segments(frames, size: float, radius: float) -> np.ndarray:
    """(S, 2, 2): the grown rectangles' sides (pushed out by GAP) and the walls' lines."""
    centre, axes, half = frames
    h = half + GAP
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    corners = centre[:, None] + np.einsum("kcj,kji->kci", signs[None] * h[:, None], axes)
    sides = np.stack([corners, np.roll(corners, -1, axis=1)], axis=2).reshape(-1, 2, 2)
    lo, hi = radius, size - radius
    box = np.array([[[lo, lo], [hi, lo]], [[hi, lo], [hi, hi]], [[hi, hi], [lo, hi]],
                    [[lo, hi], [lo, lo]]])
    return np.concatenate([sides, box])


def _project(p: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """(S, 2): the nearest point of each segment to ``p`` (2,)."""
    a, b = seg[:, 0], seg[:, 1]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-300), 0.0, 1.0)
    return a + t[:, None] * ab


def _crossings(seg: np.ndarray) -> np.ndarray:
    """(M, 2): where pairs of ``seg`` cross."""
    i, j = np.triu_indices(len(seg), 1)
    a, r = seg[i, 0], seg[i, 1] - seg[i, 0]
    b, s = seg[j, 0], seg[j, 1] - seg[j, 0]
    den = r[:, 0] * s[:, 1] - r[:, 1] * s[:, 0]
    ok = np.abs(den) > 1e-12
    ba = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ba[:, 0] * s[:, 1] - ba[:, 1] * s[:, 0]) / den
        u = (ba[:, 0] * r[:, 1] - ba[:, 1] * r[:, 0]) / den
    ok &= (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    return a[ok] + t[ok, None] * r[ok]


def nearest_free(p, obstacles, size: float, radius: float = ROVER_RADIUS) -> np.ndarray:
    """Returns the free point (2,) nearest ``p`` (2,): outside every obstacle grown by
    ``radius`` and inside ``[radius, size - radius]^2`` (``p`` itself when it is free).
    Raises ValueError when there is none."""
    p = np.asarray(p, dtype=np.float64)
    frames = _frames(tuple(obstacles), radius)
    lo, hi = radius - 1e-9, size - radius + 1e-9

    def free(q):
        return ~_inside(q, frames) & (q >= lo).all(axis=1) & (q <= hi).all(axis=1)

    if free(p[None])[0]:
        return p.copy()
    seg = _segments(frames, size, radius)
    cand = np.concatenate([_project(p, seg), seg[:, 0]])
    cand = cand[free(cand)]
    best = np.inf if not len(cand) else np.hypot(*(cand - p).T).min()
    # Only the segments nearer than the best so far can cross nearer.
    near = seg[np.hypot(*(_project(p, seg) - p).T) <= best + 1e-9]
    cross = _crossings(near)
    cand = np.concatenate([cand, cross[free(cross)]]) if len(cross) else cand
    if not len(cand):
        raise ValueError(f"no free point in the {size:g} m arena for a rover at "
                         f"[{p[0]:g}, {p[1]:g}]")
    return cand[np.hypot(*(cand - p).T).argmin()]


def clear_rovers(xy: np.ndarray, obstacles, shown: np.ndarray, change: int, size: float,
                 radius: float = ROVER_RADIUS) -> tuple[np.ndarray, np.ndarray]:
    """One team's obstacles that appear with change ``change`` appear: returns which of
    ``obstacles`` are then present (K,) (``shown`` (K,) before) and the rovers' positions
    (R, 2) (``xy`` before). Each rover that a new obstacle, grown by ``radius``, covers is
    moved to the nearest free point, clear of the other rovers' bumpers (those not covered
    and those already moved), in rover order; the others stay where they are."""
    xy = np.array(xy, dtype=np.float64)
    new = np.array([ob.appears == change for ob in obstacles], dtype=bool).reshape(-1)
    now = np.asarray(shown, dtype=bool) | new
    present = tuple(ob for ob, n in zip(obstacles, now, strict=True) if n)
    covered = _inside(xy, _frames(tuple(ob for ob, n in zip(obstacles, new, strict=True)
                                        if n), radius))
    side = 2 * radius + START_GAP  # a rover's square: others' centres stay a bumper off it
    for i in np.flatnonzero(covered):
        others = tuple(Obstacle(tuple(xy[j]), (side, side)) for j in range(len(xy))
                       if j != i and not (covered[j] and j > i))
        xy[i] = nearest_free(xy[i], present + others, size, radius)
    return now, xy
