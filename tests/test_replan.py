"""The operator who replans (rover_mj.mission.replan), the dwell fitness it trains with, and
the surprise detector (rover_mj.mission.surprise)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rover_mj.domain import DomainConfig, coupled_observed_value
from rover_mj.learning import PRESETS, TrainConfig, load_policies, train, train_into
from rover_mj.learning.coevolution import dwell_fitness
from rover_mj.mission import MissionConfig, run_missions
from rover_mj.mission import experiment as experiment_module
from rover_mj.mission.backends import make_backend
from rover_mj.mission.changes import Change, Setting
from rover_mj.mission.detectors import DetectorConfig
from rover_mj.mission.experiment import run_experiment
from rover_mj.mission.replan import Replanner
from rover_mj.mission.step import Teams, rover_contribution, team_state
from rover_mj.scenario import load_scenario, paper_path

SCENARIOS = paper_path().parent


@pytest.fixture(scope="module")
def five(tmp_path_factory):
    """A small team of the paper's domain (5 rovers, 25 POIs), a few epochs."""
    out = tmp_path_factory.mktemp("replan") / "five"
    train_into(dataclasses.replace(PRESETS["realign"], epochs=3, pop_size=6, hidden=8,
                                   homing_steps=20), 0, out)
    return load_policies(out)


def brute_dwell_difference(traj, poi_xy, value, obs_radius, delta_min):
    """Each rover's D of each step, from explicit teams with and without it, averaged."""
    n_teams, steps, n_rovers = traj.shape[:3]

    def g(xy):  # (R', 2) -> stepwise G: each POI's closest rover within the radius
        d = np.maximum(np.hypot(*(xy[:, None] - poi_xy[None]).transpose(2, 0, 1)),
                       delta_min)
        best = d.min(axis=0) if len(xy) else np.full(len(poi_xy), np.inf)
        return float(np.sum(np.where(best <= obs_radius, value / best, 0.0)))

    out = np.zeros((n_teams, n_rovers))
    for b in range(n_teams):
        for t in range(steps):
            full = g(traj[b, t])
            for i in range(n_rovers):
                out[b, i] += full - g(np.delete(traj[b, t], i, axis=0))
    return out / steps


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_the_dwell_fitness_is_each_steps_difference_averaged(engine):
    rng = np.random.default_rng(3)
    domain = DomainConfig(n_rovers=3, n_pois=4, size=10.0, obs_radius=3.0)
    world = domain.random_world(rng)
    traj = rng.uniform(0, 10, size=(4, 7, 3, 2))
    fit = dwell_fitness("difference", traj, world, domain, None, rng, engine)
    want = brute_dwell_difference(traj, world.poi_xy, world.poi_value, 3.0, 1.0)
    np.testing.assert_allclose(fit, want, rtol=1e-12, atol=1e-12)
    g = dwell_fitness("global", traj, world, domain, None, rng, engine)
    per_step = [[coupled_observed_value(
        np.maximum(np.hypot(*(traj[b, t][:, None] - world.poi_xy[None]).transpose(2, 0, 1)),
                   1.0), world.poi_value, 3.0, 1) for t in range(7)] for b in range(4)]
    np.testing.assert_allclose(g[:, 0], np.mean(per_step, axis=1))


def test_training_on_a_given_world_from_given_parents():
    domain = DomainConfig(n_rovers=2, n_pois=3, size=20.0)
    config = TrainConfig(domain=domain, pop_size=3, epochs=3, steps=10, hidden=4,
                         sigma=0.0)
    rng = np.random.default_rng(0)
    world = domain.random_world(rng)
    base = train(dataclasses.replace(config, epochs=1), 1).populations
    parents = np.repeat(base[:, :1], 3, axis=1)
    result = train(config, 2, world=world, parents=parents)
    assert result.final.world is world  # the one world, never redrawn
    np.testing.assert_array_equal(result.populations, parents)  # sigma 0: copies only
    with pytest.raises(ValueError, match="parents must have shape"):
        train(config, 2, parents=parents[:, :2])


