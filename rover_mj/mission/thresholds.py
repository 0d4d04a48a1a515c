"""Observation thresholds derived from a training record, beside the paper's 0.01 and 0.3.

The paper found its thresholds by looking at the running average of the stepwise G of the
trained teams in the final training epoch. This makes that rule explicit: the running
average of a team that is doing its job (an expert) should rarely be LowReward and should
be HighReward about as often as not, so ``low`` is a low quantile and ``high`` the median
of the trained teams' running averages.
"""

from __future__ import annotations

import numpy as np

__all__ = ["running_averages", "derive_thresholds"]


def running_averages(stepwise: np.ndarray, window: int) -> np.ndarray:
    """Returns the running mean over the last ``window`` steps of (..., T+1) signals.

    Before ``window`` values have arrived it is the mean of those that have, as a rover's
    running average is (rover_mj.mission.RunningAverage).
    """
    stepwise = np.asarray(stepwise, dtype=np.float64)
    if stepwise.ndim < 1 or stepwise.shape[-1] < 1:
        raise ValueError(f"stepwise must have shape (..., T+1) with T+1 >= 1, got {stepwise.shape}")
    if not np.all(np.isfinite(stepwise)):
        raise ValueError(f"stepwise holds {int(np.sum(~np.isfinite(stepwise)))} NaN or "
                         f"infinite values")
    if int(window) != window or window < 1:
        raise ValueError(f"window must be an int >= 1, got {window!r}")
    csum = np.cumsum(stepwise, axis=-1)
    lagged = np.zeros_like(csum)
    lagged[..., window:] = csum[..., :-window]
    count = np.minimum(np.arange(1, stepwise.shape[-1] + 1), window)
    return (csum - lagged) / count


def derive_thresholds(
    stepwise: np.ndarray,
    *,
    window: int = 10,
    low_quantile: float = 0.05,
    high_quantile: float = 0.5,
    skip: int | None = None,
) -> dict:
    """Returns thresholds from the final epoch's stepwise team performance (teams, T+1).

    ``low`` is the ``low_quantile`` and ``high`` the ``high_quantile`` of all teams' running
    averages, skipping the first ``skip`` steps (default: one window) while the average
    fills. Also returns the fraction of the record's steps that each observation takes
    under the derived thresholds and under the paper's.
    """
    if not 0 <= low_quantile < high_quantile <= 1:
        raise ValueError("quantiles must satisfy 0 <= low_quantile < high_quantile <= 1, got "
                         f"{low_quantile!r} and {high_quantile!r}")
    avg = running_averages(stepwise, window)
    skip = window if skip is None else int(skip)
    if not 0 <= skip < avg.shape[-1]:
        raise ValueError(f"skip must be in [0, {avg.shape[-1] - 1}], got {skip}")
    values = avg[..., skip:].ravel()
    low = float(np.quantile(values, low_quantile))
    high = float(np.quantile(values, high_quantile))
    if high <= low:  # a degenerate record (e.g. mostly zeros): keep the order strict
        high = low + max(1e-6, abs(low) * 1e-3)

    def shares(lo: float, hi: float) -> dict:
        return {"low": float(np.mean(values < lo)),
                "average": float(np.mean((values >= lo) & (values < hi))),
                "high": float(np.mean(values >= hi))}

    return {
        "low": low,
        "high": high,
        "window": int(window),
        "shares": shares(low, high),
        "paper_shares": shares(0.01, 0.3),
        "mean_running_average": float(values.mean()),
    }
