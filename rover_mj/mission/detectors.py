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
- :class:`SurpriseDetector`: asks when the team's own prediction fails: the broadcast
  signal differs from the G the team computes from what it observes under the objective
  it knows, or a rover's move falls short of what it commanded
  (:mod:`rover_mj.mission.surprise`).
- :class:`ConformalDetector`: asks after a stretch of LowReward longer than a patience
  calibrated by split conformal prediction on no-change missions of the final-epoch
  teams, of the mission's own length and settings (:mod:`rover_mj.mission.calibration`),
  so that a mission without a change raises a false alarm with probability at most alpha.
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
    "SurpriseDetector",
    "ThresholdDetector",
    "conformal_patience",
]

DETECTORS = ("pomdp", "threshold", "cusum", "conformal", "surprise")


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


class _BeliefFreeDetector:
    """The base of the detectors without an expertise belief (threshold, CUSUM, conformal,
    surprise): n rovers, whether each asks, NaN beliefs."""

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


class ThresholdDetector(_BeliefFreeDetector):
    """Asks while the running average is below ``threshold`` (a fixed threshold)."""

    def __init__(self, n: int, threshold: float) -> None:
        if not math.isfinite(threshold):
            raise ValueError(f"threshold must be finite, got {threshold!r}")
        self.threshold = float(threshold)
        super().__init__(n)

    def update(self, asked, signal, running_average, observations, judging) -> None:
        self.asking = np.asarray(judging, dtype=bool) & (
            np.asarray(running_average) < self.threshold)


class CusumDetector(_BeliefFreeDetector):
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


class ConformalDetector(_BeliefFreeDetector):
    """Asks once the running average has been below ``low`` for more than ``patience``
    steps in a row (judged steps), then counts again from 0. ``patience`` is calibrated
    for a false-alarm probability of at most ``alpha`` (:func:`conformal_patience`)."""

    def __init__(self, n: int, low: float, patience: float, alpha: float) -> None:
        if math.isnan(patience) or patience < 0:
            raise ValueError(f"patience must be >= 0, got {patience!r}")
        self.low, self.patience, self.alpha = float(low), float(patience), float(alpha)
        super().__init__(n)

    def reset(self) -> None:
        super().reset()
        self.stretch = np.zeros(self.n, dtype=np.int64)

    def update(self, asked, signal, running_average, observations, judging) -> None:
        judging = np.asarray(judging, dtype=bool)
        low = np.asarray(running_average) < self.low
        stretch = np.where(judging, np.where(low, self.stretch + 1, 0), self.stretch)
        self.asking = judging & (stretch > self.patience)
        self.stretch = np.where(self.asking, 0, stretch)


class SurpriseDetector(_BeliefFreeDetector):
    """Asks where the rover is surprised (:mod:`rover_mj.mission.surprise`: the mission
    gives each step's surprise through :meth:`surprised` before :meth:`update`)."""

    needs_surprise = True

    def reset(self) -> None:
        super().reset()
        self.surprise = np.zeros(self.n, dtype=bool)

    def surprised(self, surprise) -> None:
        self.surprise = np.broadcast_to(np.asarray(surprise, dtype=bool), (self.n,))

    def update(self, asked, signal, running_average, observations, judging) -> None:
        self.asking = self.surprise.copy()


# ---------------------------------------------------------------------------- conformal
def conformal_patience(scores, alpha: float) -> float:
    """Returns the split-conformal patience: a run exchangeable with the n calibration
    runs of ``scores`` (their :func:`~rover_mj.mission.calibration.stretch_scores`) has a
    score above it, so a false alarm, with probability at most ``alpha``. It is the k-th
    smallest score with k = ceil((1 - alpha)(n + 1)); +inf (never ask) when k > n."""
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    scores = np.sort(np.asarray(scores, dtype=np.float64).reshape(-1))
    k = math.ceil((1 - alpha) * (scores.size + 1) - 1e-9)
    return math.inf if k > scores.size else float(scores[k - 1])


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
        ``conformal``, the level below which a step counts as low (the mission's --low).
    cusum_k, cusum_h: for ``cusum``, the reference level and the decision threshold.
    alpha, patience: for ``conformal``, the false-alarm level and the patience calibrated
        to it (:func:`conformal_patience`); patience None: not calibrated yet (a
        specification's, :func:`rover_mj.mission.spec.calibrated`).
    calibration_runs: for ``conformal``, the number n of no-change calibration missions
        the patience came from (:mod:`rover_mj.mission.calibration`).
    """

    kind: str = "pomdp"
    pomdp: str | None = None
    threshold: float = 0.01
    cusum_k: float = 0.3
    cusum_h: float = 3.0
    alpha: float | None = None
    patience: float | None = None
    calibration_runs: int | None = None

    def __post_init__(self) -> None:
        if self.kind not in DETECTORS:
            raise ValueError(f"detector must be one of {DETECTORS}, got {self.kind!r}")
        if self.pomdp is not None and self.kind != "pomdp":
            raise ValueError(f"pomdp (a model file) goes with kind 'pomdp', got kind "
                             f"{self.kind!r}")
        if self.kind == "conformal" and (
                self.alpha is None or not 0 < self.alpha < 1
                or (self.patience is None and not (isinstance(self.calibration_runs, int)
                                                   and self.calibration_runs >= 1))):
            raise ValueError(f"the conformal detector needs alpha in (0, 1), and a patience "
                             f"or calibration_runs >= 1 to calibrate one, got "
                             f"{self.alpha!r}, {self.patience!r} and "
                             f"{self.calibration_runs!r}")
        if not (self.cusum_k > 0 and self.cusum_h > 0):
            raise ValueError(f"cusum_k and cusum_h must be > 0, got {self.cusum_k!r} and "
                             f"{self.cusum_h!r}")

    def check(self) -> None:
        """Loads what :meth:`build` needs that a file gives (the POMDP's model, and its
        policy, solved where missing or stale), so that a bad model fails here, in this
        process, and the workers find it solved."""
        if self.kind == "pomdp":
            _expertise(self.pomdp)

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
        if self.kind == "surprise":
            return SurpriseDetector(n_rovers)
        if self.patience is None:
            raise ValueError("the conformal detector is not calibrated yet (patience None): "
                             "rover_mj.mission.spec calibrates it")
        return ConformalDetector(n_rovers, self.threshold, self.patience, self.alpha)

    def to_dict(self) -> dict:
        return asdict(self)
