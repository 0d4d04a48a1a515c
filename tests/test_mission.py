"""Missions on the kinematic backend with hand-placed worlds and hand-written controllers."""

from __future__ import annotations

import numpy as np
import pytest

from rover_mj.domain import KinematicRovers, World, quadrant_state
from rover_mj.mission import (
    Introspection,
    IntrospectionConfig,
    MissionConfig,
    Operator,
    RunningAverage,
    observe,
    run_missions,
)
from rover_mj.mission.thresholds import derive_thresholds, running_averages

QUADRANT_DIRECTION = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) / np.sqrt(2)


def straight(state):
    """Every rover drives straight ahead at full speed."""
    out = np.zeros(state.shape[:-1] + (2,))
    out[..., 0] = 1.0
    return out


def still(state):
    return np.zeros(state.shape[:-1] + (2,))


def greedy(state):
    """Heads for the body-frame quadrant with the most POI value (a hand-made policy)."""
    q = state[..., 4:].argmax(axis=-1)
    return QUADRANT_DIRECTION[q]


def world_with(rovers, headings, pois, values, target, size=100.0):
    return World(size, np.array(pois, float), np.array(values, float), target,
                 np.array(rovers, float), np.array(headings, float))


def line_world(target_offset=2.0):
    """Five rovers in a row heading +x; the target just ahead of rover 0; others far away."""
    rovers = [[50.0, 50.0 + 8 * i] for i in range(5)]
    pois = [[50.0 + target_offset, 50.0], [10.0, 10.0], [90.0, 10.0], [10.0, 90.0]]
    return world_with(rovers, np.zeros(5), pois, [6.0, 3.0, 3.0, 3.0], target=0)


def run_one(world, controller, **kw):
    intro = kw.pop("introspection", True)
    config = MissionConfig(duration=kw.pop("duration", 120), introspection=intro,
                           introspection_config=IntrospectionConfig(**kw))
    (rec,) = run_missions(KinematicRovers(), [world], controller, config)
    return rec


def test_target_next_to_a_rover_asks_within_a_few_steps_of_the_change():
    rec = run_one(line_world(), straight)
    assert rec.change_time == 0  # within r_POI at the start
    assert rec.requests, "the team never asked"
    first = rec.requests[0]
    # G-hat is positive while rover 0 passes the target (t = 0..6: it starts 2 m behind it
    # and is exactly r_POI past it at t = 6), then zero; the running average is low from
    # t = 16, when the window of W = 10 holds only zeros, and the 9th low asks: t = 24.
    last_seen = int(np.flatnonzero(rec.stepwise_g_hat > 0).max())
    assert last_seen == 6
    assert first == last_seen + 10 + 8
    assert rec.update_time == first + 1
    # Before the request the beliefs were mostly expert; the requester believed novice.
    assert np.all(rec.p_novice[:10] < 0.5)
    assert rec.p_novice[first].max() > 0.5


def test_without_introspection_never_asks_and_records_the_signal():
    rec = run_one(line_world(), straight, introspection=False)
    assert rec.requests == [] and rec.update_time is None
    assert np.all(np.isnan(rec.p_novice))
    with_intro = run_one(line_world(), straight)
    np.testing.assert_array_equal(rec.running_average, with_intro.running_average[:, :])
    np.testing.assert_array_equal(rec.positions[: with_intro.update_time + 1],
                                  with_intro.positions[: with_intro.update_time + 1])


def test_target_never_seen_never_asks():
    # Each rover parks 1 m from a POI: G stays high, the target (far away) is never seen.
    rovers = [[20.0 + 12 * i, 50.0] for i in range(5)]
    pois = [[20.0 + 12 * i, 51.0] for i in range(5)] + [[90.0, 90.0]]
    world = world_with(rovers, np.zeros(5), pois, [5.0] * 6, target=5)
    rec = run_one(world, still, duration=300)
    assert rec.change_time is None
    assert rec.requests == []
    assert rec.stepwise_g.min() == pytest.approx(25.0)
    assert np.all(rec.observation == 2)


