"""The native vector env as a Stable-Baselines3 ``VecEnv`` (``pip install rover_mj[sb3]``).

```python
from stable_baselines3 import PPO
from rover_mj.envs.sb3 import RoverVecEnv

venv = RoverVecEnv(num_envs=64, per_rover=True)        # 64 teams x 5 rovers = 320 envs
PPO("MlpPolicy", venv).learn(100_000)
```

:class:`RoverVecEnv` drives one :class:`~rover_mj.envs.gym_env.RoverExplorationVectorEnv`
(all teams stepped as one batch, no subprocesses). Two views of it:

* ``per_rover=False`` (default): one SB3 env per team, observations (R, 8), actions (R, 2),
  the team's reward (the env's ``reward``: the increase of G, or the stepwise G).
* ``per_rover=True``: one SB3 env per rover (num_envs x R of them, team-major), observations
  (8,), actions (2,), each rover's own reward, its difference evaluation (the vector env's
  ``agent_reward``): one policy shared by all rovers, each credited with D_i.

Episodes end by truncation only (``max_episode_steps``, all teams together): SB3's
convention, the next episode's first observation returned at once with
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"] = True``. The
vector env's next-step autoreset is absorbed here by one extra call, whose actions are
ignored. ``infos[i]["G"]`` is the team's episode G so far. ``seed()`` seeds each team
through ``reset(seed=[...])`` (per rover: rover 0's seed seeds the team).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from .gym_env import RoverExplorationVectorEnv

__all__ = ["RoverVecEnv"]


class RoverVecEnv(VecEnv):
    """Stable-Baselines3's ``VecEnv`` over the native vector env; see the module docstring.

    Args:
        venv: a ``RoverExplorationVectorEnv`` (``gym.make_vec(..., vectorization_mode=
            "vector_entry_point")`` or the class), made with ``agent_rewards=True`` for
            ``per_rover``; by default one is made from ``kwargs``.
        per_rover: one SB3 env per rover (difference rewards) instead of one per team.
        **kwargs: the vector env's keyword arguments when ``venv`` is None.
    """

    def __init__(self, venv: RoverExplorationVectorEnv | None = None, *, per_rover: bool = False,
                 **kwargs: Any) -> None:
        if venv is None:
            venv = RoverExplorationVectorEnv(agent_rewards=per_rover, **kwargs)
        elif kwargs:
            raise ValueError(f"pass either venv or the vector env's keyword arguments, "
                             f"not both (got {sorted(kwargs)})")
        base = getattr(venv, "unwrapped", venv)
        if not isinstance(base, RoverExplorationVectorEnv):
            raise ValueError(f"venv must be a RoverExplorationVectorEnv, got {type(venv).__name__}")
        if per_rover and not base.agent_rewards:
            raise ValueError("per_rover=True needs the vector env made with agent_rewards=True")
        self.venv, self.per_rover = base, bool(per_rover)
        self.n_teams, self.n_rovers = base.num_envs, base.config.domain.n_rovers
        obs, act = base.single_observation_space, base.single_action_space
        if self.per_rover:
            obs = spaces.Box(obs.low[0], obs.high[0], dtype=obs.dtype)
            act = spaces.Box(act.low[0], act.high[0], dtype=act.dtype)
        self._actions: np.ndarray | None = None
        super().__init__(self.n_teams * (self.n_rovers if per_rover else 1), obs, act)

    def _flat(self, x: np.ndarray) -> np.ndarray:
        """(B, R, ...) per team to what SB3 sees: (B, R, ...) or (B * R, ...) per rover."""
        return x.reshape((-1,) + x.shape[2:]) if self.per_rover else x

    def _team(self, i: int) -> int:
        return i // self.n_rovers if self.per_rover else i

    def reset(self):
        seeds = self._seeds[::self.n_rovers] if self.per_rover else self._seeds
        seed = None if all(s is None for s in seeds) else [s for s in seeds]
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        return self._flat(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(
            self.n_teams, self.n_rovers, 2)

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        if self.per_rover:
            reward = info["agent_reward"].reshape(-1)
        done = terminated | truncated
        if done.any() and not done.all():
            raise RuntimeError("the teams' episodes ended at different steps")
        obs, reward = self._flat(obs), np.asarray(reward, dtype=np.float32)
        infos = [{"G": float(info["G"][self._team(i)])} for i in range(self.num_envs)]
        dones = np.repeat(done, self.n_rovers) if self.per_rover else done
        if done.any():
            for i, o in enumerate(obs):
                infos[i]["terminal_observation"] = o
                infos[i]["TimeLimit.truncated"] = bool(truncated[self._team(i)]
                                                       and not terminated[self._team(i)])
            first, *_ = self.venv.step(self._actions)  # next-step autoreset: actions ignored
            obs = self._flat(first)
        return obs, reward, dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> list[np.ndarray | None]:
        frames = self.venv.render()
        if frames is None:
            return [None] * self.num_envs
        return [frames[self._team(i)] for i in range(self.num_envs)]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)  # one env behind all of them

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def _indices(self, indices) -> Iterable[int]:
        return self._get_indices(indices)
