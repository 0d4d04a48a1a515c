"""Training in a scenario's world: the compiled moves against obstacles and the obstacle
sensor against their numpy references, episodes of both engines with speeds, caps,
obstacles and the sensor, the training world of each gallery scenario and objective,
paper.toml's training equal to the default's bit for bit, the command line and a
mission's refusal of policies trained for another team."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from rover_mj.cli import main
from rover_mj.domain import DomainConfig, KinematicRovers, World
from rover_mj.domain.arena import ROVER_RADIUS, Obstacle, block_moves
from rover_mj.domain.kernels import block_moves_batch, obstacle_table
from rover_mj.domain.state import obstacle_state
from rover_mj.learning import TeamWeights, TrainConfig, init_genomes, train
from rover_mj.learning.episodes import run_episodes
from rover_mj.learning.world import default_sensor_range, training_world
from rover_mj.scenario import gallery, paper_path

SCENARIOS = {p.stem: p for p in gallery()}
OBSTACLES = (Obstacle((10.0, 10.0), (1.0, 8.0)), Obstacle((4.0, 14.0), (6.0, 1.0), 0.4),
             Obstacle((15.0, 4.0), (2.0, 2.0), -1.1))


def test_compiled_block_moves_equal_the_twins():
    rng = np.random.default_rng(0)
    start = rng.uniform(0, 20, size=(4000, 2))
    end = start + rng.uniform(-3, 3, size=start.shape)
    start[:5] = [10.0, 10.0]  # inside an obstacle: pushed out as the twin pushes
    ref = block_moves(start, end, OBSTACLES)
    got = block_moves_batch(start, end, obstacle_table(OBSTACLES), ROVER_RADIUS)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    moved = np.hypot(*(ref - end).T) > 1e-9
    assert 100 < moved.sum() < 4000  # many moves met an obstacle, most did not


def test_obstacle_sensor_by_hand_and_engines_equal():
    box = (Obstacle((9.0, 5.0), (2.0, 4.0)),)  # faces at x = 8 and 10, y in [3, 7]
    xy = np.array([[[5.0, 5.0], [9.0, 12.0], [30.0, 30.0]]])
    heading = np.array([[0.0, 0.0, 0.0]])
    s = obstacle_state(xy, heading, box, 10.0, 1.0)
    # Rover 0 faces the box 3 m ahead (q0 starts straight ahead); rover 1 has it 5 m to its
    # right (q3 starts straight right); rover 2 is out of range.
    np.testing.assert_allclose(s[0], [[1 / 3, 0, 0, 0], [0, 0, 0, 1 / 5], [0, 0, 0, 0]])
    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 20, size=(6, 5, 2))
    heading = rng.uniform(-np.pi, np.pi, size=(6, 5))
    ref = obstacle_state(xy, heading, OBSTACLES, 6.0, 1.0)
    got = obstacle_state(xy, heading, OBSTACLES, 6.0, 1.0, engine="compiled")
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=0)
    assert (ref > 0).sum() > 20


def _team(rng, n_teams, n_rovers, n_in, hidden=8):
    return TeamWeights(init_genomes(rng, (n_teams, n_rovers), hidden, n_in) * 2, hidden)


@pytest.mark.parametrize("sensor", [0.0, 6.0])
def test_episodes_in_a_walled_world_equal_on_both_engines_and_the_twin(sensor):
    rng = np.random.default_rng(2)
    n_teams, n_rovers = 6, 4
    team = _team(rng, n_teams, n_rovers, 12 if sensor else 8)
    start = np.array([[6.0, 6.0], [12.0, 9.0], [3.0, 3.0], [17.0, 12.0]])
    kw = {"rover_xy": start, "heading": rng.uniform(-3, 3, size=(n_teams, n_rovers)),
          "poi_xy": rng.uniform(0, 20, size=(n_teams, 7, 2)),
          "poi_value": rng.uniform(1, 5, size=(n_teams, 7)), "size": 20.0, "steps": 12,
          "delta_min": 1.0, "speed": np.array([1.0, 2.0, 0.5, 1.0]),
          "cap": np.array([np.inf, 0.7, np.inf, 0.0]), "obstacles": OBSTACLES,
          "sensor_range": sensor}
    a = run_episodes(team, engine="numpy", **kw)
    b = run_episodes(team, engine="compiled", **kw)
    np.testing.assert_allclose(b.trajectory, a.trajectory, rtol=0, atol=1e-9)
    step = np.hypot(*np.diff(a.trajectory, axis=1).transpose(3, 0, 1, 2))
    assert np.all(step[..., 1] <= 0.7 + 1e-12) and np.all(step[..., 3] == 0)  # the caps
    assert step[..., 1].max() > 0.5 and step[..., 2].max() <= 0.5 + 1e-12  # the speeds
    # No rover's centre inside an obstacle grown by its bumper.
    for ob in OBSTACLES:
        c, s = math.cos(ob.yaw), math.sin(ob.yaw)
        d = a.trajectory - ob.centre
        lx, ly = c * d[..., 0] + s * d[..., 1], c * d[..., 1] - s * d[..., 0]
        inside = (np.abs(lx) < ob.size[0] / 2 + ROVER_RADIUS) & (
            np.abs(ly) < ob.size[1] / 2 + ROVER_RADIUS)
        assert not inside.any()
    # The same moves as the kinematic twin's, step by step, from the recorded states.
    twin = KinematicRovers("numpy", speed=kw["speed"], obstacles=OBSTACLES)
    worlds = [World(20.0, kw["poi_xy"][i], kw["poi_value"][i], 0, start, kw["heading"][i])
              for i in range(n_teams)]
    twin.reset(worlds)
    for i in range(n_teams):
        twin.fault(i, 1, 0.7 / 2.0)
        twin.fault(i, 3, 0.0)
    from rover_mj.domain import quadrant_state

    for t in range(12):
        state = quadrant_state(twin.positions, twin.headings, kw["poi_xy"], kw["poi_value"],
                               delta_min=1.0)
        if sensor:
            state = np.concatenate([state, obstacle_state(twin.xy, twin.heading, OBSTACLES,
                                                          sensor, 1.0)], axis=-1)
        twin.step_unchecked(team(state))
        np.testing.assert_allclose(twin.positions, a.trajectory[:, t + 1], rtol=0, atol=1e-9)


def _text(name: str) -> str:
    return SCENARIOS[name].read_text()


def test_the_training_world_of_each_scenario_and_objective():
    walled = training_world(_text("walled"), 0, default_sensor_range(_text("walled")))
    assert len(walled.obstacles) == 6 and walled.sensor_range == 10.0
    assert walled.speed is None and walled.radius is None
    assert default_sensor_range(_text("paper")) == 0.0
    blocked = _text("blocked")
    before, after = training_world(blocked, 0), training_world(blocked, 1)
    assert (len(before.obstacles), len(after.obstacles)) == (2, 3)
    w = before.draw(np.random.default_rng(0))
    east = w.poi_xy[:, 0] >= 60.5
    assert east.any() and np.array_equal(before.values(w), w.poi_value)
    assert np.all(after.values(w)[east] == 0) and np.all(after.values(w)[~east] > 0)
    fault = training_world(_text("fault"), 1)
    assert fault.cap[0] == 0 and np.all(np.isinf(fault.cap[1:]))
    assert training_world(_text("fault"), 0).speed is None
    scouts = training_world(_text("scouts"))
    assert list(scouts.speed) == [2.0, 2.0] + [1.0] * 6
    assert list(scouts.radius) == [8.0, 8.0] + [4.0] * 6
    # The paper's change: the target alone counts after it.
    paper = training_world(_text("paper"), 1)
    w = paper.draw(np.random.default_rng(3))
    v = paper.values(w)
    assert v[w.target] == w.poi_value[w.target] and np.count_nonzero(v) == 1
    with pytest.raises(ValueError, match="objective must be an int in \\[0, 1\\]"):
        training_world(_text("paper"), 2)


def test_each_rovers_radius_counts_in_training():
    # Scouts see POIs up to 8 m: a scout 6 m from a POI earns it, a standard rover not.
    arena = training_world(_text("scouts"))
    closest = np.full((1, 8, 2), 50.0)
    closest[0, 0, 0] = 6.0  # scout
    closest[0, 2, 1] = 6.0  # standard rover
    seen = arena.observable(closest)
    assert seen[0, 0, 0] == 6.0 and np.isinf(seen[0, 2, 1]) and np.isinf(seen[0, 1, 0])


def small(cfg: TrainConfig, **kw) -> TrainConfig:
    return dataclasses.replace(cfg, pop_size=4, epochs=3, steps=20, hidden=6, **kw)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_paper_toml_trains_the_defaults_populations_bit_for_bit(engine):
    ref = train(small(TrainConfig(), engine=engine), 3)
    run = train(small(TrainConfig(), engine=engine, scenario=paper_path().read_text()), 3)
    assert run.populations.tobytes() == ref.populations.tobytes()
    assert run.mean_g.tobytes() == ref.mean_g.tobytes()
    assert run.final.stepwise_g.tobytes() == ref.final.stepwise_g.tobytes()


def test_training_in_a_fixed_layout_with_fixed_starts_keeps_its_world(tmp_path):
    text = """
