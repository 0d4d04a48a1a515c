"""Copies of stepped envs (deepcopy, pickle), their generators, and the speed noise's seeding:
both backends, the Gymnasium, vector and PettingZoo APIs, with and without introspection."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import rover_mj.envs  # noqa: F401  (registers the envs)
from rover_mj.envs import rover_exploration_v0
from rover_mj.envs.gym_env import ENV_ID
from rover_mj.envs.introspection import IntrospectionParallelWrapper, IntrospectionWrapper
from rover_mj.mission import BACKENDS

KINDS = ("gym", "gym+introspection", "parallel", "parallel+introspection", "vector")


def make(kind: str, backend: str, **kwargs):
    if kind.startswith("gym"):
        env = gym.make(ENV_ID, backend=backend, **kwargs)
        return IntrospectionWrapper(env) if kind.endswith("introspection") else env
    if kind.startswith("parallel"):
        env = rover_exploration_v0.parallel_env(backend=backend, **kwargs)
        return IntrospectionParallelWrapper(env) if kind.endswith("introspection") else env
    return gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        backend=backend, **kwargs)


def reset(env, **kwargs):
    obs, _ = env.reset(**kwargs)
    return obs


def step(env, a: np.ndarray):
    """Steps with a (B, R, 2) action bank row; returns (observation, reward) as arrays."""
    base = env.unwrapped
    if isinstance(base, rover_exploration_v0.RoverExplorationParallelEnv):
        obs, rew, *_ = env.step(dict(zip(env.agents, a[0], strict=True)))
        return np.stack(list(obs.values())), np.array(list(rew.values()))
    obs, rew, *_ = env.step(a if getattr(base, "num_envs", None) else a[0])
    return np.asarray(obs), np.asarray(rew)


def worlds(env) -> np.ndarray:
    return np.stack([w.poi_xy for w in env.unwrapped.episodes.worlds])


def actions(rng, n: int, teams: int = 2) -> np.ndarray:
    return rng.uniform(-1, 1, size=(n, teams, 5, 2)).astype(np.float32)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("kind", KINDS)
def test_a_stepped_env_its_deepcopy_and_its_pickle_step_identically(kind, backend):
    env = make(kind, backend)
    reset(env, seed=0)
    rng = np.random.default_rng(1)
    for a in actions(rng, 3):
        step(env, a)
    copies = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    path = 0.0
    for a in actions(rng, 50):
        before = copies[0].unwrapped.episodes.positions
        obs, rew = step(env, a)
        for c in copies:
            c_obs, c_rew = step(c, a)
            np.testing.assert_array_equal(c_obs, obs)
            np.testing.assert_array_equal(c_rew, rew)
            np.testing.assert_array_equal(c.unwrapped.episodes.positions,
                                          env.unwrapped.episodes.positions)
        path += np.linalg.norm(copies[0].unwrapped.episodes.positions - before, axis=-1)
    # The copies' rovers did move, about 0.75 m a step (one whose ctrl went nowhere would
    # stand still).
    assert path.min() > 20.0


def test_a_copied_physics_rover_follows_a_1_m_command_and_renders():
    env = gym.make(ENV_ID, backend="physics", render_mode="rgb_array", width=64, height=64)
    env.reset(seed=0)
    env.step(np.zeros((5, 2), np.float32))
    env.render()  # the renderer (a GL context) is not copied: each copy opens its own
    copies = (copy.deepcopy(env), pickle.loads(pickle.dumps(env)))
    a = np.tile([1.0, 0.0], (5, 1)).astype(np.float32)
    env.step(a)
    for c in copies:
        before = c.unwrapped.positions
        c.step(a)
        np.testing.assert_allclose(np.linalg.norm(c.unwrapped.positions - before, axis=1), 1.0,
                                   atol=0.05)
        np.testing.assert_array_equal(c.render(), env.render())


@pytest.mark.parametrize("kind", ("gym", "parallel+introspection", "vector"))
def test_copies_reset_without_a_seed_differ_and_with_one_agree(kind):
    env = make(kind, "kinematic")
    reset(env, seed=0)
    envs = [env, copy.deepcopy(env), pickle.loads(pickle.dumps(env)), copy.deepcopy(env)]
    for e in envs:
        reset(e)
    drawn = [worlds(e) for e in envs]
    for i in range(len(drawn)):
        for j in range(i):
            assert not np.allclose(drawn[i], drawn[j]), (i, j)
    for e in envs:
        reset(e, seed=5)
    for w in map(worlds, envs[1:]):
        np.testing.assert_array_equal(w, worlds(envs[0]))


def noisy_run(env, seed: int, world=None, steps: int = 4) -> np.ndarray:
    env.reset(seed=seed, options={"world": world} if world is not None else None)
    a = np.tile([1.0, 0.5], (5, 1)).astype(np.float32)
    return np.stack([(env.step(a), env.unwrapped.positions)[1] for _ in range(steps)])


def test_the_speed_noise_is_seeded_by_reset():
    noisy = {"backend": "physics", "physics_options": {"speed_noise": 0.3}}
    a, b = gym.make(ENV_ID, **noisy), gym.make(ENV_ID, **noisy)
    run = noisy_run(a, 3)
    np.testing.assert_array_equal(noisy_run(b, 3), run)  # same seed, same noise
    world = a.unwrapped.world
    other = noisy_run(b, 4, world)  # the same world, another seed: other noise
    assert np.abs(other - noisy_run(a, 3, world)).max() > 1e-3
    # Without noise the seed does not matter in a given world: the difference was noise.
    quiet = gym.make(ENV_ID, backend="physics")
    np.testing.assert_array_equal(noisy_run(quiet, 3, world), noisy_run(quiet, 4, world))
    # The vector env seeds it too, and its copies keep the noise's state.
    v1, v2 = (gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                           **noisy) for _ in range(2))
    for v in (v1, v2):
        v.reset(seed=8)
        v.step(np.ones((2, 5, 2), np.float32))
    c = copy.deepcopy(v1)
    for v in (v1, v2, c):
        v.step(np.ones((2, 5, 2), np.float32))
    np.testing.assert_array_equal(v2.unwrapped.episodes.positions, v1.unwrapped.episodes.positions)
    np.testing.assert_array_equal(c.unwrapped.episodes.positions, v1.unwrapped.episodes.positions)
    with pytest.raises(ValueError, match="physics_options may not set rng"):
        gym.make(ENV_ID, backend="physics",
                 physics_options={"speed_noise": 0.1, "rng": np.random.default_rng()})
