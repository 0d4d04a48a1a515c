"""Missions and experiments as values: a specification, and the function that runs it.

A specification names everything a run depends on: the training folder of the policies,
the backend, the seed of the test teams and worlds, and the mission's configuration
(:class:`~rover_mj.mission.MissionConfig`, with its
:class:`~rover_mj.mission.IntrospectionConfig` and
:class:`~rover_mj.mission.detectors.DetectorConfig`). The command line, the sweep and the
scripts build one (from the flat parameters: :mod:`rover_mj.mission.params`; with a
scenario's: :mod:`rover_mj.scenario.merge`) and call :func:`run_experiment_spec` or
:func:`run_mission_spec`::

    from rover_mj.mission.spec import run_experiment_spec

    from rover_mj.scenario.merge import experiment_spec

    spec = experiment_spec({"backend": "kinematic", "duration": 300,
                            "detector": "threshold"}, policies="runs/paper")
    result, summary = run_experiment_spec(spec)

A conformal detector is given by its alpha and number of calibration runs; its patience
is calibrated when the specification runs (:func:`calibrated`), on no-change missions of
the policies, cached in their folder.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from rover_mj.checks import SEED_MAX, is_int, require

from .backends import BACKENDS
from .changes import Setting
from .detectors import conformal_patience
from .mission import MissionConfig

__all__ = [
    "MAX_TEAMS",
    "MAX_WORKERS",
    "ExperimentSpec",
    "MissionScenario",
    "MissionSpec",
    "Prepared",
    "calibrated",
    "prepare",
    "run_experiment_spec",
    "run_mission_spec",
]

MAX_TEAMS = 10_000
MAX_WORKERS = 1024


@runtime_checkable
class MissionScenario(Protocol):
    """What a specification needs of a scenario (:class:`rover_mj.scenario.Scenario` is
    one): the mission package uses scenarios without importing the package that reads
    them."""

    source: str
    n_rovers: int

    def setting(self) -> Setting: ...

    def world(self, rng): ...


@dataclass(frozen=True)
class _Run:
    """The fields a mission and an experiment share (see :class:`ExperimentSpec`)."""

    policies: str
    backend: str = "physics"
    seed: int = 0
    mission: MissionConfig = field(default_factory=MissionConfig)
    update_policies: str | None = None
    scenario: MissionScenario | None = None

    def __post_init__(self) -> None:
        require(isinstance(self.policies, str) and self.policies != "", self, "policies",
                "a training folder (a non-empty str)")
        require(self.backend in BACKENDS, self, "backend", f"one of {BACKENDS}")
        require(is_int(self.seed) and 0 <= self.seed <= SEED_MAX, self, "seed",
                f"an int in [0, {SEED_MAX}]")
        require(isinstance(self.mission, MissionConfig), self, "mission", "a MissionConfig")
        require(self.update_policies is None or (isinstance(self.update_policies, str)
                                                 and self.update_policies != ""),
                self, "update_policies", "None or a training folder (a non-empty str)")
        if (self.mission.update == "policy") != (self.update_policies is not None):
            raise ValueError(
                "update 'policy' needs the networks the operator sends: --update-policies "
                "DIR (policies.update_folder in a scenario)" if self.update_policies is None
                else f"--update-policies (policies.update_folder in a scenario) goes with "
                     f"update 'policy' only, got update {self.mission.update!r}")
        require(self.scenario is None or isinstance(self.scenario, MissionScenario), self,
                "scenario", "None or a rover_mj.scenario.Scenario")


@dataclass(frozen=True)
class ExperimentSpec(_Run):
    """The paper's experiment: ``teams`` test teams of the policies in ``policies``, each
    in a new world, with and without introspection (:func:`run_experiment_spec`).

    policies: a training folder (``rover-mj train``).
    backend: one of ``kinematic``, ``physics``.
    seed: of the teams and their worlds, in [0, 2**63 - 1].
    mission: the mission's configuration (its ``introspection`` is set per arm).
    update_policies: with ``mission.update == "policy"``, the training folder of the
        networks the operator sends (``rover-mj train --preset target``); else None.
    teams: test teams, in [1, the population size] (sampled without replacement).
    workers: processes (None: the cores); the results do not depend on it.
    """

    teams: int = 15
    workers: int | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        require(is_int(self.teams) and 1 <= self.teams <= MAX_TEAMS, self, "teams",
                f"an int in [1, {MAX_TEAMS}]")
        require(self.workers is None or (is_int(self.workers)
                                         and 1 <= self.workers <= MAX_WORKERS),
                self, "workers", f"None or an int in [1, {MAX_WORKERS}]")


@dataclass(frozen=True)
class MissionSpec(_Run):
    """One test team's mission: team ``team`` of ``rover-mj experiment``'s teams with the
    same seed, in its world (:func:`run_mission_spec`). The other fields are those of
    :class:`ExperimentSpec`; ``team`` is in [0, the population size - 1] and
    ``mission.introspection`` says which arm runs."""

    team: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        require(is_int(self.team) and 0 <= self.team < MAX_TEAMS, self, "team",
                f"an int in [0, {MAX_TEAMS - 1}]")


@dataclass(frozen=True)
class Prepared:
    """What a specification's run needs, read and checked: the populations and their
    domain, the operator's populations (or None) and the calibrated mission."""

    populations: object
    domain: object
    update_populations: object
    mission: MissionConfig


