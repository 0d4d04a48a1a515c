"""Homing after the operator's update: do the policies reach a target they alone can see?

The paper's update masks every rover's state down to the target POI (no other POI, no
rovers). Whether that realigns a team depends on how the trained networks answer such a
state, which is far outside a 25-POI field when the target is far: one POI at distance d
gives V / d in one quadrant and zeros elsewhere. This module measures it directly:

* **networks alone**: every network of every population, alone in the arena with one POI
  (value U[value_low, value_high]) at distance d in a random direction, random heading;
* **whole test teams**: the test teams (sampled without replacement, as the experiment
  samples them), five rovers from the start disc, the target at distance d from the
  arena's centre in a random direction.

Both run the update's state (only the target, ``see_rovers=False``) for ``steps`` policy
steps; a rover has *reached* the target when it comes within r_POI of it. Placements keep
the target and the start inside the arena (directions are drawn among those that fit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rover_mj.domain import DomainConfig, World

from .backends import make_backend

__all__ = ["HOMING_DISTANCES", "HomingResult", "alone_worlds", "home", "run_homing", "team_worlds"]

HOMING_DISTANCES = (5.0, 10.0, 20.0, 30.0, 40.0, 60.0)


def _direction_that_fits(rng: np.random.Generator, origin_box: tuple[float, float],
                         distance: float, size: float, margin: float) -> np.ndarray:
    """Returns a unit vector u such that some point of the square ``origin_box`` (lo, hi on
    both axes) plus ``distance * u`` lies in [margin, size - margin]^2 (rejection)."""
    lo, hi = origin_box
    for _ in range(10_000):
        a = rng.uniform(-np.pi, np.pi)
        u = np.array([np.cos(a), np.sin(a)])
        end_lo, end_hi = lo + distance * u, hi + distance * u
        if np.all(np.maximum(end_lo, end_hi) >= margin) \
                and np.all(np.minimum(end_lo, end_hi) <= size - margin):
            return u
    raise ValueError(f"no direction fits a target {distance} m away in a {size} m arena")


def alone_worlds(rng: np.random.Generator, n: int, distance: float,
                 domain: DomainConfig) -> list[World]:
    """Returns ``n`` one-rover, one-POI worlds: the POI ``distance`` from the rover in a
    random direction that fits the arena, the rover uniform where that holds, random
    heading, POI value uniform in the domain's value range."""
    size, margin = domain.size, 1.0
    out = []
    for _ in range(n):
        u = _direction_that_fits(rng, (margin, size - margin), distance, size, margin)
        # The rover's coordinates for which rover + distance * u stays inside, per axis.
        lo = np.maximum(margin, margin - distance * u)
        hi = np.minimum(size - margin, size - margin - distance * u)
        rover = rng.uniform(lo, hi)
        poi = rover + distance * u
        value = rng.uniform(domain.value_low, domain.value_high)
        heading = rng.uniform(-np.pi, np.pi)
        out.append(World(size, poi[None], np.array([value]), 0, rover[None],
                         np.array([heading])))
    return out


def team_worlds(rng: np.random.Generator, n: int, distance: float,
                domain: DomainConfig) -> list[World]:
    """Returns ``n`` worlds with the domain's rover start (the disc around the centre) and
    one POI, the target, ``distance`` from the centre in a random direction that fits."""
    size, centre = domain.size, domain.size / 2
    out = []
    for _ in range(n):
        start = domain.random_world(rng)
        u = _direction_that_fits(rng, (centre, centre), distance, size, 1.0)
        poi = centre + distance * u
        value = rng.uniform(domain.value_low, domain.value_high)
        out.append(World(size, poi[None], np.array([value]), 0, start.rover_xy,
                         start.rover_heading))
    return out


def home(backend: str, worlds: list[World], team, steps: int, domain: DomainConfig, *,
         engine: str | None = None, backend_kwargs: dict | None = None
         ) -> tuple[np.ndarray, np.ndarray]:
    """Runs the update's state (only the target, ``poi_xy[:, 0]``, visible; no rovers) for
    ``steps`` steps; returns (each rover's first step within r_POI of the target (B, R),
    -1 if never; the distances at the end (B, R)).

    ``team`` is the B teams' :class:`~rover_mj.learning.TeamWeights`. On the kinematic
    backend the episodes are one :func:`~rover_mj.learning.episodes.run_episodes` call (``engine``:
    compiled by default); on physics, a step loop of the physics backend.
    """
    from rover_mj.domain.state import quadrant_state

    poi_xy = np.stack([w.poi_xy for w in worlds])
    poi_value = np.stack([w.poi_value for w in worlds])
    if backend == "kinematic":
        from rover_mj.domain import DEFAULT_ENGINE
        from rover_mj.learning.episodes import run_episodes

        ep = run_episodes(team, rover_xy=np.stack([w.rover_xy for w in worlds]),
                          heading=np.stack([w.rover_heading for w in worlds]), poi_xy=poi_xy,
                          poi_value=poi_value, size=np.array([w.size for w in worlds]),
                          steps=steps, delta_min=domain.delta_min, see_rovers=False,
                          engine=engine or DEFAULT_ENGINE)
        traj = ep.trajectory
    else:
        rovers = make_backend(backend, **(backend_kwargs or {}))
        rovers.reset(worlds)
        traj = [rovers.positions]
        for _ in range(steps):
            state = quadrant_state(traj[-1], rovers.headings, poi_xy, poi_value,
                                   delta_min=domain.delta_min, see_rovers=False)
            rovers.step(team(state))
            traj.append(rovers.positions)
        traj = np.stack(traj, axis=1)
    d = np.sqrt(((traj - poi_xy[:, None, :1]) ** 2).sum(-1))  # (B, T+1, R): to the target
    near = d <= domain.obs_radius
    first = np.where(near.any(axis=1), near.argmax(axis=1), -1)
    return first, d[:, -1]


