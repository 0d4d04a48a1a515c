"""Gymnasium and PettingZoo environments of the rover mission.

``rover_mj/RoverExploration-v0`` (Gymnasium, all rovers one agent, with a native vector
env) is registered on ``import rover_mj.envs``; :mod:`rover_mj.envs.rover_exploration_v0`
is the PettingZoo ``ParallelEnv``, one agent per rover. Their module docstrings are the manuals.
"""

from .registration import register_envs as _register_envs

_register_envs()  # by entry-point strings: the envs' modules are imported on first make
