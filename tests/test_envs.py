"""The Gymnasium env and its native vector env: API checks, rewards against the domain's
functions, determinism, seeding, bad input, autoreset, and agreement with the single env."""

from __future__ import annotations

import importlib
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rover_mj.envs  # noqa: F401  (registers the env)
from rover_mj.domain import (
    World,
    difference_reward,
    global_reward,
    quadrant_state,
    stepwise_reward,
)
from rover_mj.envs.gym_env import ENV_ID, RoverExplorationEnv

R_POI, DMIN = 4.0, 1.0
KW = {"obs_radius": R_POI, "delta_min": DMIN}


def small_world() -> World:
    """A 12 x 12 world dense with POIs; the target is in a corner, out of sight at t = 0."""
    rng = np.random.default_rng(7)
    pois = np.vstack([[1.0, 1.0], rng.uniform(0, 12, size=(7, 2))])
    values = rng.uniform(1, 10, size=8)
    rovers = np.array([[6.0, 6.0], [6.5, 5.5], [5.5, 6.5]])
    return World(12.0, pois, values, 0, rovers, np.array([0.3, 2.0, -1.0]))


def chase(positions, headings, goal, rng, noise=0.6):
    """Body-frame actions (R, 2) that head for ``goal`` with noise: a team that finds things."""
    d = goal - positions
    c, s = np.cos(headings), np.sin(headings)
    a = np.stack([c * d[:, 0] + s * d[:, 1], c * d[:, 1] - s * d[:, 0]], axis=-1)
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-9)
    return np.clip(a + noise * rng.normal(size=a.shape), -1, 1).astype(np.float32)


def run_episode(env, world, steps, seed=0):
    """Returns (trajectory (T+1, R, 2), rewards (T,), infos) of a chasing team in ``world``."""
    rng = np.random.default_rng(seed)
    obs, info = env.reset(options={"world": world})
    base = env.unwrapped
    traj, rewards, infos = [base.positions], [], [info]
    for _ in range(steps):
        a = chase(base.positions, base.headings, world.target_xy, rng)
        obs, r, term, trunc, info = env.step(a)
        assert not term
        traj.append(base.positions)
        rewards.append(r)
        infos.append(info)
    return np.stack(traj), np.array(rewards), infos


# --- API ----------------------------------------------------------------------------------


def test_check_env_kinematic_with_render():
    env = gym.make(ENV_ID, backend="kinematic", render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # also makes it again through the spec for each render mode
    assert env.metadata["render_fps"] == 1.0


def test_import_rover_mj_envs_is_light_and_registers():
    code = ("import sys, rover_mj.envs, gymnasium as gym; "
            "s = gym.spec('rover_mj/RoverExploration-v0'); "
            "heavy = [m for m in ('torch', 'mujoco', 'rover_mj.envs.gym_env', 'cv2') "
            "if m in sys.modules]; "
            "print(heavy, s.max_episode_steps, s.vector_entry_point)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split("\n")[0] == (
        "[] 100 rover_mj.envs.gym_env:RoverExplorationVectorEnv")


def test_spaces_and_time_limit():
    env = gym.make(ENV_ID, n_rovers=3, n_pois=6, max_episode_steps=7)
    assert env.action_space == gym.spaces.Box(-1, 1, (3, 2), np.float32)
    assert env.observation_space.shape == (3, 8)
    np.testing.assert_array_equal(env.observation_space.high[:, :4], 2.0)
    np.testing.assert_array_equal(env.observation_space.high[:, 4:], 60.0)
    env.reset(seed=1)
    truncs = [env.step(env.action_space.sample())[3] for _ in range(7)]
    assert truncs == [False] * 6 + [True]


def test_observation_is_the_quadrant_state():
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=3)
    base = env.unwrapped
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
    w = base.world
    expected = quadrant_state(base.positions, base.headings, w.poi_xy, w.poi_value, delta_min=DMIN)
    np.testing.assert_allclose(obs, expected, rtol=1e-12, atol=0)
    assert obs.dtype == np.float64 and env.observation_space.contains(obs)


# --- rewards against the domain's functions -----------------------------------------------


