#!/usr/bin/env python
"""Training variants side by side: homing after the operator's update, the team's G on the
paper's 25-POI worlds, the experiment's statistics, training time.

    python scripts/training_variants.py --variants "paper;realign" --seeds 0,1

Variants are separated by ";"; each is a preset of ``rover-mj train``
(``rover_mj.learning.PRESETS``) or a preset with overrides, ``name=preset:key=value:...``
(values as JSON, e.g. ``h300=realign:homing_steps=300``). Trainings go to
runs/variants/<name>_s<seed> and are reused when present. For each: homing (networks
alone and test teams at 20, 40 and 60 m), the mean episode G of the test teams on new
25-POI worlds (100 steps), and the experiment (15 teams per seed) pooled over the seeds.
Prints a Markdown table and writes it with the figures as JSON into --out.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def parse_variant(text: str):
    from rover_mj.learning import PRESETS

    name, _, spec = text.partition("=")
    preset, *overrides = (spec or name).split(":")
    if preset not in PRESETS:
        raise SystemExit(f"unknown preset {preset!r} (have {sorted(PRESETS)})")
    changes = {}
    for item in overrides:
        key, _, value = item.partition("=")
        changes[key] = json.loads(value)
    if "world_pois" in changes:
        changes["world_pois"] = tuple(changes["world_pois"])
    return name, dataclasses.replace(PRESETS[preset], **changes)


def field_g(pops, domain, seed: int, n_worlds: int = 4) -> float:
    """Mean episode G of the test teams on new worlds of the paper's field (100 steps)."""
    from rover_mj.domain import global_reward
    from rover_mj.learning import rollout

    rng = np.random.default_rng(seed)
    members = np.repeat(pops.test_teams(rng, pops.pop_size), n_worlds, axis=0)
    field = dataclasses.replace(domain, n_pois=25)
    worlds = [field.random_world(rng) for _ in range(len(members))]
    traj = rollout(lambda s: pops.team_actions(members, s), worlds, 100, field)
    g = global_reward(traj, np.stack([w.poi_xy for w in worlds]),
                      np.stack([w.poi_value for w in worlds]), obs_radius=field.obs_radius,
                      delta_min=field.delta_min)
    return float(g.mean())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="paper;realign")
    ap.add_argument("--seeds", default="0")
    ap.add_argument("--backend", choices=["kinematic", "physics"], default="kinematic",
                    help="backend of the homing bench and the experiment")
    ap.add_argument("--out", default=str(ROOT / "renders" / "variants"))
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args()

    from rover_mj.io import write_json, write_text
    from rover_mj.learning import load_populations, save_training, train
    from rover_mj.mission.experiment import run_experiment, summarize
    from rover_mj.mission.homing import run_homing

    seeds = [int(s) for s in args.seeds.split(",")]
    results = []
    for text in args.variants.split(";"):
        name, config = parse_variant(text)
        homing, g, summaries, train_s = [], [], [], []
        for seed in seeds:
            d = ROOT / "runs" / "variants" / f"{name}_s{seed}"
            if not (d / "config.json").exists():
                t0 = time.perf_counter()
                save_training(train(config, seed), d, overwrite=True)
                train_s.append(time.perf_counter() - t0)
                print(f"{name} seed {seed}: trained in {train_s[-1]:.0f} s", flush=True)
            else:
                rec = json.loads((d / "config.json").read_text())
                train_s.append(rec.get("summary", {}).get("wall_s", float("nan")))
            pops = load_populations(d)
            domain = pops.domain_config()
            homing.append(run_homing(pops, backend=args.backend, distances=(20, 40, 60),
                                     trials=2, team_trials=2, seed=seed).summary())
            g.append(field_g(pops, domain, seed + 500))
            exp = run_experiment(pops, backend=args.backend, seed=1000 + seed,
                                 domain=dataclasses.replace(domain, n_pois=25),
                                 workers=args.workers)
            summaries.append(summarize(exp))
        row = {"variant": name, "config": config.to_dict(), "seeds": seeds,
               "train_s": float(np.nanmean(train_s)), "field_g": float(np.mean(g))}
        for i, dist in enumerate((20, 40, 60)):
            row[f"alone_{dist}"] = float(np.mean([h["rows"][i]["alone_reached"] for h in homing]))
            row[f"team_{dist}"] = float(np.mean([h["rows"][i]["team_reached"] for h in homing]))
        pooled = {k: sum(s[k] for s in summaries) for k in
                  ("teams", "asked_once", "asked_never", "asked_more_than_once",
                   "request_before_change", "target_seen")}
        pooled["teams_with_requests_before_change"] = pooled.pop("request_before_change")
        seen = max(pooled["target_seen"], 1)
        at_end = [s["seen_fraction_rovers_at_target_end"] for s in summaries]
        at_end_wo = [s["seen_fraction_rovers_at_target_end_without"] for s in summaries]
        w = [s["target_seen"] for s in summaries]
        row.update(pooled)
        row["at_end"] = float(np.average([a or 0 for a in at_end], weights=w)) if sum(w) else 0
        row["at_end_without"] = float(np.average([a or 0 for a in at_end_wo], weights=w)) \
            if sum(w) else 0
        row["asked_once_of_seen"] = pooled["asked_once"] / seen
        results.append(row)
        print(json.dumps({k: v for k, v in row.items() if k != "config"}), flush=True)

    head = ("| variant | alone 20/40/60 m | team 20/40/60 m | G (25 POIs) | teams | seen | "
            "asked once | never | more | before change | at target end with / without | "
            "train s |")
    lines = [head, "|" + " --- |" * 12]
    for r in results:
        lines.append(
            f"| {r['variant']} | {100 * r['alone_20']:.0f} / {100 * r['alone_40']:.0f} / "
            f"{100 * r['alone_60']:.0f} % | {100 * r['team_20']:.0f} / {100 * r['team_40']:.0f}"
            f" / {100 * r['team_60']:.0f} % | {r['field_g']:.1f} | {r['teams']} | "
            f"{r['target_seen']} | {r['asked_once']} | {r['asked_never']} | "
            f"{r['asked_more_than_once']} | {r['teams_with_requests_before_change']} | "
            f"{100 * r['at_end']:.0f} / {100 * r['at_end_without']:.0f} % | "
            f"{r['train_s']:.0f} |")
    table = "\n".join(lines)
    print(table)
    out = Path(args.out)
    write_text(out / f"variants_{args.backend}.md", table + "\n")
    write_json(out / f"variants_{args.backend}.json", results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
