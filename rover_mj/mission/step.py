"""A mission step of B teams: its signals, and the rovers' state with the operator's update.

Missions (:func:`rover_mj.mission.run_missions`) and the envs (``rover_mj.envs``) both step
B teams in lockstep and, at every step t, need the same numbers: each rover's bounded
distance to every POI, whether the target POI has been observed, the team's stepwise G and
G-hat, each rover's stepwise D and D-hat, and the state each rover's network reads, which
the operator's update changes. :func:`step_signals` computes the first, :func:`team_state`
the second, for both, so that an env and a mission on the same world and actions report
the same figures (tested).

They live in ``mission`` rather than ``domain`` because they compose the domain's
evaluations into the paper's mission: the target's first sight, the broadcast signal and
the operator's update (:data:`UPDATES`) are the mission's notions; the envs sit above the
mission layer and import them from here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rover_mj.domain import (
    CoupledTerms,
    World,
    check_coupling,
    check_engine,
    closest_unchecked,
    coupled_difference,
    coupled_observed_value,
    coupled_terms,
    quadrant_index,
    quadrant_state_unchecked,
    stack_worlds,
    to_body_frame,
)
from rover_mj.domain.state import obstacle_state

from .changes import PAPER_CHANGES, Change, Setting, objectives
from .introspection import SIGNALS

__all__ = ["UPDATES", "StepSignals", "Teams", "apply_changes", "rover_contribution",
           "step_signals", "team_state"]

# What the operator sends when it answers (docs/design.md, "Operator updates"):
#   "mask":   the paper's update: every rover's state sees only the target POI and no rovers;
#             the rovers keep their trained networks.
#   "policy": new networks for the new objective, trained by the same coevolution on
#             single-target worlds (``rover-mj train --preset target``); their state is
#             what they trained on: the target POI (the only POI) and the other rovers.
#   "target_and_team": the rovers keep their trained networks, and their state sees the
#             target POI alone and the other rovers: for a target that needs k rovers at
#             once (coupling k > 1), the teammates stay in view, so that a team trained
#             to gather at POIs may gather at the target (docs/coupling.md).
#   "replan": new networks trained at the request for the objective in force, in the team's
#             own world from its poses (:mod:`rover_mj.mission.replan`); their state is the
#             full state under the objective, the faulted rover included (they trained
#             with it).
UPDATES = ("mask", "policy", "target_and_team", "replan")


@dataclass(frozen=True, eq=False)
class Teams:
    """B worlds' POIs as arrays, with the domain's parameters and the mission's changes:
    what a step reads.

    ``poi_xy`` (B, P, 2), ``poi_value`` (B, P), ``target`` (B,) int; ``obs_radius`` and
    ``delta_min`` (r_POI, delta_min);
    ``engine`` the implementation of the state and the difference evaluations;
    ``changes`` the mission's changes (:mod:`rover_mj.mission.changes`) and ``objectives``
    (C, B, P) every POI's value after each; ``rover_radius`` (R,) each rover's own
    observation radius, or None (r_POI for every rover, the paper's); ``coupling`` k, the
    rovers a POI needs at once (G, G-hat, D and D-hat are the domain's coupled ones,
    :func:`rover_mj.domain.coupled_observed_value`; 1: the paper's).
    """

    poi_xy: np.ndarray
    poi_value: np.ndarray
    target: np.ndarray
    obs_radius: float
    delta_min: float
    engine: str
    changes: tuple[Change, ...] = PAPER_CHANGES
    objectives: np.ndarray | None = None
    rover_radius: np.ndarray | None = None
    coupling: int = 1
    sensor_range: float = 0.0
    obstacles: tuple = ()

    @classmethod
    def from_worlds(cls, worlds: Sequence[World], obs_radius: float, delta_min: float,
                    engine: str, setting: Setting | None = None, *, coupling: int = 1,
                    sensor_range: float = 0.0) -> Teams:
        """Returns the arrays of ``worlds`` (equal rover and POI counts) in ``setting``
        (None: the paper's), POIs needing ``coupling`` rovers at once."""
        setting = Setting() if setting is None else setting
        w = stack_worlds(list(worlds))
        poi_value, target = w["poi_value"], w["target"]
        radius = None
        if setting.rover_radius is not None:
            radius = np.asarray(setting.rover_radius, dtype=np.float64)
            obs_radius = float(radius.max())
        return cls(w["poi_xy"], poi_value, target, float(obs_radius), float(delta_min),
                   check_engine(engine),
                   tuple(setting.changes),
                   objectives(setting.changes, w["poi_xy"], poi_value, target), radius,
                   check_coupling(coupling), float(sensor_range), setting.obstacles)

    @property
    def n_teams(self) -> int:
        return len(self.target)

    def observable(self, per_rover: np.ndarray) -> np.ndarray:
        """Returns the distances (B, R, P) with each rover's beyond its own observation
        radius set to inf (no rover observes a POI beyond its radius; unchanged where the
        radii are all r_POI)."""
        if self.rover_radius is None:
            return per_rover
        return np.where(per_rover <= self.rover_radius[:, None], per_rover, np.inf)

    def observes(self, per_rover: np.ndarray) -> np.ndarray:
        """Returns (B, R, P): whether each rover observes each POI, within its own radius."""
        return self.observable(per_rover) <= self.obs_radius

    def step_terms(self, per_rover: np.ndarray) -> tuple[CoupledTerms, CoupledTerms]:
        """Returns the :class:`rover_mj.domain.CoupledTerms` of one step, from the rovers'
        distances (B, R, P): of all POIs (G, D) and under the first change's objective
        (G-hat, D-hat). At coupling k > 1 an episode's G is each POI's best step, not a
        value of the closest approaches: the element-wise maxima of these over the steps
        give it (the envs keep them so, for missions of one change)."""
        r, k = self.obs_radius, self.coupling
        seen = self.observable(per_rover)[:, None]
        return (coupled_terms(seen, self.poi_value, r, k),
                coupled_terms(seen, self.objective(), r, k))

    def objective(self, stage: np.ndarray | None = None) -> np.ndarray:
        """Returns the objective (B, P) that G-hat measures at ``stage`` (B,), the count
        of changes that have happened: the first change's before any, else the latest's."""
        if stage is None:
            return self.objectives[0]
        k = np.maximum(np.asarray(stage) - 1, 0)
        return self.objectives[k, np.arange(self.n_teams)]

    def evaluate(self, per_rover: np.ndarray, stage: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Returns G and G-hat (B,) from each rover's distance to each POI (B, R, P): at one
        step (stepwise) or, at coupling 1 only, the closest approach over steps (the
        episode's, eqs. 2 and 5); G-hat under the objective of ``stage``
        (:meth:`objective`). Distances may be inf (a rover that cannot see a POI)."""
        r, k = self.obs_radius, self.coupling
        seen = self.observable(per_rover)
        return (coupled_observed_value(seen, self.poi_value, r, k),
                coupled_observed_value(seen, self.objective(stage), r, k))

    def difference(self, per_rover: np.ndarray, stage: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Returns D and D-hat (B, R), the difference evaluations of :meth:`evaluate`'s G and
        G-hat, from the same (B, R, P) distances."""
        r, k, engine = self.obs_radius, self.coupling, self.engine
        seen = self.observable(per_rover)
        return (coupled_difference(seen, self.poi_value, r, k, engine=engine),
                coupled_difference(seen, self.objective(stage), r, k, engine=engine))


@dataclass(frozen=True, eq=False)
class StepSignals:
    """The signals of step t of B teams (see :func:`step_signals`).

    ``distances`` (B, R, P): each rover's bounded distance to each POI at t;
    ``target_distance`` (B, R): the same to the target; ``target_seen`` (B,): the target has
    been observed (by a rover within its observation radius) at some step <= t; ``stage``
    (B,): how many of the mission's changes have happened by t; ``seen`` (B,): at least
    one (the paper's: the target has been observed); ``first_sight`` (B,): t is the step
    of the first change; ``stepwise_g``, ``stepwise_g_hat`` (B,): the team's G and G-hat at
    t alone; ``t`` the step.
    """

    teams: Teams
    distances: np.ndarray
    target_distance: np.ndarray
    seen: np.ndarray
    first_sight: np.ndarray
    stepwise_g: np.ndarray
    stepwise_g_hat: np.ndarray
    target_seen: np.ndarray | None = None
    stage: np.ndarray | None = None
    t: int = 0

    def stepwise_difference(self) -> tuple[np.ndarray, np.ndarray]:
        """Returns each rover's stepwise D and D-hat (B, R): computed on demand, as the team
        signal does not need them."""
        return self.teams.difference(self.distances, self.stage)

    def signal(self, kind: str) -> np.ndarray:
        """Returns the signal (B, R) each rover's introspection reads at t: the objective
        before the first change, G, and G-hat from it on; ``kind`` ``"team"`` (the
        team's stepwise value, the same for every rover) or ``"local"`` (each rover's own
        stepwise difference evaluation)."""
        if kind == "team":
            g = np.where(self.seen, self.stepwise_g_hat, self.stepwise_g)
            return g[:, None].repeat(self.distances.shape[1], axis=1)
        if kind == "local":
            d, d_hat = self.stepwise_difference()
            return np.where(self.seen[:, None], d_hat, d)
        raise ValueError(f"signal must be one of {SIGNALS}, got {kind!r}")

    def on_objective(self) -> np.ndarray:
        """Returns (B, R): whether each rover observes, within its radius, a POI that
        counts under the objective of G-hat now (for the paper's change: it is at the
        target)."""
        seen = self.teams.observes(self.distances)
        counts = self.teams.objective(self.stage) > 0
        return (seen & counts[:, None, :]).any(axis=2)


def step_signals(teams: Teams, positions: np.ndarray, before: StepSignals | None = None
                 ) -> StepSignals:
    """Returns the signals of one step of B teams with rovers at ``positions`` (B, R, 2).

    ``before``: the previous step's signals (None at t = 0). A change triggers at its
    step, or at the target's first sight, once the change before it has happened.
    """
    distances = closest_unchecked(positions[:, None], teams.poi_xy, teams.delta_min, -3)
    n = teams.n_teams
    target_distance = distances[np.arange(n), :, teams.target]  # (B, R)
    seen_now = teams.observes(target_distance[..., None])[..., 0].any(axis=1)
    if before is None:
        t, target_before, stage = 0, np.zeros(n, dtype=bool), np.zeros(n, dtype=np.int64)
    else:
        t, target_before, stage = before.t + 1, before.target_seen, before.stage.copy()
    target_seen = target_before | seen_now
    was = stage > 0
    for k, c in enumerate(teams.changes):
        ready = (stage == k) & (target_seen if c.at is None else np.full(n, t >= c.at))
        stage[ready] += 1
    g, g_hat = teams.evaluate(distances, stage)
    changed = stage > 0
    return StepSignals(teams, distances, target_distance, changed, changed & ~was, g, g_hat,
                       target_seen, stage, t)


def team_state(teams: Teams, positions: np.ndarray, headings: np.ndarray,
               updated: np.ndarray | None = None, update: str = "mask",
               stage: np.ndarray | None = None, beliefs: np.ndarray | None = None
               ) -> np.ndarray:
    """Returns every rover's state (B, R, 8) (eqs. 3, 4), and (B, R, 12) with its obstacle
    sensor after them where ``teams.sensor_range`` > 0, with the operator's update applied
    to the teams where ``updated`` (B,) holds: that of the change in force at ``stage``
    (:meth:`Teams.objective`; :mod:`rover_mj.mission.changes` says what each kind's is).

    ``update`` (one of :data:`UPDATES`) says what the update's state sees: ``"mask"`` the
    objective's POIs (for the paper's change the target alone, and no rovers),
    ``"policy"`` and ``"target_and_team"`` the objective's POIs and the other rovers (what
    the networks the operator sends trained with; the team's own networks), a faulted
    rover hidden; ``"replan"`` the same with the faulted rover in view. ``beliefs`` (B, P):
    the values the teams not updated weigh (a team's own estimate,
    :mod:`rover_mj.mission.adjust`; None: the worlds' values).
    """
    if update not in UPDATES:
        raise ValueError(f"update must be one of {UPDATES}, got {update!r}")
    n = teams.n_teams
    if updated is None:
        updated = np.zeros(n, dtype=bool)
    k = np.zeros(n, dtype=np.int64) if stage is None else np.maximum(stage - 1, 0)
    weights = np.where(updated[:, None], teams.objective(stage),
                       teams.poi_value if beliefs is None else beliefs)
    kind = np.array([teams.changes[i].kind for i in k])
    hide_all = updated & (kind == "target") if update == "mask" else np.zeros(n, dtype=bool)
    state = quadrant_state_unchecked(positions, headings, teams.poi_xy, weights,
                                     teams.delta_min, None, ~hide_all, engine=teams.engine)
    faulted = np.flatnonzero(updated & (kind == "fault")) if update != "replan" else ()
    if len(faulted):
        rover = np.array([teams.changes[k[b]].rover for b in faulted])
        state[faulted] -= rover_contribution(positions[faulted], headings[faulted], rover,
                                             teams.delta_min)
    if teams.sensor_range > 0:
        state = np.concatenate([state, sensor_state(teams, positions, headings, stage)],
                               axis=-1)
    return state


def sensor_state(teams: Teams, positions: np.ndarray, headings: np.ndarray,
                 stage: np.ndarray | None) -> np.ndarray:
    """Returns every rover's obstacle sensor (B, R, 4) (:func:`obstacle_state`) against the
    obstacles in force at ``stage`` (a blocked change's once it has happened)."""
    stage = np.zeros(teams.n_teams, dtype=np.int64) if stage is None else np.asarray(stage)
    out = np.empty(positions.shape[:2] + (4,))
    for s in np.unique(stage):
        rows = stage == s
        shown = [ob for ob in teams.obstacles if ob.appears is None or ob.appears < s]
        out[rows] = obstacle_state(positions[rows], headings[rows], shown,
                                   teams.sensor_range, teams.delta_min, engine=teams.engine)
    return out


def rover_contribution(positions: np.ndarray, headings: np.ndarray, rover: np.ndarray,
                       delta_min: float) -> np.ndarray:
    """Returns (B, R, 8): what rover ``rover[b]`` of each team adds to its teammates'
    states (eq. 3: 1 / delta in the quadrant it is in; nothing to its own), so that
    subtracting it hides that rover."""
    b = np.arange(len(rover))
    other = positions[b, rover][:, None, :]  # (B, 1, 2)
    dx = other[..., 0] - positions[..., 0]
    dy = other[..., 1] - positions[..., 1]
    xb, yb = to_body_frame(dx, dy, np.cos(headings), np.sin(headings))
    q = quadrant_index(xb, yb)
    out = np.zeros(positions.shape[:2] + (8,))
    w = 1.0 / np.maximum(np.hypot(dx, dy), delta_min)
    w[b, rover] = 0.0
    np.put_along_axis(out, q[..., None], w[..., None], axis=2)
    return out


def apply_changes(backend, changes, before, after) -> np.ndarray | None:
    """Tells ``backend`` of the faults and blocking obstacles of the changes that happened
    between stages ``before`` and ``after`` (B,) (None: the start). Returns how far each
    rover (B, R) was moved out of an obstacle that appeared on it, or None when none was."""
    start = np.zeros_like(after) if before is None else before
    moved = None
    for b in np.flatnonzero(after > start):
        for k in range(start[b], after[b]):
            c = changes[k]
            if c.kind == "fault":
                backend.fault(b, c.rover, c.torque)
            elif c.kind == "blocked":
                out = backend.show_obstacle(b, k)
                if out is not None and np.any(out):
                    if moved is None:
                        moved = np.zeros((len(after), len(out)))
                    moved[b] += out
    return moved
