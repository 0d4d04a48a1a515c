"""The rover domain's evaluations: stepwise G, episode G (eq. 2) and difference evaluations D.

Shapes follow one convention: ``rover_xy`` is (..., T+1, R, 2) — a trajectory of T steps
with its start position at t = 0 — and ``poi_xy`` (..., P, 2), ``poi_value`` (..., P) whose
leading axes broadcast against the trajectory's. G-hat (eq. 5) is these same functions
applied to the target POI alone (``poi_xy[..., [target], :]``).

Distances are bounded from below, ``delta = max(||x - y||, delta_min)`` (the paper prints
``min``; docs/design.md fixes it), and a POI counts when ``delta <= obs_radius``.

Coupling k (:data:`DomainConfig.coupling <rover_mj.domain.DomainConfig>`; docs/coupling.md):
a POI counts at a step only when at least k rovers are within ``obs_radius`` at that step,
and is then worth V over the mean bounded distance of its k closest rovers; the episode
takes each POI's best step. ``coupling=1`` is the paper's domain and runs the original code
(``closest_unchecked`` and ``observed_value``), bit for bit. The coupled functions take
each rover's distances as they are, ``inf`` included (a rover that cannot see a POI).

``engine="numpy"`` (the reference) or ``"compiled"`` (:mod:`rover_mj.domain.kernels`)
decides how the closest approaches over time and the difference evaluations are computed;
the two agree to rounding (tested). The unchecked functions (``closest_unchecked``,
``observed_value``, ``difference_from_closest``, ``stepwise_reward_unchecked``) are the
fast paths for callers whose inputs are already valid (training, envs, missions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .engine import check_engine

__all__ = [
    "CoupledTerms",
    "check_coupling",
    "check_points",
    "check_values",
    "closest_approach",
    "closest_unchecked",
    "coupled_difference",
    "coupled_observed_value",
    "coupled_terms",
    "coupled_trajectory_terms",
    "difference_from_closest",
    "difference_reward",
    "DPP_TIE_WEIGHT",
    "dpp_from_terms",
    "dpp_tie_from_terms",
    "dpp_reward",
    "global_reward",
    "observed_value",
    "poi_terms",
    "step_distances_unchecked",
    "stepwise_reward",
    "stepwise_reward_unchecked",
]


def _check_params(obs_radius: float, delta_min: float) -> None:
    if not np.isfinite(obs_radius) or obs_radius <= 0:
        raise ValueError(f"obs_radius must be a positive finite number, got {obs_radius!r}")
    if not np.isfinite(delta_min) or delta_min <= 0:
        raise ValueError(f"delta_min must be a positive finite number, got {delta_min!r}")


def check_points(name: str, a: np.ndarray, min_ndim: int) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim < min_ndim or a.shape[-1] != 2:
        raise ValueError(f"{name} must have shape (..., 2) with at least {min_ndim} axes, "
                         f"got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return a


def check_values(poi_xy: np.ndarray, poi_value: np.ndarray) -> np.ndarray:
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
    rover_xy = check_points("rover_xy", rover_xy, 3)
    poi_xy = check_points("poi_xy", poi_xy, 2)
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
    rover_xy = check_points("rover_xy", rover_xy, 3)
    poi_xy = check_points("poi_xy", poi_xy, 2)
    poi_value = check_values(poi_xy, poi_value)
    return rover_xy, poi_xy, poi_value


def stepwise_reward(rover_xy, poi_xy, poi_value, *, obs_radius: float, delta_min: float,
                    coupling: int = 1):
    """Returns the team's instantaneous G at every time step, shape (..., T+1).

    Eq. 2 with t fixed: for each POI the closest rover at that step counts (``coupling`` k:
    the k closest, when all k are within ``obs_radius``).
    """
    rover_xy, poi_xy, poi_value = _prepare(rover_xy, poi_xy, poi_value, obs_radius, delta_min)
    return stepwise_reward_unchecked(rover_xy, poi_xy, poi_value, obs_radius, delta_min,
                                     check_coupling(coupling))


def stepwise_reward_unchecked(rover_xy, poi_xy, poi_value, obs_radius, delta_min,
                              coupling: int = 1):
    """Unchecked :func:`stepwise_reward` for hot loops."""
    if coupling == 1:
        closest = closest_unchecked(rover_xy, poi_xy, delta_min, -2)  # (..., T+1, P)
        return observed_value(closest, poi_value[..., None, :], obs_radius)
    return poi_terms(step_distances_unchecked(rover_xy, poi_xy, delta_min),
                     poi_value[..., None, :], obs_radius, coupling).sum(axis=-1)


def global_reward(rover_xy, poi_xy, poi_value, *, obs_radius: float, delta_min: float,
                  engine: str = "numpy", coupling: int = 1):
    """Returns the episode's G (eq. 2), shape (...): closest approach over rovers and t = 0..T.

    ``coupling`` k > 1: each POI's best step, a step worth V over the mean distance of the
    k closest rovers when all k are within ``obs_radius`` (docs/coupling.md).
    """
    rover_xy, poi_xy, poi_value = _prepare(rover_xy, poi_xy, poi_value, obs_radius, delta_min)
    if check_coupling(coupling) > 1:
        return coupled_trajectory_terms(rover_xy, poi_xy, poi_value, obs_radius, delta_min,
                                        coupling, engine=check_engine(engine)).global_reward()
    if check_engine(engine) == "numpy":
        closest = closest_unchecked(rover_xy, poi_xy, delta_min, (-3, -2))  # (..., P)
    else:
        closest = _closest_over_time(rover_xy, poi_xy, delta_min, engine).min(axis=-2)
    return observed_value(closest, poi_value, obs_radius)


def difference_reward(rover_xy, poi_xy, poi_value, *, obs_radius: float, delta_min: float,
                      engine: str = "numpy", coupling: int = 1):
    """Returns every rover's difference evaluation D_i = G(z) - G(z_-i), shape (..., R).

    z_-i removes rover i's whole trajectory. Coupling 1: computed from each POI's two
    closest rovers (removing a rover changes a POI's term only when it was that POI's
    first closest); k > 1: from :func:`coupled_trajectory_terms`.
    """
    rover_xy, poi_xy, poi_value = _prepare(rover_xy, poi_xy, poi_value, obs_radius, delta_min)
    if check_coupling(coupling) > 1:
        return coupled_trajectory_terms(rover_xy, poi_xy, poi_value, obs_radius, delta_min,
                                        coupling, engine=check_engine(engine)).difference()
    per_rover = _closest_over_time(rover_xy, poi_xy, delta_min, check_engine(engine))
    return difference_from_closest(per_rover, poi_value, obs_radius, engine=engine)


def dpp_reward(rover_xy, poi_xy, poi_value, *, obs_radius: float, delta_min: float,
               coupling: int, engine: str = "numpy"):
    """Returns every rover's D++ (Rahmattalabi et al. 2016), shape (..., R).

    D++(n) = (G(z + n z_i) - G(z)) / n adds n copies of rover i's trajectory; the rule of
    :func:`dpp_from_terms` picks n in 1..k-1, or D. Coupling 1: D.
    """
    rover_xy, poi_xy, poi_value = _prepare(rover_xy, poi_xy, poi_value, obs_radius, delta_min)
    if check_coupling(coupling) == 1:
        return difference_reward(rover_xy, poi_xy, poi_value, obs_radius=obs_radius,
                                 delta_min=delta_min, engine=engine)
    return coupled_trajectory_terms(rover_xy, poi_xy, poi_value, obs_radius, delta_min,
                                    coupling, coupling - 1, engine=check_engine(engine)).dpp()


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


# Coupling k ---------------------------------------------------------------------------------


def check_coupling(coupling) -> int:
    """Returns ``coupling`` as an int; raises ValueError unless it is an int >= 1."""
    if isinstance(coupling, bool | np.bool_) or not isinstance(coupling, int | np.integer) \
            or coupling < 1:
        raise ValueError(f"coupling must be an int >= 1, got {coupling!r}")
    return int(coupling)


def poi_terms(distances: np.ndarray, poi_value: np.ndarray, obs_radius: float, coupling: int
              ) -> np.ndarray:
    """Returns each POI's worth at one step, (..., P), from each rover's bounded distance to
    it (..., R, P) and the values (..., P): V over the mean of the ``coupling`` smallest
    distances where the ``coupling``-th smallest is within ``obs_radius`` (at least k rovers
    observe it), else 0; 0 too where the team has fewer than k rovers.

    Unchecked. Distances may be ``inf`` (a rover that cannot see the POI: it never counts).
    """
    shape = np.broadcast_shapes(distances.shape[:-2] + distances.shape[-1:], poi_value.shape)
    if coupling > distances.shape[-2]:
        return np.zeros(shape)
    nearest = np.sort(distances, axis=-2)[..., :coupling, :]  # (..., k, P), ascending
    seen = nearest[..., -1, :] <= obs_radius
    mean = nearest.sum(axis=-2) / coupling
    with np.errstate(invalid="ignore"):  # inf / inf where unseen, discarded
        return np.where(seen, poi_value / mean, 0.0)


@dataclass(frozen=True, eq=False)
class CoupledTerms:
    """Each POI's best step over an episode, for the team and its counterfactuals.

    ``best`` (..., P): the team's; ``without`` (..., R, P): with rover i removed (its whole
    trajectory); ``with_copies`` (..., C, R, P): with n = 1..C counterfactual copies of
    rover i added at its own positions, row n - 1 (C = 0: none computed).
    """

    best: np.ndarray
    without: np.ndarray
    with_copies: np.ndarray

    def global_reward(self) -> np.ndarray:
        """G (...): the sum over POIs of their best step."""
        return self.best.sum(axis=-1)

    def difference(self) -> np.ndarray:
        """D_i = G(z) - G(z_-i), (..., R)."""
        return self.global_reward()[..., None] - self.without.sum(axis=-1)

    def dpp_each(self) -> np.ndarray:
        """D++ with n copies, (G(z + n z_i) - G(z)) / n, for n = 1..C: (..., C, R)."""
        n = np.arange(1, self.with_copies.shape[-3] + 1)[:, None]
        return (self.with_copies.sum(axis=-1) - self.global_reward()[..., None, None]) / n

    def dpp(self) -> np.ndarray:
        """D++ (..., R) by the published rule (:func:`dpp_from_terms`)."""
        return dpp_from_terms(self.difference(), self.dpp_each())

    def dpp_best(self) -> np.ndarray:
        """D++ read as the best over n (..., R): max(D, D++(1), ..., D++(C))."""
        return np.maximum(self.difference(), self.dpp_each().max(axis=-2, initial=-np.inf))

    def dpp_tie(self) -> np.ndarray:
        """rover_mj's rule (:func:`dpp_tie_from_terms`), (..., R)."""
        d = self.difference()
        return dpp_tie_from_terms(d, dpp_from_terms(d, self.dpp_each()))


