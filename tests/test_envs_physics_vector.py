"""The physics vector env on the batched backend: each team bit for bit the single physics
env (PhysicsRovers) of its seed (its per-agent rewards: tests/test_envs_vector.py; its
copies: tests/test_envs_copies.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rover_mj.envs  # noqa: F401  (registers the envs)
from rover_mj.envs.gym_env import ENV_ID, RoverExplorationEnv
from rover_mj.physics import HAVE_BATCH, BatchedPhysicsRovers, PhysicsRovers

SEEDS = [11, 4, 7]
KEYS = ("G", "G_hat", "stepwise_G", "stepwise_G_hat", "D", "D_hat", "phase")


def vector(**kwargs):
    return gym.make_vec(ENV_ID, num_envs=len(SEEDS), backend="physics", **kwargs)


def test_team_i_of_a_seed_list_is_the_single_physics_env_with_seed_i_across_autoreset():
    venv = vector(max_episode_steps=2, mission_change=True, size=20.0, n_pois=8)
    # (An older MuJoCo without mujoco.batch: PhysicsRovers, the same dynamics.)
    assert type(venv.unwrapped.backend) is (BatchedPhysicsRovers if HAVE_BATCH else PhysicsRovers)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    vobs, vinfo = venv.reset(seed=SEEDS)
    singles = [RoverExplorationEnv(backend="physics", mission_change=True, size=20.0,
                                   n_pois=8) for _ in SEEDS]
    assert type(singles[0].backend) is PhysicsRovers
    starts = [env.reset(seed=s) for env, s in zip(singles, SEEDS, strict=True)]
    rng = np.random.default_rng(0)
    for t in range(5):  # 2 steps, the autoreset step (each team's next world), 2 steps
        a = rng.uniform(-1, 1, size=(3, 5, 2)).astype(np.float32)
        for i, (obs, info) in enumerate(starts):
            assert np.array_equal(vobs[i], obs)
            for key in KEYS:
                assert np.array_equal(vinfo[key][i], info[key]), key
        vobs, vr, vterm, vtrunc, vinfo = venv.step(a)
        assert not vterm.any() and vtrunc.all() == (t in (1, 4))
        if t == 2:
            assert not vtrunc.any() and np.all(vr == 0)
            starts = [env.reset() for env in singles]
            continue
        starts = []
        for i, env in enumerate(singles):
            obs, r, _, _, info = env.step(a[i])
            assert vr[i] == r
            starts.append((obs, info))
    # Physics, not the twin: the rovers tracked their commands with an error.
    ep = venv.unwrapped.episodes
    assert venv.unwrapped.backend.time == pytest.approx(2.0)
    assert np.abs(ep.positions - np.stack([w.rover_xy for w in ep.worlds])).max() > 0.3


needs_batch = pytest.mark.skipif(not HAVE_BATCH, reason="mujoco.batch came with MuJoCo 3.17")


@needs_batch
def test_the_thread_count_changes_nothing_and_is_checked():
    runs = []
    for threads in (1, 2):
        venv = vector(physics_options={"threads": threads}, max_episode_steps=3)
        assert venv.unwrapped.backend.threads == threads
        obs, _ = venv.reset(seed=3)
        for a in np.random.default_rng(2).uniform(-1, 1, (2, 3, 5, 2)):
            obs, *_ = venv.step(a)
        runs.append(obs)
    assert np.array_equal(*runs)
    with pytest.raises(ValueError, match="threads must be an int >= 1"):
        vector(physics_options={"threads": 0})
    with pytest.raises(ValueError, match="threads"):  # the single env has one team
        RoverExplorationEnv(backend="physics", physics_options={"threads": 2})


@needs_batch
def test_bench_envs_times_the_physics_vector_env_against_the_single_env_and_the_floor(capsys):
    import json

    from rover_mj.cli import main

    assert main(["bench", "envs", "--seconds", "0.02", "--num-envs", "1",
                 "--physics-num-envs", "2", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    row, single = result["physics_vector_2"], result["gym_physics"]["env_steps_per_s"]
    assert row["env_steps_per_s"] > 0 and row["floor_env_steps_per_s"] > 0
    assert np.isclose(row["over_single_env"], row["env_steps_per_s"] / single)
    assert np.isclose(row["time_over_floor_cores"], row["floor_env_steps_per_s"]
                      * result["physics_cores"] / row["env_steps_per_s"])


def test_without_mujoco_batch_the_vector_env_runs_on_physics_rovers(monkeypatch):
    import rover_mj.physics
    from rover_mj.physics import batch

    monkeypatch.setattr(rover_mj.physics, "HAVE_BATCH", False)
    monkeypatch.setattr(batch, "HAVE_BATCH", False)
    with pytest.raises(ImportError, match=r"needs mujoco >= 3\.17"):
        BatchedPhysicsRovers()
    venv = vector(physics_options={"threads": 2}, max_episode_steps=2)
    assert type(venv.unwrapped.backend) is PhysicsRovers
    obs, _ = venv.reset(seed=1)
    obs2, *_ = venv.step(np.ones((3, 5, 2)))
    assert obs2.shape == obs.shape == (3, 5, 8)
