r"""The multi-rover exploration mission as a PettingZoo ``ParallelEnv``, one agent per rover.

## Description

The mission of :mod:`rover_mj.envs.gym_env` (read its manual for the domain,
the backends and the mission change), with every rover its own agent, as the paper trains
them: one policy per rover, each scored by its difference evaluation D_i.

```python
from rover_mj.envs import rover_exploration_v0

env = rover_exploration_v0.parallel_env(reward="difference", max_cycles=100)
observations, infos = env.reset(seed=0)
while env.agents:
    actions = {agent: env.action_space(agent).sample() for agent in env.agents}
    observations, rewards, terminations, truncations, infos = env.step(actions)
```

PettingZoo names an env's module ``<name>_v<version>``: this module,
``rover_mj.envs.pettingzoo_env``, is also ``rover_mj.envs.rover_exploration_v0`` (the same
module object). ``parallel_env`` is the ``ParallelEnv``; ``raw_env`` the same as an AEC env
(PettingZoo's ``parallel_to_aec`` conversion, no wrappers), ``env`` that with the
order-enforcing wrapper.

| | |
| --- | --- |
| Agents | ``rover_0`` ... ``rover_{n_rovers - 1}`` (five by default) |
| Action space | ``Box(-1, 1, (2,), float32)`` per agent |
| Observation space | ``Box(0, high, (8,), float64)`` per agent |
| Import | ``from rover_mj.envs import rover_exploration_v0`` |

## Action Space

Per agent, a displacement in the rover's body frame (x forward, y left) for one 1 s step,
scaled down to length 1 when longer. Every live agent must act at every step; an action of
another shape, with NaN or infinite entries, or for an unknown agent raises ``ValueError``.

| Num | Action | Min | Max | Unit |
| --- | --- | --- | --- | --- |
| 0 | displacement forward (body x) | -1 | 1 | m |
| 1 | displacement to the left (body y) | -1 | 1 | m |

## Observation Space

Per agent, its 8 quadrant sums (eqs. 3 and 4), quadrants q0 front-left, q1 back-left, q2
back-right, q3 front-right; delta = max(distance, delta_min).

| Num | Observation | Min | Max |
| --- | --- | --- | --- |
| q = 0..3 | other rovers in quadrant q: sum of 1 / delta | 0 | (n_rovers - 1) / delta_min |
| 4 + q | POIs in quadrant q: sum of value / delta | 0 | n_pois * value_high / delta_min |

## Rewards

``reward="difference"`` (default): each agent receives the increase of its difference
evaluation D_i = G(z) - G(z_-i) over the step (z_-i: the episode without rover i), so its
rewards sum to its D_i of the episode. D_i can fall when another rover gets closer to a
POI that rover i was closest to, so this reward can be negative. ``reward="global"``:
every agent receives the increase of the team's G (the episode sums to G).
``reward="stepwise"``: every agent receives the team's instantaneous G.

With ``mission_change=True``, once the target has been observed (step t_c) D_i is replaced
by D_i(z_0..t_c-1) + D-hat_i (the difference evaluation of G-hat), G by G(z_0..t_c-1) +
G-hat and the stepwise G by the stepwise G-hat, as in the Gymnasium env.

``infos[agent]`` carries ``G``, ``G_hat``, ``stepwise_G``, ``stepwise_G_hat`` (the team's),
``D`` and ``D_hat`` (this rover's) and ``phase`` (``"before"`` or ``"after"`` the target is
first observed).

## Episode End

Agents never terminate; all are truncated after ``max_cycles`` steps (default 100, the
paper's training episodes; 1000 for its test missions), and ``agents`` is then empty.

## Arguments

``max_cycles`` (100), ``numeric_info`` (False; True makes ``infos[agent]["phase"]`` 0
before and 1 after, so that every info value is a number, as TorchRL's
``PettingZooWrapper`` needs), ``reward`` (``"difference"``, ``"global"`` or ``"stepwise"``) and
every argument of the Gymnasium env: ``backend``, ``size``, ``n_rovers``, ``n_pois``,
``obs_radius``, ``delta_min``, ``start_radius``, ``value_low``, ``value_high``,
``coupling``, ``mission_change``, ``render_mode`` (``"rgb_array"`` or ``"human"``,
``metadata["render_fps"] = 1``),
``width``, ``height``, ``physics_options``, ``scenario`` (a scenario file: its worlds,
team, changes and arena). An unknown keyword argument raises
``TypeError``; a bad value ``ValueError``. ``reset(seed=s)`` seeds the world's generator;
``reset(options={"world": world})`` starts from a given world.

## State

``state()`` is the global state (for centralised critics, as in MPE2), in ``state_space``,
a ``Box`` of shape (4 n_rovers + 5 n_pois + 1,) in [-1, 1]: per rover x / size, y / size,
cos and sin of its heading; per POI x / size, y / size, value / value_high, 1 for the
target (else 0) and the team's closest approach so far / (size sqrt 2); last, t / max_cycles.

## Rendering

``"rgb_array"`` returns the Gymnasium env's frames. ``"human"`` shows them in a window (a
matplotlib figure, updated at every reset and step; ``render()`` returns None); where no
window can open (no DISPLAY or WAYLAND_DISPLAY on Linux, or a non-interactive matplotlib
backend) the first frame raises RuntimeError saying so. Copies (deepcopy, pickle) step
as the original and draw fresh worlds, as the Gymnasium env's manual says.

## Version History

* v0: first version: difference, global and stepwise rewards, the mission change,
  kinematic and physics backends.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from ._render import Frames, HumanWindow
from .core import EnvConfig, EpisodeBatch, FreshGenerators, check_action, make_backend
from .gym_env import DT, _world_option, observation_space

__all__ = ["RoverExplorationParallelEnv", "env", "parallel_env", "raw_env"]

REWARDS = ("difference", "global", "stepwise")


def state_space(config: EnvConfig) -> spaces.Box:
    """Returns the space of :meth:`RoverExplorationParallelEnv.state`, (4 R + 5 P + 1,).

    In order: per rover x / size, y / size, cos heading, sin heading; per POI x / size,
    y / size, value / value_high, 1 for the target (else 0), the team's closest approach so
    far / (size sqrt 2); last, the step t / max_cycles.
    """
    d = config.domain
    low = np.concatenate([np.tile([0.0, 0.0, -1.0, -1.0], d.n_rovers),
                          np.zeros(5 * d.n_pois), [0.0]])
    return spaces.Box(low, np.ones_like(low), dtype=np.float64)


class RoverExplorationParallelEnv(FreshGenerators, ParallelEnv):
    """The rover mission, one agent per rover; the module docstring is the manual."""

    metadata = {
        "name": "rover_exploration_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 1.0 / DT,
        "is_parallelizable": True,
    }

    def __init__(self, max_cycles: int = 100, numeric_info: bool = False,
                 **kwargs: Any) -> None:
        if int(max_cycles) != max_cycles or max_cycles < 1:
            raise ValueError(f"max_cycles must be an int >= 1, got {max_cycles!r}")
        if not isinstance(numeric_info, bool | np.bool_):
            raise ValueError(f"numeric_info must be True or False, got {numeric_info!r}")
        self.numeric_info = bool(numeric_info)
        self.config = EnvConfig.from_kwargs(kwargs, rewards=REWARDS, default_reward="difference",
                                            where=type(self).__name__,
                                            also=("max_cycles", "numeric_info"),
                                            render_modes=self.metadata["render_modes"])
        self.max_cycles = int(max_cycles)
        self.render_mode = self.config.render_mode
        n = self.config.domain.n_rovers
        self.possible_agents = [f"rover_{i}" for i in range(n)]
        self.agents: list[str] = []
        high = observation_space(self.config).high[0]
        # One space object per agent, returned by every call (PettingZoo's API test checks it).
        self.observation_spaces = {a: spaces.Box(0.0, high, dtype=np.float64)
                                   for a in self.possible_agents}
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
                              for a in self.possible_agents}
        self.backend = make_backend(self.config)
        self.episodes = EpisodeBatch(self.config, self.backend)
        self._frames = Frames(self.config, self.backend) if self.render_mode else None
        self._window = HumanWindow(self.metadata["name"]) if self.render_mode == "human" else None
        self.state_space = state_space(self.config)
        self.np_random, self.np_random_seed = seeding.np_random()

    def fresh_generators(self) -> None:
        self.np_random, self.np_random_seed = seeding.np_random()

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[self._known(agent)]

    def _known(self, agent: str) -> str:
        if agent not in self.observation_spaces:
            raise ValueError(f"agent must be one of {self.possible_agents}, got {agent!r}")
        return agent

    @property
    def world(self):
        """The current episode's :class:`rover_mj.domain.World`."""
        if not self.episodes.worlds:
            raise RuntimeError("call reset() before reading the world")
        return self.episodes.worlds[0]

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
        world = _world_option(options) or self.config.world(self.np_random)
        self.episodes.reset([world], self.np_random)
        self.agents = list(self.possible_agents)
        if self._frames is not None:
            self._frames.reset(self.episodes, 0)
        if self._window is not None:
            self.render()
        return self._observations(), self._infos()

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("no live agents: call reset() to start an episode")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict from agent to action, "
                             f"got {type(actions).__name__}")
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            raise ValueError(f"actions must hold one action per live agent {self.agents}; "
                             f"missing {missing}, not live {extra}")
        a = np.stack([check_action(actions[agent], (2,), name=f"actions[{agent!r}]")
                      for agent in self.agents])
        ep = self.episodes
        ep.step(a[None])
        if self._frames is not None:
            self._frames.record(ep, 0)
        if self._window is not None:
            self.render()
        if self.config.reward == "difference":
            rewards = dict(zip(self.agents, ep.difference_reward[0].tolist(), strict=True))
        else:
            team = ep.stepwise_reward if self.config.reward == "stepwise" else ep.global_reward
            rewards = dict.fromkeys(self.agents, float(team[0]))
        done = ep.t >= self.max_cycles
        observations, infos = self._observations(), self._infos()
        terminations = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, done)
        if done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _observations(self) -> dict:
        obs = self.episodes.observation()[0]
        return dict(zip(self.agents, obs, strict=True))

    def _infos(self) -> dict:
        team = self.episodes.team_info(0)
        if self.numeric_info:
            team["phase"] = int(self.episodes.after[0])
        d, d_hat = team.pop("D").tolist(), team.pop("D_hat").tolist()
        return {a: {**team, "D": d[i], "D_hat": d_hat[i]} for i, a in enumerate(self.agents)}

    def state(self) -> np.ndarray:
        """Returns the global state now, in ``state_space``; see :func:`state_space`."""
        if not self.episodes.worlds:
            raise RuntimeError("call reset() before state()")
        return np.append(self.episodes.state(0), min(self.episodes.t / self.max_cycles, 1.0))

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() needs render_mode='rgb_array' or 'human' at construction")
            return None
        if not self.episodes.worlds:
            raise RuntimeError("call reset() before render()")
        frame = self._frames.frame(self.episodes, 0)
        if self._window is None:
            return frame
        self._window.show(frame)
        return None

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
        if self._frames is not None:
            self._frames.close()
        self.episodes.close()


def parallel_env(**kwargs: Any) -> RoverExplorationParallelEnv:
    """Returns the ParallelEnv; keyword arguments as in the module docstring."""
    return RoverExplorationParallelEnv(**kwargs)


def raw_env(**kwargs: Any) -> parallel_to_aec_wrapper:
    """Returns the env as a PettingZoo AEC env, without wrappers."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs: Any) -> OrderEnforcingWrapper:
    """Returns the AEC env with PettingZoo's order-enforcing wrapper."""
    return OrderEnforcingWrapper(raw_env(**kwargs))