# D++'s weight in :func:`dpp_tie_from_terms`: small enough that D orders the networks
# wherever D tells them apart by more than w times D++ (at most the sum of the POI values
# over delta_min: 2.5e-4 for 25 POIs of value at most 10).
DPP_TIE_WEIGHT = 1e-6


def dpp_tie_from_terms(difference: np.ndarray, dpp: np.ndarray) -> np.ndarray:
    """Returns rover_mj's "D, D++ breaking D's ties" (..., R): D + w D++ (w =
    :data:`DPP_TIE_WEIGHT`), from D and the published D++ (:func:`dpp_from_terms`).

    Elitist selection only ranks a rover's networks: this ranks them by D, and the networks
    D cannot tell apart (most often those whose D is 0: no partner at any POI) by D++.
    Not the published rule (docs/coupling.md, "D++ where D already learns").
    """
    return difference + DPP_TIE_WEIGHT * dpp


def dpp_from_terms(difference: np.ndarray, dpp_each: np.ndarray) -> np.ndarray:
    """Returns D++ (..., R) from D (..., R) and D++ with n = 1..C copies (..., C, R).

    Rahmattalabi et al. (2016), Algorithm 1, with C = k - 1: if D++ with k - 1 copies is
    not above D, D++ is D; otherwise copies are added one at a time, n = 1, 2, ..., and D++
    is the first D++(n) above D++(n - 1), D++(0) being D. (Some D++(n) always is: were
    none above its predecessor, D++(k - 1) would not be above D.) C = 0: D.
    """
    c = dpp_each.shape[-2]
    out = np.array(difference, dtype=np.float64, copy=True)
    if c == 0:
        return out
    undecided = dpp_each[..., -1, :] > difference
    previous = difference
    for n in range(c):
        now = dpp_each[..., n, :]
        take = undecided & (now > previous)
        out = np.where(take, now, out)
        undecided &= ~take
        previous = now
    return out


