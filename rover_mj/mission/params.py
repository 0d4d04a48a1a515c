"""The mission's parameters: one table, and the configuration it makes.

Each flat name of an experiment (an option of ``rover-mj mission``, ``experiment`` and
``sweep``, a key of a scenario's ``[introspection]`` table, a key of ``sweep --set``, a
column of a sweep's tables) is one :class:`Param` of :data:`PARAMS`: its type, its range
or choices, its help text and the field of the dataclass that owns it, whose default is
the parameter's default. The command line's flags (:mod:`rover_mj.commands.mission`), the
scenario's validation (:mod:`rover_mj.scenario.schema`), the sweep's ``--set`` parsing and
help (:mod:`rover_mj.commands.sweep`) and the specifications (:func:`mission_config`,
:func:`build_experiment_spec`) are made from it, so adding a mission parameter is one row here
and the field of the class that uses it.

The table is written by hand over the dataclasses rather than derived by a library
(pydantic, tyro, jsonargparse): the dataclasses' field names are the paper's
(``low_threshold``, ``kind``) while the flat names are the command line's (``low``,
``detector``), the ranges are the command line's limits (far beyond any sensible run)
rather than the dataclasses' own checks, and the scenario's errors name the file and the
key path, which the libraries' messages would not.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from rover_mj.checks import SEED_MAX, is_finite_real, is_int

from .backends import BACKENDS
from .detectors import DETECTORS, DetectorConfig
from .introspection import SIGNALS, TEAM_RULES, THRESHOLD_MODES, IntrospectionConfig
from .mission import MissionConfig
from .spec import MAX_TEAMS, ExperimentSpec, MissionSpec
from .step import UPDATES

__all__ = [
    "MAX_STEPS",
    "PARAMS",
    "Param",
    "build_experiment_spec",
    "build_mission_spec",
    "mission_config",
    "scenario_mission",
]

# Mission lengths beyond this are refused: a record holds every step of every rover.
MAX_STEPS = 1_000_000
_BIG = 1e12  # the range of the thresholds: any finite value a user means
_OWNERS = "<the owner's>"  # a row's default: its owner's field's


@dataclass(frozen=True)
class Param:
    """One flat parameter.

    name: the flat name (``--name-with-dashes`` on the command line).
    kind: ``int``, ``float``, ``choice``, ``path`` or ``text`` (a value parsed by
        ``parse``).
    owner, field: the dataclass and its field that hold the value (and its default).
    lo, hi, lo_open: the range of a number; choices: those of a ``choice``.
    help: the command line's help text (without the default, which is added).
    scenario: whether a scenario's ``[introspection]`` table may set it.
    default: where the owner's field has none of its own (None there meaning "not
        used"): the value the command line and the scenario take.
    parse_text: for ``text``, the function that turns text into the value (raising
        ValueError saying what is expected).
    metavar: the flag's metavar (None: argparse's).
    """

    name: str
    kind: str
    owner: type | None = None
    field: str | None = None
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple = ()
    help: str = ""
    scenario: bool = False
    default: Any = _OWNERS
    parse_text: Any = None
    metavar: str | None = None

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    def default_value(self):
        """Returns the default: the row's own, else the owner's field's."""
        if self.default != _OWNERS or self.owner is None:
            return None if self.default == _OWNERS else self.default
        f = {f.name: f for f in dataclasses.fields(self.owner)}[self.field]
        return f.default if f.default is not dataclasses.MISSING else f.default_factory()

    def what(self) -> str:
        """Returns what a value must be, in words ("an integer in [1, 1000000]")."""
        if self.kind == "int":
            return f"an integer in [{self.lo}, {self.hi}]"
        if self.kind == "float":
            return f"a number in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"
        if self.kind == "choice":
            return f"one of {', '.join(repr(c) for c in self.choices)}"
        return "a non-empty string"

    def check(self, value):
        """Returns ``value`` (a scenario's TOML value, a library's argument) as the
        parameter's value; raises ValueError (``must be ...``) when it is not one."""
        if self.kind == "int":
            ok = is_int(value) and self.lo <= value <= self.hi
            value = int(value) if ok else value
        elif self.kind == "float":
            ok = is_finite_real(value) and (self.lo < value if self.lo_open
                                            else self.lo <= value) and value <= self.hi
            value = float(value) if ok else value
        elif self.kind == "choice":
            ok = isinstance(value, str) and value in self.choices
        elif self.kind == "text":
            return self.parse(value) if isinstance(value, str) else self._refuse(value)
        else:
            ok = isinstance(value, str) and value.strip() != ""
        return value if ok else self._refuse(value)

    def _refuse(self, value):
        raise ValueError(f"must be {self.what()}, got {value!r}")

    def parse(self, text: str):
        """Returns the command line's ``text`` as the parameter's value; raises ValueError
        (``must be ...``) when it is not one."""
        if self.kind == "text":
            return self.parse_text(text)
        if self.kind == "int":
            try:
                value = int(text, 10)
            except ValueError:
                self._refuse(text)
        elif self.kind == "float":
            try:
                value = float(text)
            except ValueError:
                self._refuse(text)
            if not math.isfinite(value):
                self._refuse(text)
        else:
            value = text
        return self.check(value)


