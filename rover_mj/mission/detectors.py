"""Detectors: "ask now?" for each rover of a team, fed by the stepwise signal.

Every detector has one interface, the one :class:`~rover_mj.mission.Introspection` drives
each policy step::

    detector.reset()                      # the mission's start, or the operator's answer
    detector.update(asked, signal, running_average, observations, judging)
    asks = detector.ask()                 # (n,) bool: which rovers ask at this step

``asked`` is what each rover did at the previous step, ``signal`` the stepwise signal it
received, ``running_average`` its running average and ``observations`` the POMDP's
discretisation of it (0 low, 1 average, 2 high); rovers where ``judging`` is False (the
grace period) keep their state. ``p_novice`` is the belief in the novice state where a
detector has one (NaN otherwise).

- :class:`PomdpDetector`: the paper's query policy (the expertise POMDP's belief and its
  solved policy), the default.
- :class:`ThresholdDetector`: asks while the running average is below a fixed threshold.
- :class:`CusumDetector`: Page's CUSUM for a fall of the stepwise signal below a
  reference level.
- :class:`ConformalDetector`: a threshold on the running average calibrated by split
  conformal prediction on the training record's final-epoch stepwise performance, so that
  a run like those in the record raises a false alarm with probability at most alpha.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = [
    "DETECTORS",
    "ConformalDetector",
    "CusumDetector",
    "DetectorConfig",
    "PomdpDetector",
    "ThresholdDetector",
    "conformal_threshold",
    "lowest_running_averages",
]

DETECTORS = ("pomdp", "threshold", "cusum", "conformal")


class PomdpDetector:
    """The paper's query policy behind the detector interface: a QueryPolicy's beliefs,
    updated with (the previous action, the observation), and its policy's action."""

    def __init__(self, query_policy) -> None:
        self.query = query_policy
        self.n = query_policy.n
        model = query_policy.model
        self.request_action = model.action_index("request")
        self.no_request_action = model.action_index("norequest")

    def reset(self) -> None:
        self.query.reset()

    def update(self, asked, signal, running_average, observations, judging) -> None:
        actions = np.where(asked, self.request_action, self.no_request_action)
        before = self.query.beliefs.copy()
        self.query.update(actions, observations)
        if not np.all(judging):
            self.query.beliefs[~judging] = before[~judging]

    def ask(self) -> np.ndarray:
        return self.query.act() == self.request_action

    @property
    def beliefs(self) -> np.ndarray:
        return self.query.beliefs

    @property
    def p_novice(self) -> np.ndarray:
        return self.query.p_novice


class _Stateless:
    """What the detectors without a belief share: n rovers, NaN beliefs."""

    def __init__(self, n: int) -> None:
        if int(n) != n or n < 1:
            raise ValueError(f"n must be an int >= 1, got {n!r}")
        self.n = int(n)
        self.reset()

    def reset(self) -> None:
        self.asking = np.zeros(self.n, dtype=bool)

    def ask(self) -> np.ndarray:
        return self.asking.copy()

    @property
    def beliefs(self) -> np.ndarray:
        return np.full((self.n, 2), np.nan)

    @property
    def p_novice(self) -> np.ndarray:
        return np.full(self.n, np.nan)


class ThresholdDetector(_Stateless):
    """Asks while the running average is below ``threshold`` (a fixed threshold)."""

    def __init__(self, n: int, threshold: float) -> None:
        if math.isnan(threshold) or threshold == math.inf:
            raise ValueError(f"threshold must be a number below +inf, got {threshold!r}")
        self.threshold = float(threshold)
        super().__init__(n)

    def update(self, asked, signal, running_average, observations, judging) -> None:
        self.asking = np.asarray(judging, dtype=bool) & (
            np.asarray(running_average) < self.threshold)


class ConformalDetector(ThresholdDetector):
    """A :class:`ThresholdDetector` whose threshold is calibrated for a false-alarm
    probability of at most ``alpha`` (see :func:`conformal_threshold`)."""

    def __init__(self, n: int, threshold: float, alpha: float) -> None:
        self.alpha = float(alpha)
        super().__init__(n, threshold)