@dataclass
class HomingResult:
    """Per distance: which networks alone and which test-team rovers reached the target.

    ``alone_first`` maps d to (R, N, trials) first-reach steps (-1: never);
    ``team_first`` maps d to (teams, trials, R).
    """

    backend: str
    steps: int
    distances: tuple[float, ...]
    alone_first: dict[float, np.ndarray]
    team_first: dict[float, np.ndarray]
    team_end_distance: dict[float, np.ndarray]
    obs_radius: float

    def summary(self) -> dict:
        """Returns the figures as plain values; keys are stable (``bench homing --json``)."""
        def median_time(first: np.ndarray):
            hit = first[first >= 0]
            return float(np.median(hit)) if hit.size else None

        rows = []
        for d in self.distances:
            a, t = self.alone_first[d], self.team_first[d]
            rows.append({
                "distance": d,
                "alone_reached": float((a >= 0).mean()),
                "alone_median_time": median_time(a),
                "team_reached": float((t >= 0).mean()),
                "team_median_time": median_time(t),
                "team_at_target_end": float(
                    (self.team_end_distance[d] <= self.obs_radius).mean()),
                # Per network: the fraction of its trials in which it reached the target.
                "per_network_reached": (a >= 0).mean(axis=-1).tolist(),
            })
        return {"backend": self.backend, "steps": self.steps, "rows": rows}


def run_homing(populations, *, backend: str = "kinematic", distances=HOMING_DISTANCES,
               trials: int = 4, teams: int | None = None, team_trials: int = 4,
               steps: int = 300, seed: int = 0, domain: DomainConfig | None = None,
               backend_kwargs: dict | None = None, engine: str | None = None
               ) -> HomingResult:
    """Measures homing under the paper's update for every network and the test teams.

    One generator seeded with ``seed`` draws every placement; the test teams are
    ``populations.test_teams`` from it (``teams``: the population size by default).
    """
    from rover_mj.learning.policy import TeamWeights

    domain = domain or DomainConfig(n_rovers=populations.n_rovers)
    if isinstance(trials, bool) or int(trials) != trials or trials < 1:
        raise ValueError(f"trials must be an int >= 1, got {trials!r}")
    if isinstance(steps, bool) or int(steps) != steps or steps < 1:
        raise ValueError(f"steps must be an int >= 1, got {steps!r}")
    distances = tuple(float(d) for d in distances)
    if not distances or any(not np.isfinite(d) or d <= 0 or d > domain.size * 0.7
                            for d in distances):
        raise ValueError(f"distances must be in (0, {domain.size * 0.7:g}] m, got {distances}")
    rng = np.random.default_rng(seed)
    r, n = populations.n_rovers, populations.pop_size
    teams = n if teams is None else teams
    members = populations.test_teams(rng, teams)
    # Every network alone: a batch of R * N * trials one-rover teams.
    genomes = np.repeat(populations.genomes.reshape(r * n, 1, -1), trials, axis=0)
    alone_net = TeamWeights(genomes, populations.hidden, populations.input_transform)
    team_members = np.repeat(members, team_trials, axis=0)
    team_net = populations.team_weights(team_members)
    kw = {"engine": engine, "backend_kwargs": backend_kwargs}
    alone_first, team_first, team_end = {}, {}, {}
    for d in distances:
        worlds = alone_worlds(rng, r * n * trials, d, domain)
        first, _ = home(backend, worlds, alone_net, steps, domain, **kw)
        alone_first[d] = first.reshape(r, n, trials)
        worlds = team_worlds(rng, teams * team_trials, d, domain)
        first, end = home(backend, worlds, team_net, steps, domain, **kw)
        team_first[d] = first.reshape(teams, team_trials, r)
        team_end[d] = end.reshape(teams, team_trials, r)
    return HomingResult(backend, int(steps), distances, alone_first, team_first, team_end,
                        domain.obs_radius)
