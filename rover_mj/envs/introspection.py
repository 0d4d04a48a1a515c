"""Introspection wrappers: beliefs, requests and the operator's update on the envs' observations.

:class:`IntrospectionWrapper` wraps the Gymnasium env (``gym.make(ENV_ID)`` or the bare
:class:`~rover_mj.envs.gym_env.RoverExplorationEnv`),
:class:`IntrospectionParallelWrapper` the PettingZoo ``ParallelEnv``. Both run the paper's
introspection (Sec. II) with :class:`rover_mj.mission.Introspection` and
:class:`rover_mj.mission.Operator`, as :func:`rover_mj.mission.run_missions` does, at reset
(t = 0) and after every step t:

1. The signal (:meth:`rover_mj.mission.StepSignals.signal`): the broadcast team signal,
   stepwise G before any rover has observed the target and stepwise G-hat from that step
   on (whatever the env's own ``reward`` and ``mission_change``); with
   ``IntrospectionConfig(signal="local")`` each rover's stepwise difference evaluation of
   the same objective.
2. Every rover pushes it into its running average, discretises that into the POMDP's
   observation, updates its own expertise belief and runs its query policy; the team asks
   when the team rule holds, and the operator records the request.
3. From ``latency`` steps after the team's first request, the operator's update is in
   force: every observation becomes the state that sees the target POI alone and no rovers
   (:func:`rover_mj.mission.team_state`, as in the missions; the same as
   ``quadrant_state(..., poi_mask=world.target_mask(), see_rovers=False)``).

Rewards, terminations and truncations pass through unchanged. ``info`` gains (per agent
in PettingZoo, each rover's own entry; the team's values are the same for all agents):

| key | value |
| --- | --- |
| ``signal`` | the signal each rover received, (R,) |
| ``running_average`` | its running average over the window, (R,) |
| ``pomdp_observation`` | 0 LowReward, 1 AverageReward, 2 HighReward, (R,) |
| ``belief`` | each rover's belief over the POMDP's states, (R, S) |
| ``p_novice`` | each rover's belief in "novice", (R,) |
| ``request`` | whether each rover's query policy asks at this step, (R,) bool |
| ``team_asked`` | whether the team asked at this step (the team rule) |
| ``n_requests`` | the team's requests so far in the episode |
| ``operator_update`` | whether this observation is the operator's update |

With a ``scenario``, its ``[introspection]`` table gives the window, thresholds, signal,
team rule, latency and detector where ``config`` and ``query_policy`` are not given; given,
they win, whatever their value.

Made by name: ``gym.make("rover_mj/RoverExplorationIntrospection-v0", ...)`` (registered
on ``import rover_mj.envs``) and, PettingZoo-style, this module's :func:`parallel_env`,
:func:`raw_env` and :func:`env`; ``config`` and ``query_policy`` go to the wrapper, every
other keyword argument to the env.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import BaseParallelWrapper, OrderEnforcingWrapper

from rover_mj.mission import Introspection, IntrospectionConfig

from .core import EpisodeBatch
from .gym_env import RoverExplorationEnv
from .pettingzoo_env import RoverExplorationParallelEnv
from .pettingzoo_env import parallel_env as bare_parallel_env

__all__ = ["IntrospectionParallelWrapper", "IntrospectionWrapper", "env", "introspective_env",
           "parallel_env", "raw_env"]


def scenario_introspection(scenario, config: IntrospectionConfig | None, query_policy,
                           n_rovers: int):
    """Returns (config, query_policy) of a wrapper: each as given (even at its default),
    else the scenario's ``[introspection]`` values, else the default
    (:func:`rover_mj.scenario.merge.precedence`)."""
    if scenario is None or (config is not None and query_policy is not None):
        return config, query_policy
    from rover_mj.mission.params import mission_config

    mission = mission_config({k: v for k, v in scenario.params().items()
                              if k != "duration"})
    if config is None:
        config = mission.introspection_config
    if query_policy is None and mission.detector.kind != "pomdp":
        if mission.detector.kind == "conformal":
            raise ValueError(f"{scenario.source}: introspection.detector: the conformal "
                             "detector is calibrated on a training folder's missions; pass "
                             "query_policy (a calibrated ConformalDetector)")
        query_policy = mission.detector.build(n_rovers)
    return config, query_policy


class _TeamIntrospection:
    """One team's introspection layer and operator, fed from the env's :class:`EpisodeBatch`."""

    def __init__(self, n_rovers: int, config: IntrospectionConfig | None, query_policy,
                 scenario=None) -> None:
        config, query_policy = scenario_introspection(scenario, config, query_policy,
                                                      n_rovers)
        self.layer = Introspection(n_rovers, config, query_policy)
        self.config = self.layer.config

    def reset(self) -> None:
        self.layer.reset()

    def apply(self, ep: EpisodeBatch, obs: np.ndarray) -> tuple[np.ndarray, dict]:
        """Runs step t's introspection; returns the (R, 8) observation and the info terms."""
        layer = self.layer
        signal = ep.now.signal(self.config.signal)[0]
        asked = layer.step(signal)
        updated = layer.update_active
        if updated:
            obs = ep.observation(updated=np.array([True]))[0]
        info = {
            "signal": signal,
            "running_average": np.array(layer.running_average, dtype=np.float64),
            "pomdp_observation": np.array(layer.observations),
            "belief": np.array(layer.beliefs, dtype=np.float64),
            "p_novice": np.array(layer.p_novice, dtype=np.float64),
            "request": np.array(layer.asking, dtype=bool),
            "team_asked": asked,
            "n_requests": len(layer.requests),
            "operator_update": updated,
        }
        return obs, info


class IntrospectionWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """The Gymnasium env with introspection; see the module docstring.

    It records its arguments (``gymnasium.utils.RecordConstructorArgs``), so that the
    wrapped env's ``spec`` remakes it with ``gym.make(env.spec)``.

    Args:
        env: ``gym.make("rover_mj/RoverExploration-v0", ...)`` or the bare env.
        config: window, thresholds, signal, team rule, operator latency (the paper's by
            default).
        query_policy: a ``rover_mj.pomdp.QueryPolicy`` for R rovers; by default each rover
            runs the expertise model's solved policy.
    """

    def __init__(self, env: gym.Env, config: IntrospectionConfig | None = None,
                 query_policy=None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, config=config, query_policy=query_policy)
        gym.Wrapper.__init__(self, env)
        base = env.unwrapped
        if not isinstance(base, RoverExplorationEnv):
            raise ValueError(f"env must be a RoverExplorationEnv (or wrap one), "
                             f"got {type(base).__name__}")
        self.introspection = _TeamIntrospection(base.config.domain.n_rovers, config,
                                                query_policy, base.config.scenario)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.introspection.reset()
        obs, extra = self.introspection.apply(self.env.unwrapped.episodes, obs)
        return obs, {**info, **extra}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs, extra = self.introspection.apply(self.env.unwrapped.episodes, obs)
        return obs, reward, terminated, truncated, {**info, **extra}


class IntrospectionParallelWrapper(BaseParallelWrapper):
    """The PettingZoo env with introspection; see the module docstring.

    Args as for :class:`IntrospectionWrapper`, with ``env`` a
    :class:`~rover_mj.envs.pettingzoo_env.RoverExplorationParallelEnv`.
    """

    def __init__(self, env, config: IntrospectionConfig | None = None,
                 query_policy=None) -> None:
        base = env.unwrapped
        # The AEC env's unwrapped is the parallel env too: check the wrapped env's own API.
        if not isinstance(env, ParallelEnv) or not isinstance(base, RoverExplorationParallelEnv):
            raise ValueError(f"env must be a RoverExplorationParallelEnv (or a parallel "
                             f"wrapper of one), got {type(env).__name__}")
        super().__init__(env)
        self.introspection = _TeamIntrospection(base.config.domain.n_rovers, config,
                                                query_policy, base.config.scenario)

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self.introspection.reset()
        return self._apply(obs, infos)

    def step(self, actions: dict):
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        obs, infos = self._apply(obs, infos)
        return obs, rewards, terminations, truncations, infos

    def _apply(self, obs: dict, infos: dict) -> tuple[dict, dict[str, Any]]:
        agents = self.env.unwrapped.possible_agents
        stacked = np.stack([obs[a] for a in agents])  # every agent is live until the end
        new, extra = self.introspection.apply(self.env.unwrapped.episodes, stacked)
        team = {k: extra.pop(k) for k in ("team_asked", "n_requests", "operator_update")}
        out_obs, out_infos = {}, {}
        for i, agent in enumerate(agents):
            out_obs[agent] = new[i]
            out_infos[agent] = {**infos[agent], **{k: v[i] for k, v in extra.items()}, **team}
        return out_obs, out_infos


def introspective_env(config: IntrospectionConfig | None = None, query_policy=None,
                      **kwargs: Any) -> IntrospectionWrapper:
    """Returns the Gymnasium env with introspection: the entry point of
    ``gym.make("rover_mj/RoverExplorationIntrospection-v0", ...)``; ``kwargs`` are the env's."""
    return IntrospectionWrapper(RoverExplorationEnv(**kwargs), config, query_policy)


def parallel_env(config: IntrospectionConfig | None = None, query_policy=None,
                 **kwargs: Any) -> IntrospectionParallelWrapper:
    """Returns the PettingZoo ParallelEnv with introspection; ``kwargs`` are the env's
    (those of :func:`rover_mj.envs.pettingzoo_env.parallel_env`)."""
    return IntrospectionParallelWrapper(bare_parallel_env(**kwargs), config, query_policy)


def raw_env(**kwargs: Any) -> parallel_to_aec_wrapper:
    """Returns :func:`parallel_env` as a PettingZoo AEC env, without wrappers."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs: Any) -> OrderEnforcingWrapper:
    """Returns the AEC env with introspection and PettingZoo's order-enforcing wrapper."""
    return OrderEnforcingWrapper(raw_env(**kwargs))
