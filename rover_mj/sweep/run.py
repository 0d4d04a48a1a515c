"""One sweep from start to end: cells, trainings, POMDP variants, Ray tasks, outputs."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import time
from dataclasses import dataclass, field
from pathlib import Path

from rover_mj.learning.coevolution import DEFAULT_PRESET

from .cells import (
    MODEL_KEYS,
    POMDP_KEYS,
    TRAIN_KEYS,
    cell_id,
    cell_spec,
    expand,
    expertise_variant,
    run_cell,
    training_name,
)
from .engine import CellStore, import_ray, ray_session, run_tasks

__all__ = ["SweepOptions", "run_sweep", "train_one"]


@dataclass(frozen=True)
class SweepOptions:
    """What a sweep takes besides its folder and its ``--set`` lists.

    params: the flat experiment parameters the user gave (:data:`rover_mj.mission.params.
        PARAMS` names), the fixed values of every cell; with a scenario they win over its
        values, which win over the defaults (:func:`rover_mj.scenario.merge.precedence`).
    policies, update_policies: training folders for every cell (None: trained cells).
    pomdp: an expertise model file for every cell (None: the shipped one).
    train_seeds, preset, train_epochs: the trained cells' seeds, preset and epochs.
    workers, address: the CPUs of a local Ray, or an existing cluster's address.
    overwrite: write into a non-empty folder that is not a sweep's.
    """

    params: dict = field(default_factory=dict)
    policies: str | None = None
    update_policies: str | None = None
    pomdp: str | None = None
    train_seeds: list[int] | None = None
    preset: str = DEFAULT_PRESET
    train_epochs: int | None = None
    workers: int | None = None
    address: str | None = None
    overwrite: bool = False


def train_one(out: str, preset: str, seed: int, epochs: int | None) -> str:
    """Trains the policies of preset ``preset`` (with ``epochs`` epochs; None: the
    preset's) with ``seed`` into the folder ``out``, replacing what is there (a Ray
    task); returns the folder."""
    from rover_mj.errors import marked_checks
    from rover_mj.learning import PRESETS, train_into

    config = PRESETS[preset]
    if epochs is not None:
        config = dataclasses.replace(config, epochs=epochs)
    with marked_checks():
        train_into(config, seed, out, overwrite=True)
    return out


def _trained(path: Path) -> bool:
    from rover_mj.learning import load_populations

    try:
        load_populations(path)
    except (OSError, ValueError, KeyError):
        return False
    return True


def _cells(args: SweepOptions, sets: dict[str, list]) -> dict[str, dict]:
    """Returns the sweep's cells by id, in the order of the product."""
    from rover_mj.mission.params import PARAMS

    swept_training = [k for k in TRAIN_KEYS if k in sets]
    if args.policies is not None and (swept_training or args.train_seeds is not None):
        raise ValueError("--policies gives every cell its policies; --train-seeds and --set "
                         f"{', '.join(swept_training) or 'train_seed'} train them: not both")
    if args.policies is None and args.train_seeds is not None and "train_seed" in sets:
        raise ValueError("--train-seeds and --set train_seed say the same: give one")
    if args.update_policies is not None and args.policies is None:
        raise ValueError("--update-policies goes with --policies (trained cells train the "
                         "operator's networks too)")
    typed = args.params
    if "scenario" not in typed and "scenario" not in sets:
        # Every parameter is in every cell (and its name): the typed value or the default.
        base = {k: typed.get(k, p.default_value()) for k, p in PARAMS.items()
                if k != "scenario"}
    else:
        # The scenario's values stand for the parameters not typed; seed, backend and
        # teams, which a scenario does not set, are in every cell.
        base = {k: typed[k] if k in typed else p.default_value()
                for k, p in PARAMS.items()
                if k in typed or k in ("seed", "backend", "teams")}
        sets["scenario"] = [str(Path(x).absolute()) for x in sets.get(
            "scenario", [typed.get("scenario")])]
        base.pop("scenario", None)
    if args.pomdp is not None:
        base.update(_model(args.pomdp, sets, base.get("detector", "pomdp")))
    if args.policies is None:
        base["preset"] = args.preset
        if args.train_epochs is not None:
            base["train_epochs"] = args.train_epochs
        sets.setdefault("train_seed", args.train_seeds or [0])
    cells = {}
    for cell in expand(base, sets):
        if cell.get("detector", "pomdp") != "pomdp":  # the POMDP's parameters do not touch it
            cell = {k: v for k, v in cell.items() if k not in POMDP_KEYS + MODEL_KEYS}
        cells.setdefault(cell_id(cell), cell)
    return cells


