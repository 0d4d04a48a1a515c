#!/usr/bin/env python
"""The main job: train if needed, run the paper's experiment with and without introspection
on physics, and write MP4s and figures into renders/.

The experiment and the videos (``scripts/render_missions.py``, whose arms render in
processes of their own) run at the same time; the time of each stage is printed at the
end. Run through ``bash scripts/main.sh`` (which sets up .venv first). Options:
  --policies DIR   trained policies (default runs/train; trained there unless it loads)
  --seed S         seed of the experiment and the renders (default 0)
  --quick          short missions (200 s) for a smoke run
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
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
        print(f"== training the rover policies into {policies}, default preset ({why})",
              flush=True)
        if cli(["train", "--out", str(policies), "--overwrite"]) != 0:
            return 1
    else:
        print(f"== using the trained policies in {policies}")
    stages = {"train": time.perf_counter() - t0}
    # The experiment in one process, the videos in others (their own workers), at once;
    # the experiment's report is printed when it is done, so the two do not interleave.
    print("== at the same time: the paper's experiment (15 teams on physics, with and "
          "without introspection) and the videos and figures of one team", flush=True)
    t1 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as log:
        procs = {
            "experiment": subprocess.Popen(
                [sys.executable, "-m", "rover_mj.cli", "experiment", "--policies",
                 str(policies), "--out", str(ROOT / "renders" / "experiment"), "--backend",
                 "physics", "--seed", str(args.seed), "--overwrite", *duration],
                stdout=log, stderr=subprocess.STDOUT, text=True),
            "videos and figures": subprocess.Popen(
                [sys.executable, str(ROOT / "scripts" / "render_missions.py"), "--policies",
                 str(policies), "--seed", str(args.seed), *duration]),
        }
        try:
            while len(stages) < 1 + len(procs):  # each stage's own end
                for name, proc in procs.items():
                    if name not in stages and proc.poll() is not None:
                        stages[name] = time.perf_counter() - t1
                time.sleep(0.2)
        except BaseException:
            for proc in procs.values():
                proc.kill()
            raise
        log.seek(0)
        print("== the paper's experiment", flush=True)
        print(log.read(), end="", flush=True)
    for name, proc in procs.items():
        if proc.returncode != 0:
            print(f"== {name} failed (exit status {proc.returncode})", file=sys.stderr)
            return proc.returncode
    total = time.perf_counter() - t0
    print("== stage times (wall seconds; the experiment and the videos ran side by side):")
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