def test_operator_update_makes_the_state_see_only_the_target():
    seen = []

    def recording(state):
        seen.append(state.copy())
        return straight(state)

    world = line_world()
    rec = run_one(world, recording, duration=60)
    u = rec.update_time
    assert u is not None and u < 60
    states = np.array(seen)[:, 0]  # (T, R, 8)
    for t in (u - 1, u, u + 5):
        full = quadrant_state(rec.positions[t], rec.headings[t], world.poi_xy,
                              world.poi_value, delta_min=1.0)
        only = quadrant_state(rec.positions[t], rec.headings[t], world.poi_xy,
                              world.poi_value, delta_min=1.0, poi_mask=world.target_mask(),
                              see_rovers=False)
        np.testing.assert_allclose(states[t], full if t < u else only)
    assert np.all(states[u:, :, :4] == 0)
    assert np.any(states[: u, :, :4] > 0)


def test_operator_update_turns_a_greedy_team_onto_the_target():
    # The target is near rover 0's start; the other POIs pull the team elsewhere. With the
    # update every rover sees only the target and converges; without it they do not.
    rovers = [[50.0, 40.0 + 5 * i] for i in range(5)]
    pois = [[46.1, 40.0], [85.0, 85.0], [88.0, 80.0], [80.0, 88.0]]
    world = world_with(rovers, np.full(5, np.pi / 2), pois, [1.0, 10.0, 10.0, 10.0], target=0)
    with_intro = run_one(world, greedy, duration=400)
    without = run_one(world, greedy, duration=400, introspection=False)
    assert with_intro.change_time == 0 and with_intro.requests
    assert with_intro.converged_time is not None and without.converged_time is None
    assert (with_intro.reached_time >= 0).sum() == 5
    assert (without.reached_time >= 0).sum() <= 1
    s = with_intro.summary()
    assert s["converged"] and s["rovers_reached"] == 5 and s["rovers_at_target_end"] == 5
    assert without.summary()["rovers_at_target_end"] == 0
    assert s["mean_g_hat_after_change"] > without.summary()["mean_g_hat_after_change"]


def test_batched_missions_equal_single_missions():
    worlds = [line_world(2.0), line_world(3.0)]
    config = MissionConfig(duration=80)
    both = run_missions(KinematicRovers(), worlds, straight, config,
                        introspection=[True, False])
    for world, rec, intro in zip(worlds, both, [True, False], strict=True):
        (alone,) = run_missions(KinematicRovers(), [world], straight,
                                MissionConfig(duration=80, introspection=intro))
        np.testing.assert_array_equal(rec.positions, alone.positions)
        assert rec.requests == alone.requests
        np.testing.assert_array_equal(rec.signal, alone.signal)


def test_local_signal_lets_beliefs_diverge():
    rec = run_one(line_world(), straight, signal="local")
    # Rover 0 alone saw the target: only its own signal was ever non-zero after the change.
    assert rec.signal[:3, 0].min() > 0 and np.all(rec.signal[:, 1:] == 0)
    assert not np.allclose(rec.p_novice[1:30, 0], rec.p_novice[1:30, 1])


def test_team_rules():
    def asks(rule, n_asking):
        layer = Introspection(5, IntrospectionConfig(team_rule=rule, grace=0))
        layer.detector.ask = lambda: np.arange(5) < n_asking
        return layer.step(np.zeros(5))

    assert [asks("any", n) for n in (0, 1, 5)] == [False, True, True]
    assert [asks("majority", n) for n in (2, 3)] == [False, True]
    assert [asks("all", n) for n in (4, 5)] == [False, True]


def test_running_average_observation_and_operator_by_hand():
    avg = RunningAverage(2, 3)
    np.testing.assert_allclose(avg.push([3.0, 0.0]), [3.0, 0.0])
    np.testing.assert_allclose(avg.push([0.0, 0.0]), [1.5, 0.0])
    avg.push([0.0, 0.3])
    np.testing.assert_allclose(avg.push([0.0, 0.0]), [0.0, 0.1])
    np.testing.assert_array_equal(observe([0.0, 0.0099, 0.01, 0.2999, 0.3, 5.0], 0.01, 0.3),
                                  [0, 0, 1, 1, 2, 2])
    op = Operator(latency=2)
    assert not op.update_active(10)
    op.request(5)
    op.request(7)
    assert op.requests == [5, 7] and op.update_time == 7
    assert not op.update_active(6) and op.update_active(7)
    signal = np.array([[3.0, 0, 0, 0, 0.3], [1, 1, 1, 1, 1]])
    np.testing.assert_allclose(running_averages(signal, 3),
                               [[3.0, 1.5, 1.0, 0.0, 0.1], [1, 1, 1, 1, 1]])