[arena]
size = 30.0
obstacles = [{ centre = [15.0, 15.0], size = [1.0, 12.0] }]
[pois]
points = [{ xy = [25.0, 15.0], value = 5.0 }, { xy = [5.0, 25.0], value = 2.0 }]
target = 0
[team]
count = 2
poses = [{ xy = [5.0, 15.0], heading = 0.0 }, { xy = [6.0, 10.0], heading = 90.0 }]
rovers = [{ speed = 1.5 }, {}]
"""
    dom = DomainConfig(size=30.0, n_rovers=2, n_pois=2, sensor_range=default_sensor_range(text))
    cfg = small(TrainConfig(domain=dom), scenario=text)
    assert cfg.n_inputs == 12
    run = train(cfg, 0)
    w = run.final.world
    np.testing.assert_array_equal(w.poi_xy, [[25.0, 15.0], [5.0, 25.0]])
    np.testing.assert_array_equal(w.rover_xy, [[5.0, 15.0], [6.0, 10.0]])
    assert run.populations.shape[-1] == 12 * 6 + 3 * 6 + 2
    with pytest.raises(ValueError, match="domain"):
        TrainConfig(domain=DomainConfig(), scenario=text)


def test_train_a_scenario_from_the_command_line_and_a_mission_refuses_another_team(
        tmp_path, capsys):
    sc = tmp_path / "walls.toml"
    common = ("[arena]\nsize = 30.0\n{walls}[pois]\ncount = 4\n[team]\ncount = 3\n"
              "start = { centre = [10.0, 15.0], radius = 2.0 }\n")
    sc.write_text(common.replace("{walls}", "obstacles = [{ centre = [20.0, 15.0], "
                                            "size = [1.0, 10.0] }]\n") + """
