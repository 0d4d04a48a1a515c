"""A sweep's plots of the statistics (:mod:`rover_mj.mission.statistics`) with their 95 %
intervals."""

from __future__ import annotations

import numpy as np

from rover_mj.mission.statistics import ASK_WITHIN, STATISTICS

__all__ = ["MAIN", "plot_key", "plot_tradeoff"]

def _err(centre, low, high) -> np.ndarray:
    """Returns matplotlib's (2, n) error bars from intervals: NaN (no interval) as 0, and
    never negative (a Wilson bound at 0 or 1 sits a rounding error beyond the estimate)."""
    c, lo, hi = (np.asarray(v, dtype=float) for v in (centre, low, high))
    return np.clip(np.nan_to_num([c - lo, hi - c]), 0, None)


def _label(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def plot_tradeoff(groups: list[tuple[dict, dict]]):
    """Returns the trade-off figure: for each group (its parameters, its statistics),
    the median delay from the change to the first request (with its interval) against
    the share of teams with superfluous requests (with its Wilson interval), one series
    per detector, points labelled by the request penalty where it is set."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    series: dict[str, list] = {}
    for params, stats in groups:
        series.setdefault(str(params.get("detector", "pomdp")), []).append((params, stats))
    for det, items in series.items():
        xs = [s["superfluous"]["p"] for _, s in items]
        ys = [s["median_first_request_delay"]["median"] for _, s in items]
        xerr = _err(xs, [s["superfluous"]["low"] for _, s in items],
                    [s["superfluous"]["high"] for _, s in items])
        yerr = _err(ys, [s["median_first_request_delay"]["low"] for _, s in items],
                    [s["median_first_request_delay"]["high"] for _, s in items])
        ax.errorbar(xs, ys, xerr=xerr, yerr=yerr, fmt="o-"
                    if len(items) > 1 else "o", capsize=3, label=det)
        for (params, _), x, y in zip(items, xs, ys, strict=True):
            if params.get("request_penalty") is not None:
                ax.annotate(f"R={_label(params['request_penalty'])}", (x, y),
                            textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.set_xlabel("teams with superfluous requests (more than one, or before the change)")
    ax.set_ylabel("median delay change -> first request [s]")
    ax.set_title("Ask fast or ask rarely: the query policy's trade-off (95 % intervals)")
    ax.grid(alpha=0.3)
    ax.legend(title="detector")
    fig.tight_layout()
    return fig


MAIN = ("asked_once", "superfluous", "false_alarm", f"seen_asked_within_{ASK_WITHIN}")


def plot_key(key: str, groups: list[tuple[object, dict]]):
    """Returns one figure: the main statistics (with intervals) against the values of
    the swept ``key`` (the other keys pooled)."""
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    labels = [_label(v) for v, _ in groups]
    x = np.arange(len(groups))
    for i, name in enumerate(MAIN):
        p = np.array([s[name]["p"] for _, s in groups], dtype=float)
        lo = np.array([s[name]["low"] for _, s in groups], dtype=float)
        hi = np.array([s[name]["high"] for _, s in groups], dtype=float)
        a1.errorbar(x + (i - 1.5) * 0.06, p, yerr=_err(p, lo, hi), fmt="o-",
                    capsize=3, label=STATISTICS[name][0])
    a1.set_ylabel("share of teams")
    d = [s["median_first_request_delay"] for _, s in groups]
    m = np.array([v["median"] for v in d], dtype=float)
    a2.errorbar(x, m, yerr=_err(m, [v["low"] for v in d], [v["high"] for v in d]), fmt="o-",
                capsize=3)
    a2.set_ylabel("median delay change -> first request [s]")
    for a in (a1, a2):
        a.set_xticks(x, labels)
        a.set_xlabel(key)
        a.grid(alpha=0.3)
    a1.legend(fontsize=7)
    fig.suptitle(f"sweep over {key} (95 % intervals)")
    fig.tight_layout()
    return fig
