"""A sweep's cells: plain dicts of parameters, the product of the ``--set`` lists.

A cell names everything its result depends on: the experiment's options (seeds among
them), where its policies come from (a folder, or a training: preset, epochs, seed), and
the expertise POMDP's parameters when they differ from the shipped model. It runs as
``rover-mj experiment`` with the options of :func:`experiment_argv` would, so its figures
depend on nothing else: not on the engine, the number of workers or the order of cells.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import itertools
import math
from pathlib import Path

__all__ = [
    "EXPERIMENT_KEYS",
    "MAX_CELLS",
    "MODEL_KEYS",
    "POMDP_KEYS",
    "TRAIN_KEYS",
    "expand",
    "cell_id",
    "experiment_argv",
    "expertise_variant",
    "parse_sets",
    "run_cell",
    "train_argv",
]

# The expertise POMDP's parameters a sweep can set: the reward of RequestAssistance in the
# Expert state, the prior hazard of a change (expert -> novice per second without a
# request), and the observation model Z(o | novice) and Z(o | expert) as "low:average:high".
POMDP_KEYS = ("request_penalty", "hazard", "z_novice", "z_expert")
# A cell's expertise model when the sweep's --pomdp gives it: the file and its digest.
MODEL_KEYS = ("pomdp", "pomdp_digest")
# The most cells one sweep takes (a 20,000-cell sweep starts its first cells within
# seconds of Ray's start; laying out 100,000 and checking them takes a minute on 2 cores,
# 10^6 would take gigabytes): a larger grid is several sweeps, over parts of a key's values.
MAX_CELLS = 20_000
TRAIN_KEYS = ("train_seed", "preset", "train_epochs")
# Options of the experiment a cell never takes from --set: they are the sweep's doing.
_NOT_KEYS = {"help", "policies", "update_policies", "pomdp"}


class _Refused(Exception):
    pass


class _RaisingParser(argparse.ArgumentParser):
    def error(self, message: str):
        raise _Refused(" ".join(message.split()))


@functools.cache
def experiment_parser() -> argparse.ArgumentParser:
    """Returns a parser of ``rover-mj experiment``'s options that raises on a bad value
    (one, made once: parsing leaves a parser as it was)."""
    from rover_mj.commands.experiment import add_experiment_options

    p = _RaisingParser(add_help=False, prog="rover-mj experiment")
    add_experiment_options(p, policies_required=False)
    return p


@functools.cache
def _experiment_flags() -> dict[str, str]:
    return {a.dest: a.option_strings[0] for a in experiment_parser()._actions
            if a.option_strings and a.dest not in _NOT_KEYS}


EXPERIMENT_KEYS = tuple(_experiment_flags())


def _probabilities(text: str) -> tuple[float, ...]:
    try:
        z = tuple(float(x) for x in text.split(":"))
    except ValueError:
        raise _Refused(f"expected three probabilities low:average:high, got {text!r}") \
            from None
    if len(z) != 3 or not all(0 <= x <= 1 for x in z) or abs(sum(z) - 1) > 1e-9:
        raise _Refused(f"expected three probabilities low:average:high summing to 1, got "
                       f"{text!r}")
    return z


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
    from rover_mj.commands.options import ints, seed
    from rover_mj.commands.train import PRESET_NAMES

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
            "z_novice": lambda t: ":".join(map(repr, _probabilities(t))),
            "z_expert": lambda t: ":".join(map(repr, _probabilities(t)))}


def parse_value(key: str, text: str):
    """Returns ``text`` as the value of ``key``, as the experiment (or training, or
    POMDP) would take it; raises ValueError naming the key and what is wrong."""
    flags = _experiment_flags()
    try:
        if key in flags:
            ns = experiment_parser().parse_args([flags[key], text])
            return getattr(ns, key)
        others = _other_parsers()
        if key in others:
            return others[key](text)
    except _Refused as exc:
        raise ValueError(f"--set {key}={text}: {exc}") from None
    raise ValueError(f"--set {key}: unknown key; keys are "
                     f"{', '.join(sorted(EXPERIMENT_KEYS + TRAIN_KEYS + POMDP_KEYS))}")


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


def expand(base: dict, sets: dict[str, list]) -> list[dict]:
    """Returns the cells: ``base`` with every combination of the ``sets`` values, in the
    order of the product (the first key varying slowest); raises ValueError, before
    making any, when they would be more than :data:`MAX_CELLS`."""
    keys = list(sets)
    n = math.prod(len(sets[k]) for k in keys)
    if n > MAX_CELLS:
        raise ValueError(f"--set: {' x '.join(f'{len(sets[k])} {k}' for k in keys)} values "
                         f"make {n:,} cells, more than a sweep's limit of {MAX_CELLS:,}: "
                         "split it into sweeps over fewer values")
    return [{**base, **dict(zip(keys, combo, strict=True))}
            for combo in itertools.product(*(sets[k] for k in keys))]


def cell_id(cell: dict) -> str:
    """Returns the cell's name: a digest of its parameters (the name of its file)."""
    from rover_mj.io import to_json

    return hashlib.sha256(to_json(cell).encode()).hexdigest()[:20]


def training_name(preset: str, seed: int, epochs: int | None) -> str:
    return f"{preset}{'' if epochs is None else f'_e{epochs}'}_seed{seed}"


def train_argv(out: Path, preset: str, seed: int, epochs: int | None) -> list[str]:
    """Returns the ``rover-mj train`` command line of one training."""
    return ["train", "--out", str(out), "--preset", preset, "--seed", str(seed),
            *([] if epochs is None else ["--epochs", str(epochs)])]


def expertise_variant(params: dict):
    """Returns the expertise POMDP with the parameters of ``params`` (those of POMDP_KEYS
    it holds) in place of the shipped model's, or None when it holds none."""
    from rover_mj.pomdp import expertise_variant as variant

    given = {k: params[k] for k in POMDP_KEYS if k in params}
    if not given:
        return None
    for key in ("z_novice", "z_expert"):
        if key in given:
            given[key] = given[key].split(":")
    return variant(**given)


def experiment_argv(cell: dict, policies: str, update_policies: str | None,
                    pomdp: str | None) -> list[str]:
    """Returns the ``rover-mj experiment`` options that run ``cell`` (but --out)."""
    flags = _experiment_flags()
    argv = ["--policies", str(policies)]
    if update_policies is not None:
        argv += ["--update-policies", str(update_policies)]
    if pomdp is not None:
        argv += ["--pomdp", str(pomdp)]
    for key, flag in flags.items():
        if key not in cell:
            continue
        value = cell[key]
        if isinstance(value, bool):
            if value:
                argv.append(flag)
        elif value is not None:
            argv += [flag, repr(value) if isinstance(value, float) else str(value)]
    return argv


def run_cell(argv: list[str]) -> dict:
    """Runs one cell, ``rover-mj experiment`` with the options ``argv`` in one process;
    returns {"summary": its figures, "teams": its team table}."""
    from rover_mj.commands.experiment import figures, pick_figure_team, prepare
    from rover_mj.mission.experiment import team_table

    try:
        args = experiment_parser().parse_args(argv)
    except _Refused as exc:
        raise ValueError(f"rover-mj experiment {' '.join(argv)}: {exc}") from None
    result, summary = figures(args, prepare(args), workers=1)
    summary["figure_team"] = pick_figure_team(result)
    return {"summary": summary, "teams": team_table(result)}
