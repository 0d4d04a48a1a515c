"""rover-mj sweep: experiments over the product of parameter lists, on Ray, resumable."""

from __future__ import annotations

import argparse
import functools
import math

from .experiment import add_experiment_options
from .options import ints, lists, seed

# Options of the experiment a cell never takes from --set: they are the sweep's doing.
_NOT_KEYS = {"help", "policies", "update_policies", "pomdp"}


class _Refused(Exception):
    pass


class _RaisingParser(argparse.ArgumentParser):
    def error(self, message: str):
        raise _Refused(" ".join(message.split()))


@functools.cache
def _experiment_parser() -> argparse.ArgumentParser:
    """Returns a parser of ``rover-mj experiment``'s options that raises on a bad value
    (one, made once: parsing leaves a parser as it was)."""
    p = _RaisingParser(add_help=False, prog="rover-mj experiment")
    add_experiment_options(p, policies_required=False)
    return p


@functools.cache
def experiment_flags() -> dict[str, str]:
    """Returns {key: flag} of the experiment options a cell takes (the parameters of
    rover_mj.mission.spec.PARAMS)."""
    return {a.dest: a.option_strings[0] for a in _experiment_parser()._actions
            if a.option_strings and a.dest not in _NOT_KEYS}


def _probabilities(text: str) -> str:
    try:
        z = tuple(float(x) for x in text.split(":"))
    except ValueError:
        raise _Refused(f"expected three probabilities low:average:high, got {text!r}") \
            from None
    if len(z) != 3 or not all(0 <= x <= 1 for x in z) or abs(sum(z) - 1) > 1e-9:
        raise _Refused(f"expected three probabilities low:average:high summing to 1, got "
                       f"{text!r}")
    return ":".join(map(repr, z))


def _number(lo: float, hi: float):
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise _Refused(f"expected a number, got {text!r}") from None
        if not (math.isfinite(x) and lo <= x <= hi):
            raise _Refused(f"expected a number in [{lo:g}, {hi:g}], got {text}")
        return x
    return parse


def _other_parsers() -> dict:
    from .train import PRESET_NAMES

    def wrap(f):
        def parse(text):
            try:
                return f(text)
            except argparse.ArgumentTypeError as exc:
                raise _Refused(str(exc)) from None
        return parse

    def preset(text):
        if text not in PRESET_NAMES:
            raise _Refused(f"expected one of {sorted(PRESET_NAMES)}, got {text!r}")
        return text

    return {"train_seed": wrap(seed), "preset": preset,
            "train_epochs": wrap(ints(1, 1_000_000)),
            "request_penalty": _number(-1e6, 1e6), "hazard": _number(0, 1),
            "z_novice": _probabilities, "z_expert": _probabilities}


def parse_value(key: str, text: str):
    """Returns ``text`` as the value of ``key``, as the experiment (or training, or
    POMDP) would take it; raises ValueError naming the key and what is wrong."""
    from rover_mj.sweep.cells import POMDP_KEYS, TRAIN_KEYS

    flags = experiment_flags()
    try:
        if key in flags:
            ns = _experiment_parser().parse_args([flags[key], text])
            return getattr(ns, key)
        others = _other_parsers()
        if key in others:
            return others[key](text)
    except _Refused as exc:
        raise ValueError(f"--set {key}={text}: {exc}") from None
    raise ValueError(f"--set {key}: unknown key; keys are "
                     f"{', '.join(sorted((*flags, *TRAIN_KEYS, *POMDP_KEYS)))}")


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

    return run_sweep(args, parse_sets(args.set))
