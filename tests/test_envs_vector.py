"""The native vector env's per-agent rewards and per-team seeds; every documented way to
make the envs by name."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rover_mj.envs  # noqa: F401  (registers the envs)
from rover_mj.domain import difference_reward
from rover_mj.envs import introspection, rover_exploration_v0
from rover_mj.envs.gym_env import ENV_ID, RoverExplorationEnv
from rover_mj.envs.registration import INTROSPECTION_ENV_ID

SEEDS = [11, 4, 7]


def vector(**kwargs):
    return gym.make_vec(ENV_ID, num_envs=len(SEEDS), vectorization_mode="vector_entry_point",
                        **kwargs)


def test_team_i_of_a_seed_list_is_the_single_env_with_seed_i_across_autoreset():
    venv = vector(max_episode_steps=3)
    venv.reset(seed=SEEDS)
    singles = [RoverExplorationEnv() for _ in SEEDS]
    for env, s in zip(singles, SEEDS, strict=True):
        env.reset(seed=s)
    for env, w in zip(singles, venv.unwrapped.episodes.worlds, strict=True):
        np.testing.assert_array_equal(w.poi_xy, env.world.poi_xy)
    for _ in range(4):  # 3 steps, then the autoreset step draws each team's next world
        venv.step(np.zeros((3, 5, 2), np.float32))
    for env, w in zip(singles, venv.unwrapped.episodes.worlds, strict=True):
        env.reset()  # the single env's next world, from the same generator
        np.testing.assert_array_equal(w.rover_xy, env.world.rover_xy)
    venv.reset(seed=[1, None, 2])  # None: that team's generator from fresh entropy
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP


# Physics: a small world, so that a few steps see POIs (the batched backend's rewards
# against the single physics env's).
@pytest.mark.parametrize(("backend", "steps", "world"), [
    ("kinematic", 60, {}), ("physics", 4, {"size": 20.0, "n_pois": 8})])
@pytest.mark.parametrize("mission_change", [False, True])
def test_agent_rewards_are_the_parallel_envs_difference_rewards(mission_change, backend,
                                                                 steps, world):
    venv = vector(agent_rewards=True, mission_change=mission_change, max_episode_steps=steps,
                  backend=backend, **world)
    _, info = venv.reset(seed=SEEDS)
    np.testing.assert_array_equal(info["agent_reward"], 0.0)
    penvs = [rover_exploration_v0.parallel_env(reward="difference", max_cycles=steps,
                                               mission_change=mission_change, backend=backend,
                                               **world) for _ in SEEDS]
    for p, s in zip(penvs, SEEDS, strict=True):
        p.reset(seed=s)
    rng = np.random.default_rng(0)
    total = np.zeros((3, 5))
    for _ in range(steps):
        a = rng.uniform(-1, 1, size=(3, 5, 2)).astype(np.float32)
        _, team_reward, _, _, info = venv.step(a)
        for i, p in enumerate(penvs):
            _, rew, *_ = p.step(dict(zip(p.agents, a[i], strict=True)))
            np.testing.assert_allclose(info["agent_reward"][i], list(rew.values()),
                                       rtol=1e-12, atol=1e-15)
        total += info["agent_reward"]
        assert info["_agent_reward"].all() and team_reward.shape == (3,)
    if not mission_change:  # an episode's per-agent rewards sum to each rover's D
        np.testing.assert_allclose(total, info["D"], rtol=1e-10, atol=1e-12)
    assert np.abs(total).max() > 0  # rovers do see POIs
    assert "agent_reward" not in vector().reset(seed=0)[1]


def test_stepwise_agent_rewards_are_the_stepwise_difference_evaluations():
    venv = vector(agent_rewards=True, reward="stepwise", size=20.0, n_pois=10)
    venv.reset(seed=SEEDS)
    rng = np.random.default_rng(1)
    for _ in range(5):
        _, _, _, _, info = venv.step(rng.uniform(-1, 1, (3, 5, 2)).astype(np.float32))
        ep = venv.unwrapped.episodes
        for i, w in enumerate(ep.worlds):
            d = difference_reward(ep.positions[i][None], w.poi_xy, w.poi_value, obs_radius=4.0,
                                  delta_min=1.0)
            np.testing.assert_allclose(info["agent_reward"][i], d, rtol=1e-12, atol=1e-15)
    assert np.abs(info["agent_reward"]).max() > 0  # the small world: rovers do see POIs


@pytest.mark.parametrize("mode", [None, "vector_entry_point", "sync"])
@pytest.mark.parametrize("env_id", [ENV_ID, INTROSPECTION_ENV_ID])
def test_make_vec_finds_every_option(env_id, mode):
    if env_id == INTROSPECTION_ENV_ID and mode == "vector_entry_point":
        pytest.skip("the introspection env has no native vector env (sync is its vector env)")
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode=mode, backend="physics",
                        n_rovers=3, n_pois=6, reward="stepwise", mission_change=True,
                        render_mode="rgb_array", width=64, height=48, max_episode_steps=2)
    obs, _ = venv.reset(seed=[1, 2])
    assert obs.shape == (2, 3, 8)
    for _ in range(2):
        *_, trunc, _ = venv.step(venv.action_space.sample())
    assert trunc.all()
    frames = venv.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3)


@pytest.mark.parametrize("mod", [rover_exploration_v0, introspection])
def test_pettingzoo_style_functions_find_every_option(mod):
    for make in (mod.parallel_env, mod.raw_env, mod.env):
        env = make(backend="physics", n_rovers=3, n_pois=6, reward="global",
                   mission_change=True, max_cycles=2, render_mode="rgb_array", width=64,
                   height=48)
        env.reset(seed=0)
        assert env.render().shape == (48, 64, 3)
        assert len(env.possible_agents) == 3


def test_bench_envs_times_the_vector_env_with_and_without_agent_rewards(capsys):
    import json

    from rover_mj.cli import main

    assert main(["bench", "envs", "--seconds", "0.02", "--num-envs", "2", "--no-physics",
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for reward in ("global", "stepwise"):
        row = result[f"vector_2_{reward}_agent_rewards"]
        assert row["env_steps_per_s"] > 0 and row["without_env_steps_per_s"] > 0
        assert np.isclose(row["time_ratio_to_without"],
                          row["without_env_steps_per_s"] / row["env_steps_per_s"])
