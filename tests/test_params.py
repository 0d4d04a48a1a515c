"""The one table of the mission's parameters, and the one precedence rule: a value the user
typed wins over the scenario's, whatever it is (the default included), which wins over the
default."""

from __future__ import annotations

import argparse
import dataclasses

import pytest

from rover_mj import cli
from rover_mj.mission import IntrospectionConfig, MissionConfig
from rover_mj.mission.detectors import DetectorConfig
from rover_mj.mission.params import PARAMS, mission_config
from rover_mj.mission.spec import ExperimentSpec
from rover_mj.scenario import ScenarioError, load_scenario, parse_scenario
from rover_mj.scenario.merge import precedence

# A scenario whose every value differs from the default of its parameter.
SCENARIO = """
name = "typed"
[mission]
duration = 300
[introspection]
window = 30
latency = 3
detector = "threshold"
threshold = 0.05
[policies]
folder = "unused"
seed = 5
"""


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "typed.toml"
    path.write_text(SCENARIO)
    return str(path)


def parse(argv: list[str]) -> argparse.Namespace:
    return cli.build_parser().parse_args(argv)


# ---------------------------------------------------------------------------- the table
def test_each_default_is_its_owners():
    intro, detector, mission = IntrospectionConfig(), DetectorConfig(), MissionConfig()
    spec = ExperimentSpec(policies="p")
    assert {k: p.default_value() for k, p in PARAMS.items()} == {
        "seed": spec.seed, "backend": spec.backend, "duration": mission.duration,
        "window": intro.window, "low": intro.low_threshold, "high": intro.high_threshold,
        "signal": intro.signal, "team_rule": intro.team_rule, "latency": intro.latency,
        "thresholds": intro.thresholds, "update": mission.update,
        "replan_epochs": mission.replan_epochs, "adjust_epochs": mission.adjust_epochs,
        "adjust_window": mission.adjust_window, "oracle_epochs": mission.oracle_epochs,
        "detector": detector.kind,
        "threshold": detector.threshold, "cusum_k": detector.cusum_k,
        "cusum_h": detector.cusum_h, "alpha": 0.1, "calibration_runs": 100,
        "scenario": None, "teams": spec.teams}
    # The thresholds are the expertise model's observations'.
    from rover_mj.pomdp.expertise import EXPERTISE_THRESHOLDS
    assert (intro.low_threshold, intro.high_threshold) == EXPERTISE_THRESHOLDS
    # A missing parameter keeps the same default in the configuration it makes.
    assert mission_config({}) == mission
    conformal = mission_config({"detector": "conformal"}).detector
    assert (conformal.alpha, conformal.calibration_runs) == (0.1, 100)


def test_the_commands_flags_and_the_scenarios_keys_are_the_tables():
    """Every parameter is a flag of experiment and sweep (mission: all but teams), there in
    the Namespace exactly when typed, even at its default."""
    fixed = {"experiment": ["--policies", "p", "--out", "o"],
             "sweep": ["--out", "o"], "mission": ["--policies", "p"]}
    for command, argv in fixed.items():
        assert not set(PARAMS) & set(vars(parse([command, *argv])))  # nothing typed
        for name, param in PARAMS.items():
            default = param.default_value()
            # No default: a path's, or a choice left to resolve (thresholds: by domain).
            text = (("x.toml" if param.kind == "path" else param.choices[0])
                    if default is None else str(default))
            if command == "mission" and name == "teams":
                with pytest.raises(SystemExit):  # mission has no --teams
                    parse([command, *argv, param.flag, text])
                continue
            args = parse([command, *argv, param.flag, text])
            assert getattr(args, name) == (text if default is None else default), name
    from rover_mj.scenario.schema import INTROSPECTION_KEYS
    assert set(INTROSPECTION_KEYS) == set(PARAMS) - {"seed", "backend", "duration",
                                                     "scenario", "teams"}


