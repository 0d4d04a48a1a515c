"""rover_mj.mission.spec: missions and experiments as checked values, run by the library."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rover_mj import cli
from rover_mj.learning import PRESETS, load_policies, train_into
from rover_mj.mission import MissionConfig
from rover_mj.mission.params import mission_config
from rover_mj.mission.spec import (
    ExperimentSpec,
    MissionSpec,
    prepare,
    run_experiment_spec,
    run_mission_spec,
)
from rover_mj.scenario.merge import experiment_spec


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("spec") / "train"
    config = dataclasses.replace(PRESETS["paper"], epochs=3, pop_size=6)
    result, paths = train_into(config, 3, out)
    assert sorted(paths) == sorted(p.name for p in out.iterdir() if p.is_file())
    assert result.best_g.shape == (3,)
    return out


@pytest.mark.parametrize("fields, message", [
    ({"teams": 0}, "teams must be an int in [1, 10000], got 0"),
    ({"teams": 2.5}, "teams must be an int in [1, 10000], got 2.5"),
    ({"backend": "gpu"}, "backend must be one of ('kinematic', 'physics'), got 'gpu'"),
    ({"seed": -1}, "seed must be an int in [0, 9223372036854775807], got -1"),
    ({"workers": 0}, "workers must be None or an int in [1, 1024], got 0"),
    ({"policies": ""}, "policies must be a training folder (a non-empty str), got ''"),
    ({"update_policies": "t"}, "--update-policies (policies.update_folder in a scenario) goes "
                               "with update 'policy' only, got update 'mask'"),
    ({"mission": {"duration": 3}}, "mission must be a MissionConfig"),
])
def test_a_bad_field_is_refused_naming_it_and_its_range(fields, message):
    with pytest.raises(ValueError) as exc:
        ExperimentSpec(**{"policies": "p", **fields})
    assert message in str(exc.value)


def test_a_team_out_of_range_is_refused():
    with pytest.raises(ValueError, match=r"team must be an int in \[0, 9999\], got -1"):
        MissionSpec(policies="p", team=-1)


def test_flat_parameters_map_onto_the_configs():
    spec = experiment_spec({"seed": 4, "backend": "kinematic", "duration": 50,
                                       "low": 0.05, "latency": 3, "detector": "conformal",
                                       "alpha": 0.2, "calibration_runs": 9, "teams": 2},
                                      policies="p")
    m = spec.mission
    assert (spec.seed, spec.backend, spec.teams, m.duration) == (4, "kinematic", 2, 50)
    assert (m.introspection_config.low_threshold, m.introspection_config.latency) == (0.05, 3)
    d = m.detector
    # The conformal detector counts steps below the low threshold; it calibrates later.
    assert (d.kind, d.threshold, d.alpha, d.calibration_runs, d.patience) == (
        "conformal", 0.05, 0.2, 9, None)
    with pytest.raises(ValueError, match="not calibrated"):
        d.build(2)
    plain = mission_config({"detector": "threshold", "alpha": 0.2, "calibration_runs": 9})
    assert (plain.detector.alpha, plain.detector.calibration_runs) == (None, None)
    with pytest.raises(ValueError, match="unknown parameter 'windows'"):
        mission_config({"windows": 3})
    with pytest.raises(ValueError, match="pomdp .a model file. goes with kind 'pomdp'"):
        mission_config({"detector": "cusum"}, pomdp="x.pomdp")
    assert mission_config({}) == MissionConfig()


def test_the_command_line_builds_the_specification_of_its_options():
    from rover_mj.commands import mission

    args = cli.build_parser().parse_args(
        ["experiment", "--policies", "p", "--out", "o", "--backend", "kinematic",
         "--duration", "30", "--window", "5", "--detector", "cusum", "--cusum-h", "2",
         "--teams", "3", "--workers", "2", "--seed", "7"])
    assert mission.experiment_spec(args) == experiment_spec(
        {"backend": "kinematic", "duration": 30, "window": 5, "detector": "cusum",
         "cusum_h": 2.0, "teams": 3, "seed": 7}, policies="p", workers=2)


def test_a_mission_replays_its_team_of_the_experiment_and_workers_do_not_matter(trained):
    params = {"backend": "kinematic", "duration": 40, "seed": 5, "detector": "threshold",
              "threshold": 0.5}
    spec = experiment_spec({**params, "teams": 3}, policies=str(trained),
                                      workers=1)
    result, summary = run_experiment_spec(spec)
    _, again = run_experiment_spec(dataclasses.replace(spec, workers=2))
    assert summary["teams"] == 3 and summary["seed"] == 5
    # One name a statistic: the summary's counts are the sweep's statistics' k, each
    # counted here from the team table.
    from rover_mj.mission.experiment import team_table
    from rover_mj.mission.statistics import STATISTICS, team_statistics

    rows = team_table(result)
    stats = team_statistics(rows)
    assert summary["asked_once"] == sum(r["n_requests"] == 1 for r in rows)
    assert summary["request_before_change"] == sum(r["requests_before_change"] > 0
                                                   for r in rows)
    assert summary["requests_before_change"] == sum(r["requests_before_change"]
                                                    for r in rows)
    shared = [k for k in STATISTICS if k in summary]
    assert len(shared) == 8
    for k in shared:
        if k.startswith("seen_"):  # a share of the teams that saw the target (None: none)
            assert summary[k] == (stats[k]["p"] if stats[k]["n"] else None), k
        else:
            assert summary[k] == stats[k]["k"], k
    assert {k: v for k, v in again.items() if k != "seconds"} == {
        k: v for k, v in summary.items() if k != "seconds"}
    # prepare() resolves the coupling the spec leaves open: the training folder's domain's.
    assert spec.mission.coupling is None
    # And the thresholds: the paper's, in the paper's domain.
    assert summary["mission"] == dataclasses.replace(
        spec.mission, coupling=1, introspection_config=dataclasses.replace(
            spec.mission.introspection_config, thresholds="paper")).to_dict()
    assert 0 <= summary["figure_team"] < 3
    one = MissionSpec(policies=str(trained), team=2, backend="kinematic", seed=5,
                      mission=spec.mission)
    record, team = run_mission_spec(one)
    np.testing.assert_array_equal(team[0], result.members[2])
    np.testing.assert_array_equal(record.positions, result.with_intro[2].positions)
    assert record.requests == result.with_intro[2].requests


def test_prepare_checks_against_the_policies(trained):
    pops, _ = load_policies(trained)
    assert pops.pop_size == 6
    with pytest.raises(ValueError, match=r"teams must be in \[1, 6\]"):
        prepare(ExperimentSpec(policies=str(trained), teams=7))
    with pytest.raises(ValueError, match=r"team must be in \[0, 5\]"):
        prepare(MissionSpec(policies=str(trained), team=6))
    with pytest.raises(FileNotFoundError):
        prepare(ExperimentSpec(policies=str(trained / "none"), teams=2))
