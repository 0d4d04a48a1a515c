"""A sweep's cells: plain dicts of parameters, the product of the ``--set`` lists.

A cell names everything its result depends on: the experiment's options (seeds among
them), where its policies come from (a folder, or a training: preset, epochs, seed), and
the expertise POMDP's parameters when they differ from the shipped model. Its experiment
parameters are those of :data:`rover_mj.mission.params.PARAMS`: it runs as the
:class:`~rover_mj.mission.spec.ExperimentSpec` of :func:`cell_spec`, so its figures depend
on nothing else: not on the engine, the number of workers or the order of cells.
"""

from __future__ import annotations

import hashlib
import itertools
import math

from rover_mj.checks import SEED_MAX
from rover_mj.learning.coevolution import PRESETS
from rover_mj.mission.params import PARAMS, Param

__all__ = [
    "KEYS",
    "MAX_CELLS",
    "MODEL_KEYS",
    "POMDP_KEYS",
    "TRAIN_KEYS",
    "cell_id",
    "cell_spec",
    "expand",
    "expertise_variant",
    "run_cell",
    "training_name",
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
# Where a trained cell's policies come from: rover_mj.learning.PRESETS[preset] with
# train_epochs epochs (None: the preset's), trained with seed train_seed.
TRAIN_KEYS = ("train_seed", "preset", "train_epochs")


def _probabilities(text: str) -> str:
    try:
        z = tuple(float(x) for x in text.split(":"))
    except ValueError:
        raise ValueError(f"expected three probabilities low:average:high, got {text!r}") \
            from None
    if len(z) != 3 or not all(0 <= x <= 1 for x in z) or abs(sum(z) - 1) > 1e-9:
        raise ValueError(f"expected three probabilities low:average:high summing to 1, got "
                         f"{text!r}")
    return ":".join(map(repr, z))


# Every key of a cell, each parsed and checked as its row says: the experiment's
# parameters (rover_mj.mission.params.PARAMS), then the training's and the POMDP's.
KEYS: dict[str, Param] = {**PARAMS, **{p.name: p for p in (
    Param("train_seed", "int", lo=0, hi=SEED_MAX, default=0),
    Param("preset", "choice", choices=tuple(sorted(PRESETS)), default=None),
    Param("train_epochs", "int", lo=1, hi=1_000_000, default=None),
    Param("request_penalty", "float", lo=-1e6, hi=1e6, default=None),
    Param("hazard", "float", lo=0.0, hi=1.0, default=None),
    Param("z_novice", "text", parse_text=_probabilities, default=None),
    Param("z_expert", "text", parse_text=_probabilities, default=None),
)}}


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


def cell_spec(cell: dict, policies: str, update_policies: str | None, pomdp: str | None,
              *, workers: int | None = 1):
    """Returns the ExperimentSpec that runs ``cell`` (its experiment parameters) with the
    policies of ``policies`` (and ``update_policies``) and the expertise model file
    ``pomdp`` (None: the shipped one)."""
    from rover_mj.scenario.merge import experiment_spec

    return experiment_spec({k: v for k, v in cell.items() if k in PARAMS},
                           policies=policies, update_policies=update_policies,
                           pomdp=pomdp, workers=workers)


def run_cell(spec) -> dict:
    """Runs one cell's ExperimentSpec (:func:`cell_spec`) in this process; returns
    {"summary": its figures, "teams": its team table}."""
    from rover_mj.errors import marked_checks
    from rover_mj.mission.experiment import team_table
    from rover_mj.mission.spec import run_experiment_spec

    with marked_checks():
        result, summary = run_experiment_spec(spec)
    return {"summary": summary, "teams": team_table(result)}