@pytest.mark.parametrize("key, value", [
    ("window", 0), ("window", 2.5), ("latency", -1), ("cusum_k", 0.0), ("alpha", 0.6),
    ("signal", "global"), ("detector", "oracle"), ("calibration_runs", True)])
def test_one_check_refuses_a_bad_value_on_the_cli_in_a_scenario_and_in_a_sweep(
        tmp_path, capsys, key, value):
    """The same row refuses the value in all three, naming the flag, the key path or the
    --set key."""
    what = PARAMS[key].what()
    with pytest.raises(ScenarioError) as exc:
        parse_scenario({"introspection": {key: value}}, "f.toml")
    assert str(exc.value).startswith(f"f.toml: introspection.{key}: must be {what}, got ")
    text = str(value).lower() if isinstance(value, bool) else str(value)
    from rover_mj.commands.sweep import parse_value
    with pytest.raises(ValueError, match=f"--set {key}={text}: must be "):
        parse_value(key, text)
    if isinstance(value, bool):
        return
    argv = ["experiment", "--policies", str(tmp_path), "--out", str(tmp_path / "o"),
            PARAMS[key].flag, text]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert f"argument {PARAMS[key].flag}: " in err and err.count("\n") == 1


# ---------------------------------------------------------------------------- precedence
def test_precedence_typed_over_scenario_over_default():
    assert precedence({"a": 1}, {"a": 2, "b": 2}, {"a": 3, "b": 3, "c": 3}) == {
        "a": 1, "b": 2, "c": 3}
    assert precedence({}, {}, {"a": 3}) == {"a": 3}


# Each flag typed at its default value, against the scenario's other value.
AT_DEFAULT = ["--duration", "1000", "--window", "10", "--latency", "1", "--detector", "pomdp"]


def _at_default(mission: MissionConfig) -> None:
    assert mission.duration == 1000
    assert (mission.introspection_config.window, mission.introspection_config.latency) == (
        10, 1)
    assert mission.detector.kind == "pomdp"


def _scenarios(mission: MissionConfig) -> None:
    assert mission.duration == 300
    assert (mission.introspection_config.window, mission.introspection_config.latency) == (
        30, 3)
    assert (mission.detector.kind, mission.detector.threshold) == ("threshold", 0.05)


def test_mission_a_flag_typed_at_its_default_wins_over_the_scenario(scenario):
    from rover_mj.commands.mission import mission_spec

    typed = mission_spec(parse(["mission", "--scenario", scenario, *AT_DEFAULT]))
    _at_default(typed.mission)
    assert typed.seed == 0 and typed.policies == "unused"
    _scenarios(mission_spec(parse(["mission", "--scenario", scenario])).mission)


def test_experiment_a_flag_typed_at_its_default_wins_over_the_scenario(scenario):
    from rover_mj.commands.mission import experiment_spec

    base = ["experiment", "--scenario", scenario, "--out", "o"]
    _at_default(experiment_spec(parse(base + AT_DEFAULT)).mission)
    _scenarios(experiment_spec(parse(base)).mission)
    # Without a scenario the defaults hold, typed or not.
    plain = ["experiment", "--policies", "p", "--out", "o"]
    assert experiment_spec(parse(plain + AT_DEFAULT)) == experiment_spec(parse(plain))


def test_sweep_set_and_its_fixed_flags_typed_at_the_default_win_over_the_scenario(scenario):
    from rover_mj.commands.mission import typed_params
    from rover_mj.commands.sweep import parse_sets
    from rover_mj.sweep.cells import cell_spec
    from rover_mj.sweep.run import SweepOptions, _cells

    args = parse(["sweep", "--scenario", scenario, "--policies", "p", "--out", "o",
                  "--latency", "1", "--set", "window=10,20"])
    cells = _cells(SweepOptions(params=typed_params(args), policies="p"),
                   parse_sets(args.set))
    specs = [cell_spec(c, "p", None, None) for c in cells.values()]
    got = [(s.mission.introspection_config.window, s.mission.introspection_config.latency,
            s.mission.duration) for s in specs]
    assert got == [(10, 1, 300), (20, 1, 300)]  # duration: the scenario's, not typed


