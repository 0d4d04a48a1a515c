"""Surprise: where the team's own prediction of its mission fails (``detector =
"surprise"``).

The team knows what it was trained for and what it observes: the POIs within its rovers'
radii (where they are, and their values under the objective it knows), where each rover
is, what each rover commanded, and the arena's obstacles. From that it predicts two
things every step, and a rover is surprised where either fails:

* **the signal**: the broadcast stepwise value should be the team's G under the objective
  it knows, which only the POIs it observes make up; a change of the POIs' values, of
  which POIs count (the paper's target, a ``blocked`` region) shows as soon as a rover
  observes a POI whose worth changed (all rovers share the team signal, so all are
  surprised);
* **its own move**: a rover whose commanded move (clipped to its top speed, kept out of
  the known obstacles and the arena's edge) fell short by more than half, of a move of at
  least :data:`MIN_MOVE`, for :data:`STUCK_STEPS` steps in a row, each commanded in the
  direction of the one before (a stuck rover's state stands still, and so does its
  command; a rover turning about at a POI falls short on physics without being stuck), is
  stuck: a ``fault``, or an obstacle it did not know of. A move that the known obstacles
  or the arena's edge cut short in the prediction does not count: on physics a rover
  pushed into a known face turns into it and barely slides, where the twin's model slides
  it along, so there a stuck rover and one pressing on a wall it knows look the same.

What it cannot see: a change on POIs no rover observes (until one does), a fault of a
rover that was not moving, an obstacle no rover runs into. Once the operator answers,
the team knows the objective, the faults and the obstacles in force at its request, and
predicts with them.

On the twin both predictions are exact until a change; on physics the move's is within
the waypoint controller's tracking, far inside half a move.
"""

from __future__ import annotations

import numpy as np

from rover_mj.domain import poi_terms, to_world_frame
from rover_mj.domain.arena import block_moves
from rover_mj.domain.kinematic import clip_displacements

__all__ = ["CROWDED", "MIN_MOVE", "SAME_DIRECTION", "SIGNAL_TOLERANCE", "STUCK_STEPS", "Surprise"]

# A move counts for the stuck test from this length (m); a rover is stuck after this many
# short moves in a row; the signal differs from the prediction beyond this relative
# tolerance (rounding: both are sums of the same terms).
MIN_MOVE = 0.25
STUCK_STEPS = 3
SAME_DIRECTION = 0.85  # the cosine between two commanded moves that count as the same
CROWDED = 1.0  # a teammate closer than this (m, centre to centre): no stuck test
SIGNAL_TOLERANCE = 1e-9


