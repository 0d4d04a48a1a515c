"""Teams on test worlds through the domain's checked public functions (no training shortcuts)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from rover_mj.domain import (
    DEFAULT_ENGINE,
    DomainConfig,
    KinematicRovers,
    World,
    quadrant_state,
    stack_worlds,
)

__all__ = ["rollout"]


def rollout(policy: Callable[[np.ndarray], np.ndarray], worlds: Sequence[World], steps: int,
            domain: DomainConfig, *, engine: str = DEFAULT_ENGINE) -> np.ndarray:
    """Returns the trajectories (B, T+1, R, 2) of B teams, team b in ``worlds[b]``.

    ``policy`` maps states (B, R, 8) to displacements (B, R, 2), e.g.
    ``lambda s: populations.team_actions(members, s)``. Every step goes through
    ``quadrant_state`` and ``KinematicRovers.step`` with their checks, so this is the
    reference that the training's hot loop is tested against. ``engine`` is the state's
    and the kinematic step's (``"numpy"`` or ``"compiled"``).
    """
    if isinstance(steps, bool) or int(steps) != steps or steps < 0:
        raise ValueError(f"steps must be an int >= 0, got {steps!r}")
    w = stack_worlds(list(worlds))
    rovers = KinematicRovers(engine)
    rovers.reset(list(worlds))
    traj = [rovers.positions]
    for _ in range(int(steps)):
        state = quadrant_state(rovers.positions, rovers.headings, w["poi_xy"], w["poi_value"],
                               delta_min=domain.delta_min, engine=engine)
        rovers.step(policy(state))
        traj.append(rovers.positions)
    return np.stack(traj, axis=1)
