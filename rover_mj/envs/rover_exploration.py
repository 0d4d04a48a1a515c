"""``rover_mj.envs.rover_exploration`` is :mod:`rover_mj.envs.gym_env`, the Gymnasium env.

The same module object under a second name, so that imports of and ``gym.make`` strings
with ``rover_mj.envs.rover_exploration`` find the same classes, functions and ``ENV_ID``.
"""

import sys

from . import gym_env

sys.modules[__name__] = gym_env