def test_global_rewards_sum_to_G_and_infos_match_the_domain():
    world = small_world()
    env = gym.make(ENV_ID, size=12.0, n_rovers=3, n_pois=8, max_episode_steps=40)
    traj, rewards, infos = run_episode(env, world, 40)
    target = [world.target]
    g = global_reward(traj, world.poi_xy, world.poi_value, **KW)
    assert g > 5.0  # the chasing team does observe POIs, so the check means something
    np.testing.assert_allclose(rewards.sum(), g, rtol=1e-12)
    sw = stepwise_reward(traj, world.poi_xy, world.poi_value, **KW)
    sw_hat = stepwise_reward(traj, world.poi_xy[target], world.poi_value[target], **KW)
    for t in (0, 1, 5, 17, 40):
        part = traj[: t + 1]
        info = infos[t]
        np.testing.assert_allclose(info["G"], global_reward(part, world.poi_xy, world.poi_value,
                                                            **KW), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(info["D"], difference_reward(part, world.poi_xy,
                                                                world.poi_value, **KW),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(info["G_hat"], global_reward(
            part, world.poi_xy[target], world.poi_value[target], **KW), rtol=1e-12)
        np.testing.assert_allclose(info["D_hat"], difference_reward(
            part, world.poi_xy[target], world.poi_value[target], **KW), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(info["stepwise_G"], sw[t], rtol=1e-12)
        np.testing.assert_allclose(info["stepwise_G_hat"], sw_hat[t], rtol=1e-12)


def first_sight(traj, world):
    """Returns t_c, the first step at which some rover is within r_POI of the target."""
    d = np.linalg.norm(traj - world.target_xy, axis=-1).min(axis=-1)
    return int(np.argmax(np.maximum(d, DMIN) <= R_POI))


@pytest.mark.parametrize("mission_change", [False, True])
def test_stepwise_rewards_and_the_phase(mission_change):
    world = small_world()
    env = gym.make(ENV_ID, size=12.0, n_rovers=3, n_pois=8, reward="stepwise",
                   mission_change=mission_change, max_episode_steps=30)
    traj, rewards, infos = run_episode(env, world, 30)
    t_c = first_sight(traj, world)
    assert 2 <= t_c < 25
    assert [i["phase"] for i in infos] == ["before"] * t_c + ["after"] * (31 - t_c)
    sw = stepwise_reward(traj, world.poi_xy, world.poi_value, **KW)[1:]
    if mission_change:
        target = [world.target]
        sw_hat = stepwise_reward(traj, world.poi_xy[target], world.poi_value[target], **KW)[1:]
        sw = np.where(np.arange(1, 31) >= t_c, sw_hat, sw)
    np.testing.assert_allclose(rewards, sw, rtol=1e-12, atol=0)


def test_mission_change_global_reward_sums_to_G_before_plus_G_hat():
    world = small_world()
    env = gym.make(ENV_ID, size=12.0, n_rovers=3, n_pois=8, mission_change=True,
                   max_episode_steps=30)
    traj, rewards, infos = run_episode(env, world, 30)
    t_c = first_sight(traj, world)
    target = [world.target]
    g_before = global_reward(traj[:t_c], world.poi_xy, world.poi_value, **KW)
    g_hat = global_reward(traj, world.poi_xy[target], world.poi_value[target], **KW)
    assert g_hat > 0 and g_before > 0
    np.testing.assert_allclose(rewards.sum(), g_before + g_hat, rtol=1e-12)
    # the step that finds the target earns G-hat of that step; nothing is ever taken back
    np.testing.assert_allclose(rewards[t_c - 1], infos[t_c]["G_hat"], rtol=1e-12)
    assert np.all(rewards >= 0)


# --- determinism and seeding ---------------------------------------------------------------


def rollout(env, seed, steps):
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        action = rng.uniform(-1, 1, size=env.action_space.shape).astype(np.float32)
        obs, r, term, trunc, info = env.step(action)
        out += [obs, np.atleast_1d(r), np.atleast_1d(info["G"]), np.asarray(info["D"])]
        if np.all(trunc) and not isinstance(env, gym.vector.VectorEnv):
            obs, info = env.reset()
            out.append(obs)
    return out


def test_1000_steps_bit_identical():
    a = rollout(gym.make(ENV_ID, mission_change=True), 11, 1000)
    b = rollout(gym.make(ENV_ID, mission_change=True), 11, 1000)
    assert len(a) == len(b)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    c = rollout(gym.make(ENV_ID, mission_change=True), 12, 10)
    assert not np.array_equal(a[0], c[0])


def test_vector_1000_steps_bit_identical():
    def make():
        return gym.make_vec(ENV_ID, num_envs=8, vectorization_mode="vector_entry_point")

    a, b = rollout(make(), 5, 1000), rollout(make(), 5, 1000)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_a_different_seed_gives_a_different_world():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    w0 = env.unwrapped.world
    env.reset(seed=0)
    assert np.array_equal(env.unwrapped.world.poi_xy, w0.poi_xy)
    env.reset(seed=1)
    w1 = env.unwrapped.world
    env.reset()
    w2 = env.unwrapped.world
    for w in (w1, w2):
        assert not np.any(np.isclose(w.poi_xy, w0.poi_xy))
        assert not np.any(np.isclose(w.rover_xy, w0.rover_xy))
    assert not np.any(np.isclose(w1.poi_value, w2.poi_value))


# --- bad input ----------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [np.zeros((4, 2)), np.zeros(10), np.zeros((5, 3)),
                                 [[0.0, 0.0]] * 5 + [[1.0, 1.0]]])
def test_wrong_action_shape_is_a_clear_error(bad):
    env = RoverExplorationEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(5, 2\)"):
        env.step(bad)


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_nan_action_is_a_clear_error(value):
    env = RoverExplorationEnv()
    env.reset(seed=0)
    a = np.zeros((5, 2))
    a[2, 1] = value
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(a)
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must have shape \(3, 5, 2\)"):
        venv.step(a)
    with pytest.raises(ValueError, match="actions must be finite"):
        venv.step(np.broadcast_to(a, (3, 5, 2)))


def test_unknown_and_bad_keyword_arguments():
    with pytest.raises(TypeError, match="'n_rover' \\(did you mean 'n_rovers'\\?\\)"):
        gym.make(ENV_ID, n_rover=3)
    with pytest.raises(TypeError, match="unknown keyword"):
        gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", colour="red")
    for kwargs, field in [({"backend": "pybullet"}, "backend"), ({"n_rovers": 0}, "n_rovers"),
                          ({"obs_radius": -1.0}, "obs_radius"), ({"reward": "difference"},
                                                                  "reward"),
                          ({"render_mode": "human"}, "render_mode"),
                          ({"physics_options": {"timestep": 0.01}}, "physics_options")]:
        with pytest.raises(ValueError, match=field):
            RoverExplorationEnv(**kwargs)
    env = RoverExplorationEnv(n_rovers=3)
    with pytest.raises(ValueError, match="n_rovers=3"):
        env.reset(options={"world": World(12.0, np.ones((2, 2)), np.ones(2), 0,
                                          np.ones((4, 2)), np.zeros(4))})
    with pytest.raises(RuntimeError, match="reset"):
        RoverExplorationEnv().step(np.zeros((5, 2)))


# --- the vector env -----------------------------------------------------------------------


def test_vector_env_is_the_single_env_for_one_team_across_autoreset():
    """num_envs=1 and seed s is the single env with seed s, bit for bit, episode after episode."""
    venv = gym.make_vec(ENV_ID, num_envs=1, vectorization_mode="vector_entry_point",
                        max_episode_steps=20, mission_change=True)
    env = gym.make(ENV_ID, max_episode_steps=20, mission_change=True)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    vobs, vinfo = venv.reset(seed=4)
    obs, info = env.reset(seed=4)
    rng = np.random.default_rng(0)
    for t in range(63):  # three episodes with their autoreset steps
        a = rng.uniform(-1, 1, size=(5, 2)).astype(np.float32)
        vobs, vr, vterm, vtrunc, vinfo = venv.step(a[None])
        if t % 21 == 20:  # the step after a truncation starts the next episode
            obs, info = env.reset()
            assert vr[0] == 0.0 and not vtrunc[0] and not vterm[0]
        else:
            obs, r, term, trunc, info = env.step(a)
            assert vr[0] == r and vtrunc[0] == trunc and vterm[0] == term
            assert trunc == (t % 21 == 19)
        assert np.array_equal(vobs[0], obs)
        for key in ("G", "G_hat", "stepwise_G", "stepwise_G_hat", "D", "D_hat", "phase"):
            assert np.array_equal(vinfo[key][0], info[key]), key
            assert vinfo[f"_{key}"].all()


def test_vector_teams_are_independent_episodes():
    """Team k of a batch of 3 is the single env run in team k's world with team k's actions."""
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point",
                        size=30.0, n_pois=12, mission_change=True)
    vobs, _ = venv.reset(seed=9)
    worlds = venv.unwrapped.episodes.worlds
    assert len({w.target for w in worlds} | {float(w.poi_xy[0, 0]) for w in worlds}) > 3
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, size=(25, 3, 5, 2)).astype(np.float32)
    steps = [venv.step(a) for a in actions]
    for k, world in enumerate(worlds):
        env = gym.make(ENV_ID, size=30.0, n_pois=12, mission_change=True)
        obs, _ = env.reset(options={"world": world})
        np.testing.assert_allclose(vobs[k], obs, rtol=1e-13)
        for a, (vo, vr, _, _, vi) in zip(actions, steps, strict=True):
            obs, r, _, _, info = env.step(a[k])
            np.testing.assert_allclose(vo[k], obs, rtol=1e-13)
            np.testing.assert_allclose(vr[k], r, rtol=1e-13, atol=1e-15)
            np.testing.assert_allclose(vi["D"][k], info["D"], rtol=1e-13, atol=1e-15)


