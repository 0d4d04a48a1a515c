#!/usr/bin/env python
"""The scenario gallery: each scenario's experiment (15 teams, with and without
introspection) and a video of one of its teams, and the gallery's table.

For every scenario of ``assets/scenarios`` (or those named), runs its experiment on
``--backend`` (physics by default) with the scenario's policies (its ``policies.folder``;
``--policies`` for scenarios that name none, such as paper.toml), then films the team that
asked for help first (the experiment's figure team) from its recorded missions: the
arena from above, with introspection on the left and without on the right, into
``renders/scenarios/NAME.mp4``, and its last frame into ``docs/scenarios/NAME.png``.
Prints the table and writes it to ``renders/scenarios/table.md`` and ``table.json``:

  asked once / more than once / never  of the teams
  median delay                         from the first change to the first request
                                       (teams that asked after it)
  false alarms                         requests before the change (teams with any)
  on objective at end                  the share of rovers observing a POI that counts
                                       under the new objective at the end, with / without
                                       introspection (teams whose mission changed)
  post-change G-hat                    each changed mission's mean stepwise G-hat from
                                       the change on, with / without introspection /
                                       the oracle's (--oracle-epochs), and with's share
                                       of the oracle's
  replan                               the median seconds of the operator's replans
  introspection helps                  yes where that share is 10 points higher with it

``--table FILE.json`` (FILE the table.json of runs, one or more) prints the table of rows
already run, running nothing; ``--shrink FILE.png`` rewrites stills with a 128-colour
palette (what a run does to its own).

Usage: python scripts/scenario_gallery.py [NAME ...] [--policies runs/scenarios/five]
       [--backend physics] [--teams 15] [--workers 2] [--thresholds paper|derived]
       [--no-videos] [--speedup 40] [--update replan] [--detector surprise]
       [--replan-epochs 100] [--oracle-epochs 1000]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="scenario names (default: the whole gallery)")
    ap.add_argument("--policies", default=str(ROOT / "runs" / "scenarios" / "five"),
                    help="policies of the scenarios whose file names none")
    ap.add_argument("--backend", choices=["physics", "kinematic"], default="physics")
    ap.add_argument("--teams", type=int, default=15)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--thresholds", choices=["paper", "derived"], default=None,
                    help="the window and thresholds (default: the scenario's, else derived "
                         "where it is not the paper's domain)")
    for flag, what in (("--update", "the operator's update"), ("--detector", "the detector"),
                       ("--team-rule", "the team rule (adjust: the team adjusts itself "
                        "first, and a third arm asks at once)"),
                       ("--replan-epochs", "the epochs of each replan"),
                       ("--oracle-epochs", "the oracle arm's budget (0: none)")):
        number = flag.endswith("-epochs")
        ap.add_argument(flag, default=None, type=int if number else str,
                        help=f"{what} (default: the scenario's)")
    ap.add_argument("--out", default=str(ROOT / "renders" / "scenarios"))
    ap.add_argument("--stills", default=str(ROOT / "docs" / "scenarios"))
    ap.add_argument("--no-videos", action="store_true")
    ap.add_argument("--speedup", type=float, default=40.0,
                    help="mission seconds per video second")
    ap.add_argument("--table", nargs="+", metavar="FILE.json",
                    help="print the table of these table.json files' rows and stop")
    ap.add_argument("--shrink", nargs="+", metavar="FILE.png",
                    help="rewrite these stills with a 128-colour palette and stop")
    return ap.parse_args(argv)


def row(name: str, result, summary) -> dict:
    """The gallery table's row of one scenario's experiment."""
    with_intro, without = result.with_intro, result.without_intro
    n = np.array([len(r.requests) for r in with_intro])
    changed = [k for k, r in enumerate(with_intro) if r.change_time is not None]
    delays = [r.summary()["first_request_delay"] for r in with_intro]
    delays = [d for d in delays if d is not None]
    false = [sum(t < r.change_time for t in r.requests) if r.change_time is not None
             else len(r.requests) for r in with_intro]

    def share(records):
        ends = [records[k].on_objective[-1] for k in changed]
        return float(np.mean(np.concatenate(ends))) if ends else None

    return {"scenario": name, "backend": result.backend, "teams": len(with_intro),
            "changed": len(changed), "asked_once": int((n == 1).sum()),
            "asked_more_than_once": int((n > 1).sum()), "asked_never": int((n == 0).sum()),
            "median_delay": float(np.median(delays)) if delays else None,
            "false_alarms": int(sum(false)),
            "teams_with_false_alarms": int(sum(f > 0 for f in false)),
            "on_objective_end": share(with_intro), "on_objective_end_without": share(without),
            "changed_asked": int(sum(n[k] > 0 for k in changed)),
            "changed_asked_more": int(sum(n[k] > 1 for k in changed)),
            "update": summary["mission"]["update"],
            "detector": summary["mission"]["detector"]["kind"],
            **{k: summary[f"changed_{k}"] for k in (
                "post_change_g_hat", "post_change_g_hat_without", "post_change_g_hat_oracle",
                "fraction_rovers_on_objective_end_oracle")},
            "replan_seconds_median": summary["replan_seconds_median"],
            "arms": summary["arms"],
            "thresholds": {k: summary["mission"]["introspection_config"][k]
                           for k in ("thresholds", "window", "low_threshold",
                                     "high_threshold")},
            "seconds": round(result.seconds, 1)}


def shrink_png(path) -> None:
    """Rewrites the PNG ``path`` with a 128-colour palette (a still of the docs: about a
    seventh of the size), atomically."""
    import io

    from PIL import Image

    from rover_mj.io import atomic_open

    with Image.open(path) as im:
        q = im.convert("RGB").quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    buf = io.BytesIO()
    q.save(buf, format="PNG", optimize=True)
    with atomic_open(path, "wb") as f:
        f.write(buf.getvalue())


def helps(r: dict) -> str:
    """"yes" where introspection raises the share of rovers on the new objective at the
    end by 10 points or more, "no" otherwise (docs/scenarios.md says why)."""
    a, b = r["on_objective_end"], r["on_objective_end_without"]
    if a is None or b is None:
        return "-"
    return "yes" if a - b >= 0.1 else "no"


def markdown(rows: list[dict]) -> str:
    def f(v, pct=False):
        if v is None:
            return "-"
        return f"{100 * v:.0f} %" if pct else (f"{v:g}" if isinstance(v, float) else str(v))

    def g(v):
        return "-" if v is None else f"{v:.2f}"

    lines = ["| scenario | backend | update, detector | teams (changed) | asked once / more "
             "/ never | median delay (s) | false alarms (teams) | post-change G-hat, with / "
             "without / oracle | with, of the oracle's | on objective at end, with / without "
             "/ oracle | replan (s, median) | introspection helps |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        post, oracle = r.get("post_change_g_hat"), r.get("post_change_g_hat_oracle")
        share = f"{100 * post / oracle:.0f} %" if post is not None and oracle else "-"
        lines.append(
            f"| {r['scenario']} | {r['backend']} | {r.get('update', 'mask')}, "
            f"{r.get('detector', 'pomdp')} | {r['teams']} ({r['changed']}) | "
            f"{r['asked_once']} / {r['asked_more_than_once']} / {r['asked_never']} | "
            f"{f(r['median_delay'])} | {r['false_alarms']} ({r['teams_with_false_alarms']}) | "
            f"{g(post)} / {g(r.get('post_change_g_hat_without'))} / {g(oracle)} | {share} | "
            f"{f(r['on_objective_end'], True)} / {f(r['on_objective_end_without'], True)} / "
            f"{f(r.get('fraction_rovers_on_objective_end_oracle'), True)} | "
            f"{g(r.get('replan_seconds_median'))} | {helps(r)} |")
    arms = [r for r in rows if "ask_at_once" in r.get("arms", {})]
    if arms:
        lines += ["", "| scenario | backend | arm | human requests per changed team | "
                  "requests before the change | own adjustments per changed team | median "
                  "delay to realigned networks (s) | post-change G-hat | of ask at once's | "
                  "of the oracle's |", "|---|---|---|---|---|---|---|---|---|---|"]
        for r in arms:
            a = r["arms"]
            ask, oracle = a["ask_at_once"]["post_change_g_hat"], \
                a.get("oracle", {}).get("post_change_g_hat")
            for name, label in (("without", "without introspection"),
                                ("ask_at_once", "ask at once"), ("with", "adjust, then ask")):
                x = a[name]
                post = x["post_change_g_hat"]

                def pct(ref, post=post):
                    return "-" if not ref or post is None else f"{100 * post / ref:.0f} %"

                lines.append(
                    f"| {r['scenario']} | {r['backend']} | {label} | "
                    f"{x['requests_per_changed_team']:.2f} | {x['requests_before_change']} | "
                    f"{x['adjustments_per_changed_team']:.2f} | "
                    f"{f(x['median_delay_to_realignment'])} | {g(post)} | {pct(ask)} | "
                    f"{pct(oracle)} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    sys.path.insert(0, str(ROOT))
    from rover_mj.io import write_text
    from rover_mj.mission.spec import run_experiment_spec
    from rover_mj.render.video import render_comparison
    from rover_mj.scenario import gallery, load_scenario
    from rover_mj.scenario.merge import experiment_spec

    args = parse_args(argv)
    if args.shrink:
        for path in args.shrink:
            shrink_png(path)
        return 0
    if args.table:
        rows = [r for f in args.table for r in json.loads(Path(f).read_text())]
        print(markdown(rows))
        return 0
    paths = {p.stem: p for p in gallery()}
    names = args.names or list(paths)
    unknown = [n for n in names if n not in paths]
    if unknown:
        print(f"unknown scenario(s) {unknown}; the gallery has {sorted(paths)}",
              file=sys.stderr)
        return 2
    out, stills = Path(args.out), Path(args.stills)
    out.mkdir(parents=True, exist_ok=True)
    stills.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in names:
        sc = load_scenario(paths[name])
        backend = args.backend
        if backend == "kinematic" and sc.arena.terrain:
            print(f"{name}: terrain is not modelled on the twin: run on physics")
            backend = "physics"
        policies = None if sc.policies.folder is not None else args.policies
        params = {"scenario": sc, "backend": backend, "teams": args.teams, "seed": args.seed}
        for key in ("thresholds", "update", "detector", "team_rule", "replan_epochs",
                    "oracle_epochs"):
            if getattr(args, key) is not None:
                params[key] = getattr(args, key)
        spec = experiment_spec(params, policies=policies, workers=args.workers)
        t0 = time.perf_counter()
        result, summary = run_experiment_spec(spec)
        r = row(name, result, summary)
        rows.append(r)
        print(json.dumps(r), flush=True)
        if not args.no_videos:
            k = summary["figure_team"]
            setting = sc.setting()
            render_comparison(
                result.with_intro[k], result.without_intro[k],
                side_by_side=out / f"{name}.mp4", stills={"side_by_side": stills / f"{name}.png"},
                width=480, height=360, speedup=args.speedup, fps=16.0, end_hold=1.0,
                obstacles=setting.obstacles, terrain=sc.arena.terrain, workers=args.workers)
            shrink_png(stills / f"{name}.png")
            r["video_team"] = k
        r["wall_s"] = round(time.perf_counter() - t0, 1)
        write_text(out / "table.json", json.dumps(rows, indent=1) + "\n")
        write_text(out / "table.md", markdown(rows))
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