def test_train_typed_preset_and_seed_at_their_defaults_win_over_the_scenario(tmp_path):
    from rover_mj.commands.train import DEFAULT, train_config
    from rover_mj.learning import PRESETS

    path = tmp_path / "s.toml"
    path.write_text('[policies]\npreset = "target"\nseed = 5\nepochs = 7\n')
    domain = load_scenario(path).domain()
    args = parse(["train", "--scenario", str(path), "--preset", "realign", "--seed", "0",
                  "--out", "o"])
    config = train_config(args)
    assert (args.preset, args.seed) == ("realign", 0)
    assert config == dataclasses.replace(PRESETS["realign"], epochs=7, domain=domain,
                                         scenario=path.read_text(), objective=0)
    args = parse(["train", "--scenario", str(path), "--out", "o"])
    assert train_config(args).homing_steps == PRESETS["target"].homing_steps
    assert (args.preset, args.seed) == ("target", 5)
    # A scenario that names no preset trains rover-mj train's default preset.
    path.write_text("[policies]\nseed = 1\n")
    args = parse(["train", "--scenario", str(path), "--out", "o"])
    config = train_config(args)
    assert args.preset == DEFAULT
    assert config == dataclasses.replace(PRESETS[DEFAULT], domain=domain,
                                         scenario=path.read_text())


def test_envs_a_config_given_at_its_default_wins_over_the_scenario(scenario):
    import gymnasium as gym

    import rover_mj.envs  # noqa: F401  (registers the envs)
    from rover_mj.envs.registration import INTROSPECTION_ENV_ID
    from rover_mj.mission.detectors import ThresholdDetector

    typed = gym.make(INTROSPECTION_ENV_ID, scenario=scenario, config=IntrospectionConfig())
    layer = typed.unwrapped and typed.get_wrapper_attr("introspection").layer
    assert (layer.config.window, layer.config.latency) == (10, 1)
    assert isinstance(layer.detector, ThresholdDetector)  # not given: the scenario's
    plain = gym.make(INTROSPECTION_ENV_ID, scenario=scenario)
    layer = plain.get_wrapper_attr("introspection").layer
    assert (layer.config.window, layer.config.latency) == (30, 3)
    assert layer.detector.threshold == 0.05
    typed.close()
    plain.close()


# ---------------------------------------------------------------------------- errors
def test_a_check_is_one_line_and_a_bug_keeps_its_traceback(tmp_path, capsys, monkeypatch):
    """A ValueError of the package's own checks is the user's (one line, status 2); one
    that numpy raises inside the package's code is a bug, and propagates."""
    import pickle

    import numpy as np

    from rover_mj.commands import experiment as command
    from rover_mj.errors import CheckError, is_user_error, marked_checks

    argv = ["experiment", "--policies", str(tmp_path), "--out", str(tmp_path / "o"),
            "--low", "0.5"]  # low >= high: IntrospectionConfig's check
    assert cli.main(argv) == 2
    assert "low_threshold and high_threshold must satisfy" in capsys.readouterr().err

    def buggy(args):
        return np.zeros(3).reshape(2, 2)  # numpy's ValueError: a bug

    monkeypatch.setattr(command, "experiment_spec", buggy)
    with pytest.raises(ValueError, match="cannot reshape"):
        cli.main(argv[:-2])

    def check():
        raise ValueError("x must be > 0")  # a raise, but not the package's: not marked

    with pytest.raises(ValueError) as exc:
        with marked_checks():
            check()
    assert not isinstance(exc.value, CheckError)
    with pytest.raises(CheckError) as exc:
        with marked_checks():
            IntrospectionConfig(window=0)  # the package's check
    again = pickle.loads(pickle.dumps(exc.value))
    assert is_user_error(again) and str(again) == "window must be an int >= 1, got 0"
    with pytest.raises(ValueError) as bug:
        with marked_checks():
            buggy(None)
    assert not isinstance(bug.value, CheckError) and not is_user_error(bug.value)