def coupled_terms(step_distances: np.ndarray, poi_value: np.ndarray, obs_radius: float,
                  coupling: int, copies: int = 0) -> CoupledTerms:
    """Returns the :class:`CoupledTerms` of an episode from each rover's bounded distance to
    each POI at every step, (..., T+1, R, P) (``inf`` allowed), and the values (..., P);
    ``copies`` C: how many counterfactual copies of each rover to add (k - 1 for D++).

    The numpy reference: every counterfactual team is built and evaluated as it is.
    """
    d = step_distances
    n_rovers = d.shape[-2]
    value = poi_value[..., None, :]  # against (..., T+1, P)
    best = poi_terms(d, value, obs_radius, coupling).max(axis=-2)
    eye = np.eye(n_rovers, dtype=bool)[:, None, :, None]  # (R_i, 1, R, 1)
    alone = d[..., None, :, :, :]  # (..., 1, T+1, R, P)
    without = poi_terms(np.where(eye, np.inf, alone), value[..., None, :, :], obs_radius,
                        coupling).max(axis=-2)  # (..., R, P)
    own = np.moveaxis(d, -2, -3)[..., None, :]  # (..., R_i, T+1, 1, P)
    team = np.broadcast_to(alone, d.shape[:-3] + (n_rovers,) + d.shape[-3:])
    with_copies = [
        poi_terms(np.concatenate([team, np.repeat(own, n, axis=-2)], axis=-2),
                  value[..., None, :, :], obs_radius, coupling).max(axis=-2)
        for n in range(1, copies + 1)
    ]
    stacked = (np.stack(with_copies, axis=-3) if with_copies
               else np.zeros(without.shape[:-2] + (0,) + without.shape[-2:]))
    return CoupledTerms(best, without, stacked)