def calibrated(mission: MissionConfig, policies: str, populations, domain,
               seed: int, scenario=None) -> MissionConfig:
    """Returns ``mission`` with its conformal detector's patience calibrated on no-change
    missions of ``populations`` in the ``scenario``'s worlds (None: the domain's), with
    the mission's window and thresholds (cached in the folder ``policies``:
    :func:`rover_mj.mission.calibration.cached_no_change_scores`); any other, or a
    calibrated one, as it is."""
    d = mission.detector
    if d.kind != "conformal" or d.patience is not None:
        return mission
    from .calibration import cached_no_change_scores

    scores = cached_no_change_scores(policies, populations, domain, mission, seed,
                                     d.calibration_runs, scenario)["scores"]
    return dataclasses.replace(mission, detector=dataclasses.replace(
        d, patience=conformal_patience(scores, d.alpha), calibration_runs=len(scores)))


def prepare(spec: ExperimentSpec | MissionSpec, *, calibrate: bool = True,
            load=None) -> Prepared:
    """Reads and checks what ``spec`` needs before anything runs: its policies (and the
    operator's, of the same shape), the number of teams or the team against their
    population size, the expertise model (solved where missing or stale); with
    ``calibrate``, the conformal detector's calibration. ``load`` reads a training
    folder (default :func:`rover_mj.learning.load_policies`; a sweep passes one that
    reads each folder once). With ``calibrate``, also the window and thresholds
    (:func:`rover_mj.mission.calibration.derived_thresholds`). Raises ValueError or
    OSError naming what is wrong."""
    if load is None:
        from rover_mj.learning import load_policies as load
    pops, domain = load(spec.policies)
    if isinstance(spec, ExperimentSpec) and not 1 <= spec.teams <= pops.pop_size:
        raise ValueError(f"teams must be in [1, {pops.pop_size}] (the population size of "
                         f"{spec.policies}: teams are sampled without replacement), got "
                         f"{spec.teams}")
    if isinstance(spec, MissionSpec) and not 0 <= spec.team < pops.pop_size:
        raise ValueError(f"team must be in [0, {pops.pop_size - 1}] (the population size of "
                         f"{spec.policies}), got {spec.team}")
    if spec.scenario is not None and spec.scenario.n_rovers != pops.n_rovers:
        raise ValueError(f"{spec.scenario.source}: team.count: the scenario's team has "
                         f"{spec.scenario.n_rovers} rovers, the policies in {spec.policies} "
                         f"{pops.n_rovers} (train its own: rover-mj train --scenario "
                         f"{spec.scenario.source} --out DIR)")
    if spec.scenario is not None:
        check_trained_team(spec.scenario, pops, spec.policies)
    if spec.scenario is not None and spec.backend == "kinematic":
        spec.scenario.arena.check_twin()
    update = None
    if spec.update_policies is not None:
        update, _ = load(spec.update_policies)
        if (update.n_rovers, update.pop_size) != (pops.n_rovers, pops.pop_size):
            raise ValueError(f"update_policies has {update.n_rovers} rovers x "
                             f"{update.pop_size} networks, policies {pops.n_rovers} x "
                             f"{pops.pop_size}")
    mission = spec.mission.for_domain(domain)  # the coupling, where the spec leaves it
    if calibrate:
        from .calibration import derived_thresholds

        mission = derived_thresholds(mission, spec.policies, pops, domain, spec.seed,
                                     spec.scenario)
        mission = calibrated(mission, spec.policies, pops, domain, spec.seed, spec.scenario)
    mission.detector.check()
    return Prepared(pops, domain, update, mission)


