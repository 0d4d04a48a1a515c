"""Gymnasium and PettingZoo environments of the rover mission.

:mod:`rover_mj.envs.gym_env`: ``rover_mj/RoverExploration-v0`` (Gymnasium, all rovers one
agent, with a native vector env), registered on ``import rover_mj.envs``;
:mod:`rover_mj.envs.pettingzoo_env` (also ``rover_mj.envs.rover_exploration_v0``, by
PettingZoo's naming): the PettingZoo ``ParallelEnv``, one agent per rover;
:mod:`rover_mj.envs.introspection`: both with beliefs, requests and the operator's update.
Their module docstrings are the manuals. ``rover_mj.envs.rover_exploration`` is another
name of ``gym_env``.
"""

from .registration import register_envs as _register_envs

_register_envs()  # by entry-point strings: the envs' modules are imported on first make