class CusumDetector(_Stateless):
    """Page's CUSUM for a fall of the stepwise signal x below the reference ``k``:
    S_t = max(0, S_{t-1} + k - x_t); a rover asks when S_t >= ``h`` and starts again
    from S = 0. With x = 0 after the change it asks ceil(h / k) steps later."""

    def __init__(self, n: int, k: float, h: float) -> None:
        if not (math.isfinite(k) and k > 0 and math.isfinite(h) and h > 0):
            raise ValueError(f"CUSUM k and h must be finite and > 0, got {k!r} and {h!r}")
        self.k, self.h = float(k), float(h)
        super().__init__(n)

    def reset(self) -> None:
        super().reset()
        self.statistic = np.zeros(self.n)

    def update(self, asked, signal, running_average, observations, judging) -> None:
        judging = np.asarray(judging, dtype=bool)
        s = np.maximum(0.0, self.statistic + self.k - np.asarray(signal, dtype=np.float64))
        s = np.where(judging, s, self.statistic)
        self.asking = judging & (s >= self.h)
        self.statistic = np.where(self.asking, 0.0, s)


# ---------------------------------------------------------------------------- conformal
def lowest_running_averages(stepwise: np.ndarray, window: int) -> np.ndarray:
    """Returns each run's nonconformity score: the lowest running average (window W) it
    reaches from its first positive step on (as a rover judges from its first positive
    signal), shape (runs,); a run that never scores gets 0."""
    from .thresholds import running_averages

    stepwise = np.asarray(stepwise, dtype=np.float64)
    avg = running_averages(stepwise, window)
    started = np.maximum.accumulate(stepwise > 0, axis=-1)
    scores = np.where(started, avg, np.inf).min(axis=-1)
    return np.where(np.isfinite(scores), scores, 0.0)


def conformal_threshold(stepwise: np.ndarray, window: int, alpha: float) -> float:
    """Returns the split-conformal threshold tau on the running average: a run exchangeable
    with the calibration runs ``stepwise`` (runs, T+1) ever falls below tau with
    probability at most ``alpha``. tau is the k-th lowest score with k = floor(alpha (n+1))
    (at most k of the n+1 ranks lie below it); -inf (never ask) when k = 0."""
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    scores = np.sort(lowest_running_averages(stepwise, window))
    k = math.floor(alpha * (scores.size + 1))
    return -math.inf if k == 0 else float(scores[k - 1])


# ---------------------------------------------------------------------------- config
@functools.lru_cache(maxsize=16)
def _expertise(pomdp: str | None):
    from rover_mj.pomdp import load_expertise

    return load_expertise() if pomdp is None else load_expertise(pomdp)


@dataclass(frozen=True)
class DetectorConfig:
    """Which detector a mission's rovers run, and its parameters.

    kind: one of :data:`DETECTORS`.
    pomdp: for ``pomdp``, a ``.pomdp`` model file (its policy is solved beside it when
        missing or stale); None: the shipped expertise model.
    threshold: for ``threshold``, the fixed threshold on the running average; for
        ``conformal``, the calibrated one (:func:`conformal_threshold`).
    cusum_k, cusum_h: for ``cusum``, the reference level and the decision threshold.
    alpha: for ``conformal``, the false-alarm level it was calibrated to.
    """

    kind: str = "pomdp"
    pomdp: str | None = None
    threshold: float = 0.01
    cusum_k: float = 0.3
    cusum_h: float = 3.0
    alpha: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in DETECTORS:
            raise ValueError(f"detector must be one of {DETECTORS}, got {self.kind!r}")
        if self.kind == "conformal" and (self.alpha is None or not 0 < self.alpha < 1):
            raise ValueError(f"the conformal detector needs alpha in (0, 1), got {self.alpha!r}")
        if not (self.cusum_k > 0 and self.cusum_h > 0):
            raise ValueError(f"cusum_k and cusum_h must be > 0, got {self.cusum_k!r} and "
                             f"{self.cusum_h!r}")

    def build(self, n_rovers: int):
        """Returns a fresh detector for ``n_rovers`` rovers."""
        if self.kind == "pomdp":
            from rover_mj.pomdp import QueryPolicy

            model, policy = _expertise(self.pomdp)
            return PomdpDetector(QueryPolicy(model, policy, n=n_rovers))
        if self.kind == "threshold":
            return ThresholdDetector(n_rovers, self.threshold)
        if self.kind == "cusum":
            return CusumDetector(n_rovers, self.cusum_k, self.cusum_h)
        return ConformalDetector(n_rovers, self.threshold, self.alpha)

    def to_dict(self) -> dict:
        return asdict(self)