def test_the_replans_state_keeps_the_faulted_rover_in_view():
    rng = np.random.default_rng(1)
    domain = DomainConfig()
    worlds = [domain.random_world(rng) for _ in range(2)]
    setting = Setting(changes=(Change("fault", at=5, rover=2, torque=0.0),))
    teams = Teams.from_worlds(worlds, 4.0, 1.0, "numpy", setting)
    xy = rng.uniform(40, 60, size=(2, 5, 2))
    heading = rng.uniform(-np.pi, np.pi, size=(2, 5))
    updated, stage = np.array([True, True]), np.array([1, 1])
    mask = team_state(teams, xy, heading, updated, "mask", stage)
    replan = team_state(teams, xy, heading, updated, "replan", stage)
    hidden = rover_contribution(xy, heading, np.array([2, 2]), 1.0)
    np.testing.assert_allclose(replan - mask, hidden)
    assert np.abs(hidden).sum() > 0


def test_a_replan_is_the_same_for_the_same_request_and_seed(five):
    pops, domain = five
    sc = load_scenario(SCENARIOS / "values.toml")
    members, worlds = experiment_module.test_setup(pops, domain, 2, 0, sc)
    mission = MissionConfig(update="replan", replan_epochs=3, coupling=1)
    plan = Replanner.for_teams(pops, members, worlds, [0, 1], 7, mission, domain, sc)
    w = worlds[0]
    a, seconds = plan.plan(0, 260, w.rover_xy, w.rover_heading, 1)
    b, _ = plan.plan(0, 260, w.rover_xy, w.rover_heading, 1)
    c, _ = plan.plan(0, 261, w.rover_xy, w.rover_heading, 1)
    assert seconds > 0
    np.testing.assert_array_equal(a.genomes, b.genomes)
    assert not np.array_equal(a.genomes, c.genomes)
    assert plan.config.dwell and plan.config.fitness == "difference"
    assert plan.config.homing_steps == 0 and not plan.config.new_world_per_epoch