def test_derive_thresholds_from_a_record():
    rng = np.random.default_rng(0)
    stepwise = rng.exponential(1.0, size=(30, 101)) * (rng.uniform(size=(30, 101)) < 0.5)
    out = derive_thresholds(stepwise, window=10)
    avg = running_averages(stepwise, 10)[:, 10:].ravel()
    assert out["low"] == pytest.approx(np.quantile(avg, 0.05))
    assert out["high"] == pytest.approx(np.median(avg))
    assert out["shares"]["low"] == pytest.approx(0.05, abs=0.01)
    assert sum(out["shares"].values()) == pytest.approx(1.0)


@pytest.mark.parametrize("field,value", [("window", 0), ("low_threshold", 0.5),
                                         ("signal", "mine"), ("team_rule", "some"),
                                         ("latency", -1)])
def test_bad_introspection_config(field, value):
    with pytest.raises(ValueError, match=field):
        IntrospectionConfig(**{field: value})


def test_bad_mission_config():
    with pytest.raises(ValueError, match="duration"):
        MissionConfig(duration=0)
    with pytest.raises(ValueError, match="obs_radius"):
        MissionConfig(obs_radius=-1.0)


def test_introspection_restarts_for_the_realigned_policy():
    # After the update the straight-driving team never sees the target again: the layer
    # waits for a positive signal, at most ``grace`` steps, then asks after 9 more lows.
    for grace in (0, 60):
        rec = run_one(line_world(), straight, duration=200, grace=grace)
        first, second = rec.requests[:2]
        u = rec.update_time
        assert u == first + 1
        assert second == u + grace + 8
        assert np.all(rec.p_novice[u:u + grace] == rec.p_novice[u])  # start belief, held


@pytest.mark.parametrize("latency", [0, 1, 3])
def test_every_answer_restarts_introspection(latency):
    # The straight-driving team never sees the target again after passing it: every request
    # is answered, and each answer gives the realigned policy a new grace period.
    rec = run_one(line_world(), straight, duration=300, grace=20, latency=latency)
    gaps = np.diff(rec.requests)
    lag = max(latency, 1)
    assert len(rec.requests) >= 3
    np.testing.assert_array_equal(gaps, lag + 20 + 8)
    assert rec.update_time == rec.requests[0] + latency
    op = Operator(latency)
    op.request(4)
    assert [t for t in range(12) if op.answers(t)] == [4 + lag]


def test_records_written_and_read_back_are_the_same_missions(tmp_path):
    from rover_mj.mission.records import load_records, save_records

    seen, unseen = line_world(), line_world(target_offset=45.0)
    records = run_missions(KinematicRovers(), [seen, unseen], greedy, MissionConfig(duration=30),
                           introspection=[True, False])
    assert records[0].change_time is not None and records[1].update_time is None
    save_records(tmp_path / "r.npz", records)
    again = load_records(tmp_path / "r.npz")
    assert len(again) == 2
    for a, b in zip(records, again, strict=True):
        for name in ("introspection", "change_time", "update_time", "obs_radius"):
            assert getattr(a, name) == getattr(b, name), name
        for name in ("positions", "headings", "signal", "p_novice", "request", "team_asked",
                     "stepwise_g_hat", "observation"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert b.summary() == a.summary()
        for name in ("poi_xy", "poi_value", "rover_xy", "rover_heading"):
            np.testing.assert_array_equal(getattr(a.world, name), getattr(b.world, name))
        assert (a.world.size, a.world.target) == (b.world.size, b.world.target)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad.npz: not a file of mission records"):
        load_records(tmp_path / "bad.npz")
