"""The statistics of an experiment's team table: one function for an experiment and a
sweep's cells, one name for each statistic, each with its 95 % interval.

Proportions get Wilson score intervals; the median delay from the change to the first
request gets the distribution-free interval between two order statistics (binomial
ranks), so every interval is a computation, not a draw.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ASK_WITHIN", "STATISTICS", "flat_statistics", "median_interval",
           "team_statistics", "wilson"]

# The seconds after the change within which a team that saw the target "asked at once".
ASK_WITHIN = 30

Z95 = 1.959963984540054


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float, float]:
    """Returns (proportion, low, high): the Wilson score interval of k successes in n
    (NaNs for n = 0)."""
    if n == 0:
        return (math.nan,) * 3
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return p, max(0.0, centre - half), min(1.0, centre + half)


def median_interval(values, level: float = 0.95) -> tuple[float, float, float]:
    """Returns (median, low, high): the sample median and the order statistics
    x_(j) <= median <= x_(k) that cover the true median with probability >= level
    (the widest pair when n is too small for the level; NaNs for no values)."""
    from math import comb

    x = np.sort(np.asarray(values, dtype=np.float64))
    n = x.size
    if n == 0:
        return (math.nan,) * 3
    cdf = np.cumsum([comb(n, i) for i in range(n + 1)]) / 2.0**n  # P(Bin(n, 1/2) <= i)
    tail = (1 - level) / 2
    # The largest j with P(B <= j - 1) <= tail: [x_(j), x_(n+1-j)] then covers the median
    # with probability >= 1 - 2 tail.
    j = min(max(1, int(np.searchsorted(cdf, tail, side="right"))), (n + 1) // 2)
    return float(np.median(x)), float(x[j - 1]), float(x[n - j])


# Name -> (what it counts, the teams it counts among), over a cell's team table.
STATISTICS = {
    "asked_once": ("asked exactly once", "all teams"),
    "asked_never": ("never asked", "all teams"),
    "asked_more_than_once": ("asked more than once", "all teams"),
    "request_before_change": ("asked before the change", "all teams"),
    "superfluous": ("asked more than once or before the change", "all teams"),
    "target_seen": ("saw the target", "all teams"),
    f"seen_asked_within_{ASK_WITHIN}": (f"asked within {ASK_WITHIN} s of the change",
                                        "teams that saw the target"),
    "false_alarm": ("asked at all", "teams whose twin without introspection never saw the "
                    "target (no change)"),
}


def team_statistics(rows: list[dict]) -> dict:
    """Returns every statistic of :data:`STATISTICS` as {"k", "n", "p", "low", "high"}
    over the team rows (a cell's, or several cells' pooled), and the median first-request
    delay with its interval."""
    seen = [r for r in rows if r["target_seen"]]
    # No change: the twin without introspection (the same team and world) never saw the
    # target. The team with introspection flies as its twin until its first request, so
    # any request of such a team is a false alarm, even one after which it found the
    # target (the update shows it nothing but the target).
    unseen = [r for r in rows if not r["target_seen_without"]]
    req = [r["n_requests"] for r in rows]
    before = [r["requests_before_change"] > 0 for r in rows]
    counts = {
        "asked_once": (sum(n == 1 for n in req), len(rows)),
        "asked_never": (sum(n == 0 for n in req), len(rows)),
        "asked_more_than_once": (sum(n > 1 for n in req), len(rows)),
        "request_before_change": (sum(before), len(rows)),
        "superfluous": (sum(n > 1 or b for n, b in zip(req, before, strict=True)), len(rows)),
        "target_seen": (len(seen), len(rows)),
        f"seen_asked_within_{ASK_WITHIN}": (sum(r["first_request_delay"] is not None
                                                and r["first_request_delay"] <= ASK_WITHIN
                                                for r in seen), len(seen)),
        "false_alarm": (sum(r["n_requests"] > 0 for r in unseen), len(unseen)),
    }
    out = {}
    for name, (k, n) in counts.items():
        p, lo, hi = wilson(int(k), int(n))
        out[name] = {"k": int(k), "n": int(n), "p": p, "low": lo, "high": hi}
    delays = [r["first_request_delay"] for r in seen if r["first_request_delay"] is not None]
    m, lo, hi = median_interval(delays)
    out["median_first_request_delay"] = {"n": len(delays), "median": m, "low": lo, "high": hi}
    return out


def flat_statistics(stats: dict) -> dict:
    """Returns the statistics as flat columns: NAME, NAME_low, NAME_high (and NAME_k,
    NAME_n for the proportions)."""
    out = {}
    for name, s in stats.items():
        value = s["median"] if "median" in s else s["p"]
        out[name] = value
        out[f"{name}_low"], out[f"{name}_high"] = s["low"], s["high"]
        if "k" in s:
            out[f"{name}_k"] = s["k"]
        out[f"{name}_n"] = s["n"]
    return out
