"""The rover's condensed state (eqs. 3 and 4): rover and POI density in body-frame quadrants."""

from __future__ import annotations

import functools

import numpy as np

from .engine import check_engine
from .rewards import check_points, check_values

__all__ = ["N_SENSOR", "SENSOR_RANGE", "obstacle_state", "quadrant_index", "quadrant_state",
           "quadrant_state_unchecked", "to_body_frame"]

#: Entries of the optional obstacle sensor (:func:`obstacle_state`), one per quadrant.
N_SENSOR = 4
#: The obstacle sensor's default range (m): a rover at the paper's 1 m a step sees a wall
#: ten steps ahead.
SENSOR_RANGE = 10.0


def to_body_frame(dx, dy, cos_heading, sin_heading) -> tuple[np.ndarray, np.ndarray]:
    """Returns (x_b, y_b): world-frame offsets (dx, dy) rotated into a body frame (x forward,
    y left); the heading's cosine and sine broadcast against dx. This is R(-heading) applied
    to the offset; the sign of the sine is where published rover-domain code goes wrong.
    """
    return cos_heading * dx + sin_heading * dy, cos_heading * dy - sin_heading * dx


def to_world_frame(xb, yb, cos_heading, sin_heading) -> tuple[np.ndarray, np.ndarray]:
    """Returns (dx, dy): body-frame offsets (x_b, y_b) rotated into the world frame, the
    inverse of :func:`to_body_frame` (R(heading) applied to the offset)."""
    return cos_heading * xb - sin_heading * yb, sin_heading * xb + cos_heading * yb


# Quadrant by the signs (-1, 0, 1) of the body-frame x and y, looked up at
# 3 sign(x) + sign(y) + 4: exact on the boundaries, and a few array operations.
_QUADRANT_OF_SIGNS = np.array([2, 2, 1, 3, 0, 1, 3, 0, 0], dtype=np.int64)


def quadrant_index(x_b: np.ndarray, y_b: np.ndarray) -> np.ndarray:
    """Returns the quadrant, floor((atan2(y, x) mod 2 pi) / (pi / 2)), as int in 0..3.

    Computed from signs, so that boundary points are exact: a point on a boundary belongs
    to the quadrant that starts there (straight ahead is q0, straight left q1, straight
    behind q2, straight right q3); the origin itself is q0, as atan2(0, 0) = 0.
    """
    code = np.sign(x_b)
    code *= 3
    code += np.sign(y_b)
    code += 4
    return _QUADRANT_OF_SIGNS[code.astype(np.intp)]


def quadrant_state(
    rover_xy,
    heading,
    poi_xy,
    poi_value,
    *,
    delta_min: float,
    poi_mask=None,
    see_rovers: bool = True,
    engine: str = "numpy",
) -> np.ndarray:
    """Returns every rover's 8-number state, shape (..., R, 8).

    Args:
        rover_xy: (..., R, 2) rover positions.
        heading: (..., R) rover headings.
        poi_xy: (..., P, 2) POI positions; poi_value: (..., P).
        delta_min: lower bound of distances.
        poi_mask: optional boolean (..., P); POIs where it is false are not seen. With
            ``see_rovers=False`` this is the operator's update (only the target visible).
        see_rovers: when false, entries 0..3 are zero; a bool array (...,) decides per
            batch element (per team).
        engine: ``"numpy"`` (the reference) or ``"compiled"``; equal for the same inputs.

    Entries 0..3: sum over the other rovers in quadrant q of 1 / delta (eq. 3). Entries
    4..7: sum over POIs in quadrant q of V / delta (eq. 4). Quadrants as in
    :func:`quadrant_index`.
    """
    if not np.isfinite(delta_min) or delta_min <= 0:
        raise ValueError(f"delta_min must be a positive finite number, got {delta_min!r}")
    rover_xy = check_points("rover_xy", rover_xy, 2)
    poi_xy = check_points("poi_xy", poi_xy, 2)
    poi_value = check_values(poi_xy, poi_value)
    heading = np.asarray(heading, dtype=np.float64)
    if heading.shape != rover_xy.shape[:-1]:
        raise ValueError(f"heading must have shape {rover_xy.shape[:-1]} to match rover_xy, "
                         f"got {heading.shape}")
    if not np.all(np.isfinite(heading)):
        raise ValueError("heading contains NaN or infinite values")
    return quadrant_state_unchecked(rover_xy, heading, poi_xy, poi_value, delta_min, poi_mask,
                                    see_rovers, engine=check_engine(engine))