def _row(name: str, kind: str, owner: type | None, field: str | None, help: str = "",
         **kw) -> Param:
    return Param(name, kind, owner, field, help=help, **kw)


# The parameters, in their order: the command line's, and the columns of a sweep's tables.
_ROWS = (
    _row("seed", "int", ExperimentSpec, "seed", "seed of team sampling and worlds",
         lo=0, hi=SEED_MAX),
    _row("backend", "choice", ExperimentSpec, "backend", choices=BACKENDS),
    _row("duration", "int", MissionConfig, "duration", "mission length in 1 s steps",
         lo=1, hi=MAX_STEPS),
    _row("window", "int", IntrospectionConfig, "window", "running-average window W",
         lo=1, hi=MAX_STEPS, scenario=True),
    _row("low", "float", IntrospectionConfig, "low_threshold", "LowReward threshold",
         lo=-_BIG, hi=_BIG, scenario=True),
    _row("high", "float", IntrospectionConfig, "high_threshold", "HighReward threshold",
         lo=-_BIG, hi=_BIG, scenario=True),
    _row("signal", "choice", IntrospectionConfig, "signal",
         "belief update from the team signal (paper) or each rover's own D",
         choices=SIGNALS, scenario=True),
    _row("team_rule", "choice", IntrospectionConfig, "team_rule", choices=TEAM_RULES,
         scenario=True),
    _row("latency", "int", IntrospectionConfig, "latency", "operator latency in steps",
         lo=0, hi=MAX_STEPS, scenario=True),
    _row("thresholds", "choice", IntrospectionConfig, "thresholds",
         "the window and thresholds: as given (paper: 10, 0.01 and 0.3 unless set) or "
         "derived from no-introspection missions of the policies in the mission's own "
         "world (the default where it is not the paper's: coupling > 1, obstacles, other "
         "speeds, sizes or changes; docs/coupling.md)", choices=THRESHOLD_MODES,
         scenario=True),
    _row("update", "choice", MissionConfig, "update",
         "what the operator sends: the paper's observation mask (only the target "
         "visible), the networks of --update-policies, or a mask that keeps the teammates "
         "in view (target_and_team: for a target that needs several rovers at once, "
         "docs/coupling.md), or networks the operator trains at each request for the "
         "objective in force, in the team's world from its poses (replan)",
         choices=UPDATES, scenario=True),
    _row("replan_epochs", "int", MissionConfig, "replan_epochs",
         "with --update replan: the epochs of each replan", lo=1, hi=100_000,
         scenario=True),
    _row("adjust_epochs", "int", MissionConfig, "adjust_epochs",
         "with --team-rule adjust: each of the team's own adjustments' budget (epochs)",
         lo=1, hi=100_000, scenario=True),
    _row("adjust_window", "int", MissionConfig, "adjust_window",
         "with --team-rule adjust: the steps an adjustment has to bring the signal back "
         "before the team asks", lo=1, hi=MAX_STEPS, scenario=True),
    _row("oracle_epochs", "int", MissionConfig, "oracle_epochs",
         "the oracle arm's budget: networks trained like a replan at the change, for "
         "this many epochs, acting from it with no delay (0: no oracle arm; 1000: the "
         "default preset's)", lo=0, hi=100_000, scenario=True),
    _row("detector", "choice", DetectorConfig, "kind",
         "when a rover asks: the paper's query policy (pomdp), a fixed threshold on the "
         "running average, Page's CUSUM on the stepwise signal, or a stretch of LowReward "
         "(--low) longer than a patience calibrated on no-change missions of this length "
         "and these settings for a false-alarm probability of at most --alpha (conformal)",
         choices=DETECTORS, scenario=True),
    _row("threshold", "float", DetectorConfig, "threshold",
         "with --detector threshold: ask while the running average is below",
         lo=-_BIG, hi=_BIG, scenario=True),
    _row("cusum_k", "float", DetectorConfig, "cusum_k",
         "with --detector cusum: reference level of the stepwise signal",
         lo=0.0, hi=_BIG, lo_open=True, scenario=True),
    _row("cusum_h", "float", DetectorConfig, "cusum_h",
         "with --detector cusum: decision threshold of the CUSUM statistic",
         lo=0.0, hi=_BIG, lo_open=True, scenario=True),
    # DetectorConfig's alpha and calibration_runs are None unless the detector is the
    # conformal one; these are the values it then takes.
    _row("alpha", "float", DetectorConfig, "alpha",
         "with --detector conformal: the false-alarm probability it is calibrated to",
         lo=0.0, hi=0.5, lo_open=True, scenario=True, default=0.1),
    _row("calibration_runs", "int", DetectorConfig, "calibration_runs",
         "with --detector conformal: no-change missions (the target never seen, "
         "kinematic, worlds apart from the test ones) it is calibrated on; cached in the "
         "--policies folder", lo=1, hi=100_000, scenario=True, default=100),
    _row("scenario", "path", ExperimentSpec, "scenario",
         "a scenario file (docs/scenarios.md): its worlds, team, obstacles, changes and "
         "introspection settings; a flag given here overrides the scenario's",
         metavar="FILE.toml"),
    _row("teams", "int", ExperimentSpec, "teams", "test teams", lo=1, hi=MAX_TEAMS),
)
PARAMS: dict[str, Param] = {p.name: p for p in _ROWS}