class Surprise:
    """The surprise of B teams of R rovers, step by step (see the module doc).

    Args:
        teams: the missions' :class:`rover_mj.mission.step.Teams`.
        setting: their :class:`rover_mj.mission.changes.Setting` (speeds, known obstacles).
        size: the arena's side (m).
    """

    def __init__(self, teams, setting, size: float) -> None:
        self.teams = teams
        self.known = np.zeros(teams.n_teams, dtype=np.int64)  # the stage the team knows
        # What the team believes each POI is worth (B, P): the values it was trained for,
        # the objective the operator tells it, or what it inferred itself
        # (:mod:`rover_mj.mission.adjust`).
        self.values = np.array(teams.poi_value, dtype=np.float64)
        self.residual = np.zeros(teams.n_teams)
        self.signal_off = np.zeros(teams.n_teams, dtype=bool)  # the signal's prediction failed
        self.unit = None  # each POI's worth per unit of value at the step (B, P)
        speed = setting.rover_speed
        self.speed = None if speed is None else np.asarray(speed, dtype=np.float64)
        self.obstacles = setting.obstacles  # a blocked change's known once it is told
        self.size = float(size)
        self.expected = None  # each rover's predicted position after its command
        self.start = None
        self.last = None
        self.short = None
        self.cut = None  # where the known obstacles or the edge cut the predicted move
        self.faulted: set[tuple[int, int]] = set()  # (team, rover) known to be faulted

    def told(self, b: int, stage: int) -> None:
        """The operator's answer reached team ``b``: it knows the objective and the faults
        of the first ``stage`` changes."""
        self.known[b] = stage
        if stage > 0:
            self.values[b] = self.teams.objective(np.full(self.teams.n_teams, stage))[b]
        for c in self.teams.changes[:stage]:
            if c.kind == "fault":
                self.faulted.add((b, c.rover))

    def step(self, now, signal: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Returns (B, R): whether each rover is surprised at the step of ``now`` (its
        :class:`rover_mj.mission.step.StepSignals`), with ``signal`` (B, R) the team
        signal it received and ``xy`` (B, R, 2) where the rovers are."""
        teams = self.teams
        seen = teams.observable(now.distances)
        self.unit = poi_terms(seen, np.ones(seen.shape[-1]), teams.obs_radius, teams.coupling)
        predicted = (self.unit * self.values).sum(axis=-1)
        sig = signal[:, 0]
        self.residual = sig - predicted
        off = np.abs(self.residual) > SIGNAL_TOLERANCE * (1.0 + np.abs(predicted))
        self.signal_off = off
        out = np.repeat(off[:, None], xy.shape[1], axis=1)
        self.last = xy.copy()
        if self.expected is not None:
            wanted = np.hypot(*(self.expected - self.start).transpose(2, 0, 1))
            missed = np.hypot(*(self.expected - xy).transpose(2, 0, 1))
            # A stuck rover's state stands still, so it commands the same move again; a
            # rover that turns about (at a POI) falls short on physics without being stuck.
            same = (self.previous * (self.expected - self.start)).sum(axis=-1) >= \
                SAME_DIRECTION * np.hypot(*self.previous.transpose(2, 0, 1)) * wanted
            # A move the known obstacles or the edge cut short is no stuck test: on
            # physics the rover turns into the face and barely slides, where the twin's
            # model slides it along (blocked.toml on physics, 15 teams: 29 requests before
            # the change where such moves counted, none where they do not). A rover with a
            # teammate within reach may be held by it (bumpers collide on physics; the
            # twin's rovers pass through each other): no stuck test there either.
            gap = np.linalg.norm(xy[:, :, None] - xy[:, None, :], axis=-1)
            own = np.arange(xy.shape[1])
            gap[:, own, own] = np.inf  # a rover is no teammate of its own
            crowded = gap.min(axis=-1) < CROWDED
            short = (wanted >= MIN_MOVE) & (missed > 0.5 * wanted) & same & ~self.cut \
                & ~crowded
            self.short = np.where(short, self.short + 1, 0)
            for b, rover in self.faulted:
                self.short[b, rover] = 0
            out |= self.short >= STUCK_STEPS
        return out

    def commanded(self, xy: np.ndarray, heading: np.ndarray, action: np.ndarray) -> None:
        """Takes the rovers' commanded body-frame displacements (B, R, 2) from ``xy`` and
        ``heading`` (B, R): the next step's move prediction."""
        a = clip_displacements(action)
        if self.speed is not None:
            a = a * self.speed[:, None]
        move = np.stack(to_world_frame(a[..., 0], a[..., 1], np.cos(heading),
                                       np.sin(heading)), axis=-1)
        free = xy + move
        end = np.clip(free, 0.0, self.size)
        for stage in np.unique(self.known) if self.obstacles else ():
            known = [ob for ob in self.obstacles if ob.appears is None or ob.appears < stage]
            rows = self.known == stage
            if known:
                end[rows] = block_moves(xy[rows].reshape(-1, 2), end[rows].reshape(-1, 2),
                                        known).reshape(end[rows].shape)
        np.clip(end, 0.0, self.size, out=end)
        self.cut = np.hypot(*(end - free).transpose(2, 0, 1)) > 1e-9
        if self.short is None:
            self.short = np.zeros(xy.shape[:2], dtype=np.int64)
        self.previous = np.zeros_like(move) if self.expected is None else \
            self.expected - self.start
        self.start, self.expected = xy.copy(), end
