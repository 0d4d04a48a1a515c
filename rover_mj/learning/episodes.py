"""Batched training episodes on the kinematic twin: numpy reference or one compiled call.

:func:`run_episodes` runs B teams of stacked networks for ``steps`` policy steps, each team
in its own world (POIs, values, arena size, start), and returns each rover's closest
approach to each POI over the episode (all that G, G-hat and D need) and, on request, the
trajectories. ``engine="numpy"`` is the reference (the training's loop of numpy calls,
bit for bit what the training ran before the compiled kernel); ``engine="compiled"`` is
one call of :func:`rover_mj.learning.kernels.episode_batch`.

How far apart the two engines are (tested in ``tests/test_kernels.py``): for the same
inputs, the state, one kinematic step and the G and D of given trajectories agree to
1e-12 (the state, the closest approaches and G exactly). Over an episode the two differ
by rounding only (the networks' sums in another order, a tanh within 3 ulp of numpy's,
the heading's cosine and sine carried instead of recomputed), but the closed loop
amplifies a rounding difference by about 2x every 5 steps for random networks, so the
trajectories agree to 1e-12 over about the first 20 steps and to about 1e-8 at 100
steps. Training is unaffected unless two fitnesses are that close: see
:mod:`rover_mj.learning.coevolution`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rover_mj.domain import (
    DEFAULT_ENGINE,
    check_engine,
    clip_displacements,
    closest_unchecked,
    kinematic_step_unchecked,
    quadrant_state_unchecked,
)
from rover_mj.domain.arena import ROVER_RADIUS, block_moves, obstacle_table
from rover_mj.domain.state import obstacle_state

from .policy import INPUT_SCALE, TeamWeights

__all__ = ["Episodes", "run_episodes"]


@dataclass(frozen=True, eq=False)
class Episodes:
    """What :func:`run_episodes` returns.

    Attributes:
        closest: (B, R, P) each rover's closest bounded distance to each POI over t = 0..T.
        trajectory: (B, T+1, R, 2) positions at t = 0..T, or None when not recorded.
        xy, heading: (B, R, 2), (B, R) the positions and headings at T.
    """

    closest: np.ndarray
    trajectory: np.ndarray | None
    xy: np.ndarray
    heading: np.ndarray


def run_episodes(team: TeamWeights, *, rover_xy, heading, poi_xy, poi_value, size, steps: int,
                 delta_min: float, see_rovers=True, poi_visible=None, record: bool = True,
                 engine: str = DEFAULT_ENGINE, speed=None, cap=None, obstacles=(),
                 sensor_range: float = 0.0) -> Episodes:
    """Returns B teams' episodes of ``steps`` policy steps; unchecked (a hot path).

    Args:
        team: the B teams' stacked networks (with their input transform).
        rover_xy, heading: the start, (B, R, 2) and (B, R), or one (R, 2), (R,) for all.
        poi_xy, poi_value: each team's POIs, (B, P, 2) and (B, P), or one world's for all.
            A POI of value 0 (padding to a common P) adds nothing to the state or to G.
        size: the arena's side, a number or (B,).
        steps: policy steps T.
        delta_min: lower bound of distances.
        see_rovers: whether the state sees the other rovers, a bool or (B,).
        poi_visible: optional bool (P,) or (B, P); POIs where false are not in the state
            (they still count for the closest approach). With ``see_rovers=False`` and only
            the target visible this is the operator's update.
        record: return the trajectories too.
        engine: ``"compiled"`` or ``"numpy"`` (the reference).
        speed, cap: each rover's top speed and a faulted rover's cap on its displacement's
            norm (inf: none), (R,) or (B, R); None: the paper's 1 m a step (both given or
            neither). Moves as :meth:`rover_mj.domain.KinematicRovers.step_unchecked`.
        obstacles: the :class:`rover_mj.domain.arena.Obstacle` that moves are kept out of
            (grown by the rover's bumper), all of them in every team.
        sensor_range: > 0 for networks of 12 inputs: the state's entries 8..11 are the
            obstacle sensor (:func:`rover_mj.domain.state.obstacle_state`).
    """
    check_engine(engine)
    n_teams, n_rovers = team.shape
    # C order: a copy of a broadcast array keeps its odd strides otherwise, and each layout
    # would compile the episode kernel again.
    xy = np.array(np.broadcast_to(rover_xy, (n_teams, n_rovers, 2)), dtype=np.float64,
                  order="C")
    hd = np.array(np.broadcast_to(heading, (n_teams, n_rovers)), dtype=np.float64, order="C")
    obstacles = tuple(obstacles)
    if (team.n_in > 8) != (sensor_range > 0):
        raise ValueError(f"networks of {team.n_in} inputs need sensor_range "
                         f"{'> 0' if team.n_in > 8 else '0'}, got {sensor_range!r}")
    if engine == "numpy":
        return _numpy_episodes(team, xy, hd, poi_xy, poi_value, size, steps, delta_min,
                               see_rovers, poi_visible, record, speed, cap, obstacles,
                               sensor_range)
    from .kernels import TRANSFORMS, episode_batch

    poi_xy = np.asarray(poi_xy, dtype=np.float64)
    n_pois = poi_xy.shape[-2]
    pois = np.broadcast_to(poi_xy, (n_teams, n_pois, 2))
    weight = np.asarray(poi_value, dtype=np.float64)
    if poi_visible is not None:
        weight = weight * np.asarray(poi_visible, dtype=bool)

    def plain(a, shape, dtype=np.float64) -> np.ndarray:
        # Writable and C-ordered whatever came in (a world's frozen arrays, broadcasts):
        # each other layout or flag would compile the episode kernel once more.
        return np.require(np.broadcast_to(a, shape), dtype, ["C", "W"])

    traj = np.empty((n_teams if record else 0, steps + 1, n_rovers, 2))
    closest = np.empty((n_teams, n_rovers, n_pois))
    pool, members = team.pool_members()
    rows = (n_teams, 0 if speed is None else n_rovers)
    table = obstacle_table(obstacles)
    episode_batch(xy, hd, plain(pois[..., 0], (n_teams, n_pois)),
                  plain(pois[..., 1], (n_teams, n_pois)), plain(weight, (n_teams, n_pois)),
                  plain(np.asarray(size, dtype=np.float64), (n_teams,)),
                  plain(np.asarray(see_rovers, dtype=bool), (n_teams,), bool),
                  plain(pool, pool.shape), plain(members, members.shape, np.int64),
                  int(team.hidden), int(TRANSFORMS[team.input_transform]), float(INPUT_SCALE),
                  int(steps), float(delta_min), traj, closest,
                  plain(1.0 if speed is None else speed, rows),
                  plain(1.0 if cap is None else cap, rows), plain(table, table.shape),
                  float(ROVER_RADIUS), float(sensor_range), int(team.n_in))
    return Episodes(closest=closest, trajectory=traj if record else None, xy=xy, heading=hd)


def _numpy_episodes(team, xy, hd, poi_xy, poi_value, size, steps, delta_min, see_rovers,
                    poi_visible, record, speed, cap, obstacles, sensor_range) -> Episodes:
    """The reference: one numpy call per part per step, for all teams at once; the
    arena's moves as the twin's (:meth:`rover_mj.domain.KinematicRovers.step_unchecked`)."""
    traj = np.empty((xy.shape[0], steps + 1) + xy.shape[1:])
    traj[:, 0] = xy
    side = np.asarray(size, dtype=np.float64)
    side = side[:, None, None] if side.ndim else side
    for t in range(1, steps + 1):
        state = quadrant_state_unchecked(xy, hd, poi_xy, poi_value, delta_min, poi_visible,
                                         see_rovers)
        if sensor_range > 0:
            state = np.concatenate([state, obstacle_state(xy, hd, obstacles, sensor_range,
                                                          delta_min)], axis=-1)
        a = clip_displacements(team(state))
        if speed is not None:
            a = a * np.asarray(speed)[..., None]
            norm = np.hypot(a[..., 0], a[..., 1])
            a = a * np.where(norm > cap, cap / np.maximum(norm, 1e-300), 1.0)[..., None]
        start = xy.copy()
        kinematic_step_unchecked(xy, hd, a, side)
        if obstacles:
            xy[:] = block_moves(start.reshape(-1, 2), xy.reshape(-1, 2), obstacles
                                ).reshape(xy.shape)
        traj[:, t] = xy
    closest = closest_unchecked(traj, poi_xy, delta_min, -3)
    return Episodes(closest=closest, trajectory=traj if record else None, xy=xy, heading=hd)

