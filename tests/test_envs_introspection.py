"""The introspection wrappers against rover_mj.mission.run_missions (the same mission, step
by step and bit for bit), the operator's update against the domain's quadrant_state, and the
PettingZoo wrapper against the Gymnasium one."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from rover_mj.domain import KinematicRovers, World, quadrant_state
from rover_mj.envs import rover_exploration_v0
from rover_mj.envs.gym_env import ENV_ID
from rover_mj.envs.introspection import IntrospectionParallelWrapper, IntrospectionWrapper
from rover_mj.mission import IntrospectionConfig, MissionConfig, run_missions

STEPS = 80


def mission_world() -> World:
    """The target is in sight at the start; a bright cluster of POIs lies far away."""
    rng = np.random.default_rng(3)
    cluster = np.array([6.0, 32.0]) + rng.uniform(-2, 2, size=(6, 2))
    pois = np.vstack([[22.0, 20.0], cluster, rng.uniform(0, 40, size=(3, 2))])
    values = np.r_[2.0, np.full(6, 9.0), rng.uniform(1, 3, size=3)]
    rovers = np.array([[20.0, 20.0], [19.0, 21.0], [21.0, 19.5], [20.5, 21.5]])
    return World(40.0, pois, values, 0, rovers, np.array([0.0, 1.0, 2.0, -2.0]))


def greedy(state: np.ndarray) -> np.ndarray:
    """Displacements (B, R, 2): towards the middle of the quadrant with the most POI value."""
    q = state[..., 4:].argmax(axis=-1)
    angle = np.pi / 4 + q * np.pi / 2
    a = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    return np.where(state[..., 4:].sum(axis=-1, keepdims=True) > 0, a, [1.0, 0.0])


def gym_run(signal: str):
    world = mission_world()
    env = IntrospectionWrapper(
        gym.make(ENV_ID, size=40.0, n_rovers=4, n_pois=10, max_episode_steps=STEPS,
                 mission_change=True),
        IntrospectionConfig(signal=signal))
    obs, info = env.reset(options={"world": world})
    rows = [(obs, info, env.unwrapped.positions)]
    for _ in range(STEPS):
        obs, reward, terminated, truncated, info = env.step(greedy(obs[None])[0])
        rows.append((obs, info, env.unwrapped.positions))
    assert truncated
    return world, rows


@pytest.mark.parametrize("signal", ["team", "local"])
def test_gym_wrapper_is_the_mission_step_by_step(signal):
    world, rows = gym_run(signal)
    config = MissionConfig(duration=STEPS, introspection_config=IntrospectionConfig(signal=signal))
    (rec,) = run_missions(KinematicRovers(), [world], greedy, config)
    info = [r[1] for r in rows]
    np.testing.assert_array_equal(np.stack([r[2] for r in rows]), rec.positions)
    np.testing.assert_array_equal(np.stack([i["signal"] for i in info]), rec.signal)
    np.testing.assert_array_equal(np.stack([i["p_novice"] for i in info]), rec.p_novice)
    np.testing.assert_array_equal(np.stack([i["running_average"] for i in info]),
                                  rec.running_average)
    np.testing.assert_array_equal(np.stack([i["pomdp_observation"] for i in info]),
                                  rec.observation)
    np.testing.assert_array_equal(np.stack([i["request"] for i in info]), rec.request)
    asked = [t for t, i in enumerate(info) if i["team_asked"]]
    assert asked == rec.requests and len(asked) >= 1
    updated = [t for t, i in enumerate(info) if i["operator_update"]]
    assert updated == list(range(rec.update_time, STEPS + 1))
    assert rec.update_time == asked[0] + 1  # the default latency
    assert info[-1]["n_requests"] == len(asked)
    np.testing.assert_array_equal(np.stack([i["belief"][:, 0] for i in info]), rec.p_novice)


def test_operator_update_is_the_target_only_state():
    world, rows = gym_run("team")
    update = next(t for t, r in enumerate(rows) if r[1]["operator_update"])
    assert 5 < update < STEPS - 20
    for t in (0, update - 1, update, update + 10, STEPS):
        obs, info, xy = rows[t]
        assert info["operator_update"] == (t >= update)
        if t >= update:
            assert np.all(obs[:, :4] == 0.0)
            # the target alone, in one quadrant, with V_target / delta
            d = np.maximum(np.linalg.norm(world.target_xy - xy, axis=-1), 1.0)
            np.testing.assert_allclose(obs[:, 4:].sum(axis=1), world.poi_value[0] / d,
                                       rtol=1e-12)
            assert np.all((obs[:, 4:] > 0).sum(axis=1) == 1)
        else:
            assert np.all(obs[:, :4].sum(axis=1) > 0.0)  # the other rovers are seen
    # the rovers, seeing only the target, converge on it: G-hat is high at the end
    assert rows[update - 1][1]["stepwise_G_hat"] == 0.0
    assert rows[-1][1]["stepwise_G_hat"] > 0.3


def test_masked_observation_matches_quadrant_state_with_headings():
    world = mission_world()
    env = IntrospectionWrapper(gym.make(ENV_ID, size=40.0, n_rovers=4, n_pois=10,
                                        max_episode_steps=STEPS, mission_change=True))
    obs, info = env.reset(options={"world": world})
    base = env.unwrapped
    checked = 0
    for _ in range(STEPS):
        obs, _, _, _, info = env.step(greedy(obs[None])[0])
        kw = {"poi_mask": world.target_mask(), "see_rovers": False} \
            if info["operator_update"] else {}
        expected = quadrant_state(base.positions, base.headings, world.poi_xy, world.poi_value,
                                  delta_min=1.0, **kw)
        np.testing.assert_allclose(obs, expected, rtol=1e-12, atol=0)
        checked += bool(kw)
    assert checked > 10


def test_parallel_wrapper_agrees_with_the_gym_wrapper():
    world, rows = gym_run("team")
    env = IntrospectionParallelWrapper(rover_exploration_v0.parallel_env(
        size=40.0, n_rovers=4, n_pois=10, max_cycles=STEPS, mission_change=True))
    obs, infos = env.reset(options={"world": world})
    t = 0
    while True:
        gym_obs, gym_info, _ = rows[t]
        np.testing.assert_array_equal(np.stack([obs[a] for a in env.possible_agents]), gym_obs)
        for i, agent in enumerate(env.possible_agents):
            assert infos[agent]["p_novice"] == gym_info["p_novice"][i]
            assert infos[agent]["request"] == gym_info["request"][i]
            assert infos[agent]["operator_update"] == gym_info["operator_update"]
            assert infos[agent]["D"] == gym_info["D"][i]
        if not env.agents:
            break
        a = greedy(np.stack([obs[a] for a in env.agents])[None])[0]
        obs, _, _, _, infos = env.step(dict(zip(env.agents, a, strict=True)))
        t += 1
    assert t == STEPS


def test_parallel_wrapper_passes_the_api_test_and_refuses_other_envs():
    env = IntrospectionParallelWrapper(rover_exploration_v0.parallel_env())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=300)
    with pytest.raises(ValueError, match="RoverExplorationEnv"):
        IntrospectionWrapper(gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="RoverExplorationParallelEnv"):
        IntrospectionParallelWrapper(rover_exploration_v0.raw_env())


def sighting_world() -> World:
    """The target 10 m east of the team, out of sight at the start; a POI in sight of one
    rover, the others far off."""
    pois = np.array([[28.0, 20.0], [16.0, 23.0], [4.0, 36.0], [36.0, 36.0], [20.0, 38.0]])
    rovers = np.array([[18.0, 20.0], [17.0, 21.5], [18.5, 18.5]])
    return World(40.0, pois, np.array([3.0, 2.0, 4.0, 1.0, 2.5]), 0, rovers,
                 np.array([0.0, 0.5, -0.5]))


@pytest.mark.parametrize(("backend", "steps"), [("kinematic", 40), ("physics", 20)])
def test_env_and_mission_report_the_same_step_signals(backend, steps):
    """The same world and actions through the Gymnasium env (with introspection) and through
    run_missions: per step the same stepwise G and G-hat, the same D (before the target's
    first sight) and D-hat (from it on) as each rover's local signal, and the same states,
    the operator's update included."""
    from rover_mj.mission import make_backend
    from rover_mj.mission.detectors import ThresholdDetector

    world = sighting_world()
    config = IntrospectionConfig(signal="local", grace=0, latency=2)
    env = IntrospectionWrapper(
        gym.make(ENV_ID, backend=backend, size=40.0, n_rovers=3, n_pois=5,
                 max_episode_steps=steps),
        config, ThresholdDetector(3, 0.05))
    obs, info = env.reset(options={"world": world})
    rows = [(obs, info, env.unwrapped.episodes.stepwise_difference())]
    for _ in range(steps):
        obs, _, _, _, info = env.step(greedy(obs[None])[0])
        rows.append((obs, info, env.unwrapped.episodes.stepwise_difference()))

    states = []

    def controller(state):
        states.append(state[0])
        return greedy(state)

    (rec,) = run_missions(make_backend(backend), [world], controller,
                          MissionConfig(duration=steps, introspection_config=config),
                          query_policy_factory=lambda n: ThresholdDetector(n, 0.05))
    info = [r[1] for r in rows]
    change = rec.change_time
    assert change is not None and 2 < change < steps - 2  # both phases are compared
    assert rec.update_time is not None and rec.update_time < steps - 2
    assert [i["phase"] for i in info] == ["before"] * change + ["after"] * (steps + 1 - change)
    np.testing.assert_array_equal([i["stepwise_G"] for i in info], rec.stepwise_g)
    np.testing.assert_array_equal([i["stepwise_G_hat"] for i in info], rec.stepwise_g_hat)
    d = np.stack([r[2][0][0] for r in rows[:change]])
    d_hat = np.stack([r[2][1][0] for r in rows[change:]])
    np.testing.assert_array_equal(d, rec.signal[:change])
    np.testing.assert_array_equal(d_hat, rec.signal[change:])
    assert (d > 0).any() and (d_hat > 0).any()
    np.testing.assert_array_equal(np.stack([i["signal"] for i in info]), rec.signal)
    np.testing.assert_array_equal(np.stack([r[0] for r in rows[:-1]]), np.stack(states))
    assert [i["operator_update"] for i in info] == [t >= rec.update_time
                                                    for t in range(steps + 1)]
