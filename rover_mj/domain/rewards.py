"""The rover domain's evaluations: stepwise G, episode G (eq. 2) and difference evaluations D.

Shapes follow one convention: ``rover_xy`` is (..., T+1, R, 2) — a trajectory of T steps
with its start position at t = 0 — and ``poi_xy`` (..., P, 2), ``poi_value`` (..., P) whose
leading axes broadcast against the trajectory's. G-hat (eq. 5) is these same functions
applied to the target POI alone (``poi_xy[..., [target], :]``).

Distances are bounded from below, ``delta = max(||x - y||, delta_min)`` (the paper prints
``min``; docs/design.md fixes it), and a POI counts when ``delta <= obs_radius``.

``engine="numpy"`` (the reference) or ``"compiled"`` (:mod:`rover_mj.domain.kernels`)
decides how the closest approaches over time and the difference evaluations are computed;
the two agree to rounding (tested). The unchecked functions (``closest_unchecked``,
``observed_value``, ``difference_from_closest``, ``stepwise_reward_unchecked``) are the
fast paths for callers whose inputs are already valid (training, envs, missions).
"""

from __future__ import annotations

import numpy as np

from .engine import check_engine

__all__ = [
    "closest_approach",
    "closest_unchecked",
    "difference_from_closest",
    "difference_reward",
    "global_reward",
    "observed_value",
    "stepwise_reward",
    "stepwise_reward_unchecked",
]


def _check_params(obs_radius: float, delta_min: float) -> None:
    if not np.isfinite(obs_radius) or obs_radius <= 0:
        raise ValueError(f"obs_radius must be a positive finite number, got {obs_radius!r}")
    if not np.isfinite(delta_min) or delta_min <= 0:
        raise ValueError(f"delta_min must be a positive finite number, got {delta_min!r}")


