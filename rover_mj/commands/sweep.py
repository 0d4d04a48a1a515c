"""rover-mj sweep: experiments over the product of parameter lists, on Ray, resumable."""

from __future__ import annotations

import argparse

from .experiment import add_experiment_options
from .options import ints, seed


def _seeds(text: str) -> list[int]:
    try:
        values = [seed(x) for x in text.split(",")]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected comma-separated seeds, got {text!r}") \
            from None
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"a seed is repeated in {text!r}")
    return values


def register(sub, common) -> None:
    from rover_mj.sweep.cells import MAX_CELLS

    from .train import DEFAULT, PRESET_NAMES

    p = sub.add_parser(
        "sweep", parents=[common],
        help="experiments over the product of --set lists, on Ray, resumable",
        description="Runs one experiment per cell, the cells being the product of the "
                    "--set lists; every experiment option is the fixed value of every "
                    "cell. Each finished cell is kept under DIR/cells, so running the same "
                    "command again runs only the missing cells (at most "
                    f"{MAX_CELLS:,} cells a sweep). It shows its progress as cells "
                    "finish; Ctrl-C stops it, keeping the finished cells.")
    add_experiment_options(p, policies_required=False)
    p.add_argument("--out", required=True, metavar="DIR", help="the sweep's folder")
    p.add_argument("--train-seeds", type=_seeds, metavar="S,S,...",
                   help="train the policies with these seeds (instead of --policies): one "
                        "training per distinct preset, epochs and seed, under DIR/trainings")
    p.add_argument("--preset", choices=sorted(PRESET_NAMES), default=DEFAULT,
                   help="training preset of the trained cells (default: %(default)s)")
    p.add_argument("--train-epochs", type=ints(1, 1_000_000),
                   help="training epochs (default: the preset's)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="sweep KEY over the values; KEY is an experiment option (seed, "
                        "backend, duration, window, low, high, signal, team_rule, latency, "
                        "teams, update, detector, threshold, cusum_k, cusum_h, alpha), "
                        "train_seed, preset, train_epochs, or a parameter of the expertise "
                        "POMDP: request_penalty, hazard, z_novice, z_expert (L:A:H)")
    p.add_argument("--address", metavar="ADDR",
                   help="an existing Ray cluster (ray start --head prints it); default: a "
                        "local Ray started for the run")
    p.add_argument("--workers", type=ints(1, 1024), default=None,
                   help="CPUs of the local Ray (default: the cores)")
    p.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty folder that is not a sweep's")
    p.set_defaults(func=run)


def run(args) -> dict:
    from rover_mj.sweep.run import run_sweep

    return run_sweep(args)
