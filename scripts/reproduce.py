#!/usr/bin/env python
"""The main job: train if needed, run the paper's experiment with and without introspection
on physics, and write MP4s and figures into renders/.

Run through ``bash scripts/main.sh`` (which sets up .venv first). Options:
  --policies DIR   trained policies (default runs/train; trained there unless it loads)
  --seed S         seed of the experiment and the renders (default 0)
  --quick          short missions (200 s) for a smoke run
"""

from __future__ import annotations

import argparse
import subprocess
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
    if why is not None:
        print(f"== training the rover policies into {policies}, default preset ({why})",
              flush=True)
        if cli(["train", "--out", str(policies), "--overwrite"]) != 0:
            return 1
    else:
        print(f"== using the trained policies in {policies}")
    print("== the paper's experiment: 15 teams on physics, with and without introspection",
          flush=True)
    if cli(["experiment", "--policies", str(policies), "--out", str(ROOT / "renders" /
            "experiment"), "--backend", "physics", "--seed", str(args.seed), "--overwrite",
            *duration]) != 0:
        return 1
    print("== videos and figures of one team", flush=True)
    rc = subprocess.call([sys.executable, str(ROOT / "scripts" / "render_missions.py"),
                          "--policies", str(policies), "--seed", str(args.seed), *duration])
    if rc != 0:
        return rc
    print(f"== done in {time.perf_counter() - t0:.0f} s; see {ROOT / 'renders'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
