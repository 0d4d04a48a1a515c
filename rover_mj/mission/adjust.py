"""The team that adjusts itself before it asks (``team_rule = "adjust"``).

A surprised team (:mod:`rover_mj.mission.surprise`) first tries to explain the surprise
with what it knows, and only asks the human where it cannot, or where its own fix does not
hold:

* **A POI's value.** Where the signal departs from the team's prediction, a POI it
  observes is worth something else now (the signal is linear in the POIs' values). That
  tells the team that the objective moved, but not what became of the POIs no rover
  observes: one that fell does not say where the value went (in the paper's change every
  other POI fell and the target kept its value), one that rose does not say which others
  rose with it (a team that re-learned each POI it saw alone, from the gap between signal
  and prediction, and adjusted to the first risen one settled there, at half the G-hat of
  asking: docs/scenarios.md, ``rise``). So the team asks at once.
* **A stopped teammate.** A rover that moved less than :data:`STOPPED` of its command for
  :data:`rover_mj.mission.surprise.STUCK_STEPS` steps (it stopped in every direction it
  tried) has lost its motors: the team holds it still in its own training. A rover that
  moved part of the way (slid along something) met an obstacle it does not know of:
  the team cannot map it, and asks at once.

With its estimate the team replans on board: the operator's training
(:class:`rover_mj.mission.replan.Replanner`), in its own world as it now believes it is,
for ``adjust_epochs`` epochs, acting at once with the new networks. It asks the human
when the surprise cannot be explained (above), after :data:`MAX_ADJUSTMENTS` adjustments,
or when ``adjust_window`` W steps after its first adjustment the signal's mean over them
is below its mean over the W steps before the first surprise (the adjustment did not
bring the signal back). The human's answer (any update) ends the team's own
adjustments.

What the signal cannot tell: what became of the POIs no rover observes once one POI's
value moved (the ``values`` change, a ``blocked`` region, the paper's ``target`` change):
the team asks at once; a change no rover observes; the shape of a new obstacle. What the
moves tell it whole: which teammate stopped, and that it stopped in every direction.
"""

from __future__ import annotations

import numpy as np

from .surprise import MIN_MOVE, STUCK_STEPS

__all__ = ["MAX_ADJUSTMENTS", "STOPPED", "SelfAdjust"]

# A rover moved less than this fraction of its commanded move: stopped (a fault).
STOPPED = 0.05
# The team's own adjustments before it asks the human whatever happens.
MAX_ADJUSTMENTS = 5


class SelfAdjust:
    """The self-adjustment of B teams (see the module doc).

    Args:
        surprise: the teams' :class:`rover_mj.mission.surprise.Surprise` (its beliefs
            are the ones adjusted).
        replanner: the on-board replan (:class:`rover_mj.mission.replan.Replanner`).
        epochs: each adjustment's training budget (epochs).
        window: W, the steps an adjustment has to bring the signal back.
        active: (B,) the teams that adjust themselves (the others ask at once).
    """

    def __init__(self, surprise, replanner, epochs: int, window: int, active) -> None:
        self.surprise = surprise
        self.replanner = replanner
        self.epochs, self.window = int(epochs), int(window)
        self.active = np.asarray(active, dtype=bool)
        b = surprise.values.shape[0]
        self.first = np.full(b, -1)  # the step of the first surprise
        self.adjusted = np.full(b, -1)  # the step of the first adjustment
        self.count = np.zeros(b, dtype=np.int64)
        # Decided to ask the human: the team keeps asking (its introspection may not judge
        # yet, before its signal first rose) until the request goes out (:meth:`requested`),
        # then waits for the answer.
        self.asking = np.zeros(b, dtype=bool)
        self.sent = np.zeros(b, dtype=bool)
        self.history: list[np.ndarray] = []  # the team signal, step by step
        self.stopped: list[set[int]] = [set() for _ in range(b)]
        self.times: list[list[int]] = [[] for _ in range(b)]
        self.seconds: list[list[float]] = [[] for _ in range(b)]

    def requested(self, b: int) -> None:
        """Team ``b``'s request went out to the human."""
        self.sent[b] = self.asking[b]

    def answered(self, b: int) -> None:
        """The human's answer reached team ``b``: it knows the objective; a later surprise
        starts afresh."""
        self.asking[b] = self.sent[b] = False
        self.first[b] = self.adjusted[b] = -1
        self.stopped[b] = set()

    def filter(self, t: int, surprised: np.ndarray, signal: np.ndarray, xy: np.ndarray,
               heading: np.ndarray, plans: list) -> np.ndarray:
        """Returns the surprise (B, R) that asks the human at step ``t``: each active
        team's own explanation and adjustment first (installing its networks in
        ``plans``); the others' as it is."""
        self.history.append(signal[:, 0].copy())
        out = surprised.copy()
        for b in np.flatnonzero(self.active):
            ask = False
            if self.asking[b]:  # the request, or its answer, is on its way
                out[b] = not self.sent[b]
                continue
            if surprised[b].any():
                if self.first[b] < 0:
                    self.first[b] = t
                explained = self._explain(b)
                if explained is None or self.count[b] >= MAX_ADJUSTMENTS:
                    ask = True
                elif explained:
                    self._adjust(b, t, xy, heading, plans)
            if not ask and self.adjusted[b] >= 0 and t == self.adjusted[b] + self.window:
                ask = not self._recovered(b)
                if not ask:  # the fix held: a later surprise is a new episode
                    self.first[b] = self.adjusted[b] = -1
            out[b] = self.asking[b] = ask
        return out

    def _explain(self, b: int) -> bool | None:
        """Updates team ``b``'s beliefs from its surprise: True where they changed (a
        teammate found stopped), False where nothing new can be read yet (wait), None
        where it cannot be explained (ask)."""
        s = self.surprise
        if s.signal_off[b]:
            return None  # a POI's value moved: what became of the others, no rover sees
        changed = False
        stuck = () if s.short is None else np.flatnonzero(s.short[b] >= STUCK_STEPS)
        for rover in stuck:
            wanted = np.hypot(*(s.expected[b, rover] - s.start[b, rover]))
            moved = np.hypot(*(s.last[b, rover] - s.start[b, rover]))
            if wanted >= MIN_MOVE and moved <= STOPPED * wanted:
                if rover not in self.stopped[b]:
                    self.stopped[b].add(int(rover))
                    s.faulted.add((b, int(rover)))
                    changed = True
            else:
                return None  # slid along something it does not know of
        return changed

    def _adjust(self, b: int, t: int, xy, heading, plans: list) -> None:
        s = self.surprise
        team, took = self.replanner.plan(b, t, xy[b], heading[b], 0, self.epochs,
                                         values=s.values[b], stopped=sorted(self.stopped[b]))
        plans[b] = team
        if self.adjusted[b] < 0:
            self.adjusted[b] = t
        self.count[b] += 1
        self.times[b].append(t)
        self.seconds[b].append(took)

    def _recovered(self, b: int) -> bool:
        """Whether the signal's mean over the W steps since the first adjustment is at
        least its mean over the W steps before the first surprise."""
        h = np.array(self.history)[:, b]
        t0, t1, w = self.first[b], self.adjusted[b], self.window
        before = h[max(t0 - w, 0):t0]
        after = h[t1 + 1:t1 + 1 + w]
        return before.size == 0 or after.mean() >= before.mean()
