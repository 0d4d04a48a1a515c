#!/usr/bin/env python
"""Introspection on coupled missions: the paper's experiment with teams trained at coupling
k, where the target needs k rovers within r_POI at once, for several operator updates.

Teams come from the training folders given (``rover-mj train --coupling K``, e.g. the
D++ runs of scripts/coupling_curves.py); the coupling is the folders' domain's. Each
folder gives experiments of ``pop_size`` teams (sampled without replacement, each in a new
world), seed after seed, round robin over the folders, until ``--teams`` teams ran; both
arms (with and without introspection) of a team share its world. For each update prints,
and writes into ``--json``:

- the teams that saw the target (first sight: one rover within r_POI);
- asked once / more than once / never, requests before the change, and the median delay
  from the first sight to the first request (teams that saw the target and asked);
- the teams whose target was observed by k rovers at once after the operator's update
  (with introspection), and after the first sight without introspection (no update);
- the most rovers within r_POI of the target at once after the first sight, the team
  mean, in both arms.

Usage: python scripts/coupling_missions.py FOLDER... [--teams 100] [--backend kinematic]
[--duration 1000] [--updates mask,target_and_team,replan] [--thresholds paper|derived]
[--detector pomdp|surprise] [--team-rule any|adjust] [--oracle-epochs N] [--workers 2]
[--json FILE]

``--team-rule adjust`` runs a third arm, asking at once, beside the team that adjusts
itself first (:mod:`rover_mj.mission.adjust`), and reports both arms' human requests,
own adjustments and post-change G-hat over the teams that saw the target;
``--oracle-epochs N`` an oracle arm (networks trained for the target with N epochs at
coupling k from the team's poses at the change, acting from the change,
:mod:`rover_mj.mission.replan`), whose post-change G-hat is reported beside them.

``--thresholds derived`` (the default: coupled missions are not the paper's) reads each
folder's window and thresholds off 100 missions of its own without introspection
(:func:`rover_mj.mission.calibration.derived_thresholds`, calibration seed 0, cached in
the folder); ``paper`` keeps the paper's 10 s, 0.01 and 0.3.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def team_rows(result, k: int) -> list[dict]:
    """One row per team of an ExperimentResult: the figures above."""
    rows = []
    asks = result.ask_at_once or [None] * len(result.with_intro)
    oracles = result.oracle or [None] * len(result.with_intro)
    for a, b, ask, oracle in zip(result.with_intro, result.without_intro, asks, oracles,
                                 strict=True):
        s = a.summary()

        def most_together(rec):
            if rec.change_time is None:
                return 0
            near = rec.target_distance[rec.change_time:] <= rec.obs_radius
            return int(near.sum(axis=1).max())

        rows.append({
            "target_seen": a.change_time is not None,
            "n_requests": s["n_requests"],
            "requests_before_change": s["requests_before_change"],
            "delay": s["first_request_delay"],
            "updated": a.update_time is not None,
            "coupled_after_update": a.update_time is not None
            and a.target_observed_by(k, a.update_time),
            "coupled_after_change_without": b.change_time is not None
            and b.target_observed_by(k, b.change_time),
            "most_together": most_together(a),
            "most_together_without": most_together(b),
            "post_change_g_hat": s["mean_g_hat_after_change"],
            "post_change_g_hat_without": b.summary()["mean_g_hat_after_change"],
            "replan_seconds": list(a.replan_seconds),
            "adjustments": len(a.adjust_times),
            **({} if ask is None else {
                "n_requests_ask": len(ask.requests),
                "post_change_g_hat_ask": ask.summary()["mean_g_hat_after_change"]}),
            **({} if oracle is None else {
                "post_change_g_hat_oracle": oracle.summary()["mean_g_hat_after_change"]}),
        })
    return rows


def summary(rows: list[dict]) -> dict:
    n = len(rows)
    req = np.array([r["n_requests"] for r in rows])
    delays = [r["delay"] for r in rows if r["target_seen"] and r["delay"] is not None]
    return {
        "teams": n,
        "target_seen": sum(r["target_seen"] for r in rows),
        "asked_once": int((req == 1).sum()),
        "asked_more": int((req > 1).sum()),
        "asked_never": int((req == 0).sum()),
        "requests_before_change": int(sum(r["requests_before_change"] for r in rows)),
        "teams_asked_before_change": sum(r["requests_before_change"] > 0 for r in rows),
        "seen_asked": sum(r["target_seen"] and r["n_requests"] > 0 for r in rows),
        "seen_asked_more": sum(r["target_seen"] and r["n_requests"] > 1 for r in rows),
        "median_delay": float(np.median(delays)) if delays else None,
        "updated": sum(r["updated"] for r in rows),
        "coupled_after_update": sum(r["coupled_after_update"] for r in rows),
        "coupled_after_change_without": sum(r["coupled_after_change_without"] for r in rows),
        "mean_most_together": float(np.mean([r["most_together"] for r in rows])),
        "mean_most_together_without": float(np.mean([r["most_together_without"]
                                                     for r in rows])),
        **{k: float(np.mean([r[k] for r in rows if r["target_seen"]]))
           if any(r["target_seen"] for r in rows) else None
           for k in ("post_change_g_hat", "post_change_g_hat_without")},
        "replan_seconds_median": float(np.median(sec)) if (
            sec := [x for r in rows for x in r["replan_seconds"]]) else None,
        **_arms(rows),
    }


def _arms(rows: list[dict]) -> dict:
    """Per team that saw the target: human requests and own adjustments of the team rule's
    arm, and, where it ran, of the arm that asks at once; their post-change G-hat."""
    seen = [r for r in rows if r["target_seen"]]
    names = {"n_requests": "requests_per_seen_team", "adjustments": "adjustments_per_seen_team",
             "n_requests_ask": "requests_per_seen_team_ask",
             "post_change_g_hat_ask": "post_change_g_hat_ask",
             "post_change_g_hat_oracle": "post_change_g_hat_oracle"}
    return {name: float(np.mean([r[key] for r in seen]))
            for key, name in names.items() if seen and key in seen[0]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--teams", type=int, default=100)
    ap.add_argument("--backend", default="kinematic", choices=["kinematic", "physics"])
    ap.add_argument("--duration", type=int, default=1000)
    ap.add_argument("--updates", default="mask,target_and_team")
    ap.add_argument("--thresholds", default="derived", choices=["paper", "derived"])
    ap.add_argument("--detector", default="pomdp",
                    help="the detector (surprise: the team's own prediction)")
    ap.add_argument("--team-rule", default="any",
                    help="the team's rule for asking (adjust: it adjusts itself first, and "
                         "a third arm asks at once)")
    ap.add_argument("--oracle-epochs", type=int, default=0,
                    help="the oracle arm's budget (0: none)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()

    from rover_mj.io import write_json
    from rover_mj.learning import load_policies
    from rover_mj.mission import MissionConfig
    from rover_mj.mission.calibration import derived_thresholds
    from rover_mj.mission.detectors import DetectorConfig
    from rover_mj.mission.experiment import run_experiment
    from rover_mj.mission.introspection import IntrospectionConfig

    loaded = [(f, *load_policies(f)) for f in sorted(args.folders)]
    couplings = {d.coupling for _, _, d in loaded}
    if len(couplings) != 1:
        raise SystemExit(f"the folders must share one coupling, got {sorted(couplings)}")
    (k,) = couplings
    out = {"coupling": k, "backend": args.backend, "duration": args.duration,
           "thresholds": args.thresholds, "team_rule": args.team_rule,
           "folders": [f for f, _, _ in loaded], "updates": {}}
    print(f"coupling {k}, {args.backend}, {args.duration} s missions, {args.teams} teams from "
          f"{len(loaded)} training folders", flush=True)
    for update in args.updates.split(","):
        config = MissionConfig(duration=args.duration, update=update,
                               oracle_epochs=args.oracle_epochs,
                               detector=DetectorConfig(kind=args.detector),
                               introspection_config=IntrospectionConfig(
                                   thresholds=args.thresholds, team_rule=args.team_rule))
        configs = [derived_thresholds(config.for_domain(domain), folder, pops, domain, 0)
                   for folder, pops, domain in loaded]
        for (folder, _, _), c in zip(loaded, configs, strict=True):
            i = c.introspection_config
            print(f"  {folder}: window {i.window}, low {i.low_threshold:.4g}, high "
                  f"{i.high_threshold:.4g} ({i.thresholds})", flush=True)
        rows, done, seed, t0 = [], 0, 0, time.perf_counter()
        while done < args.teams:
            for (_, pops, domain), config in zip(loaded, configs, strict=True):
                n = min(pops.pop_size, args.teams - done)
                if n <= 0:
                    break
                result = run_experiment(pops, n_teams=n, backend=args.backend, seed=seed,
                                        config=config, domain=domain, workers=args.workers)
                rows += team_rows(result, k)
                done += n
            seed += 1
        s = summary(rows)
        s["seconds"] = time.perf_counter() - t0
        out["updates"][update] = s
        out.setdefault("teams", {})[update] = rows
        print(f"  {update}: {s}", flush=True)
    print("\n| update | teams | target seen | asked once / more / never | requests before "
          "change | teams asked before change | of the teams that saw it, asked / more than "
          "once | median delay (s) | updated | k at the target after the update (with) | "
          "k at the target after first sight (without) | most at the target at once, "
          "with / without | post-change G-hat, with / without |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for update, s in out["updates"].items():
        med = "-" if s["median_delay"] is None else f"{s['median_delay']:g}"
        print(f"| {update} | {s['teams']} | {s['target_seen']} | {s['asked_once']} / "
              f"{s['asked_more']} / {s['asked_never']} | {s['requests_before_change']} | "
              f"{s['teams_asked_before_change']} | {s['seen_asked']} / {s['seen_asked_more']} "
              f"| {med} "
              f"| {s['updated']} | {s['coupled_after_update']} | "
              f"{s['coupled_after_change_without']} | {s['mean_most_together']:.2f} / "
              f"{s['mean_most_together_without']:.2f} | {s['post_change_g_hat']:.3f} / "
              f"{s['post_change_g_hat_without']:.3f} |")
    if args.team_rule == "adjust" or args.oracle_epochs:
        print("\n| update | human requests per team that saw the target: with / ask at once "
              "| own adjustments | post-change G-hat: with / ask at once / without / oracle |")
        print("|---|---|---|---|")

        def cell(s, key, f):
            return "-" if s.get(key) is None else format(s[key], f)

        for update, s in out["updates"].items():
            print(f"| {update} | {cell(s, 'requests_per_seen_team', '.2f')} / "
                  f"{cell(s, 'requests_per_seen_team_ask', '.2f')} | "
                  f"{cell(s, 'adjustments_per_seen_team', '.2f')} | "
                  f"{cell(s, 'post_change_g_hat', '.3f')} / "
                  f"{cell(s, 'post_change_g_hat_ask', '.3f')} / "
                  f"{cell(s, 'post_change_g_hat_without', '.3f')} / "
                  f"{cell(s, 'post_change_g_hat_oracle', '.3f')} |")
    if args.json:
        write_json(Path(args.json), out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