rovers = [{ speed = 1.5 }, {}, { obs_radius = 6.0 }]
[mission]
duration = 30
changes = [{ kind = "fault", trigger = 10, rover = 0 }]
[policies]
epochs = 2
pop = 4
objective = 1
""")
    out = tmp_path / "pol"
    assert main(["train", "--scenario", str(sc), "--out", str(out), "--json"]) == 0
    capsys.readouterr()
    rec = json.loads((out / "config.json").read_text())
    assert rec["train"]["scenario"] == sc.read_text() and rec["train"]["objective"] == 1
    assert rec["world"] == {"scenario": "paper", "objective": 1, "sensor_range": 10.0,
                            "n_inputs": 12}
    assert rec["populations"]["hidden.weight"] == [3, 4, 32, 12]
    assert main(["experiment", "--scenario", str(sc), "--policies", str(out), "--backend",
                 "kinematic", "--teams", "2", "--out", str(tmp_path / "exp")]) == 0
    capsys.readouterr()
    other = tmp_path / "other.toml"
    other.write_text(common.replace("{walls}", ""))
    assert main(["experiment", "--scenario", str(other), "--policies", str(out), "--teams",
                 "2", "--backend", "kinematic", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "team: the policies in" in err[0] and "speeds [1.5" in err[0]
    assert main(["train", "--scenario", str(sc), "--objective", "2", "--out",
                 str(tmp_path / "y")]) == 2
    assert "--objective must be in [0, 1]" in capsys.readouterr().err


def test_a_missions_state_holds_the_sensor_of_the_obstacles_in_force():
    from rover_mj.mission.step import Teams, team_state
    from rover_mj.scenario import load_scenario

    sc = load_scenario(SCENARIOS["blocked"])
    worlds = [sc.world(np.random.default_rng(k)) for k in range(2)]
    teams = Teams.from_worlds(worlds, 4.0, 1.0, "numpy", sc.setting(), sensor_range=10.0)
    # A rover 3 m west of the passage, facing it: only the closing box is ahead.
    xy = np.array([[[57.5, 50.0]] * 5] * 2)
    heading = np.zeros((2, 5))
    state = team_state(teams, xy, heading, stage=np.array([0, 1]))
    assert state.shape == (2, 5, 12)
    np.testing.assert_array_equal(state[..., :8], team_state(
        dataclasses.replace(teams, sensor_range=0.0), xy, heading, stage=np.array([0, 1])))
    # Before the change the nearest wall points are the passage's ends
    # (x = 59.5, y = 48 and 52: 1 / hypot(2, 2) in q0 and q3); after it the box is 2 m
    # straight ahead.
    np.testing.assert_allclose(state[0, 0, 8:], [1 / math.hypot(2, 2), 0, 0,
                                                  1 / math.hypot(2, 2)])
    np.testing.assert_allclose(state[1, 0, 8:], [1 / 2, 0, 0, 1 / math.hypot(2, 2)])