def test_surprise_asks_at_a_values_change_only_and_the_replan_answers(five):
    """On the twin, the surprise detector never asks before the change (its predictions are
    exact until then); every team asks once a rover observes a POI whose value changed,
    each request is answered by one replan, the teams without a request move as without
    introspection, and the records do not depend on the workers."""
    pops, domain = five
    sc = load_scenario(SCENARIOS / "values.toml")
    config = MissionConfig(duration=320, update="replan", replan_epochs=3,
                           detector=DetectorConfig(kind="surprise"))
    runs = [run_experiment(pops, n_teams=4, backend="kinematic", seed=2, config=config,
                           domain=domain, workers=w, scenario=sc) for w in (1, 2)]
    result = runs[0]
    for a, b in zip(runs[0].with_intro, runs[1].with_intro, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
    asked = 0
    for rec, plain in zip(result.with_intro, result.without_intro, strict=True):
        assert rec.change_time == 250
        assert all(t >= rec.change_time for t in rec.requests)
        assert len(rec.replan_seconds) == len(rec.requests)
        if rec.requests:
            asked += 1
            t = rec.requests[0]
            np.testing.assert_array_equal(rec.positions[:t + 1], plain.positions[:t + 1])
        else:
            np.testing.assert_array_equal(rec.positions, plain.positions)
    assert asked >= 1


def test_surprise_sees_a_stopped_rover():
    """Rovers driving straight ahead at full speed; a fault stops rover 0 at t = 20: the
    surprise detector asks after STUCK_STEPS short moves, and never before, also where a
    wall the team knows of stops a rover."""
    from rover_mj.domain.arena import Arena, Obstacle
    from rover_mj.mission.surprise import STUCK_STEPS

    domain = DomainConfig()
    rng = np.random.default_rng(5)
    worlds = [domain.random_world(rng) for _ in range(3)]
    wall = Obstacle(centre=(50.0, 80.0), size=(100.0, 1.0))  # across the arena, known
    for arena in (Arena(), Arena(obstacles=(wall,))):
        setting = Setting(changes=(Change("fault", at=20, rover=0, torque=0.0),),
                          arena=arena)
        config = MissionConfig(duration=40, detector=DetectorConfig(kind="surprise"))
        records = run_missions(make_backend("kinematic", setting=setting), worlds,
                               lambda s: np.tile([1.0, 0.0], s.shape[:2] + (1,)), config,
                               setting=setting)
        for rec in records:
            assert rec.change_time == 20
            assert rec.requests[0] == 20 + STUCK_STEPS, rec.requests


def test_the_oracle_acts_from_the_change_and_the_summary_reports_all_three(five, capsys):
    from rover_mj.commands.experiment import print_summary
    from rover_mj.mission.experiment import summarize

    pops, domain = five
    sc = load_scenario(SCENARIOS / "values.toml")
    config = MissionConfig(duration=300, update="replan", replan_epochs=3, oracle_epochs=4,
                           detector=DetectorConfig(kind="surprise"))
    result = run_experiment(pops, n_teams=3, backend="kinematic", seed=1, config=config,
                            domain=domain, workers=1, scenario=sc)
    assert len(result.oracle) == 3
    for oracle, plain in zip(result.oracle, result.without_intro, strict=True):
        t = plain.change_time
        assert oracle.change_time == t == 250 and not oracle.requests
        assert len(oracle.replan_seconds) == 1  # one training, at the change
        np.testing.assert_array_equal(oracle.positions[:t + 1], plain.positions[:t + 1])
        assert not np.array_equal(oracle.positions[t + 2:], plain.positions[t + 2:])
    s = summarize(result)
    want = np.mean([r.summary()["mean_g_hat_after_change"] for r in result.oracle])
    assert s["changed"] == 3
    assert s["changed_post_change_g_hat_oracle"] == pytest.approx(want)
    assert s["replans"] == sum(len(r.requests) for r in result.with_intro)
    print_summary(s, sc.changes)
    out = capsys.readouterr().out
    assert "post-change G-hat (3 teams)" in out and "the oracle" in out


def test_a_team_whose_signal_shows_a_values_change_asks_at_once(five):
    """A rover alone at a POI whose value rose: the signal departs from the prediction,
    and the adjusting team asks at once without replanning on board (a POI that rose
    does not say which others did); where the value fell, likewise."""
    from rover_mj.domain import World
    from rover_mj.mission.adjust import SelfAdjust
    from rover_mj.mission.step import step_signals
    from rover_mj.mission.surprise import Surprise

    pops, domain = five
    rng = np.random.default_rng(0)
    w = domain.random_world(rng)
    xy = w.rover_xy.copy()
    xy[0] = w.poi_xy[3] + [1.5, 0.0]  # rover 0 observes POI 3 alone
    others = np.delete(np.arange(w.poi_xy.shape[0]), 3)
    far = np.min(np.hypot(*(xy[1:, None] - w.poi_xy[None, others]).transpose(2, 0, 1)))
    assert far > 4.0 and np.hypot(*(xy[0] - w.poi_xy[others]).T).min() > 4.0
    world = World(w.size, w.poi_xy, w.poi_value, w.target, np.clip(xy, 0, w.size),
                  w.rover_heading)
    setting = Setting(changes=(Change("values", at=0, pois=(3,), values=(17.5,)),))
    teams = Teams.from_worlds([world], 4.0, 1.0, "numpy", setting)
    now = step_signals(teams, world.rover_xy[None])
    signal = now.signal("team")
    surprise = Surprise(teams, setting, world.size)
    surprised = surprise.step(now, signal, world.rover_xy[None])
    assert surprised.all()  # the team signal is everyone's
    members = pops.test_teams(rng, 1)
    mission = MissionConfig(update="replan", replan_epochs=2, coupling=1)
    plan = Replanner.for_teams(pops, members, [world], [0], 0, mission, domain)
    adjust = SelfAdjust(surprise, plan, 2, 30, [True])
    plans = [None]
    asks = adjust.filter(0, surprised, signal, world.rover_xy[None],
                         world.rover_heading[None], plans)
    assert asks.all() and plans[0] is None and adjust.times == [[]]
    assert surprise.residual[0] == pytest.approx(
        (17.5 - w.poi_value[3]) * surprise.unit[0, 3], rel=1e-9)
    np.testing.assert_array_equal(surprise.values[0], w.poi_value)  # the operator tells
    # The same rover alone at a POI that fell to 0.
    setting = Setting(changes=(Change("values", at=0, pois=(3,), values=(0.0,)),))
    teams = Teams.from_worlds([world], 4.0, 1.0, "numpy", setting)
    now = step_signals(teams, world.rover_xy[None])
    surprise = Surprise(teams, setting, world.size)
    surprised = surprise.step(now, now.signal("team"), world.rover_xy[None])
    adjust = SelfAdjust(surprise, plan, 2, 30, [True])
    asks = adjust.filter(0, surprised, now.signal("team"), world.rover_xy[None],
                         world.rover_heading[None], [None])
    assert asks.all() and not adjust.times[0] and surprise.residual[0] < 0


def test_a_team_with_a_stopped_rover_adjusts_itself_instead_of_asking(five):
    """A fault stops rover 0: the adjusting team holds it still in its own replan and asks
    nobody, while the same teams asking at once each ask."""
    pops, domain = five
    sc = load_scenario(SCENARIOS / "fault.toml")
    config = MissionConfig(duration=340, update="replan", replan_epochs=3,
                           adjust_epochs=3, detector=DetectorConfig(kind="surprise"),
                           introspection_config=dataclasses.replace(
                               MissionConfig().introspection_config, team_rule="adjust"))
    result = run_experiment(pops, n_teams=3, backend="kinematic", seed=0, config=config,
                            domain=domain, workers=1, scenario=sc)
    moving = 0
    for own, ask in zip(result.with_intro, result.ask_at_once, strict=True):
        assert own.change_time == ask.change_time == 300
        np.testing.assert_array_equal(own.positions[:301], ask.positions[:301])
        if ask.requests:  # the rover was moving when it stopped
            moving += 1
            assert not own.requests and own.adjust_times
            assert own.adjust_times[0] == ask.requests[0]
    assert moving >= 1


def test_records_keep_the_replans_and_the_adjustments(five, tmp_path):
    from rover_mj.mission.records import load_records, save_records

    pops, domain = five
    sc = load_scenario(SCENARIOS / "fault.toml")
    config = MissionConfig(duration=310, update="replan", replan_epochs=2, adjust_epochs=2,
                           detector=DetectorConfig(kind="surprise"),
                           introspection_config=dataclasses.replace(
                               MissionConfig().introspection_config, team_rule="adjust"))
    result = run_experiment(pops, n_teams=2, backend="kinematic", seed=0, config=config,
                            domain=domain, workers=1, scenario=sc)
    records = result.with_intro + result.ask_at_once
    save_records(tmp_path / "r.npz", records)
    back = load_records(tmp_path / "r.npz")
    for a, b in zip(records, back, strict=True):
        assert (a.replan_seconds, a.adjust_times, a.adjust_seconds) == \
            (b.replan_seconds, b.adjust_times, b.adjust_seconds)
    assert any(r.adjust_times for r in back)


@pytest.mark.parametrize("share", [0.4, 0.0])
def test_a_move_a_known_wall_cuts_is_no_stuck_test(share):
    """A rover driven into a known wall turned by 20 degrees, the twin's prediction
    sliding it along the face: whether it covers 40 % of that slide or stays put (physics
    turns it into the face), the team is not surprised; the same rover held in the open
    is, after STUCK_STEPS steps."""
    from rover_mj.domain import World
    from rover_mj.domain.arena import Arena, Obstacle
    from rover_mj.mission.step import step_signals
    from rover_mj.mission.surprise import STUCK_STEPS, Surprise

    wall = Obstacle((15.5, 20.0), (1.0, 12.0), 0.35)
    for arena, start in ((Arena(obstacles=(wall,)), 13.0), (Arena(), 5.0)):
        setting = Setting(arena=arena)
        world = World(40.0, [[35.0, 35.0]], [1.0], 0, [[start, 20.0]], [0.0])
        teams = Teams.from_worlds([world], 4.0, 1.0, "numpy", setting)
        surprise = Surprise(teams, setting, world.size)
        xy = world.rover_xy[None].copy()
        surprised, cuts = [], []
        for t in range(8):
            surprise.commanded(xy, np.zeros((1, 1)), np.array([[[1.0, 0.0]]]))
            cuts.append(bool(surprise.cut[0, 0]))
            held = cuts[-1] if arena.obstacles else t >= 2  # in the open: held from t = 2
            xy = surprise.start + (share if held else 1.0) * (surprise.expected -
                                                              surprise.start)
            now = step_signals(teams, xy)
            surprised.append(bool(surprise.step(now, now.signal("team"), xy)[0, 0]))
        if arena.obstacles:
            assert any(cuts) and all(cuts[cuts.index(True):]) and not any(surprised)
        elif share <= 0.5:  # fell short by more than half in the open
            assert surprised.index(True) == 2 + STUCK_STEPS - 1


@pytest.mark.parametrize("apart, crowded", [(0.6, True), (5.0, False)])
def test_a_rover_held_beside_a_teammate_is_no_stuck_test(apart, crowded):
    """Two rovers driven ahead and held from t = 2 (on physics a teammate's bumper holds a
    rover where the twin's rovers pass through each other): 0.6 m apart, bumper to bumper,
    the team is not surprised; 5 m apart it is, after STUCK_STEPS steps."""
    from rover_mj.domain import World
    from rover_mj.mission.step import step_signals
    from rover_mj.mission.surprise import STUCK_STEPS, Surprise

    setting = Setting()
    world = World(40.0, [[35.0, 35.0]], [1.0], 0, [[5.0, 20.0], [5.0, 20.0 + apart]],
                  [0.0, 0.0])
    teams = Teams.from_worlds([world], 4.0, 1.0, "numpy", setting)
    surprise = Surprise(teams, setting, world.size)
    xy = world.rover_xy[None].copy()
    surprised = []
    for t in range(8):
        surprise.commanded(xy, np.zeros((1, 2)), np.array([[[1.0, 0.0], [1.0, 0.0]]]))
        xy = surprise.start + (0.0 if t >= 2 else 1.0) * (surprise.expected - surprise.start)
        now = step_signals(teams, xy)
        surprised.append(surprise.step(now, now.signal("team"), xy)[0].any())
    if crowded:
        assert not any(surprised)
    else:
        assert surprised.index(True) == 2 + STUCK_STEPS - 1


def test_the_replan_refuses_a_world_with_terrain():
    """The replan trains on the twin, which has no friction: a scenario with terrain and
    update 'replan' is refused by the package's own check (one line on the command line)."""
    from rover_mj.errors import is_user_error
    from rover_mj.mission.replan import replan_config

    sc = load_scenario(SCENARIOS / "slippery.toml")
    with pytest.raises(ValueError, match=r"update 'replan' .* 'slippery' has 2 terrain "
                                         r"patches: choose update 'mask' or 'policy'") as e:
        replan_config(PRESETS["realign"], sc, sc.domain(), 1, 3)
    assert is_user_error(e.value)


def test_a_team_that_decided_to_ask_keeps_asking_until_its_request_goes_out():
    """The team's introspection judges only once its signal first rose (or its grace
    passed): a coupled team, whose signal is mostly 0, is surprised before. The team that
    adjusts itself, having found it cannot explain the surprise, keeps asking until the
    request goes out, then waits for the answer, then starts afresh."""
    import types

    from rover_mj.mission.adjust import SelfAdjust

    surprise = types.SimpleNamespace(values=np.zeros((2, 3)), short=None,
                                     signal_off=np.array([True, False]))
    adjust = SelfAdjust(surprise, replanner=None, epochs=1, window=5, active=[True, True])
    xy, heading, plans = np.zeros((2, 2, 2)), np.zeros((2, 2)), [None, None]

    def step(t, surprised):
        return adjust.filter(t, np.array(surprised), np.zeros((2, 2)), xy, heading, plans)

    quiet = [[False, False], [False, False]]
    np.testing.assert_array_equal(step(0, [[True, False], [False, False]]),
                                  [[True, True], [False, False]])
    for t in (1, 2, 3):  # not judged yet: the request has not gone out
        np.testing.assert_array_equal(step(t, quiet), [[True, True], [False, False]])
    adjust.requested(0)
    for t in (4, 5):  # asked: nothing asks until the answer
        np.testing.assert_array_equal(step(t, [[True, True], [False, False]]), quiet)
    adjust.answered(0)
    np.testing.assert_array_equal(step(6, quiet), quiet)
    np.testing.assert_array_equal(step(7, [[False, True], [False, False]]),
                                  [[True, True], [False, False]])
