"""The multi-rover exploration domain, batched: worlds, state, G, G-hat, D.

Numpy is the reference implementation; :mod:`rover_mj.domain.kernels` holds the compiled
(numba) kernels of the same functions, chosen by ``engine=`` (:data:`ENGINES`). Knows
nothing of physics, torch or rendering.
"""

from .config import DomainConfig
from .engine import DEFAULT_ENGINE, ENGINES, check_engine
from .kinematic import (
    Backend,
    KinematicRovers,
    check_displacements,
    clip_displacements,
    kinematic_step_unchecked,
)
from .rewards import (
    closest_approach,
    closest_unchecked,
    difference_from_closest,
    difference_reward,
    global_reward,
    observed_value,
    stepwise_reward,
    stepwise_reward_unchecked,
)
from .state import quadrant_index, quadrant_state, quadrant_state_unchecked, to_body_frame
from .world import World, random_world, stack_worlds

__all__ = [
    "DEFAULT_ENGINE",
    "ENGINES",
    "Backend",
    "DomainConfig",
    "KinematicRovers",
    "World",
    "check_displacements",
    "check_engine",
    "clip_displacements",
    "closest_approach",
    "closest_unchecked",
    "difference_from_closest",
    "difference_reward",
    "global_reward",
    "kinematic_step_unchecked",
    "observed_value",
    "quadrant_index",
    "quadrant_state",
    "quadrant_state_unchecked",
    "random_world",
    "stack_worlds",
    "stepwise_reward",
    "stepwise_reward_unchecked",
    "to_body_frame",
]
