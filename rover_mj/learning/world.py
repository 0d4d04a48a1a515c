"""The world a training runs in when it is a scenario's (``TrainConfig.scenario``): what
the twin and the rewards take besides the drawn POIs and starts.

A scenario's training world (:func:`training_world`) holds, for one **objective** (the
count N of the scenario's changes that have happened: 0 before the first, the default):

* the obstacles in force: the arena's, and a ``blocked`` change's once it has happened,
  kept out of as the twin keeps rovers out of them
  (:func:`rover_mj.domain.arena.block_moves`);
* each rover's own top speed, and a faulted rover's cap (the fraction of its torque kept
  times :data:`rover_mj.domain.arena.MAX_WHEEL_SPEED`, as
  :meth:`rover_mj.domain.KinematicRovers.fault` models it);
* each rover's own observation radius (a rover does not observe a POI beyond it);
* the POI values in force after the N changes
  (:func:`rover_mj.mission.changes.objectives`): those G and the state weigh;
* the obstacle sensor's range (``DomainConfig.sensor_range``; 0: off);
* the worlds: the scenario's layout and starts (:func:`rover_mj.scenario.draw_world`), a
  fixed list of POIs or poses drawing nothing.

For ``assets/scenarios/paper.toml`` all of this is the paper's open world: the training is
the default's bit for bit (tested).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from dataclasses import dataclass

import numpy as np

from rover_mj.domain.arena import MAX_WHEEL_SPEED

__all__ = ["TrainingWorld", "default_sensor_range", "parse_training_scenario",
           "training_world", "with_estimate"]


@dataclass(frozen=True, eq=False)
class TrainingWorld:
    """A scenario's training world for one objective (see the module doc).

    Attributes:
        scenario: the :class:`rover_mj.scenario.Scenario`.
        objective: N, the changes that have happened.
        obstacles: the obstacles in force.
        speed: (R,) each rover's top speed; cap: (R,) its cap (inf: none); both None in
            the paper's world (1 m a step, no fault).
        radius: (R,) each rover's observation radius, or None where all are equal.
        sensor_range: the obstacle sensor's range (0: no sensor, 8-input networks).
        poi_values: (P,) values that stand for the objective's (a team's own estimate of
            them: :mod:`rover_mj.mission.adjust`), or None.
    """

    scenario: object
    objective: int
    obstacles: tuple
    speed: np.ndarray | None
    cap: np.ndarray | None
    radius: np.ndarray | None
    sensor_range: float
    poi_values: np.ndarray | None = None

    def draw(self, rng: np.random.Generator):
        """Returns a world of the scenario drawn with ``rng`` (its layout and starts)."""
        return self.scenario.world(rng)

    def values(self, world) -> np.ndarray:
        """Returns the POI values (P,) in force for the objective in ``world``."""
        if self.poi_values is not None:
            return self.poi_values
        if self.objective == 0:
            return world.poi_value
        from rover_mj.mission.changes import objectives

        out = objectives(self.scenario.changes[: self.objective], world.poi_xy[None],
                         world.poi_value[None], np.array([world.target]))
        return out[-1, 0]

    def observable(self, distances: np.ndarray) -> np.ndarray:
        """Returns distances (..., R, P) with each rover's beyond its own observation
        radius set to inf (unchanged where all radii are equal)."""
        if self.radius is None:
            return distances
        return np.where(distances <= self.radius[:, None], distances, np.inf)


@functools.lru_cache(maxsize=16)
def parse_training_scenario(text: str):
    """Returns the Scenario of a scenario file's TOML ``text`` (as a training folder keeps
    it); raises ValueError naming what is wrong."""
    from rover_mj.scenario import parse_scenario

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scenario: not a TOML text ({exc})") from None
    return parse_scenario(data, "scenario")


@functools.lru_cache(maxsize=16)  # per epoch in training: frozen, its arrays read-only
def training_world(text: str, objective: int = 0, sensor_range: float = 0.0
                   ) -> TrainingWorld:
    """Returns the training world of the scenario whose TOML is ``text`` after
    ``objective`` of its changes (0..C), with the obstacle sensor's ``sensor_range`` (0:
    none). A bad scenario or objective raises ValueError."""
    sc = parse_training_scenario(text)
    n_changes = len(sc.changes)
    if isinstance(objective, bool) or int(objective) != objective or not \
            0 <= objective <= n_changes:
        raise ValueError(f"objective must be an int in [0, {n_changes}] (the scenario's "
                         f"changes that have happened), got {objective!r}")
    objective = int(objective)
    sc.arena.check_twin()
    obstacles = tuple(ob for ob in sc.setting().obstacles
                      if ob.appears is None or ob.appears < objective)
    team = sc.team
    speed = np.array(team.speed, dtype=np.float64)
    cap = np.full(team.count, np.inf)
    for c in sc.changes[:objective]:
        if c.kind == "fault":
            cap[c.rover] = min(cap[c.rover], c.torque * MAX_WHEEL_SPEED)
    scaled = np.any(speed != 1.0) or np.any(np.isfinite(cap))
    radius = np.array(team.obs_radius, dtype=np.float64)
    if not (math.isfinite(sensor_range) and sensor_range >= 0):
        raise ValueError(f"sensor_range must be a finite number >= 0, got {sensor_range!r}")
    for a in (speed, cap, radius):
        a.setflags(write=False)
    return TrainingWorld(sc, objective, obstacles, speed if scaled else None,
                         cap if scaled else None,
                         radius if len(set(team.obs_radius)) > 1 else None,
                         float(sensor_range))


def with_estimate(arena: TrainingWorld, values: np.ndarray | None = None,
                  stopped=()) -> TrainingWorld:
    """Returns ``arena`` with the POI ``values`` (None: the objective's) and the rovers
    ``stopped`` held still (their motors lost): a team's own estimate of its world."""
    speed, cap = arena.speed, arena.cap
    if len(stopped):
        n = len(arena.scenario.team.speed)
        speed = np.ones(n) if speed is None else speed.copy()
        cap = np.full(n, np.inf) if cap is None else cap.copy()
        cap[list(stopped)] = 0.0
    return dataclasses.replace(arena, speed=speed, cap=cap,
                               poi_values=None if values is None
                               else np.asarray(values, dtype=np.float64))


def default_sensor_range(text: str, objective: int = 0) -> float:
    """Returns the obstacle sensor's range a training in the scenario of TOML ``text``
    takes by default: :data:`rover_mj.domain.state.SENSOR_RANGE` where obstacles are in
    force for ``objective``, else 0 (the paper's 8-input networks)."""
    from rover_mj.domain.state import SENSOR_RANGE

    return SENSOR_RANGE if training_world(text, objective).obstacles else 0.0
