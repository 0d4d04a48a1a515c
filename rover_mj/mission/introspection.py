"""Robot introspection (the paper's Sec. II): running averages, observations, beliefs, requests.

Every policy step each rover receives a performance signal (the broadcast team signal, or
its own local one), keeps the running average over the last W steps, discretises it into
the POMDP's observation (low / average / high), updates its own expertise belief with its
previous action and that observation, and runs its query policy. The team has asked when
the team rule (``any``, ``majority`` or ``all``) holds over the rovers that ask. The
:class:`Operator` answers a request after a latency with the paper's update.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = [
    "rovers_needed",
    "IntrospectionConfig",
    "Introspection",
    "Operator",
    "RunningAverage",
    "observe",
]

SIGNALS = ("team", "local")
# "adjust": the team explains the surprise and adjusts itself before it asks
# (:mod:`rover_mj.mission.adjust`); it asks as "any" when it must.
TEAM_RULES = ("any", "majority", "all", "adjust")
THRESHOLD_MODES = ("paper", "derived")


def rovers_needed(team_rule: str, n_rovers: int) -> int:
    """Returns how many of ``n_rovers`` must ask for the team to ask under ``team_rule``:
    one ("any"), all of them ("all"), or more than half ("majority")."""
    return {"any": 1, "adjust": 1, "all": n_rovers, "majority": n_rovers // 2 + 1}[team_rule]


@dataclass(frozen=True)
class IntrospectionConfig:
    """Parameters of introspection; defaults are the paper's (thresholds 0.01 and 0.3).

    window: W, steps in the running average (>= 1).
    low_threshold, high_threshold: Ḡ < low is LowReward, low <= Ḡ < high AverageReward,
        otherwise HighReward.
    signal: ``team`` (the broadcast team signal, as in the paper) or ``local`` (each rover's
        own stepwise difference evaluation, so beliefs diverge).
    team_rule: ``any`` (the paper: the team asks when any rover asks), ``majority``, ``all``.
    latency: steps from a request to the operator's update (>= 0).
    grace: after the mission's start, and again after the operator's update, a rover
        judges its expertise only once its signal has been positive, or after ``grace``
        steps (>= 0) at the latest. A policy, the trained one or the realigned one, has to
        drive to where it can score before its running average says anything about it:
        in the final training epoch every trained team's running average is LowReward for
        its first ~12 s, in test worlds with no POI near the centre the first observation
        takes up to ~40 s, and after the update the nearest rover needs 10 to 30 s to get
        back to the target. ``grace=0`` judges from the first step.
    thresholds: where ``window``, ``low_threshold`` and ``high_threshold`` come from:
        ``"paper"`` (as given: the paper's 10, 0.01 and 0.3 by default), ``"derived"``
        (from missions of the policies in the mission's own world and coupling, when the
        mission is prepared: :func:`rover_mj.mission.calibration.derived_thresholds`) or
        None (``derived`` where the domain is not the paper's, ``paper`` where it is:
        :func:`rover_mj.mission.calibration.paper_domain`).
    """

    window: int = 10
    # The paper's, those of the expertise model's observations
    # (rover_mj.pomdp.expertise.EXPERTISE_THRESHOLDS; a test holds them equal), written
    # here so that the mission's configuration loads without the POMDP toolkit (the
    # command line builds its flags from it).
    low_threshold: float = 0.01
    high_threshold: float = 0.3
    signal: str = "team"
    team_rule: str = "any"
    latency: int = 1
    grace: int = 60
    thresholds: str | None = None

    def __post_init__(self) -> None:
        if int(self.window) != self.window or self.window < 1:
            raise ValueError(f"window must be an int >= 1, got {self.window!r}")
        if not 0 <= self.low_threshold < self.high_threshold:
            raise ValueError(
                "low_threshold and high_threshold must satisfy 0 <= low < high, got "
                f"{self.low_threshold!r} and {self.high_threshold!r}"
            )
        if self.signal not in SIGNALS:
            raise ValueError(f"signal must be one of {SIGNALS}, got {self.signal!r}")
        if self.team_rule not in TEAM_RULES:
            raise ValueError(f"team_rule must be one of {TEAM_RULES}, got {self.team_rule!r}")
        if int(self.latency) != self.latency or self.latency < 0:
            raise ValueError(f"latency must be an int >= 0, got {self.latency!r}")
        if int(self.grace) != self.grace or self.grace < 0:
            raise ValueError(f"grace must be an int >= 0, got {self.grace!r}")
        if self.thresholds not in (None, *THRESHOLD_MODES):
            raise ValueError(f"thresholds must be one of {THRESHOLD_MODES} or None, got "
                             f"{self.thresholds!r}")

    def to_dict(self) -> dict:
        return asdict(self)


def observe(avg: np.ndarray, low: float, high: float) -> np.ndarray:
    """Returns the observation index per running average: 0 low, 1 average, 2 high."""
    from rover_mj.pomdp.expertise import expertise_observation

    return expertise_observation(avg, (low, high))


class RunningAverage:
    """The mean of the last W values of a signal of shape (n,), for n rovers at once.

    Before W values have arrived it is the mean of those that have.
    """

    def __init__(self, n: int, window: int) -> None:
        self.window = int(window)
        self._buf = np.zeros((self.window, int(n)))
        self._count = 0

    def reset(self) -> None:
        self._buf[:] = 0.0
        self._count = 0

    def push(self, values) -> np.ndarray:
        """Adds one value per rover and returns the running averages, shape (n,)."""
        self._buf[self._count % self.window] = values
        self._count += 1
        return self._buf[: min(self._count, self.window)].mean(axis=0)


class Operator:
    """The human expert: answers every request after ``latency`` steps with the update.

    The update (the paper's Sec. III-C) is that every rover's state sees only the target
    POI from the first answer on; a later request is answered by sending the same update
    again, which the rovers take as a fresh start of their realigned policy.
    """

    def __init__(self, latency: int = 1) -> None:
        if int(latency) != latency or latency < 0:
            raise ValueError(f"latency must be an int >= 0, got {latency!r}")
        self.latency = int(latency)
        self.reset()

    def reset(self) -> None:
        self.requests: list[int] = []

    @property
    def update_time(self) -> int | None:
        """The step of the first answer, from which the update is in force, or None."""
        return self.requests[0] + self.latency if self.requests else None

    def request(self, t: int) -> None:
        """Records a team request at step ``t``."""
        self.requests.append(int(t))

    def answers(self, t: int) -> bool:
        """Returns whether the rovers take up an answer at the start of step ``t``: one
        ``latency`` steps after a request, or the next step after an immediate answer."""
        lag = max(self.latency, 1)
        return any(r + lag == t for r in self.requests[-lag:])

    def update_active(self, t: int) -> bool:
        """Returns whether the operator's update is in force at step ``t``."""
        return self.update_time is not None and t >= self.update_time


class Introspection:
    """The introspection layer of one team of ``n_rovers``, with its operator.

    Call :meth:`step` once per policy step with the signal each rover received; it returns
    whether the team asked at that step, and :attr:`update_active` then says whether the
    operator's update is in force for the state of that step. Beliefs, observations and
    actions of the last step are attributes, so that a mission can record them.

    When the operator's answer arrives the layer starts afresh, as at the mission's start:
    running average emptied, beliefs back to the start belief, and the grace period again
    (see :class:`IntrospectionConfig`), because the rovers now run a realigned policy.
    """

    def __init__(self, n_rovers: int, config: IntrospectionConfig | None = None,
                 query_policy=None) -> None:
        from .detectors import DetectorConfig, PomdpDetector

        self.config = config or IntrospectionConfig()
        self.n_rovers = int(n_rovers)
        if query_policy is None:
            query_policy = DetectorConfig().build(self.n_rovers)
        elif not hasattr(query_policy, "ask"):  # a QueryPolicy: the paper's detector
            query_policy = PomdpDetector(query_policy)
        if query_policy.n != self.n_rovers:
            raise ValueError(f"the detector is for {query_policy.n} rovers, the team has "
                             f"{self.n_rovers}")
        self.detector = query_policy
        self.average = RunningAverage(self.n_rovers, self.config.window)
        self.operator = Operator(self.config.latency)
        self.reset()

    def reset(self) -> None:
        """Returns the layer to the mission's start (t = 0, no request, no update)."""
        self.operator.reset()
        self.t = 0
        self.update_active = False
        self._restart()

    def _restart(self) -> None:
        self.detector.reset()
        self.average.reset()
        self.asking = np.zeros(self.n_rovers, dtype=bool)
        self.observations = np.zeros(self.n_rovers, dtype=np.int64)
        self.running_average = np.zeros(self.n_rovers)
        self.started = np.zeros(self.n_rovers, dtype=bool)
        self._since = self.t

    @property
    def beliefs(self) -> np.ndarray:
        return self.detector.beliefs

    @property
    def p_novice(self) -> np.ndarray:
        return self.detector.p_novice

    @property
    def requests(self) -> list[int]:
        """The steps at which the team asked."""
        return self.operator.requests

    @property
    def needs_surprise(self) -> bool:
        """Whether the detector reads each step's surprise (:meth:`step`'s ``surprise``)."""
        return getattr(self.detector, "needs_surprise", False)

    def step(self, signal, surprise=None) -> bool:
        """Takes step t's signal per rover, shape (n_rovers,) or a scalar broadcast to all,
        and, for a detector that reads it (:attr:`needs_surprise`), each rover's surprise
        (:mod:`rover_mj.mission.surprise`).

        Returns whether the team asks for help at this step under the team rule.
        """
        signal = np.broadcast_to(np.asarray(signal, dtype=np.float64), (self.n_rovers,))
        if not np.all(np.isfinite(signal)):
            raise ValueError("signal contains NaN or infinite values")
        cfg = self.config
        if self.operator.answers(self.t):
            self._restart()
        self.running_average = self.average.push(signal)
        self.observations = observe(self.running_average, cfg.low_threshold, cfg.high_threshold)
        self.started |= signal > 0
        judging = self.started | (self.t - self._since >= cfg.grace)
        # The detector learns what the previous step's asking brought, then decides.
        if self.needs_surprise:
            self.detector.surprised(np.zeros(self.n_rovers, dtype=bool) if surprise is None
                                    else surprise)
        self.detector.update(self.asking, signal, self.running_average, self.observations,
                             judging)
        self.asking = judging & self.detector.ask()
        asked = bool(self.asking.sum() >= rovers_needed(cfg.team_rule, self.n_rovers))
        if asked:
            self.operator.request(self.t)
        self.update_active = self.operator.update_active(self.t)
        self.t += 1
        return asked
