"""Cooperative coevolution of the rovers' policies on the kinematic twin (docs/design.md:
"training").

One population of N networks per rover. Each epoch:

1. every member gets one offspring, a copy plus Gaussian noise N(0, sigma^2) on every
   weight and bias, so each rover has a pool of 2N networks;
2. teams are formed by an independent random permutation of each rover's pool: team b is
   member ``perm_r[b]`` of every rover r, 2N teams in all;
3. every team runs one episode of ``steps`` policy steps in the same world, all 2N teams
   in one batched kinematic rollout;
4. each network's fitness is its rover's difference evaluation D_i = G(z) - G(z_-i) over the
   whole episode (``fitness="difference"``), or the team's G (``"global"``), or D++ (``"dpp"``,
   Rahmattalabi et al. 2016: D with counterfactual copies of the rover, for the tightly
   coupled domain, ``DomainConfig.coupling`` > 1; D at coupling 1), or a uniform random
   number (``"random"``, a baseline that never learns);
5. N survivors per rover are selected from its pool of 2N.

Selection: ``"elitist"`` (the default) keeps the N fittest of the 2N. Parents are
re-evaluated every epoch, with new teammates and (by default) in a new world, so an elite
that was lucky once does not stay; truncation keeps the whole final population good,
which matters because the test teams draw their members from all of it. ``"tournament"``
(binary, with replacement) is there to compare: over 1000 epochs (seeds 0 and 1) it
reached a mean team G of 58-61 against 70-71 for elitist selection.

World: a new random world every epoch by default, because the networks are tested on new
worlds (15 test missions, each in its own world). On one fixed world (seeds 0 and 1) the
teams reach a mean G of 103-111 on that world but only 61 on new ones, against 66-70 on
new worlds for training on a new world every epoch: they learn the layout of its POIs
instead of how to read the state. All teams of an epoch share its world, so their
fitnesses compare like with like. ``new_world_per_epoch=False`` draws one world at the
start and keeps it.

Threads: the training loop runs no torch at all (see :mod:`rover_mj.learning.policy` for
why the stacked networks are evaluated with numpy); where torch does run per step, use
:func:`rover_mj.learning.torch_threads` with 1.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rover_mj.checks import require
from rover_mj.domain import (
    DEFAULT_ENGINE,
    ENGINES,
    DomainConfig,
    World,
    coupled_difference,
    coupled_observed_value,
    coupled_terms,
    coupled_trajectory_terms,
    difference_from_closest,
    observed_value,
    step_distances_unchecked,
    stepwise_reward,
    stepwise_reward_unchecked,
)
from rover_mj.domain.state import N_SENSOR

from .episodes import run_episodes
from .policy import INPUT_TRANSFORMS, N_STATE, TeamWeights, init_genomes, n_params
from .world import TrainingWorld, training_world

__all__ = [
    "DEFAULT_PRESET", "FITNESSES", "HOMING_SCORES", "PRESETS", "SELECTIONS", "EpochRecord",
    "TrainConfig", "TrainResult", "homing_fitness", "lone_worlds", "make_pool",
    "make_teams",
    "rollout_epoch", "select_survivors", "train",
]

FITNESSES = ("difference", "global", "dpp", "dpp_best", "dpp_tie", "random")
# The fitnesses that add counterfactual copies (k - 1) of each rover: D++ and its readings.
DPP_FITNESSES = ("dpp", "dpp_best", "dpp_tie")
HOMING_SCORES = ("closest", "dwell")
SELECTIONS = ("elitist", "tournament")


@dataclass(frozen=True)
class TrainConfig:
    """Parameters of one training run; defaults are the paper's (and docs/design.md's).

    A bad value raises ValueError naming the field and its allowed range.

    Attributes:
        domain: the rover domain (5 rovers, 25 POIs, 100 x 100 by default).
        pop_size: N, networks per rover population (15).
        epochs: training epochs (1000).
        steps: policy steps per training episode (100).
        fitness: ``"difference"``, ``"global"``, ``"dpp"`` (D++; D at coupling 1),
            ``"dpp_best"`` (D++ as the best over n), ``"dpp_tie"`` (rover_mj's: D, with
            D++ breaking D's ties; docs/coupling.md) or ``"random"``. The domain's
            ``coupling`` says how many rovers a POI needs at once (docs/coupling.md).
        hidden: H, hidden units of each network (32, "a few tens"; 16 learned as well in
            two 1000-epoch runs and is a little faster).
        sigma: standard deviation of the Gaussian mutation of every parameter (0.1: in
            300-epoch runs 0.05 and 0.1 did best, 0.2 and 0.4 a few per cent worse).
        new_world_per_epoch: a new random world every epoch (True) or one fixed world.
        selection: ``"elitist"`` or ``"tournament"``.
        input_transform: the networks' fixed input transform, ``"none"`` (the paper's) or
            ``"log"`` (see :data:`rover_mj.learning.policy.INPUT_TRANSFORMS`).
        world_pois: POI counts the epoch's field world is drawn from, uniformly; empty: the
            domain's ``n_pois`` (the paper's 25). Fewer POIs give sparse, faint fields.
        homing_steps: 0 (the paper's), or the length of a second evaluation each epoch that
            rehearses the operator's update: every network alone in ``homing_worlds``
            one-POI worlds (rover and POI uniform in the arena), where its state is the
            update's (only that POI, no rovers), for this many steps. Alone, a network's
            difference evaluation and the team's G are the same; with ``fitness="random"``
            (the baseline that never learns) there is no rehearsal.
        homing_worlds: worlds of that rehearsal per epoch, shared by all networks.
        homing_weight: weight of the rehearsal's fitness, averaged over its worlds, added
            to the network's fitness in the field.
        homing_score: the rehearsal's G of a network alone (its difference evaluation, as
            it is alone): ``"closest"``, eq. 2 (V / its closest approach within r_POI), or
            ``"dwell"``, the mean over the episode of the stepwise G, which also pays for
            arriving early and staying at the POI.
        engine: ``"compiled"`` (one compiled call per epoch's episodes) or ``"numpy"`` (the
            reference, which gives bit for bit the populations of the training before the
            compiled kernel). See :func:`train` for how far apart the two are.
        scenario: "" (the domain's open square), or a scenario file's TOML text: the
            training runs in its world (:mod:`rover_mj.learning.world`: obstacles, each
            rover's speed and observation radius, its layout and starts), with the
            domain's counts and size the scenario's.
        objective: N, the scenario's changes that have happened (0: before the first):
            the POI values, obstacles and faults in force.
        dwell: False (the paper's): the fitness is of the episode's G (each POI's closest
            approach, or best step); True: of the stepwise G averaged over the episode's
            steps (each step's D, or D++, or G, then the mean), which pays for arriving
            early and staying, as a mission's mean G-hat after a change does (the
            operator's replan, :mod:`rover_mj.mission.replan`).

    The networks read the obstacle sensor where ``domain.sensor_range`` > 0 (12 inputs;
    0: the paper's 8).
    """

    domain: DomainConfig = field(default_factory=DomainConfig)
    pop_size: int = 15
    epochs: int = 1000
    steps: int = 100
    fitness: str = "difference"
    hidden: int = 32
    sigma: float = 0.1
    new_world_per_epoch: bool = True
    selection: str = "elitist"
    input_transform: str = "none"
    world_pois: tuple[int, ...] = ()
    homing_steps: int = 0
    homing_worlds: int = 4
    homing_weight: float = 1.0
    homing_score: str = "closest"
    engine: str = DEFAULT_ENGINE
    scenario: str = ""
    objective: int = 0
    dwell: bool = False

    def __post_init__(self) -> None:
        def need(ok: bool, field: str, allowed: str) -> None:
            require(ok, self, field, allowed)

        def is_int(x) -> bool:
            return isinstance(x, int | np.integer) and not isinstance(x, bool)

        need(isinstance(self.domain, DomainConfig), "domain", "a DomainConfig")
        need(is_int(self.pop_size) and self.pop_size >= 1, "pop_size", "an int >= 1")
        need(is_int(self.epochs) and self.epochs >= 1, "epochs", "an int >= 1")
        need(is_int(self.steps) and self.steps >= 1, "steps", "an int >= 1")
        need(self.fitness in FITNESSES, "fitness", f"one of {FITNESSES}")
        need(is_int(self.hidden) and self.hidden >= 1, "hidden", "an int >= 1")
        need(isinstance(self.sigma, int | float) and np.isfinite(self.sigma)
             and self.sigma >= 0, "sigma", "a finite number >= 0")
        need(isinstance(self.new_world_per_epoch, bool), "new_world_per_epoch", "a bool")
        need(isinstance(self.dwell, bool), "dwell", "a bool")
        need(self.selection in SELECTIONS, "selection", f"one of {SELECTIONS}")
        need(self.engine in ENGINES, "engine", f"one of {ENGINES}")
        need(self.input_transform in INPUT_TRANSFORMS, "input_transform",
             f"one of {INPUT_TRANSFORMS}")
        object.__setattr__(self, "world_pois", tuple(self.world_pois))
        need(all(is_int(k) and k >= 1 for k in self.world_pois), "world_pois",
             "a sequence of ints >= 1")
        need(is_int(self.homing_steps) and self.homing_steps >= 0, "homing_steps",
             "an int >= 0")
        need(is_int(self.homing_worlds) and self.homing_worlds >= 1, "homing_worlds",
             "an int >= 1")
        need(isinstance(self.homing_weight, int | float) and np.isfinite(self.homing_weight)
             and self.homing_weight >= 0, "homing_weight", "a finite number >= 0")
        need(self.homing_score in HOMING_SCORES, "homing_score", f"one of {HOMING_SCORES}")
        need(isinstance(self.scenario, str), "scenario", "a scenario file's TOML text")
        need(is_int(self.objective) and self.objective >= 0, "objective", "an int >= 0")
        need(not self.objective or self.scenario, "objective", "0 without a scenario")
        if not self.scenario:
            return
        try:
            sc = self.world().scenario
        except ValueError as exc:
            raise ValueError(f"TrainConfig: {exc}") from None
        d = self.domain
        need((d.n_rovers, d.n_pois, d.size) == (sc.n_rovers, sc.n_pois, sc.size), "domain",
             f"the scenario's {sc.n_rovers} rovers, {sc.n_pois} POIs and {sc.size:g} m arena")
        need(not self.world_pois, "world_pois", "empty with a scenario (its layout counts)")

    def world(self) -> TrainingWorld | None:
        """Returns the scenario's training world (None without a scenario)."""
        if not self.scenario:
            return None
        return training_world(self.scenario, self.objective, self.domain.sensor_range)

    @property
    def n_inputs(self) -> int:
        """The networks' input width: 8 (the paper's state), 12 with the obstacle sensor."""
        return N_STATE + N_SENSOR if self.domain.sensor_range else N_STATE

    def to_dict(self) -> dict:
        """Returns the configuration as plain JSON-able values, the domain as a nested dict."""
        d = dataclasses.asdict(self)
        d["domain"] = self.domain.to_dict()
        d["world_pois"] = list(self.world_pois)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        """Returns the configuration that :meth:`to_dict` wrote; unknown keys are an error."""
        d = dict(d)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown training configuration keys: {unknown}")
        if "domain" in d:
            d["domain"] = DomainConfig(**d["domain"])
        return cls(**d)


# Named training configurations of ``rover-mj train --preset``. "paper" is the paper's
# configuration (TrainConfig's defaults); "realign" adds what the
# homing benchmark showed the operator's update needs (docs/results.md, "Realignment").
PRESETS: dict[str, TrainConfig] = {
    "paper": TrainConfig(),
    "realign": TrainConfig(input_transform="log", homing_steps=150, homing_score="dwell"),
    # The networks of the operator's second form of update (``--update policy``): the same
    # coevolution on single-target worlds, with episodes long enough to reach a far POI.
    "target": TrainConfig(input_transform="log", world_pois=(1,), steps=150),
}
DEFAULT_PRESET = "realign"


@dataclass(frozen=True, eq=False)
class EpochRecord:
    """The teams of one epoch and how they did.

    Attributes:
        members: (B, R) int, team b's member of rover r's pool of 2N (parents 0..N-1,
            offspring N..2N-1, offspring k of parent k - N).
        episode_g: (B,) each team's episode G (eq. 2).
        fitness: (B, R) the fitness each team's networks were given.
        stepwise_g: (B, T+1) each team's stepwise G at t = 0..T, or None when not recorded.
        world: the epoch's world.
    """

    members: np.ndarray
    episode_g: np.ndarray
    fitness: np.ndarray
    stepwise_g: np.ndarray | None
    world: World


@dataclass(frozen=True, eq=False)
class TrainResult:
    """What :func:`train` returns.

    Attributes:
        config: the configuration that ran.
        seed: the int seed, or None when a Generator was passed.
        rng_state: the Generator's ``bit_generator.state`` at the start (replays the run).
        populations: (R, N, n_params) the final populations' genomes (see
            :mod:`rover_mj.learning.policy` for the layout).
        best_g: (E,) the best team's episode G in each epoch.
        mean_g: (E,) the mean team episode G in each epoch.
        final: the final epoch's teams, with their stepwise G.
        survivor: (B, R) int, where each final-epoch team's network sits in
            ``populations`` (its index in 0..N-1), or -1 if it was not selected.
        wall_s: seconds the training took.
    """

    config: TrainConfig
    seed: int | None
    rng_state: dict
    populations: np.ndarray
    best_g: np.ndarray
    mean_g: np.ndarray
    final: EpochRecord
    survivor: np.ndarray
    wall_s: float


def rollout_epoch(world: World, team: TeamWeights, steps: int, domain: DomainConfig,
                  engine: str, record: bool, fitness: str = "global",
                  arena: TrainingWorld | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Returns (what the fitness needs, episode G (B,), the trajectories (B, T+1, R, 2) or
    None) of B teams that all start in ``world``, in the scenario's training world
    ``arena`` (None: the open square; its POI values are the objective's).

    What the fitness needs: at coupling 1, each rover's closest approach to each POI
    (B, R, P), inf beyond the rover's own observation radius; at coupling k > 1, the
    episode's :class:`rover_mj.domain.CoupledTerms` (each POI's best step, without each
    rover and, for ``fitness="dpp"``, with 1..k-1 copies of it), from the recorded
    trajectories.
    """
    k = domain.coupling
    value = world.poi_value if arena is None else arena.values(world)
    moves = {} if arena is None else {"speed": arena.speed, "cap": arena.cap,
                                      "obstacles": arena.obstacles,
                                      "sensor_range": arena.sensor_range}
    ep = run_episodes(team, rover_xy=world.rover_xy, heading=world.rover_heading,
                      poi_xy=world.poi_xy, poi_value=value, size=world.size,
                      steps=steps, delta_min=domain.delta_min, record=record or k > 1,
                      engine=engine, **moves)
    radius = None if arena is None else arena.radius
    if k == 1:
        closest = ep.closest if radius is None else arena.observable(ep.closest)
        g = observed_value(closest.min(axis=-2), value, domain.obs_radius)
        return closest, g, ep.trajectory
    copies = k - 1 if fitness in DPP_FITNESSES else 0
    if radius is None:
        terms = coupled_trajectory_terms(ep.trajectory, world.poi_xy, value,
                                         domain.obs_radius, domain.delta_min, k, copies,
                                         engine=engine)
    else:  # each rover's own radius: the reference on the masked distances
        dist = arena.observable(step_distances_unchecked(ep.trajectory, world.poi_xy,
                                                         domain.delta_min))
        terms = coupled_terms(dist, value, domain.obs_radius, k, copies)
    return terms, terms.global_reward(), ep.trajectory if record else None


def epoch_stepwise(traj: np.ndarray, world: World, domain: DomainConfig,
                   arena: TrainingWorld | None = None) -> np.ndarray:
    """Returns each team's stepwise G (B, T+1) of trajectories (B, T+1, R, 2) in
    ``world``, under the objective's values and each rover's own radius of ``arena``."""
    if arena is None:
        return stepwise_reward(traj, world.poi_xy, world.poi_value,
                               obs_radius=domain.obs_radius, delta_min=domain.delta_min,
                               coupling=domain.coupling)
    dist = arena.observable(step_distances_unchecked(traj, world.poi_xy, domain.delta_min))
    return coupled_observed_value(dist, arena.values(world), domain.obs_radius,
                                  domain.coupling)


def dwell_fitness(kind: str, traj: np.ndarray, world: World, domain: DomainConfig,
                  arena: TrainingWorld | None, rng: np.random.Generator,
                  engine: str = "numpy") -> np.ndarray:
    """Returns the fitness (B, R) of ``kind`` of each step's G, averaged over the steps of
    trajectories (B, T+1, R, 2) (``TrainConfig.dwell``): each step's D
    (:func:`rover_mj.domain.coupled_difference`; D++ by its published rule for the D++
    fitnesses, at coupling > 1) or G, at the domain's coupling, under the objective's
    values and each rover's own radius of ``arena``."""
    n_teams, n_rovers = traj.shape[0], traj.shape[2]
    if kind == "random":
        return rng.random((n_teams, n_rovers))
    value = world.poi_value if arena is None else arena.values(world)
    dist = step_distances_unchecked(traj, world.poi_xy, domain.delta_min)
    if arena is not None:
        dist = arena.observable(dist)
    k, r = domain.coupling, domain.obs_radius
    if kind == "global":
        g = coupled_observed_value(dist, value, r, k).mean(axis=1)
        return np.repeat(g[:, None], n_rovers, axis=1)
    return coupled_difference(dist, value, r, k, dpp=kind in DPP_FITNESSES,
                              engine=engine).mean(axis=1)


def lone_worlds(rng: np.random.Generator, n: int, domain: DomainConfig) -> list[World]:
    """Returns ``n`` worlds of one rover and one POI, both uniform in the arena (random
    heading, value uniform in the domain's range): the homing rehearsal's worlds."""
    size = domain.size
    out = []
    for _ in range(n):
        rover, poi = rng.uniform(0.0, size, size=(2, 1, 2))
        value = rng.uniform(domain.value_low, domain.value_high, size=1)
        out.append(World(size, poi, value, 0, rover, rng.uniform(-np.pi, np.pi, size=1)))
    return out


def homing_fitness(pool: np.ndarray, worlds: list[World], config: TrainConfig) -> np.ndarray:
    """Returns (R, 2N): each pool network's mean score alone in each of ``worlds`` (one
    rover, one POI, so its difference evaluation is the G of ``config.homing_score``), all
    R * 2N * W one-rover episodes in one batch.

    In a scenario's training world each network runs at its rover's speed (and cap), is
    scored within its rover's radius, and reads its obstacle sensor (zero: the rehearsal's
    arena is open)."""
    r, m = pool.shape[:2]
    k = len(worlds)
    dom = config.domain
    arena = config.world()
    moves, radius = {}, None
    if arena is not None:
        if arena.speed is not None:  # row = network-major, k worlds each
            moves = {"speed": np.repeat(arena.speed, m * k)[:, None],
                     "cap": np.repeat(arena.cap, m * k)[:, None]}
        moves["sensor_range"] = arena.sensor_range
        if arena.radius is not None:
            radius = np.repeat(arena.radius, m * k)
    # One-rover teams read straight from the pool, network-major: k worlds per network.
    team = TeamWeights.from_pool(pool.reshape(1, r * m, -1),
                                 np.repeat(np.arange(r * m), k)[:, None], config.hidden,
                                 config.input_transform)
    poi = np.tile(np.stack([w.poi_xy for w in worlds]), (r * m, 1, 1))
    value = np.tile(np.stack([w.poi_value for w in worlds]), (r * m, 1))
    ep = run_episodes(team, rover_xy=np.tile(np.stack([w.rover_xy for w in worlds]),
                                             (r * m, 1, 1)),
                      heading=np.tile(np.stack([w.rover_heading for w in worlds]), (r * m, 1)),
                      poi_xy=poi, poi_value=value, size=dom.size, steps=config.homing_steps,
                      delta_min=dom.delta_min, record=config.homing_score == "dwell",
                      engine=config.engine, **moves)
    if config.homing_score == "closest":
        closest = ep.closest[:, 0]
        if radius is not None:
            closest = np.where(closest <= radius[:, None], closest, np.inf)
        fit = observed_value(closest, value, dom.obs_radius)  # eq. 2, alone
    elif radius is None:  # the stepwise G of eq. 2, averaged over the episode
        fit = stepwise_reward_unchecked(ep.trajectory, poi, value, dom.obs_radius,
                                        dom.delta_min).mean(axis=-1)
    else:
        dist = step_distances_unchecked(ep.trajectory, poi, dom.delta_min)[..., 0, :]
        dist = np.where(dist <= radius[:, None, None], dist, np.inf)
        fit = observed_value(dist, value[:, None], dom.obs_radius).mean(axis=-1)
    return fit.reshape(r, m, k).mean(axis=-1)


def _fitness(kind: str, per_rover, g: np.ndarray, poi_value: np.ndarray,
             obs_radius: float, rng: np.random.Generator, engine: str = "numpy"
             ) -> np.ndarray:
    """Returns the fitness of each team's networks, (B, R), from what
    :func:`rollout_epoch` returned (closest approaches, or coupled terms)."""
    n_teams, n_rovers = g.shape[0], _team_size(per_rover)
    if kind == "difference" or kind in DPP_FITNESSES:
        if isinstance(per_rover, np.ndarray):  # coupling 1, where D++ is D
            return difference_from_closest(per_rover, poi_value, obs_radius, engine=engine)
        return getattr(per_rover, kind)() if kind in DPP_FITNESSES else per_rover.difference()
    if kind == "global":
        return np.repeat(g[:, None], n_rovers, axis=1)
    return rng.random((n_teams, n_rovers))


def _team_size(per_rover) -> int:
    """The rovers per team of :func:`rollout_epoch`'s first result."""
    return per_rover.shape[1] if isinstance(per_rover, np.ndarray) else per_rover.without.shape[1]


def _select(kind: str, fit: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Returns the survivors' indices into each pool, (R, N), from fitnesses (R, 2N)."""
    if kind == "elitist":
        # Stable: equal fitnesses keep pool order, so the run is reproducible.
        return np.argsort(-fit, axis=1, kind="stable")[:, :n]
    m = fit.shape[1]
    if m == 1:
        return np.zeros((fit.shape[0], n), dtype=np.intp)
    a = rng.integers(m, size=(fit.shape[0], n))
    b = (a + rng.integers(1, m, size=a.shape)) % m  # a different member
    fa = np.take_along_axis(fit, a, axis=1)
    fb = np.take_along_axis(fit, b, axis=1)
    return np.where(fa >= fb, a, b)


def make_pool(parents: np.ndarray, sigma: float, rng: np.random.Generator
              ) -> tuple[np.ndarray, np.ndarray]:
    """Returns (pool (R, 2N, n_params), members (2N, R)).

    The pool is the parents followed by one mutated copy of each; team b is member
    ``members[b, r]`` of every rover r's pool, by an independent permutation per rover.
    """
    r, n = parents.shape[:2]
    pool = np.empty((r, 2 * n) + parents.shape[2:])
    pool[:, :n] = parents
    # parents + sigma * noise, with no temporary beyond the draws.
    noise = rng.standard_normal(parents.shape)
    noise *= sigma
    np.add(parents, noise, out=pool[:, n:])
    members = rng.permuted(np.tile(np.arange(2 * n), (r, 1)), axis=1).T
    return pool, members


def make_teams(parents: np.ndarray, sigma: float, rng: np.random.Generator
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (pool, members, team genomes (2N, R, n_params)) as :func:`make_pool`."""
    pool, members = make_pool(parents, sigma, rng)
    return pool, members, pool[np.arange(pool.shape[0]), members]


def select_survivors(pool: np.ndarray, members: np.ndarray, fit: np.ndarray, selection: str,
                     n: int, rng: np.random.Generator, *, bonus: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Returns (the next parents (R, N, n_params), their indices in the pool (R, N)) from
    each team's fitnesses (2N, R), plus ``bonus`` (R, 2N) per pool network if given."""
    r, m = pool.shape[:2]
    pool_fit = np.empty((r, m))
    pool_fit[np.arange(r), members] = fit
    if bonus is not None:
        pool_fit += bonus
    chosen = _select(selection, pool_fit, n, rng)
    return pool[np.arange(r)[:, None], chosen], chosen


def _as_rng(rng_or_seed) -> tuple[np.random.Generator, int | None]:
    if isinstance(rng_or_seed, np.random.Generator):
        return rng_or_seed, None
    if isinstance(rng_or_seed, int | np.integer) and not isinstance(rng_or_seed, bool) \
            and rng_or_seed >= 0:
        return np.random.default_rng(int(rng_or_seed)), int(rng_or_seed)
    raise ValueError(f"rng_or_seed must be a numpy.random.Generator or an int >= 0, "
                     f"got {rng_or_seed!r}")


def train(config: TrainConfig, rng_or_seed, *,
          progress: Callable[[int, float, float], None] | None = None,
          world: World | None = None, parents: np.ndarray | None = None,
          arena: TrainingWorld | None = None) -> TrainResult:
    """Returns the final populations and the record of a cooperative-coevolution run.

    Args:
        config: what to train.
        rng_or_seed: a numpy Generator (used, and advanced) or an int seed.
        progress: called after every epoch as ``progress(epoch, best_g, mean_g)``.
        world: the one world of every epoch (its POIs and starts), drawing none; None:
            the configuration's (``new_world_per_epoch``). The operator's replan trains
            so, in the team's world from its poses (:mod:`rover_mj.mission.replan`).
        parents: the first populations (R, N, n_params), e.g. copies of a team's networks
            to start from; None: drawn at random (:func:`init_genomes`).
        arena: the scenario's training world to use instead of the configuration's
            (:func:`rover_mj.learning.world.with_estimate`: a team's estimate of it).

    The same seed and configuration give the same populations, bit for bit, on the same
    machine, on either engine. The two engines do not give each other's populations: the
    episodes agree to rounding (G and D of an epoch to about 1e-8), but elitist selection
    orders near-tied fitnesses (equal up to rounding, e.g. a D earned at t = 0, the same for
    every team) by that rounding, so the runs part from the first epoch on. Only
    ``engine="numpy"`` gives the populations of before the compiled kernel. A
    KeyboardInterrupt propagates; nothing is written here (see
    :func:`rover_mj.learning.save_training`).
    """
    if not isinstance(config, TrainConfig):
        raise ValueError(f"config must be a TrainConfig, got {type(config).__name__}")
    rng, seed = _as_rng(rng_or_seed)
    rng_state = copy.deepcopy(rng.bit_generator.state)
    t0 = time.perf_counter()
    dom, n, hidden = config.domain, config.pop_size, config.hidden
    r, m = dom.n_rovers, 2 * config.pop_size
    arena = config.world() if arena is None else arena
    if parents is None:
        parents = init_genomes(rng, (r, n), hidden, config.n_inputs)
    else:
        parents = np.array(parents, dtype=np.float64)
        shape = (r, n, n_params(hidden, config.n_inputs))
        if parents.shape != shape:
            raise ValueError(f"parents must have shape {shape}, got {parents.shape}")

    def field_world(rng: np.random.Generator) -> World:
        if arena is not None:
            return arena.draw(rng)
        if not config.world_pois:
            return dom.random_world(rng)
        k = config.world_pois[int(rng.integers(len(config.world_pois)))]
        return dataclasses.replace(dom, n_pois=k).random_world(rng)

    fixed = world is not None
    if not fixed:
        world = field_world(rng)
    best_g = np.empty(config.epochs)
    mean_g = np.empty(config.epochs)
    rover_index = np.arange(r)
    for epoch in range(config.epochs):
        if config.new_world_per_epoch and epoch > 0 and not fixed:
            # The final epoch's world, whose stepwise G defines the observation thresholds,
            # is always the domain's field.
            last = epoch == config.epochs - 1 and arena is None
            world = dom.random_world(rng) if last else field_world(rng)
        pool, members = make_pool(parents, config.sigma, rng)
        team = TeamWeights.from_pool(pool, members, hidden, config.input_transform)
        per_rover, g, traj = rollout_epoch(world, team, config.steps, dom, config.engine,
                                           epoch == config.epochs - 1 or config.dwell,
                                           config.fitness, arena)
        value = world.poi_value if arena is None else arena.values(world)
        if config.dwell:
            fit = dwell_fitness(config.fitness, traj, world, dom, arena, rng, config.engine)
        else:
            fit = _fitness(config.fitness, per_rover, g, value, dom.obs_radius, rng,
                           config.engine)
        bonus = None
        if config.homing_steps and config.fitness != "random":  # random: a baseline
            lone = lone_worlds(rng, config.homing_worlds, dom)
            bonus = config.homing_weight * homing_fitness(pool, lone, config)
        parents, chosen = select_survivors(pool, members, fit, config.selection, n, rng,
                                           bonus=bonus)
        best_g[epoch], mean_g[epoch] = g.max(), g.mean()
        if progress is not None:
            progress(epoch, float(best_g[epoch]), float(mean_g[epoch]))
    stepwise = epoch_stepwise(traj, world, dom, arena)
    # Where each final-epoch network ended up in the final population (first copy wins).
    slot = np.full((r, m), -1)
    for k in range(n - 1, -1, -1):
        slot[rover_index, chosen[:, k]] = k
    final = EpochRecord(members=members, episode_g=g, fitness=fit, stepwise_g=stepwise,
                        world=world)
    return TrainResult(
        config=config, seed=seed, rng_state=rng_state, populations=parents,
        best_g=best_g, mean_g=mean_g, final=final,
        survivor=slot[rover_index, members], wall_s=time.perf_counter() - t0,
    )