# The groups of PARAMS by the object that holds them: name -> that object's field.
_BY_OWNER = {owner: {p.name: p.field for p in _ROWS if p.owner is owner}
             for owner in (MissionConfig, IntrospectionConfig, DetectorConfig,
                           ExperimentSpec)}
_RUN = ("seed", "backend", "scenario", "teams")  # the specification's own, not the mission's


def mission_config(params: dict, *, pomdp: str | None = None,
                   introspection: bool = True) -> MissionConfig:
    """Returns the MissionConfig of the flat ``params`` (those of :data:`PARAMS` it holds
    but seed, backend, scenario and teams; a missing one keeps the dataclass's default),
    with the expertise model file ``pomdp`` (None: the shipped one). A conformal
    detector's level is the low threshold, its alpha and calibration_runs are used only by
    it (the table's defaults where not given), and it is left to calibrate (patience
    None)."""
    unknown = set(params) - set(PARAMS)
    if unknown:
        raise ValueError(f"unknown parameter {sorted(unknown)[0]!r}; the parameters are "
                         f"{', '.join(PARAMS)}")

    def fields(owner: type) -> dict:
        return {f: params[k] for k, f in _BY_OWNER[owner].items() if k in params}

    intro = IntrospectionConfig(**fields(IntrospectionConfig))
    detector = fields(DetectorConfig)
    if detector.get("kind") == "conformal":
        detector["threshold"] = intro.low_threshold
        for k in ("alpha", "calibration_runs"):
            detector.setdefault(k, PARAMS[k].default_value())
    else:
        detector.pop("alpha", None)
        detector.pop("calibration_runs", None)
    return MissionConfig(introspection=introspection, introspection_config=intro,
                         detector=DetectorConfig(pomdp=pomdp, **detector),
                         **fields(MissionConfig))


def scenario_mission(mission: MissionConfig, scenario) -> MissionConfig:
    """Returns ``mission`` with the scenario's observation radius and delta_min (the team's
    largest radius; each rover's own is in the scenario's setting) and its coupling (the
    scenario's mission, whatever the policies were trained at)."""
    if scenario is None:
        return mission
    return dataclasses.replace(mission, obs_radius=max(scenario.team.obs_radius),
                               delta_min=scenario.delta_min, coupling=scenario.coupling)


def _run_fields(params: dict, scenario) -> dict:
    run = {k: params[k] for k in ("seed", "backend") if k in params}
    return {**run, "scenario": scenario}


def build_experiment_spec(params: dict, *, policies: str, scenario=None,
                    update_policies: str | None = None, pomdp: str | None = None,
                    workers: int | None = None) -> ExperimentSpec:
    """Returns the ExperimentSpec of the flat ``params`` (:data:`PARAMS`; a missing one
    keeps its default: :func:`mission_config`) with the loaded ``scenario`` (a
    :class:`rover_mj.scenario.Scenario` or None; its values are already among ``params``:
    :func:`rover_mj.scenario.merge.experiment_spec` merges them)."""
    mission = scenario_mission(mission_config(
        {k: v for k, v in params.items() if k not in _RUN}, pomdp=pomdp), scenario)
    return ExperimentSpec(policies=str(policies), mission=mission,
                          update_policies=None if update_policies is None
                          else str(update_policies),
                          workers=workers, **_run_fields(params, scenario),
                          **({"teams": params["teams"]} if "teams" in params else {}))


def build_mission_spec(params: dict, *, policies: str, team: int, scenario=None,
                 update_policies: str | None = None, pomdp: str | None = None,
                 introspection: bool = True) -> MissionSpec:
    """Returns the MissionSpec of team ``team`` with the flat ``params`` (as for
    :func:`build_experiment_spec`; ``teams`` is not one of a mission's)."""
    mission = scenario_mission(mission_config(
        {k: v for k, v in params.items() if k not in _RUN}, pomdp=pomdp,
        introspection=introspection), scenario)
    return MissionSpec(policies=str(policies), team=team, mission=mission,
                       update_policies=None if update_policies is None
                       else str(update_policies), **_run_fields(params, scenario))
