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
    DPP_TIE_WEIGHT,
    CoupledTerms,
    check_coupling,
    closest_approach,
    closest_unchecked,
    coupled_difference,
    coupled_observed_value,
    coupled_terms,
    coupled_trajectory_terms,
    difference_from_closest,
    difference_reward,
    dpp_from_terms,
    dpp_reward,
    dpp_tie_from_terms,
    global_reward,
    observed_value,
    poi_terms,
    step_distances_unchecked,
    stepwise_reward,
    stepwise_reward_unchecked,
)
from .state import (
    quadrant_index,
    quadrant_state,
    quadrant_state_unchecked,
    to_body_frame,
    to_world_frame,
)
from .world import World, random_world, stack_worlds

__all__ = [
    "Backend",
    "CoupledTerms",
    "DEFAULT_ENGINE",
    "DomainConfig",
    "ENGINES",
    "KinematicRovers",
    "World",
    "check_coupling",
    "check_displacements",
    "check_engine",
    "clip_displacements",
    "closest_approach",
    "closest_unchecked",
    "coupled_difference",
    "coupled_observed_value",
    "coupled_terms",
    "coupled_trajectory_terms",
    "difference_from_closest",
    "difference_reward",
    "DPP_TIE_WEIGHT",
    "dpp_from_terms",
    "dpp_tie_from_terms",
    "dpp_reward",
    "global_reward",
    "kinematic_step_unchecked",
    "observed_value",
    "poi_terms",
    "quadrant_index",
    "quadrant_state",
    "quadrant_state_unchecked",
    "random_world",
    "stack_worlds",
    "step_distances_unchecked",
    "stepwise_reward",
    "stepwise_reward_unchecked",
    "to_body_frame",
    "to_world_frame",
]
