"""Each mission change kind against a hand computation of G-hat after it on a small world,
the operator's update of each kind against independent states, per-rover radii, and a
scenario mission with paper.toml equal to the default byte for byte."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rover_mj.domain import DomainConfig, World, quadrant_state
from rover_mj.domain.arena import Obstacle
from rover_mj.mission.changes import Change, Setting
from rover_mj.mission.step import Teams, step_signals, team_state

# Three POIs on a line, the target the middle one; two rovers.
POI_XY = np.array([[10.0, 10.0], [20.0, 10.0], [30.0, 10.0]])
POI_VALUE = np.array([2.0, 4.0, 6.0])
ROVERS = np.array([[10.0, 12.0], [28.0, 10.0]])  # 2 m from POI 0, 2 m from POI 2


def world(rover_xy=ROVERS) -> World:
    return World(50.0, POI_XY, POI_VALUE, 1, rover_xy, np.zeros(len(rover_xy)))


def run(changes, positions, setting_kw=None):
    """Returns the step signals of steps 0..T-1 with the rovers at positions[t]."""
    setting = Setting(changes=tuple(changes), **(setting_kw or {}))
    teams = Teams.from_worlds([world()], 4.0, 1.0, "numpy", setting)
    now, out = None, []
    for xy in positions:
        now = step_signals(teams, np.asarray(xy, dtype=np.float64)[None], now)
        out.append(now)
    return teams, out


G = 2 / 2 + 6 / 2  # both rovers observe a POI 2 m away


@pytest.mark.parametrize("change, g_hat_after", [
    (Change("target", at=2), 0.0),                                  # the target unobserved
    (Change("values", at=2, pois=(0, 2), values=(0.0, 10.0)), 10 / 2),
    (Change("values", at=2, pois=(1,), values=(8.0,)), G),           # POI 1 unobserved
    (Change("blocked", at=2, obstacle=Obstacle((25, 25), (1, 1)), region=(25, 0, 40, 20)),
     2 / 2),
    (Change("fault", at=2, rover=1, torque=0.0), G),
])
def test_g_hat_after_each_kind_of_change(change, g_hat_after):
    _, s = run([change], [ROVERS] * 4)
    assert [x.seen[0] for x in s] == [False, False, True, True]
    assert [x.first_sight[0] for x in s] == [False, False, True, False]
    assert all(x.stepwise_g[0] == pytest.approx(G) for x in s)
    assert s[3].stepwise_g_hat[0] == pytest.approx(g_hat_after)
    assert s[3].signal("team")[0, 0] == pytest.approx(g_hat_after)
    assert s[1].signal("team")[0, 0] == pytest.approx(G)  # before the change: G


def test_the_target_change_at_first_sight_is_the_papers():
    at_target = np.array([[20.0, 11.0], [28.0, 10.0]])
    _, s = run([Change("target")], [ROVERS, ROVERS, at_target, ROVERS])
    assert [x.first_sight[0] for x in s] == [False, False, True, False]
    assert s[2].stepwise_g_hat[0] == pytest.approx(4 / 1)
    assert s[3].stepwise_g_hat[0] == 0.0 and s[3].seen[0]


def test_changes_run_in_order_and_compose():
    changes = [Change("values", at=1, pois=(0,), values=(0.0,)),
               Change("blocked", at=3, obstacle=Obstacle((25, 25), (1, 1)),
                      region=(25, 0, 40, 20))]
    _, s = run(changes, [ROVERS] * 5)
    assert [int(x.stage[0]) for x in s] == [0, 1, 1, 2, 2]
    assert s[0].stepwise_g_hat[0] == pytest.approx(6 / 2)  # the first change's objective
    assert s[2].stepwise_g_hat[0] == pytest.approx(6 / 2)
    assert s[4].stepwise_g_hat[0] == 0.0  # POI 0 worthless, POI 2 closed


def test_per_rover_observation_radius():
    # Rover 0 sees 1 m only: POI 0 (2 m away) is not observed; rover 1 sees 4 m.
    _, s = run([Change("target")], [ROVERS], {"rover_radius": (1.0, 4.0)})
    assert s[0].stepwise_g[0] == pytest.approx(6 / 2)
    d, _ = s[0].stepwise_difference()
    assert d[0].tolist() == pytest.approx([0.0, 3.0])
    assert s[0].on_objective()[0].tolist() == [False, False]
    _, s = run([Change("fault", at=0)], [ROVERS], {"rover_radius": (1.0, 4.0)})
    assert s[0].on_objective()[0].tolist() == [False, True]


def test_the_update_of_each_kind():
    headings = np.array([[0.3, -1.2]])
    xy = ROVERS[None]
    plain = quadrant_state(xy, headings, POI_XY, POI_VALUE, delta_min=1.0)
    for change, values, see_rovers in [
        (Change("target"), POI_VALUE * [0, 1, 0], False),
        (Change("values", at=0, pois=(0, 2), values=(0.0, 10.0)), [0.0, 4.0, 10.0], True),
        (Change("blocked", at=0, obstacle=Obstacle((25, 25), (1, 1)), region=(25, 0, 40, 20)),
         [2.0, 4.0, 0.0], True),
    ]:
        teams, s = run([change], [ROVERS])
        for update in (False, True):
            state = team_state(teams, xy, headings, np.array([update]), "mask", s[0].stage)
            want = quadrant_state(xy, headings, POI_XY, values, delta_min=1.0,
                                  see_rovers=see_rovers) if update else plain
            np.testing.assert_allclose(state, want, rtol=1e-12, atol=1e-12)
    # A fault's update: the healthy rovers no longer see the faulted one (rover 2 of 3).
    three = np.array([[[10.0, 12.0], [28.0, 10.0], [15.0, 15.0]]])
    h3 = np.array([[0.3, -1.2, 2.0]])
    teams = Teams.from_worlds([world(three[0])], 4.0, 1.0, "numpy",
                              Setting(changes=(Change("fault", at=0, rover=2),)))
    s = step_signals(teams, three)
    state = team_state(teams, three, h3, np.array([True]), "mask", s.stage)
    without = quadrant_state(three[:, :2], h3[:, :2], POI_XY, POI_VALUE, delta_min=1.0)
    np.testing.assert_allclose(state[:, :2], without, rtol=1e-12, atol=1e-12)
    full = quadrant_state(three, h3, POI_XY, POI_VALUE, delta_min=1.0)
    np.testing.assert_allclose(state[:, 2], full[:, 2], rtol=1e-12, atol=1e-12)


def test_the_kinematic_twin_moves_each_rover_at_its_own_speed():
    from rover_mj.domain import KinematicRovers

    k = KinematicRovers(speed=[2.0, 0.5])
    k.reset(World(50.0, POI_XY, POI_VALUE, 0, [[10, 10], [10, 20]], [0.0, 0.0]))
    k.step(np.array([[[3.0, 0.0], [1.0, 0.0]]]))
    assert k.positions[0].tolist() == [[12.0, 10.0], [10.5, 20.0]]


def test_a_mission_in_paper_toml_equals_the_default_byte_for_byte():
    from rover_mj.mission import MissionConfig, make_backend, run_missions
    from rover_mj.scenario import load_scenario, paper_path
    from rover_mj.scenario.merge import experiment_spec

    paper = load_scenario(paper_path())
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    worlds_a = [paper.world(rng_a) for _ in range(3)]
    worlds_b = [DomainConfig().random_world(rng_b) for _ in range(3)]
    w = np.random.default_rng(1).normal(size=(8, 2))

    def controller(state):
        return np.tanh(state @ w)

    a_spec = experiment_spec({"scenario": str(paper_path())}, policies="p")
    b_spec = experiment_spec({}, policies="p")
    # The scenario states its coupling (1); the default leaves it to the training
    # folder's domain (the paper's: 1): equal once resolved, as prepare() resolves them.
    assert a_spec.mission.coupling == 1 and b_spec.mission.coupling is None
    assert a_spec.mission.for_domain(DomainConfig()) == b_spec.mission.for_domain(DomainConfig())
    config = dataclasses.replace(MissionConfig(duration=150), introspection=True)
    for backend in ("kinematic",):
        a = run_missions(make_backend(backend, setting=paper.setting()), worlds_a, controller,
                         config, setting=paper.setting())
        b = run_missions(make_backend(backend), worlds_b, controller, config)
        for x, y in zip(a, b, strict=True):
            for f in dataclasses.fields(x):
                u, v = getattr(x, f.name), getattr(y, f.name)
                if isinstance(u, np.ndarray):
                    assert u.dtype == v.dtype and u.tobytes() == v.tobytes(), f.name
            assert (x.change_time, x.update_time) == (y.change_time, y.update_time)
