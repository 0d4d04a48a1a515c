#!/usr/bin/env python
"""The paper's statistics over many teams, with intervals: several training seeds, each
giving 15 test teams in new worlds, both arms.

    python scripts/experiment_stats.py --train-seeds 7 --backend kinematic
    python scripts/experiment_stats.py --train-seeds 7 --backend physics --out renders/stats
    python scripts/experiment_stats.py --preset paper --backend kinematic
    python scripts/experiment_stats.py --update policy --backend kinematic

Trains into runs/train_<preset>_seed<k> where no training exists (``rover-mj train
--preset``; with ``--update policy`` also the operator's networks, preset ``target``), runs
``rover_mj.mission.experiment.run_experiment`` for each, and prints (and writes as JSON)
the pooled statistics with 95 % intervals: Wilson intervals for proportions, a bootstrap
interval for the median number of requests.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float, float]:
    """Returns (proportion, low, high): the Wilson score interval of k successes in n."""
    if n == 0:
        return (float("nan"),) * 3
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return p, max(0.0, centre - half), min(1.0, centre + half)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train-seeds", type=int, default=7)
    ap.add_argument("--backend", choices=["kinematic", "physics"], default="kinematic")
    ap.add_argument("--out", default=str(ROOT / "renders" / "stats"))
    ap.add_argument("--seed", type=int, default=1000, help="world seed of the first run")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--preset", default="realign", help="training preset of the teams")
    ap.add_argument("--update", choices=["mask", "policy"], default="mask",
                    help="what the operator sends")
    args = ap.parse_args()

    from rover_mj.cli import main as cli
    from rover_mj.io import write_json
    from rover_mj.learning import load_populations
    from rover_mj.mission import MissionConfig
    from rover_mj.mission.experiment import run_experiment, team_table

    def trained(preset: str, k: int):
        d = ROOT / "runs" / f"train_{preset}_seed{k}"
        if not (d / "config.json").exists():
            print(f"== training seed {k}, preset {preset}, into {d}", flush=True)
            if cli(["train", "--out", str(d), "--preset", preset, "--seed", str(k),
                    "--overwrite"]) != 0:
                raise SystemExit(1)
        return load_populations(d)

    rows = []
    for k in range(args.train_seeds):
        pops = trained(args.preset, k)
        update = trained("target", k) if args.update == "policy" else None
        result = run_experiment(pops, backend=args.backend, seed=args.seed + k,
                                domain=pops.domain_config(), workers=args.workers,
                                config=MissionConfig(update=args.update),
                                update_populations=update)
        part = team_table(result)
        for r in part:
            r["train_seed"] = k
        rows += part
        n1 = sum(r["n_requests"] == 1 for r in part)
        print(f"training seed {k}: {len(part)} teams, {n1} asked once, "
              f"{sum(r['n_requests'] == 0 for r in part)} never, "
              f"{result.seconds:.0f} s", flush=True)

    n = len(rows)
    seen = [r for r in rows if r["target_seen"]]
    req = np.array([r["n_requests"] for r in rows])
    seen_req = np.array([r["n_requests"] for r in seen])
    rng = np.random.default_rng(0)
    boot = [np.median(rng.choice(seen_req, size=len(seen_req))) for _ in range(2000)]
    n_rovers = len(rows[0]["members"].split())

    def prop(name, k, m):
        p, lo, hi = wilson(int(k), int(m))
        print(f"  {name:52s} {int(k):4d} / {int(m):<4d} {100 * p:5.1f} %  [{100 * lo:.1f}, "
              f"{100 * hi:.1f}]")
        return {"k": int(k), "n": int(m), "p": p, "ci95": [lo, hi]}

    print(f"{n} teams on {args.backend} ({args.train_seeds} training seeds x 15 teams, preset "
          f"{args.preset}, update {args.update})")
    stats = {
        "teams": n,
        "backend": args.backend,
        "preset": args.preset,
        "update": args.update,
        "asked_once": prop("asked exactly once (paper 9/15 = 60 %)", (req == 1).sum(), n),
        "asked_never": prop("never asked (paper 5/15 = 33 %)", (req == 0).sum(), n),
        "never_target_unseen": prop("never asked, target never seen",
                                    sum(r["n_requests"] == 0 and not r["target_seen"]
                                        for r in rows), n),
        "asked_more": prop("asked more than once (paper 1/15 = 7 %)", (req > 1).sum(), n),
        "no_request_before_change": prop("no request before the change (paper 15/15)",
                                         sum(r["requests_before_change"] == 0 for r in rows),
                                         n),
        "target_seen": prop("saw the target (paper 10/15)", len(seen), n),
        "seen_asked_once": prop("of those: asked exactly once", (seen_req == 1).sum(),
                                len(seen)),
        "seen_asked_more": prop("of those: asked more than once", (seen_req > 1).sum(),
                                len(seen)),
        "seen_ask_within_30": prop("of those: asked within 30 s of the change",
                                   sum(r["first_request_delay"] is not None
                                       and r["first_request_delay"] <= 30 for r in seen),
                                   len(seen)),
        "seen_rovers_at_target_end": prop(
            "of their rovers: at the target at the end, with introspection",
            sum(r["rovers_at_target_end"] for r in seen), n_rovers * len(seen)),
        "seen_rovers_at_target_end_without": prop(
            "of their rovers: at the target at the end, without",
            sum(r["rovers_at_target_end_without"] for r in seen), n_rovers * len(seen)),
        "seen_rovers_reached": prop("of their rovers: reached the target, with",
                                    sum(r["rovers_reached"] for r in seen),
                                    n_rovers * len(seen)),
        "seen_rovers_reached_without": prop("of their rovers: reached the target, without",
                                            sum(r["rovers_reached_without"] for r in seen),
                                            n_rovers * len(seen)),
        "seen_converged": prop("teams converged on the target, with",
                               sum(r["converged"] for r in seen), len(seen)),
        "seen_converged_without": prop("teams converged on the target, without",
                                       sum(r["converged_without"] for r in seen), len(seen)),
        "seen_median_requests": {"median": float(np.median(seen_req)),
                                 "ci95": [float(np.percentile(boot, 2.5)),
                                          float(np.percentile(boot, 97.5))]},
        "seen_median_first_request_delay": float(np.median(
            [r["first_request_delay"] for r in seen if r["first_request_delay"] is not None])),
    }
    s = stats["seen_median_requests"]
    print(f"  median requests of teams that saw the target: {s['median']:g} "
          f"[{s['ci95'][0]:g}, {s['ci95'][1]:g}]; median delay from the change to the first "
          f"request {stats['seen_median_first_request_delay']:g} s")
    out = Path(args.out)
    name = f"stats_{args.preset}_{args.update}_{args.backend}.json"
    write_json(out / name, {"stats": stats, "teams": rows})
    print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
