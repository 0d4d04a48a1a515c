"""Policies trained in a scenario's world against policies trained in the open world, in
that scenario's missions (docs/scenarios.md, "Policies trained in the scenario's world").

For each ``NAME=OPEN_DIR,WORLD_DIR`` (a gallery scenario or a scenario file, and training
folders; any folder may be given as ``LABEL:DIR``, the labels are otherwise "open" and
"world") it runs the scenario's experiment with each folder's policies (same seed, same
teams) and prints one JSON row per run and a markdown table: the gallery's columns
(``scripts/scenario_gallery.py``) plus G before the change (each team's mean stepwise G
over the steps before its first change, all steps where there is none, without
introspection; averaged over the teams) and the share of teams whose mission changed::

    python scripts/trained_worlds.py walled=runs/open5,runs/walled --teams 100

``--without-walls`` runs each scenario with its arena's obstacles taken away (the same
rules for the POIs, the starts and the changes): what the walls cost each policy.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def g_before_change(records) -> float:
    """The mean over teams of each team's mean stepwise G before its first change."""
    out = []
    for r in records:
        end = len(r.stepwise_g) if r.change_time is None else max(r.change_time, 1)
        out.append(float(np.mean(r.stepwise_g[:end])))
    return float(np.mean(out))


def main(argv=None) -> int:
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "scripts"))
    from scenario_gallery import helps, row

    from rover_mj.mission.spec import run_experiment_spec
    from rover_mj.scenario import gallery, load_scenario, parse_scenario
    from rover_mj.scenario.merge import experiment_spec

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", metavar="NAME=OPEN_DIR,WORLD_DIR")
    ap.add_argument("--backend", choices=["kinematic", "physics"], default="kinematic")
    ap.add_argument("--teams", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--detector", help="the detector (default: the scenario's)")
    ap.add_argument("--update", help="the operator's update (default: the scenario's)")
    ap.add_argument("--without-walls", action="store_true",
                    help="take the arena's obstacles away (the POIs, starts and changes as "
                         "the file says)")
    args = ap.parse_args(argv)
    paths = {p.stem: p for p in gallery()}
    rows = []
    for item in args.runs:
        name, _, folders = item.partition("=")
        path = paths.get(name, Path(name))
        if not path.is_file() or not folders:
            print(f"{item}: expected NAME=OPEN_DIR,WORLD_DIR with NAME in {sorted(paths)} "
                  "or a scenario file", file=sys.stderr)
            return 2
        sc, name = load_scenario(path), path.stem
        if args.without_walls:
            data = tomllib.loads(path.read_text())
            data.get("arena", {}).pop("obstacles", None)
            sc, name = parse_scenario(data, str(path)), f"{path.stem} without walls"
        for k, entry in enumerate(folders.split(",")):
            label, _, folder = entry.rpartition(":")
            trained = label or ("open", "world")[min(k, 1)]
            params = {"scenario": sc, "backend": args.backend, "teams": args.teams,
                      "seed": args.seed}
            params.update({key: getattr(args, key) for key in ("detector", "update")
                           if getattr(args, key) is not None})
            spec = experiment_spec(params, policies=folder, workers=args.workers)
            t0 = time.perf_counter()
            result, summary = run_experiment_spec(spec)
            r = row(name, result, summary)
            r.update(trained=trained, policies=folder,
                     g_before_change=g_before_change(result.without_intro),
                     changed_share=r["changed"] / r["teams"],
                     seconds=round(time.perf_counter() - t0, 1))
            rows.append(r)
            print(json.dumps(r), flush=True)
    print("\n| scenario | trained in | backend | teams | G before the change | target seen | "
          "asked once / more / never | false alarms (teams) | on objective at end, with / "
          "without | introspection helps |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        pct = [("-" if v is None else f"{100 * v:.0f} %")
               for v in (r["on_objective_end"], r["on_objective_end_without"])]
        print(f"| {r['scenario']} | {r['trained']} | {r['backend']} | {r['teams']} | "
              f"{r['g_before_change']:.2f} | {100 * r['changed_share']:.0f} % | "
              f"{r['asked_once']} / {r['asked_more_than_once']} / {r['asked_never']} | "
              f"{r['false_alarms']} ({r['teams_with_false_alarms']}) | {pct[0]} / {pct[1]} | "
              f"{helps(r)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