def test_vector_env_autoreset_draws_new_worlds_and_refuses_physics_kwargs_typos():
    venv = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="vector_entry_point",
                        max_episode_steps=3)
    venv.reset(seed=0)
    first = [w.poi_xy.copy() for w in venv.unwrapped.episodes.worlds]
    for _ in range(3):
        *_, trunc, _ = venv.step(venv.action_space.sample())
    assert trunc.all()
    obs, r, term, trunc, info = venv.step(venv.action_space.sample())
    assert not trunc.any() and not term.any() and np.all(r == 0) and (info["G"] >= 0).all()
    assert venv.observation_space.contains(obs)
    second = venv.unwrapped.episodes.worlds
    assert all(not np.allclose(a, b.poi_xy) for a, b in zip(first, second, strict=True))
    with pytest.raises(ValueError, match=r"list of 4 \(num_envs\) ints"):
        venv.reset(seed=[1, 2, 3])


# --- rendering ----------------------------------------------------------------------------


def test_render_rgb_array_kinematic():
    env = gym.make(ENV_ID, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    first = env.render()
    for _ in range(10):
        env.step(np.tile([[1.0, 0.2]], (5, 1)).astype(np.float32))
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert (frame != first).any(axis=-1).sum() > 50  # the rovers moved and left trails
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        render_mode="rgb_array", width=64, height=64)
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and frames[0].shape == (64, 64, 3)
    assert not np.array_equal(frames[0], frames[1])


def test_the_envs_modules_answer_to_their_other_names():
    """rover_exploration (Gymnasium) and rover_exploration_v0 (PettingZoo's naming) are the
    same module objects as gym_env and pettingzoo_env, gym.make strings included."""
    from rover_mj.envs import gym_env, pettingzoo_env, rover_exploration, rover_exploration_v0

    assert rover_exploration is gym_env and rover_exploration_v0 is pettingzoo_env
    assert importlib.import_module("rover_mj.envs.rover_exploration_v0") is pettingzoo_env
    env = gym.make("rover_mj.envs.rover_exploration:rover_mj/RoverExploration-v0")
    assert type(env.unwrapped) is gym_env.RoverExplorationEnv
    assert rover_exploration_v0.parallel_env is pettingzoo_env.parallel_env