def check_trained_team(scenario, pops, folder) -> None:
    """Raises ValueError (one line) where the policies in ``folder`` were trained in a
    scenario's world for a team of other speeds or observation radii than ``scenario``'s
    (policies of the open world run in any team of their size)."""
    trained = pops.train_config().world()
    if trained is None:
        return
    a, b = trained.scenario.team, scenario.team
    if (a.speed, a.obs_radius) != (b.speed, b.obs_radius):
        raise ValueError(f"{scenario.source}: team: the policies in {folder} were trained "
                         f"for the team of scenario {trained.scenario.name!r} (speeds "
                         f"{list(a.speed)}, radii {list(a.obs_radius)}), not this one's "
                         f"(speeds {list(b.speed)}, radii {list(b.obs_radius)}); train its "
                         f"own: rover-mj train --scenario {scenario.source} --out DIR")


def run_experiment_spec(spec: ExperimentSpec, *, prepared: Prepared | None = None,
                        progress: bool = False):
    """Runs the experiment ``spec`` describes; returns (its ExperimentResult, its summary).

    The summary is what ``rover-mj experiment --json`` prints but for the provenance:
    the paper's statistics (:func:`rover_mj.mission.experiment.summarize`), the seed, the
    policies and their digest (and the operator's), the mission's configuration and
    ``figure_team`` (:func:`rover_mj.mission.experiment.pick_figure_team`). ``prepared``
    is :func:`prepare`'s result when it was called already; ``progress`` shows the
    team-seconds done."""
    from .experiment import pick_figure_team, run_experiment, summarize

    p = prepare(spec) if prepared is None else prepared
    result = run_experiment(p.populations, n_teams=spec.teams, backend=spec.backend,
                            seed=spec.seed, config=p.mission, domain=p.domain,
                            workers=spec.workers, update_populations=p.update_populations,
                            progress=progress, scenario=spec.scenario)
    summary = summarize(result)
    summary["seed"] = spec.seed
    summary["policies"] = spec.policies
    summary["policies_digest"] = p.populations.config["files"]["populations.npz"]
    if p.update_populations is not None:
        summary["update_policies"] = spec.update_policies
        summary["update_policies_digest"] = \
            p.update_populations.config["files"]["populations.npz"]
    summary["mission"] = p.mission.to_dict()
    if spec.scenario is not None:
        summary["scenario"] = spec.scenario.source
    summary["figure_team"] = pick_figure_team(result)
    return result, summary


def run_mission_spec(spec: MissionSpec, *, prepared: Prepared | None = None):
    """Runs the mission ``spec`` describes; returns (its MissionRecord, the team's members
    (1, R))."""
    from .backends import make_backend
    from .experiment import test_setup
    from .mission import run_missions

    p = prepare(spec) if prepared is None else prepared
    pops, update = p.populations, p.update_populations
    members, worlds = test_setup(pops, p.domain, spec.team + 1, spec.seed, spec.scenario)
    team = members[spec.team:spec.team + 1]
    setting = None if spec.scenario is None else spec.scenario.setting()
    mission = p.mission.for_domain(p.domain)
    replanner = None
    if mission.update == "replan" or mission.introspection_config.team_rule == "adjust":
        from .replan import Replanner

        replanner = Replanner.for_teams(pops, team, [worlds[spec.team]], [spec.team],
                                        spec.seed, mission, p.domain, spec.scenario)
    (record,) = run_missions(
        make_backend(spec.backend, setting=setting), [worlds[spec.team]],
        lambda s: pops.team_actions(team, s), mission,
        update_controller=None if update is None else lambda s: update.team_actions(team, s),
        replanner=replanner, setting=setting)
    return record, team
