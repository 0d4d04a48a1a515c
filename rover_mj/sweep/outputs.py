"""A sweep's outputs: cells.csv, teams.csv, the plots and summary.json (written last)."""

from __future__ import annotations

from pathlib import Path

from rover_mj.mission.statistics import flat_statistics, team_statistics
from rover_mj.tables import rows_to_csv

from .report import plot_key, plot_tradeoff

__all__ = ["write_outputs"]


def _group(records: list[dict], keys: list[str]) -> list[tuple[dict, dict]]:
    """Pools the team rows of the cells that share the values of ``keys``; returns
    (those values, the pooled statistics) in first-seen order."""
    from rover_mj.io import to_json

    groups: dict[str, tuple[dict, list]] = {}
    for rec in records:
        values = {k: rec["params"].get(k) for k in keys}
        groups.setdefault(to_json(values), (values, []))[1].extend(rec["teams"])
    return [(values, team_statistics(rows)) for values, rows in groups.values()]


def write_outputs(out: Path, records: list[dict], *, swept: list[str], cached: int,
                  seconds: float) -> dict:
    from rover_mj.io import Staging, provenance, write_text
    from rover_mj.render.plots import save_figure

    from .engine import MARKER_NAME

    cells_rows, team_rows, cells_json = [], [], []
    for rec in records:
        stats = team_statistics(rec["teams"])
        cells_rows.append({**rec["params"], **flat_statistics(stats)})
        for row in rec["teams"]:
            team_rows.append({**rec["params"], **row})
        cells_json.append({**rec["params"], **rec["summary"], "statistics": stats})
    tradeoff_keys = [k for k in ("detector", "request_penalty") if k in swept] or ["detector"]
    tradeoff = _group(records, tradeoff_keys)
    by_key = {k: _group(records, [k]) for k in swept}
    with Staging(out, MARKER_NAME) as stage:
        write_text(stage.path("cells.csv"), rows_to_csv(cells_rows))
        write_text(stage.path("teams.csv"), rows_to_csv(team_rows))
        save_figure(plot_tradeoff(tradeoff), stage.path("tradeoff.png"))
        for key, groups in by_key.items():
            save_figure(plot_key(key, [(v[key], s) for v, s in groups]),
                        stage.path(f"sweep_{key}.png"))
        summary = stage.commit({
            "cells": len(records), "cached": cached, "swept": swept, "seconds": seconds,
            "tradeoff": [{**v, **s} for v, s in tradeoff],
            "by_key": {k: [{k: v[k], **s} for v, s in g] for k, g in by_key.items()},
            "provenance": provenance(),
        })
    print(f"{len(records)} cells ({cached} cached) in {seconds:.1f} s; wrote {out}/cells.csv, "
          f"teams.csv, tradeoff.png{''.join(f', sweep_{k}.png' for k in swept)}, "
          f"{MARKER_NAME}")
    return {"cells": cells_json, "cached": cached, "total": len(records),
            "seconds": seconds, "out": str(out), "tradeoff": summary["tradeoff"]}
