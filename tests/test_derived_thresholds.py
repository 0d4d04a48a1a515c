"""Thresholds from the scenario: the window and observation thresholds read off missions of
the policies in their own world (rover_mj.mission.calibration), and the paper's where the
domain is the paper's."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from rover_mj import cli
from rover_mj.domain import DomainConfig
from rover_mj.learning import PRESETS, load_policies, train_into
from rover_mj.mission import MissionConfig, calibration, run_missions
from rover_mj.mission.backends import make_backend
from rover_mj.mission.calibration import (
    derive_mission_thresholds,
    first_requests,
    paper_domain,
)
from rover_mj.mission.detectors import DetectorConfig
from rover_mj.mission.introspection import IntrospectionConfig
from rover_mj.mission.spec import prepare
from rover_mj.scenario import ScenarioError, load_scenario, paper_path, parse_scenario
from rover_mj.scenario.merge import experiment_spec

SCENARIOS = paper_path().parent


@pytest.fixture(scope="module")
def coupled(tmp_path_factory):
    """A small team trained at coupling 2 (not the paper's domain)."""
    out = tmp_path_factory.mktemp("derived") / "k2"
    domain = DomainConfig(n_pois=4, size=40.0, start_radius=10.0, coupling=2)
    config = dataclasses.replace(PRESETS["paper"], epochs=3, pop_size=6, domain=domain,
                                 fitness="dpp")
    train_into(config, 1, out)
    return out


def test_the_paper_domain_keeps_the_paper_thresholds_and_others_derive():
    assert paper_domain(DomainConfig())
    assert not paper_domain(DomainConfig(coupling=2))
    assert paper_domain(DomainConfig(), load_scenario(paper_path()))
    for name in ("walled", "scouts", "blocked", "fault", "values"):
        assert not paper_domain(DomainConfig(), load_scenario(SCENARIOS / f"{name}.toml")), name


def test_the_replayed_first_request_is_the_missions_own(coupled):
    """Replaying the no-introspection arm's signals gives the step of the first request of
    the same team in the same world with introspection."""
    pops, domain = load_policies(coupled)
    rng = np.random.default_rng(4)
    members = pops.test_teams(rng, 6)
    worlds = [domain.random_world(rng) for _ in range(6)]
    intro = IntrospectionConfig(window=5, low_threshold=0.05, high_threshold=0.5, grace=10)
    config = MissionConfig(duration=150, coupling=2, introspection_config=intro)
    records = run_missions(make_backend("kinematic"), worlds + worlds,
                           lambda s: pops.team_actions(np.concatenate([members, members]), s),
                           config, introspection=[True] * 6 + [False] * 6)
    expected = np.array([r.requests[0] if r.requests else -1 for r in records[:6]])
    signals = np.stack([r.signal for r in records[6:]])
    got = first_requests(signals, intro, DetectorConfig())
    np.testing.assert_array_equal(got, expected)
    assert (expected >= 0).any()  # the comparison saw requests


def test_the_derived_window_outlasts_a_silence_before_the_change():
    """40 missions score 1.0 a step until their change at t = 200, then 0; one is silent
    for 30 s before it. Windows of 10 and 20 s would have it ask (1 of 40, above the 2 %
    allowed); 40 s does not, and still detects every change."""
    steps, runs = 400, 40
    records = []
    for i in range(runs):
        s = np.zeros((steps, 5))
        s[:200] = 1.0
        if i == 0:
            s[100:130] = 0.0
        records.append(SimpleNamespace(signal=s, change_time=200))
    out = derive_mission_thresholds(records, MissionConfig())
    assert out["window"] == 40
    assert out["false_alarms"] == 0.0 and out["detections"] == 1.0
    assert 0 < out["low"] < out["high"]
    short = [c for c in out["candidates"] if c["window"] in (10, 20)]
    assert short and all(c["false_alarms"] == pytest.approx(1 / runs) for c in short)


def test_prepare_derives_outside_the_paper_domain_and_caches(coupled, monkeypatch):
    params = {"backend": "kinematic", "duration": 60, "teams": 2}
    paper = prepare(experiment_spec({**params, "thresholds": "paper"},
                                               policies=str(coupled))).mission
    i = paper.introspection_config
    assert (i.thresholds, i.window, i.low_threshold, i.high_threshold) == (
        "paper", 10, 0.01, 0.3)
    derived = prepare(experiment_spec(params, policies=str(coupled))).mission
    d = derived.introspection_config
    assert d.thresholds == "derived" and 0 < d.low_threshold < d.high_threshold
    assert list((coupled / "calibration").glob("thresholds-*.json"))

    def refuse(*args, **kwargs):
        raise AssertionError("the cache was not read")

    monkeypatch.setattr(calibration, "scenario_missions", refuse)
    again = prepare(experiment_spec(params, policies=str(coupled))).mission
    assert again == derived


def test_the_key_is_a_scenario_key_and_a_flag():
    s = parse_scenario({"introspection": {"thresholds": "derived"}})
    assert s.params()["thresholds"] == "derived"
    with pytest.raises(ScenarioError, match="introspection.thresholds: must be one of"):
        parse_scenario({"introspection": {"thresholds": "tuned"}})
    with pytest.raises(ValueError, match="thresholds must be one of"):
        IntrospectionConfig(thresholds="tuned")
    args = cli.build_parser().parse_args(["experiment", "--policies", "x", "--out", "o",
                                          "--thresholds", "paper"])
    assert args.thresholds == "paper"
    from rover_mj.commands import mission as command

    assert command.experiment_spec(args).mission.introspection_config.thresholds == "paper"