def quadrant_state_unchecked(rover_xy, heading, poi_xy, poi_value, delta_min, poi_mask,
                             see_rovers, *, engine: str = "numpy"):
    """Unchecked :func:`quadrant_state` for hot loops (training, envs, missions).

    With ``engine="compiled"`` it runs :func:`rover_mj.domain.kernels.quadrant_state_batch`.
    In numpy, other rovers and POIs are one set of K = R + P points with weights (1 for a
    rover, V for a POI, 0 for the rover itself or a masked POI), so that one pass of
    arithmetic and one ``bincount`` into 8 bins per rover give the whole state.
    """
    n_rovers, n_pois = rover_xy.shape[-2], poi_xy.shape[-2]
    batch = np.broadcast_shapes(rover_xy.shape[:-2], poi_xy.shape[:-2], poi_value.shape[:-1])
    if poi_mask is not None:
        poi_value = poi_value * np.asarray(poi_mask, dtype=bool)
        batch = np.broadcast_shapes(batch, poi_value.shape[:-1])
    if engine != "numpy":
        return _quadrant_state_compiled(rover_xy, heading, poi_xy, poi_value, delta_min,
                                        see_rovers, batch)
    rover_xy = np.broadcast_to(rover_xy, batch + (n_rovers, 2))
    points = np.concatenate([rover_xy, np.broadcast_to(poi_xy, batch + (n_pois, 2))], axis=-2)
    see = np.asarray(see_rovers, dtype=np.float64)[..., None]  # a bool, or one per team
    weight = np.concatenate([
        np.broadcast_to(see, batch + (n_rovers,)),
        np.broadcast_to(poi_value, batch + (n_pois,)),
    ], axis=-1)[..., None, :] * _not_self(n_rovers, n_pois)  # (..., R, K)
    # x and y apart: broadcasting with a trailing axis of 2 is several times slower.
    dx = points[..., None, :, 0] - rover_xy[..., :, None, 0]  # (..., R, K)
    dy = points[..., None, :, 1] - rover_xy[..., :, None, 1]
    c, s = np.cos(heading)[..., :, None], np.sin(heading)[..., :, None]
    xb, yb = to_body_frame(dx, dy, c, s)
    dx *= dx
    dy *= dy
    dx += dy
    np.sqrt(dx, out=dx)
    np.maximum(dx, delta_min, out=dx)
    weight /= dx
    n_rows = weight.size // (n_rovers + n_pois)
    bins = quadrant_index(xb, yb).reshape(n_rows, n_rovers + n_pois)
    bins += _bin_offset(n_rows, n_rovers, n_pois)
    out = np.bincount(bins.ravel(), weights=weight.ravel(), minlength=8 * n_rows)
    return out.reshape(batch + (n_rovers, 8))


def _quadrant_state_compiled(rover_xy, heading, poi_xy, poi_weight, delta_min, see_rovers,
                             batch):
    from .kernels import quadrant_state_batch

    n_rovers, n_pois = rover_xy.shape[-2], poi_xy.shape[-2]

    def flat(a, tail, dtype=np.float64):
        a = np.broadcast_to(np.asarray(a, dtype=dtype), batch + tail)
        return np.ascontiguousarray(a.reshape((-1,) + tail))

    out = quadrant_state_batch(
        flat(rover_xy, (n_rovers, 2)), flat(heading, (n_rovers,)), flat(poi_xy, (n_pois, 2)),
        flat(poi_weight, (n_pois,)), flat(see_rovers, (), bool), float(delta_min))
    return out.reshape(batch + (n_rovers, 8))


@functools.lru_cache(maxsize=64)
def _bin_offset(n_rows: int, n_rovers: int, n_pois: int) -> np.ndarray:
    """(n_rows, R + P) offsets into the flat 8-bin-per-rover histogram: 8 per row (one rover
    of one team), plus 0 for a rover point (entries 0..3) or 4 for a POI (entries 4..7)."""
    group = np.r_[np.zeros(n_rovers, dtype=np.int64), np.full(n_pois, 4, dtype=np.int64)]
    out = 8 * np.arange(n_rows, dtype=np.int64)[:, None] + group
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=64)
def _not_self(n_rovers: int, n_pois: int) -> np.ndarray:
    """(R, R + P) weights mask: 0 where a rover would see itself."""
    mask = np.ones((n_rovers, n_rovers + n_pois))
    mask[np.arange(n_rovers), np.arange(n_rovers)] = 0.0
    mask.setflags(write=False)
    return mask


def obstacle_state(rover_xy, heading, obstacles, sensor_range: float, delta_min: float, *,
                   engine: str = "numpy") -> np.ndarray:
    """Returns every rover's obstacle sensor, shape (..., R, 4): per body-frame quadrant
    (as :func:`quadrant_index`), the largest 1 / max(d, delta_min) over the obstacles
    whose nearest point to the rover lies in that quadrant at a distance d <=
    ``sensor_range``; 0 where there is none. The entries the networks of a walled world
    read after the eight of :func:`quadrant_state`.

    ``obstacles``: :class:`rover_mj.domain.arena.Obstacle` (their rectangles, not grown by
    the bumper), or their (K, 6) table (:func:`rover_mj.domain.kernels.obstacle_table`).
    Unchecked (a hot path); ``engine="compiled"`` runs
    :func:`rover_mj.domain.kernels.obstacle_state_batch`, equal to rounding.
    """
    from .kernels import obstacle_state_batch, obstacle_table

    table = obstacles if isinstance(obstacles, np.ndarray) else obstacle_table(obstacles)
    xy = np.asarray(rover_xy, dtype=np.float64)
    hd = np.asarray(heading, dtype=np.float64)
    if check_engine(engine) != "numpy":
        lead = xy.shape[:-2]
        flat = obstacle_state_batch(np.ascontiguousarray(xy.reshape((-1,) + xy.shape[-2:])),
                                    np.ascontiguousarray(hd.reshape((-1, xy.shape[-2]))),
                                    table, float(sensor_range), float(delta_min))
        return flat.reshape(lead + flat.shape[1:])
    out = np.zeros(xy.shape[:-1] + (N_SENSOR,))
    hc, hs = np.cos(hd), np.sin(hd)
    for cx, cy, c, s, hx, hy in table:
        x, y = xy[..., 0] - cx, xy[..., 1] - cy
        lx, ly = c * x + s * y, c * y - s * x
        ox = np.minimum(np.maximum(lx, -hx), hx) - lx
        oy = np.minimum(np.maximum(ly, -hy), hy) - ly
        d = np.sqrt(ox * ox + oy * oy)
        wx, wy = c * ox - s * oy, s * ox + c * oy
        q = quadrant_index(*to_body_frame(wx, wy, hc, hs))
        v = np.where(d <= sensor_range, 1.0 / np.maximum(d, delta_min), 0.0)
        now = np.take_along_axis(out, q[..., None], axis=-1)
        np.put_along_axis(out, q[..., None], np.maximum(now, v[..., None]), axis=-1)
    return out
