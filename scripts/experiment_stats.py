#!/usr/bin/env python
"""The paper's statistics over many teams, with intervals: a thin call of ``rover-mj sweep``
over training seeds (each giving 15 test teams in new worlds, both arms).

    python scripts/experiment_stats.py --train-seeds 7 --backend kinematic
    python scripts/experiment_stats.py --train-seeds 7 --backend physics
    python scripts/experiment_stats.py --preset paper --backend kinematic
    python scripts/experiment_stats.py --update policy --backend kinematic

Runs ``rover-mj sweep --train-seeds 0,...,N-1`` into
renders/stats/<preset>_<update>_<backend> (trainings under its trainings/, resumable);
cells.csv and summary.json there hold the statistics with 95 % Wilson intervals.
Every training seed's teams meet the worlds of the one ``--seed``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train-seeds", type=int, default=7)
    ap.add_argument("--backend", choices=["kinematic", "physics"], default="kinematic")
    ap.add_argument("--out", default=None, help="the sweep's folder")
    ap.add_argument("--seed", type=int, default=1000, help="world seed")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--preset", default="realign", help="training preset of the teams")
    ap.add_argument("--update", choices=["mask", "policy"], default="mask",
                    help="what the operator sends")
    args = ap.parse_args()

    from rover_mj.cli import main as cli

    out = args.out or str(ROOT / "renders" / "stats" /
                          f"{args.preset}_{args.update}_{args.backend}")
    argv = ["sweep", "--out", out, "--train-seeds",
            ",".join(map(str, range(args.train_seeds))), "--preset", args.preset,
            "--backend", args.backend, "--seed", str(args.seed), "--update", args.update]
    if args.workers is not None:
        argv += ["--workers", str(args.workers)]
    return cli(argv)


if __name__ == "__main__":
    sys.exit(main())
