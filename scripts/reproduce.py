#!/usr/bin/env python
"""The main job: train if needed, run the paper's experiment with and without introspection
on physics, and write MP4s and figures into renders/.

The experiment runs first (its teams on both cores) and keeps its missions; the videos
(``scripts/render_missions.py``, each arm in a process of its own) film one of its teams
from them. The time of each stage is printed at the end. Run through
``bash scripts/main.sh`` (which sets up .venv first). Options:
  --policies DIR   trained policies (default runs/train; trained there unless it loads)
  --seed S         seed of the experiment and the renders (default 0)
  --quick          short missions (200 s) for a smoke run
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policies", default=str(ROOT / "runs" / "train"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()

    from rover_mj.cli import main as cli

    t0 = time.perf_counter()
    policies = Path(args.policies)
    duration = ["--duration", "200"] if args.quick else []
    from rover_mj.learning import load_populations

    try:
        load_populations(policies)
        why = None
    except (FileNotFoundError, ValueError) as exc:  # missing, interrupted or an older format
        why = str(exc)
    trained = why is not None
    if trained:
        print(f"== training the rover policies into {policies}, default preset ({why}); a "
              "first run compiles the kernels first", flush=True)
        if cli(["train", "--out", str(policies), "--overwrite"]) != 0:
            return 1
    else:
        print(f"== using the trained policies in {policies}")
    stages = {"train": time.perf_counter() - t0}
    # The experiment on both cores (its workers), then the videos of one of its teams from
    # its own recorded missions (nothing is run twice), each arm in a process of its own.
    experiment = ROOT / "renders" / "experiment"
    print("== the paper's experiment: 15 teams on physics, with and without introspection",
          flush=True)
    t1 = time.perf_counter()
    if cli(["experiment", "--policies", str(policies), "--out", str(experiment), "--backend",
            "physics", "--seed", str(args.seed), "--overwrite", "--save-records",
            *duration]) != 0:
        return 1
    stages["experiment"] = time.perf_counter() - t1
    print("== the videos and figures of one team of it", flush=True)
    t1 = time.perf_counter()
    sys.path.insert(0, str(ROOT / "scripts"))
    import render_missions

    render_missions.main(["--records", str(experiment / "records.npz"),
                          "--out", str(ROOT / "renders")])
    stages["videos and figures"] = time.perf_counter() - t1
    total = time.perf_counter() - t0
    print("== stage times (wall seconds):")
    print(f"  {'train' + ('' if trained else ' (policies found)'):44s} {stages['train']:6.1f}")
    print(f"  {'experiment (15 teams x 2 arms, physics)':44s} {stages['experiment']:6.1f}")
    print(f"  {'videos and figures, of which:':44s} {stages['videos and figures']:6.1f}")
    timings = ROOT / "renders" / "timings.json"
    if timings.exists():
        for name, sec in json.loads(timings.read_text()).items():
            if name != "total":
                print(f"    {name:42s} {sec:6.1f}")
    print(f"  {'total':44s} {total:6.1f}")
    print(f"== done in {total:.0f} s; see {ROOT / 'renders'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
