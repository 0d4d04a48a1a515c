"""The envs through the RL libraries a user reaches for: Stable-Baselines3 (PPO on the native
vector env through RoverVecEnv), SuperSuit's vector copies, Gymnasium's RecordVideo and
TorchRL's PettingZooWrapper. Each test skips only when its library is not installed."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import require

import rover_mj.envs  # noqa: F401  (registers the envs)
from rover_mj.envs import rover_exploration_v0
from rover_mj.envs.gym_env import ENV_ID, RoverExplorationVectorEnv


def test_the_sb3_adapter_is_the_vector_env_with_same_step_autoreset():
    require("stable_baselines3")
    from rover_mj.envs.sb3 import RoverVecEnv

    steps = 4
    sb3 = RoverVecEnv(num_envs=2, per_rover=True, max_episode_steps=steps)
    ref = RoverExplorationVectorEnv(num_envs=2, agent_rewards=True, max_episode_steps=steps)
    sb3.seed(3)
    obs = sb3.reset()
    ref_obs, _ = ref.reset(seed=[3, 3 + 5])  # rover 0's seed seeds each team
    np.testing.assert_array_equal(obs, ref_obs.reshape(10, 8))
    rng = np.random.default_rng(0)
    for t in range(2 * steps):
        a = rng.uniform(-1, 1, (10, 2)).astype(np.float32)
        obs, rew, done, infos = sb3.step(a)
        r_obs, _, _, r_trunc, r_info = ref.step(a.reshape(2, 5, 2))
        np.testing.assert_allclose(rew, r_info["agent_reward"].reshape(10), rtol=1e-6)
        assert done.tolist() == [t % steps == steps - 1] * 10
        if done[0]:  # SB3's convention: the next episode's start, the last obs in infos
            np.testing.assert_array_equal(infos[7]["terminal_observation"], r_obs[1, 2])
            assert infos[0]["TimeLimit.truncated"] and r_trunc.all()
            r_obs, *_ = ref.step(a.reshape(2, 5, 2))
        np.testing.assert_array_equal(obs, r_obs.reshape(10, 8))
    team = RoverVecEnv(num_envs=3)
    assert team.num_envs == 3 and team.observation_space.shape == (5, 8)
    with pytest.raises(ValueError, match="agent_rewards=True"):
        RoverVecEnv(RoverExplorationVectorEnv(num_envs=2), per_rover=True)


@pytest.mark.parametrize("backend", ["kinematic", "physics"])
def test_sb3_check_env_passes(backend):
    require("stable_baselines3")
    import warnings

    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # Its one remark: (R, 8) observations want a policy that flattens them (MlpPolicy does).
        warnings.filterwarnings("ignore", message=".*unconventional shape")
        check_env(gym.make(ENV_ID, backend=backend).unwrapped)


def test_sb3_ppo_learns_on_the_native_vector_env():
    require("stable_baselines3")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from rover_mj.envs.sb3 import RoverVecEnv

    torch.set_num_threads(1)
    venv = VecMonitor(RoverVecEnv(num_envs=4, per_rover=True, max_episode_steps=20))
    model = PPO("MlpPolicy", venv, n_steps=20, batch_size=100, n_epochs=2, seed=0,
                device="cpu")
    model.learn(total_timesteps=400)  # 20 steps of 4 teams of 5 rovers: one rollout
    assert model.num_timesteps >= 400
    assert len(model.ep_info_buffer) == 20  # VecMonitor saw every rover's episode end
    a, _ = model.predict(venv.reset(), deterministic=True)
    assert a.shape == (20, 2)


@pytest.mark.parametrize("backend", ["kinematic", "physics"])
def test_supersuit_vector_copies_step_like_the_env(backend):
    ss = require("supersuit")

    def make():
        return rover_exploration_v0.parallel_env(backend=backend, max_cycles=30)

    env = make()
    env.reset(seed=0)
    # SuperSuit copies the env (deepcopy) into each of its vector slots.
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0,
                                 base_class="gymnasium")
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (10, 8)
    ref = [make() for _ in range(2)]
    for i, r in enumerate(ref):
        r.reset(seed=i)  # SuperSuit seeds copy i with seed + i
    rng = np.random.default_rng(0)
    for _ in range(10):
        a = rng.uniform(-1, 1, (10, 2)).astype(np.float32)
        obs, rew, term, trunc, _ = venv.step(a)
        for i, r in enumerate(ref):
            r_obs, r_rew, *_ = r.step(dict(zip(r.agents, a[5 * i:5 * i + 5], strict=True)))
            np.testing.assert_allclose(obs[5 * i:5 * i + 5], np.stack(list(r_obs.values())),
                                       rtol=1e-12)
            np.testing.assert_allclose(rew[5 * i:5 * i + 5], list(r_rew.values()), rtol=1e-12)
    venv.close()


def test_record_video_writes_an_episode(tmp_path):
    require("moviepy")
    import imageio.v3 as iio

    env = gym.make(ENV_ID, backend="physics", render_mode="rgb_array", width=96, height=96,
                   max_episode_steps=6)
    env = gym.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda k: True,
                                   disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = env.step(env.action_space.sample())
        done = term or trunc
    env.close()
    (video,) = tmp_path.glob("*.mp4")
    frames = iio.imread(video)
    assert frames.shape[0] == 7 and frames.shape[1:3] == (96, 96)  # reset + 6 steps


def test_torchrl_pettingzoo_wrapper_rolls_out():
    require("torchrl")
    from torchrl.envs import PettingZooWrapper

    env = PettingZooWrapper(rover_exploration_v0.parallel_env(max_cycles=8, numeric_info=True),
                            return_state=True,
                            group_map={"rovers": [f"rover_{i}" for i in range(5)]},
                            use_mask=False)
    env.set_seed(0)
    td = env.rollout(12, break_when_any_done=False)
    assert td["rovers", "observation"].shape == (12, 5, 8)
    assert td["next", "rovers", "reward"].shape == (12, 5, 1)
    assert td["state"].shape == (12, 4 * 5 + 5 * 25 + 1)
    done = td["next", "done"].reshape(-1).tolist()
    assert done == [False] * 7 + [True] + [False] * 3 + [False]  # truncated at 8, then reset
    # The difference rewards: an episode's sum is each rover's D at its end.
    rewards = td["next", "rovers", "reward"][:8, :, 0].sum(0).numpy()
    np.testing.assert_allclose(rewards, td["next", "rovers", "info", "D"][7].numpy(), rtol=1e-5)
    assert td["next", "rovers", "info", "phase"].dtype.is_floating_point


def test_the_rl_libraries_are_imported_only_when_asked_for():
    from conftest import modules_after

    imports = ("import rover_mj, rover_mj.envs.gym_env, rover_mj.envs.introspection, "
               "rover_mj.envs.rover_exploration_v0")
    assert modules_after(imports, ("stable_baselines3", "supersuit", "torchrl", "moviepy")) == []
