"""``rover_mj.envs.rover_exploration_v0`` is :mod:`rover_mj.envs.pettingzoo_env`, the
PettingZoo env, under PettingZoo's ``<name>_v<version>`` module naming.

The same module object under a second name: ``parallel_env``, ``raw_env``, ``env`` and
the classes are those of :mod:`rover_mj.envs.pettingzoo_env`.
"""

import sys

from . import pettingzoo_env

sys.modules[__name__] = pettingzoo_env