def _model(path: str, sets: dict, detector: str) -> dict:
    """Returns the cells' MODEL_KEYS of the sweep's --pomdp (the model checked, and
    solved once, here)."""
    from rover_mj.io import check_input_file, file_digest
    from rover_mj.mission.detectors import DetectorConfig

    if "pomdp" not in sets.get("detector", [detector]):
        raise ValueError("--pomdp goes with --detector pomdp")
    varied = [k for k in POMDP_KEYS if k in sets]
    if varied:
        raise ValueError(f"--pomdp gives the cells' expertise model, --set {varied[0]} varies "
                         "the shipped one: not both")
    path = check_input_file(path, "--pomdp")
    DetectorConfig(pomdp=str(path)).check()
    return {"pomdp": str(path.absolute()), "pomdp_digest": file_digest(path)}


def _check_folder(out: Path, overwrite: bool) -> None:
    from rover_mj.errors import OutputExistsError
    from rover_mj.io import check_out_dir

    if out.is_dir() and (out / "cells").is_dir():
        return  # a sweep's folder: resume it
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f"--out: {out} exists and is not a folder")
    check_out_dir(out, overwrite=overwrite)


def _policies(args: SweepOptions, cell: dict, out: Path) -> tuple[str, str | None]:
    if args.policies is not None:
        return (str(Path(args.policies).absolute()),
                None if args.update_policies is None
                else str(Path(args.update_policies).absolute()))
    epochs = cell.get("train_epochs")
    main = out / "trainings" / training_name(cell["preset"], cell["train_seed"], epochs)
    update = (out / "trainings" / training_name("target", cell["train_seed"], epochs)
              if cell.get("update", "mask") == "policy" else None)
    return str(main.absolute()), None if update is None else str(update.absolute())


def _pomdp(params: tuple, out: Path) -> str | None:
    """Returns the model file of a cell's expertise POMDP: the sweep's --pomdp, or the
    shipped model with the cell's parameters (``params``, the (key, value) pairs of
    MODEL_KEYS and POMDP_KEYS it holds), written under DIR/pomdp and solved there once;
    None for the shipped model."""
    from rover_mj.io import write_text
    from rover_mj.pomdp import format_pomdp, load_expertise

    given = dict(params)
    if "pomdp" in given:
        return given["pomdp"]
    model = expertise_variant(given)
    if model is None:
        return None
    text = format_pomdp(model, comment="An expertise model of rover-mj sweep: the shipped "
                                       "model with the cell's parameters")
    path = out / "pomdp" / f"{hashlib.sha256(text.encode()).hexdigest()[:16]}.pomdp"
    if not path.is_file() or path.read_text() != text:
        write_text(path, text)
    load_expertise(path)  # solves it once, into the .policy beside it
    return str(path.absolute())


def run_sweep(out, sets: dict[str, list], args: SweepOptions | None = None) -> dict:
    """Runs the sweep into the folder ``out`` over the parsed ``--set`` lists ``sets``
    ({key: [values]}, in their order; keys of :data:`rover_mj.sweep.cells.KEYS`) with
    the fixed values and sources of ``args``."""
    from rover_mj.errors import Interrupted

    args = SweepOptions() if args is None else args
    sets = dict(sets)
    out = Path(out)
    if args.address is None:
        import_ray()  # say what to install before anything else
    cells = _cells(args, sets)
    _check_folder(out, args.overwrite)
    records: dict[str, dict] = {}
    try:
        return _run(args, out, cells, records, swept=list(sets))
    except KeyboardInterrupt:
        raise Interrupted(f"{len(records)} of {len(cells)} cells are complete under "
                          f"{out / 'cells'}; the same command runs the rest") from None


