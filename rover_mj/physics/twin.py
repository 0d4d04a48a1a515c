"""The gap between the kinematic twin and physics, for the same worlds and commands."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from rover_mj.domain import KinematicRovers, World, check_displacements, clip_displacements
from rover_mj.domain.angles import wrap_angle

from .backend import PhysicsRovers

__all__ = ["compare_backends"]


def compare_backends(
    worlds: World | Sequence[World],
    commands,
    physics: PhysicsRovers | None = None,
) -> dict[str, np.ndarray]:
    """Returns step-by-step distances between the kinematic twin and physics.

    Both backends start from ``worlds`` (B of them) and receive the same ``commands``
    (T, B, R, 2). Arrays of the result, each (T, B, R):

    - ``gap``: |twin position - physics position| after step t, both run open loop from
      the start: how far apart the two trajectories drift.
    - ``step_error``: |physics position after step t - where the twin would have put the
      rover from the physics pose before step t|: the low-level controller's tracking error.
    - ``heading_error``: the absolute wrapped difference of the headings in that same
      one-step comparison (radians).
    - ``turn``: |bearing of the commanded displacement| in the body frame (radians, 0 is
      straight ahead, pi a reversal); NaN for a zero command.
    - ``distance``: the commanded displacement's norm after clipping to 1.

    ``physics`` is the backend to use (default ``PhysicsRovers()``); it is reset here.
    """
    worlds = [worlds] if isinstance(worlds, World) else list(worlds)
    physics = physics if physics is not None else PhysicsRovers()
    physics.reset(worlds)
    twin = KinematicRovers()
    twin.reset(worlds)
    b, r = physics.n_teams, physics.n_rovers
    a = np.asarray(commands, dtype=np.float64)
    if a.ndim != 4:
        raise ValueError(f"commands must have shape (T, {b}, {r}, 2), got {a.shape}")
    a = clip_displacements(check_displacements(a, (a.shape[0], b, r, 2)))
    out = {k: np.empty((a.shape[0], b, r)) for k in ("gap", "step_error", "heading_error")}
    norm = np.hypot(a[..., 0], a[..., 1])
    out["distance"] = norm
    out["turn"] = np.where(norm > 0, np.abs(np.arctan2(a[..., 1], a[..., 0])), np.nan)
    one_step = KinematicRovers()
    for t in range(a.shape[0]):
        xy, heading = physics.positions, physics.headings
        one_step.reset([replace(w, rover_xy=xy[i], rover_heading=heading[i])
                        for i, w in enumerate(worlds)])
        one_step.step(a[t])
        physics.step(a[t])
        twin.step(a[t])
        xy = physics.positions
        out["gap"][t] = np.linalg.norm(twin.positions - xy, axis=-1)
        out["step_error"][t] = np.linalg.norm(one_step.positions - xy, axis=-1)
        out["heading_error"][t] = np.abs(wrap_angle(one_step.headings - physics.headings))
    return out
