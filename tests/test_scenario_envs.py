"""The Gymnasium and PettingZoo envs with ``scenario=``: the scenario's worlds and team,
its walls on the twin, its fault applied at its time, what the twin cannot model refused."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import require

from rover_mj.domain.arena import ROVER_RADIUS
from rover_mj.scenario import gallery, load_scenario

gym = require("gymnasium")


def path(name):
    return next(p for p in gallery() if p.stem == name)


def test_gym_env_with_a_walled_scenario_keeps_rovers_out_of_the_walls():
    from rover_mj.envs.gym_env import ENV_ID

    sc = load_scenario(path("walled"))
    env = gym.make(ENV_ID, scenario=str(path("walled")), max_episode_steps=200)
    obs, _ = env.reset(seed=4)
    # The paper's 8 numbers and the obstacle sensor's 4, on by default among walls.
    assert obs.shape == (sc.n_rovers, 12) and env.observation_space.contains(obs)
    assert gym.make(ENV_ID, scenario=str(path("walled")), sensor_range=0.0
                    ).observation_space.shape == (sc.n_rovers, 8)
    world = env.unwrapped.episodes.worlds[0]
    assert (world.n_rovers, world.n_pois) == (sc.n_rovers, sc.n_pois)
    rng = np.random.default_rng(0)
    seen, sensed = [], []
    for _ in range(200):
        obs = env.step(rng.uniform(-1, 1, size=(sc.n_rovers, 2)).astype(np.float32))[0]
        seen.append(env.unwrapped.episodes.positions[0].copy())
        sensed.append(obs[:, 8:])
    pos = np.concatenate(seen)
    near = np.stack(sensed)  # 1 / distance to a wall within 10 m: in [0.1, 1] or 0
    assert near.max() > 0.1 and np.all((near == 0) | ((near >= 0.1) & (near <= 1.0)))
    assert np.ptp(pos, axis=0).min() > 1.0  # they moved
    for ob in sc.arena.obstacles:  # the walls are not turned: their frame is the world's
        local = np.abs(pos - np.asarray(ob.centre))
        half = np.asarray(ob.size) / 2 + ROVER_RADIUS
        assert not np.any((local < half - 1e-6).all(axis=1))


def test_pettingzoo_env_applies_the_scenarios_fault():
    from rover_mj.envs import rover_exploration_v0

    env = rover_exploration_v0.parallel_env(scenario=str(path("fault")), max_cycles=320)
    env.reset(seed=1)
    assert len(env.agents) == 5
    rng = np.random.default_rng(2)
    trail = []
    for _ in range(310):
        env.step({a: rng.uniform(-1, 1, size=2).astype(np.float32) for a in env.agents})
        trail.append(env.unwrapped.episodes.positions[0].copy()
                     if hasattr(env, "unwrapped") else env.episodes.positions[0].copy())
    trail = np.array(trail)
    # Rover 0 stops from t = 300 (torque 0); the others keep moving.
    assert np.all(trail[300:, 0] == trail[300, 0])
    assert np.any(trail[300:, 1] != trail[300, 1])
    assert np.any(trail[:299, 0] != trail[0, 0])


def test_a_scenario_takes_no_domain_keyword_and_the_twin_refuses_terrain():
    from rover_mj.envs.gym_env import ENV_ID

    with pytest.raises(ValueError, match="scenario sets the domain: 'n_rovers'"):
        gym.make(ENV_ID, scenario=str(path("walled")), n_rovers=3)
    with pytest.raises(ValueError, match="terrain patches are not modelled"):
        gym.make(ENV_ID, scenario=str(path("slippery")))
    env = gym.make(ENV_ID, scenario=str(path("slippery")), backend="physics")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (5, 8)