def _run(args: SweepOptions, out: Path, cells: dict[str, dict], records: dict[str, dict], *,
         swept: list[str]) -> dict:
    """Runs the sweep's missing ``cells`` into the locked folder ``out``, keeping each
    finished one in ``records`` (the cached ones first)."""
    from rover_mj.io import locked_out_dir, to_json
    from rover_mj.learning import load_policies
    from rover_mj.mission.spec import prepare

    from .outputs import write_outputs

    t0 = time.perf_counter()
    with locked_out_dir(out, overwrite=True) as out:
        store = CellStore(out)  # cells/ appears with the first finished cell
        pending = {}
        for cid, cell in cells.items():
            stored = store.get(cid, cell)
            if stored is not None:
                records[cid] = stored
            else:
                pending[cid] = cell
        n_cached = len(records)
        where = (f"the Ray cluster at {args.address}" if args.address else "a local Ray"
                 + (f" (--workers {args.workers})" if args.workers else ""))
        print(f"sweep: {len(cells)} cells, {n_cached} complete, {len(pending)} to run on "
              f"{where}", flush=True)
        trainings: dict[str, tuple] = {}
        specs: dict[str, object] = {}
        model = functools.cache(lambda params: _pomdp(params, out))
        for cid, cell in pending.items():
            policies, update = _policies(args, cell, out)
            if args.policies is None:
                for path, preset in ((policies, cell["preset"]), (update, "target")):
                    if path is not None and path not in trainings and not _trained(Path(path)):
                        trainings[path] = (path, preset, cell["train_seed"],
                                           cell.get("train_epochs"))
            params = tuple((k, cell[k]) for k in MODEL_KEYS + POMDP_KEYS if k in cell)
            try:
                specs[cid] = cell_spec(cell, policies, update, model(params))
            except ValueError as exc:
                raise ValueError(f"cell {cid} ({_describe(cell)}): {exc}") from None
        load = functools.cache(load_policies)

        def check() -> None:
            # The seed is not among what prepare(calibrate=False) checks: cells that differ
            # in their seed alone are checked once.
            checked = set()
            for cid, spec in specs.items():
                key = to_json(dataclasses.asdict(dataclasses.replace(spec, seed=0)))
                if key in checked:
                    continue
                checked.add(key)
                try:
                    prepare(spec, calibrate=False, load=load)
                except (ValueError, OSError) as exc:
                    raise ValueError(f"cell {cid} ({_describe(pending[cid])}): {exc}") \
                        from None

        if not trainings:
            check()
        if pending:
            with ray_session(args.workers, args.address) as ray:
                run_tasks(ray, train_one, [(Path(p).name, a) for p, a in trainings.items()],
                          lambda name, result: None, label="training")
                if trainings:
                    check()

                def done(cid: str, result: dict) -> None:
                    record = {"params": pending[cid], **result}
                    store.put(cid, record)
                    records[cid] = record

                run_tasks(ray, run_cell, [(cid, (spec,)) for cid, spec in specs.items()], done,
                          label="cell")
        return write_outputs(out, [records[cid] for cid in cells], swept=_swept(args, swept),
                             cached=n_cached, seconds=time.perf_counter() - t0)


def _swept(args: SweepOptions, keys: list[str]) -> list[str]:
    """Returns the swept keys: those of --set, and train_seed of --train-seeds."""
    keys = list(keys)
    if args.policies is None and "train_seed" not in keys and args.train_seeds:
        keys.append("train_seed")
    return keys


def _describe(cell: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in cell.items())
