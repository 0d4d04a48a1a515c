"""The envs on the physics backend: Gymnasium's and PettingZoo's API checks, rewards against
the domain's functions on physics trajectories, the determinism of a 300-step episode,
rendering, and no MuJoCo warning anywhere."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test
from test_envs import KW, run_episode, small_world

from rover_mj.domain import World, difference_reward, global_reward, quadrant_state
from rover_mj.envs import rover_exploration_v0
from rover_mj.envs.gym_env import ENV_ID


def no_mujoco_warnings(env) -> None:
    backend = env.unwrapped.backend
    assert all(int(d.warning.number.sum()) == 0 for d in backend.datas)


def test_check_env_physics_with_render():
    env = gym.make(ENV_ID, backend="physics", render_mode="rgb_array", width=96, height=96)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    no_mujoco_warnings(env)


def test_physics_rewards_and_observations_match_the_domain():
    world = small_world()
    env = gym.make(ENV_ID, backend="physics", size=12.0, n_rovers=3, n_pois=8,
                   max_episode_steps=25)
    traj, rewards, infos = run_episode(env, world, 25)
    assert np.linalg.norm(traj[-1] - traj[0], axis=-1).min() > 2.0  # the rovers did drive
    g = global_reward(traj, world.poi_xy, world.poi_value, **KW)
    assert g > 5.0
    np.testing.assert_allclose(rewards.sum(), g, rtol=1e-12)
    np.testing.assert_allclose(infos[-1]["D"], difference_reward(traj, world.poi_xy,
                                                                 world.poi_value, **KW),
                               rtol=1e-12, atol=1e-12)
    base = env.unwrapped
    obs = base.episodes.observation()[0]
    np.testing.assert_allclose(obs, quadrant_state(base.positions, base.headings, world.poi_xy,
                                                   world.poi_value, delta_min=KW["delta_min"]),
                               rtol=1e-12)
    no_mujoco_warnings(env)


def test_physics_300_steps_bit_identical():
    # A difference in any bit shows at the step it comes in: 300 steps (13 ms each) of
    # random commands, in which two rovers touch (at step 197, with this seed).
    def roll():
        env = gym.make(ENV_ID, backend="physics", max_episode_steps=300)
        obs, _ = env.reset(seed=2)
        rng = np.random.default_rng(2)
        out = [obs]
        for _ in range(300):
            obs, r, _, trunc, info = env.step(rng.uniform(-1, 1, (5, 2)).astype(np.float32))
            out += [obs, np.array([r, info["G"]])]
        assert trunc
        no_mujoco_warnings(env)
        return out

    a, b = roll(), roll()
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_physics_parallel_api_and_render():
    env = rover_exploration_v0.parallel_env(backend="physics", render_mode="rgb_array",
                                            width=120, height=100)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=40)
    no_mujoco_warnings(env)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (100, 120, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0  # a picture of the arena, not a blank buffer
    env.close()


def test_rovers_of_the_physics_vector_env_move_independently():
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        backend="physics", max_episode_steps=5)
    obs, _ = venv.reset(seed=0)
    a = np.zeros((2, 5, 2), dtype=np.float32)
    a[0, :, 0] = 1.0  # team 0 drives forward, team 1 stands still
    before = venv.unwrapped.episodes.positions
    for _ in range(3):
        obs, r, term, trunc, info = venv.step(a)
    after = venv.unwrapped.episodes.positions
    moved = np.linalg.norm(after - before, axis=-1)
    assert moved[0].min() > 2.0 and moved[1].max() < 0.05
    no_mujoco_warnings(venv)


def test_introspection_wrapper_on_physics():
    from rover_mj.envs.introspection import IntrospectionWrapper
    from rover_mj.mission import Introspection

    rng = np.random.default_rng(0)
    far = World(100.0, rng.uniform(0, 10, (25, 2)), rng.uniform(1, 10, 25), 0,
                50 + rng.uniform(-3, 3, (5, 2)), np.zeros(5))  # all POIs in a far corner
    env = IntrospectionWrapper(gym.make(ENV_ID, backend="physics", max_episode_steps=20))
    obs, info = env.reset(options={"world": far})
    own = Introspection(5)  # fed the broadcast signal by hand, as the mission does
    own.step(info["stepwise_G"])
    for _ in range(20):
        obs, r, term, trunc, info = env.step(np.tile([[1.0, 0.0]], (5, 1)).astype(np.float32))
        assert info["phase"] == "before" and not info["operator_update"]
        own.step(info["stepwise_G"])
        np.testing.assert_array_equal(info["p_novice"], own.p_novice)
        np.testing.assert_array_equal(info["request"], own.asking)
    assert trunc and info["belief"].shape == (5, 2) and info["signal"].shape == (5,)
    assert np.all(info["pomdp_observation"] == 0)  # out of sight of everything: LowReward
    no_mujoco_warnings(env)
