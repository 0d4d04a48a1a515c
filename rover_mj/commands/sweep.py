"""rover-mj sweep: experiments over the product of parameter lists, on Ray, resumable."""

from __future__ import annotations

import argparse

from .experiment import add_experiment_options
from .options import ints, lists, seed


def parse_value(key: str, text: str):
    """Returns ``text`` as the value of ``key`` (a key of
    :data:`rover_mj.sweep.cells.KEYS`: the experiment's, the training's or the POMDP's),
    parsed and checked as its row says; raises ValueError naming the key and what is
    wrong."""
    from rover_mj.sweep.cells import KEYS

    if key not in KEYS:
        raise ValueError(f"--set {key}: unknown key; keys are {', '.join(sorted(KEYS))}")
    try:
        return KEYS[key].parse(text)
    except ValueError as exc:
        raise ValueError(f"--set {key}={text}: {exc}") from None


def parse_sets(sets: list[str]) -> dict[str, list]:
    """Returns {key: [values]} of ``--set KEY=V1,V2,...`` options, each value checked."""
    out: dict[str, list] = {}
    for text in sets:
        key, eq, values = text.partition("=")
        key = key.strip().replace("-", "_")
        if not eq or not key:
            raise ValueError(f"--set {text}: expected KEY=V1,V2,...")
        if key in out:
            raise ValueError(f"--set {key}: given twice")
        items = [v.strip() for v in values.split(",")]
        if not values.strip() or any(v == "" for v in items):
            raise ValueError(f"--set {key}: empty value list (expected KEY=V1,V2,...)")
        parsed = [parse_value(key, v) for v in items]
        if len(set(map(repr, parsed))) != len(parsed):
            raise ValueError(f"--set {key}: a value is repeated")
        out[key] = parsed
    return out


def _seeds(text: str) -> list[int]:
    values = list(lists(seed, "seeds")(text))
    if len(set(values)) != len(values):
        raise argparse.ArgumentTypeError(f"a seed is repeated in {text!r}")
    return values


def register(sub, common) -> None:
    from rover_mj.mission.params import PARAMS
    from rover_mj.sweep.cells import MAX_CELLS, POMDP_KEYS, TRAIN_KEYS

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
                   help=f"sweep KEY over the values; KEY is an experiment option "
                        f"({', '.join(PARAMS)}), {', '.join(TRAIN_KEYS)}, or a parameter "
                        f"of the expertise POMDP: {', '.join(POMDP_KEYS)} (z_*: L:A:H)")
    p.add_argument("--address", metavar="ADDR",
                   help="an existing Ray cluster (ray start --head prints it); default: a "
                        "local Ray started for the run")
    p.add_argument("--workers", type=ints(1, 1024), default=None,
                   help="CPUs of the local Ray (default: the cores)")
    p.add_argument("--overwrite", action="store_true",
                   help="write into a non-empty folder that is not a sweep's")
    p.set_defaults(func=run)


def run(args) -> dict:
    from rover_mj.sweep.run import SweepOptions, run_sweep

    from .mission import typed_params

    options = SweepOptions(
        params=typed_params(args), policies=args.policies,
        update_policies=args.update_policies, pomdp=args.pomdp,
        train_seeds=args.train_seeds, preset=args.preset, train_epochs=args.train_epochs,
        workers=args.workers, address=args.address, overwrite=args.overwrite)
    return run_sweep(args.out, parse_sets(args.set), options)