def _check_points(name: str, a: np.ndarray, min_ndim: int) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim < min_ndim or a.shape[-1] != 2:
        raise ValueError(f"{name} must have shape (..., 2) with at least {min_ndim} axes, "
                         f"got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return a


def _check_values(poi_xy: np.ndarray, poi_value: np.ndarray) -> np.ndarray:
    v = np.asarray(poi_value, dtype=np.float64)
    if v.shape[-1:] != poi_xy.shape[-2:-1]:
        raise ValueError(f"poi_value must have shape (..., {poi_xy.shape[-2]}) to match poi_xy "
                         f"{poi_xy.shape}, got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("poi_value contains NaN or infinite values")
    return v


def closest_approach(rover_xy, poi_xy, *, delta_min: float, engine: str = "numpy"
                     ) -> np.ndarray:
    """Returns each rover's closest bounded distance to each POI over time, (..., R, P)."""
    rover_xy = _check_points("rover_xy", rover_xy, 3)
    poi_xy = _check_points("poi_xy", poi_xy, 2)
    _check_params(1.0, delta_min)  # only delta_min is used here
    return _closest_over_time(rover_xy, poi_xy, delta_min, check_engine(engine))


def _closest_over_time(rover_xy, poi_xy, delta_min, engine):
    """(..., T+1, R, 2) trajectories -> closest approaches (..., R, P) by ``engine``."""
    if engine == "numpy":
        return closest_unchecked(rover_xy, poi_xy, delta_min, -3)
    from .kernels import closest_trajectory

    batch = np.broadcast_shapes(rover_xy.shape[:-3], poi_xy.shape[:-2])
    n_times, n_rovers = rover_xy.shape[-3:-1]
    n_pois = poi_xy.shape[-2]
    traj = np.broadcast_to(rover_xy, batch + rover_xy.shape[-3:]).reshape(
        -1, n_times, n_rovers, 2)
    pois = np.broadcast_to(poi_xy, batch + poi_xy.shape[-2:]).reshape(-1, n_pois, 2)
    out = closest_trajectory(np.ascontiguousarray(traj), np.ascontiguousarray(pois),
                             float(delta_min))
    return out.reshape(batch + (n_rovers, n_pois))


def closest_unchecked(rover_xy: np.ndarray, poi_xy: np.ndarray, delta_min: float, axis
                      ) -> np.ndarray:
    """Returns the bounded distance to each POI minimised over ``axis`` of (..., T+1, R, P).

    Unchecked numpy: rover_xy (..., T+1, R, 2) and poi_xy (..., P, 2) broadcast.
    """
    # The square root is monotone: take the minimum first.
    return np.maximum(np.sqrt(_sq_distances(rover_xy, poi_xy).min(axis=axis)), delta_min)


def _sq_distances(rover_xy: np.ndarray, poi_xy: np.ndarray) -> np.ndarray:
    # x and y apart: broadcasting with a trailing axis of 2 is several times slower.
    dx = rover_xy[..., :, :, None, 0] - poi_xy[..., None, None, :, 0]
    dy = rover_xy[..., :, :, None, 1] - poi_xy[..., None, None, :, 1]
    dx *= dx
    dy *= dy
    dx += dy
    return dx


def observed_value(closest: np.ndarray, value: np.ndarray, obs_radius: float) -> np.ndarray:
    """Returns the sum over POIs of V / closest where closest <= obs_radius, shape (...).

    Unchecked: eq. 2 from closest distances (..., P) and values (..., P).
    """
    seen = closest <= obs_radius
    return np.where(seen, value / closest, 0.0).sum(axis=-1)


def _prepare(rover_xy, poi_xy, poi_value, obs_radius, delta_min):
    _check_params(obs_radius, delta_min)
    rover_xy = _check_points("rover_xy", rover_xy, 3)
    poi_xy = _check_points("poi_xy", poi_xy, 2)
    poi_value = _check_values(poi_xy, poi_value)
    return rover_xy, poi_xy, poi_value


def stepwise_reward(rover_xy, poi_xy, poi_value, *, obs_radius: float, delta_min: float):
    """Returns the team's instantaneous G at every time step, shape (..., T+1).

    Eq. 2 with t fixed: for each POI the closest rover at that step counts.
    """
    rover_xy, poi_xy, poi_value = _prepare(rover_xy, poi_xy, poi_value, obs_radius, delta_min)
    return stepwise_reward_unchecked(rover_xy, poi_xy, poi_value, obs_radius, delta_min)


def stepwise_reward_unchecked(rover_xy, poi_xy, poi_value, obs_radius, delta_min):
    """Unchecked :func:`stepwise_reward` for hot loops."""
    closest = closest_unchecked(rover_xy, poi_xy, delta_min, -2)  # (..., T+1, P)
    return observed_value(closest, poi_value[..., None, :], obs_radius)


def global_reward(rover_xy, poi_xy, poi_value, *, obs_radius: float, delta_min: float,
                  engine: str = "numpy"):
    """Returns the episode's G (eq. 2), shape (...): closest approach over rovers and t = 0..T."""
    rover_xy, poi_xy, poi_value = _prepare(rover_xy, poi_xy, poi_value, obs_radius, delta_min)
    if check_engine(engine) == "numpy":
        closest = closest_unchecked(rover_xy, poi_xy, delta_min, (-3, -2))  # (..., P)
    else:
        closest = _closest_over_time(rover_xy, poi_xy, delta_min, engine).min(axis=-2)
    return observed_value(closest, poi_value, obs_radius)


def difference_reward(rover_xy, poi_xy, poi_value, *, obs_radius: float, delta_min: float,
                      engine: str = "numpy"):
    """Returns every rover's difference evaluation D_i = G(z) - G(z_-i), shape (..., R).

    z_-i removes rover i's whole trajectory. Computed from each POI's two closest rovers:
    removing a rover changes a POI's term only when it was that POI's (first) closest.
    """
    rover_xy, poi_xy, poi_value = _prepare(rover_xy, poi_xy, poi_value, obs_radius, delta_min)
    per_rover = _closest_over_time(rover_xy, poi_xy, delta_min, check_engine(engine))
    return difference_from_closest(per_rover, poi_value, obs_radius, engine=engine)


def difference_from_closest(per_rover: np.ndarray, poi_value: np.ndarray, obs_radius: float,
                            *, engine: str = "numpy"):
    """Returns D_i, shape (..., R), from each rover's closest approach to each POI (..., R, P).

    Unchecked; the envs keep ``per_rover`` up to date step by step and call this directly.
    ``poi_value`` (..., P) broadcasts against ``per_rover``'s leading axes.
    """
    if engine != "numpy":
        return _difference_compiled(per_rover, poi_value, obs_radius)
    n_rovers = per_rover.shape[-2]
    best = per_rover.min(axis=-2)  # (..., P)
    if n_rovers == 1:
        second = np.full_like(best, np.inf)
    else:
        second = np.partition(per_rover, 1, axis=-2)[..., 1, :]
    first = np.argmin(per_rover, axis=-2)  # ties: one rover is first, the other is second
    is_first = first[..., None, :] == np.arange(n_rovers)[:, None]  # (..., R, P)
    without = np.where(is_first, second[..., None, :], best[..., None, :])
    value = np.broadcast_to(poi_value[..., None, :], without.shape)
    g = observed_value(best, poi_value, obs_radius)
    with np.errstate(divide="ignore"):
        g_without = observed_value(without, value, obs_radius)
    return g[..., None] - g_without


def _difference_compiled(per_rover, poi_value, obs_radius):
    from .kernels import difference_from_closest_batch

    batch = np.broadcast_shapes(per_rover.shape[:-2], poi_value.shape[:-1])
    n_rovers, n_pois = per_rover.shape[-2:]
    closest = np.broadcast_to(per_rover, batch + (n_rovers, n_pois)).reshape(-1, n_rovers,
                                                                             n_pois)
    value = np.broadcast_to(poi_value, batch + (n_pois,)).reshape(-1, n_pois)
    _, d = difference_from_closest_batch(np.ascontiguousarray(closest, dtype=np.float64),
                                         np.ascontiguousarray(value, dtype=np.float64),
                                         float(obs_radius))
    return d.reshape(batch + (n_rovers,))