def step_distances_unchecked(rover_xy: np.ndarray, poi_xy: np.ndarray, delta_min: float
                             ) -> np.ndarray:
    """Returns every rover's bounded distance to every POI at every step, (..., T+1, R, P),
    of trajectories (..., T+1, R, 2) and POIs (..., P, 2)."""
    return np.maximum(np.sqrt(_sq_distances(rover_xy, poi_xy)), delta_min)


def coupled_trajectory_terms(rover_xy, poi_xy, poi_value, obs_radius: float, delta_min: float,
                             coupling: int, copies: int = 0, *, engine: str = "numpy"
                             ) -> CoupledTerms:
    """Returns the :class:`CoupledTerms` of trajectories (..., T+1, R, 2); unchecked.

    ``engine="compiled"``: :func:`rover_mj.domain.kernels.coupled_trajectory`, equal to
    the reference to rounding (tested to rtol 1e-12).
    """
    if engine == "numpy":
        return coupled_terms(step_distances_unchecked(rover_xy, poi_xy, delta_min), poi_value,
                             obs_radius, coupling, copies)
    from .kernels import coupled_trajectory

    batch = np.broadcast_shapes(rover_xy.shape[:-3], poi_xy.shape[:-2], poi_value.shape[:-1])
    n_times, n_rovers = rover_xy.shape[-3:-1]
    n_pois = poi_xy.shape[-2]
    traj = np.broadcast_to(rover_xy, batch + rover_xy.shape[-3:]).reshape(
        -1, n_times, n_rovers, 2)
    pois = np.broadcast_to(poi_xy, batch + (n_pois, 2)).reshape(-1, n_pois, 2)
    value = np.broadcast_to(poi_value, batch + (n_pois,)).reshape(-1, n_pois)
    best, without, with_copies = coupled_trajectory(
        np.ascontiguousarray(traj, dtype=np.float64), np.ascontiguousarray(pois, np.float64),
        np.ascontiguousarray(value, np.float64), float(obs_radius), float(delta_min),
        int(coupling), int(copies))
    return CoupledTerms(best.reshape(batch + (n_pois,)),
                        without.reshape(batch + (n_rovers, n_pois)),
                        with_copies.reshape(batch + (copies, n_rovers, n_pois)))


def coupled_observed_value(per_rover: np.ndarray, poi_value: np.ndarray, obs_radius: float,
                           coupling: int = 1) -> np.ndarray:
    """Returns the team's G at one step, (...), from each rover's distance to each POI
    (..., R, P): :func:`observed_value` of the closest rover for ``coupling`` 1 (also for
    closest approaches over an episode: eq. 2), :func:`poi_terms` summed otherwise.

    Unchecked; ``inf`` distances allowed.
    """
    if coupling == 1:
        return observed_value(per_rover.min(axis=-2), poi_value, obs_radius)
    return poi_terms(per_rover, poi_value, obs_radius, coupling).sum(axis=-1)


def coupled_difference(per_rover: np.ndarray, poi_value: np.ndarray, obs_radius: float,
                       coupling: int = 1, *, dpp: bool = False, engine: str = "numpy"
                       ) -> np.ndarray:
    """Returns each rover's D (or D++ with ``dpp``), (..., R), at one step from its distance
    to each POI (..., R, P): :func:`difference_from_closest` for ``coupling`` 1 (where D++
    is D; also for closest approaches over an episode), :func:`coupled_terms` of that one
    step otherwise (the numpy reference whatever ``engine``: one step's B x R
    counterfactual teams). Unchecked; ``inf`` distances allowed.
    """
    if coupling == 1:
        return difference_from_closest(per_rover, poi_value, obs_radius, engine=engine)
    terms = coupled_terms(per_rover[..., None, :, :], poi_value, obs_radius, coupling,
                          coupling - 1 if dpp else 0)
    return terms.dpp() if dpp else terms.difference()
