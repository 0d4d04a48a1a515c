"""A training run on disk: what :func:`save_training` writes and :func:`load_populations` reads.

Files in the output folder (each written atomically, no pickle anywhere):

``populations.npz``
    The final population of every rover as stacked ``PolicyNet`` state dicts: for each
    key of ``PolicyNet(H).state_dict()`` an array of shape (R, N) + that key's shape:
    ``hidden.weight`` (R, N, H, n_in) (n_in 8, or 12 for networks that read the obstacle
    sensor), ``hidden.bias`` (R, N, H), ``out.weight`` (R, N, 2, H), ``out.bias`` (R, N, 2),
    float64. Entry [r, k] is member k of rover r's population.
``final_epoch_performance.npz``
    Every team evaluated in the final epoch (B = 2N teams: parents and offspring):
    ``stepwise_g`` (B, T+1), the team's stepwise G at t = 0..T (the data set that defines
    the POMDP's observation thresholds); ``episode_g`` (B,); ``fitness`` (B, R);
    ``members`` (B, R), each network's index in its rover's pool of 2N; ``survivor``
    (B, R), its index in ``populations.npz`` or -1 if it was not selected; and the epoch's
    world: ``world_size`` (), ``world_poi_xy`` (P, 2), ``world_poi_value`` (P,),
    ``world_target`` (), ``world_rover_xy`` (R, 2), ``world_rover_heading`` (R,).
``learning_curve.csv`` and ``learning_curve.png``
    The best and the mean team episode G of every epoch.
``config.json``
    The resolved configuration (training and domain parameters, seed, the generator's
    starting state; the scenario's TOML and the objective a training in a scenario's world
    ran for, and ``world``: its name, the objective, the sensor's range, the networks'
    inputs), the array shapes, and a summary. It is written last and removed
    first when a folder is overwritten, so a folder without it is an incomplete run, and
    :func:`load_populations` refuses it.
"""

from __future__ import annotations

import csv
import io
import os
import zipfile
from pathlib import Path

import numpy as np

from rover_mj import __version__
from rover_mj.domain import DomainConfig
from rover_mj.io import (
    Staging,
    atomic_open,
    check_digest,
    locked_out_dir,
    provenance,
    read_marker,
    write_npz,
    write_text,
)

from .coevolution import TrainConfig, TrainResult, train
from .policy import N_ACTION, n_params, unpack
from .populations import Populations

__all__ = [
    "FILES",
    "load_final_performance",
    "load_populations",
    "load_training_record",
    "populations_of",
    "save_training",
]

FORMAT = "rover_mj.training"
FORMAT_VERSION = 2  # 2: config.json holds the digest of every file, and provenance
FILES = ("populations.npz", "final_epoch_performance.npz", "learning_curve.csv",
         "learning_curve.png", "config.json")


def _param_shapes(hidden: int, n_in: int) -> dict[str, tuple[int, ...]]:
    return {"hidden.weight": (hidden, n_in), "hidden.bias": (hidden,),
            "out.weight": (N_ACTION, hidden), "out.bias": (N_ACTION,)}


def _config_record(result: TrainResult) -> dict:
    cfg = result.config
    r, n, h, k = cfg.domain.n_rovers, cfg.pop_size, cfg.hidden, cfg.n_inputs
    arena = cfg.world()
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "rover_mj_version": __version__,
        "provenance": provenance(),
        "train": cfg.to_dict(),
        "seed": result.seed,
        "rng_state": result.rng_state,
        "n_rovers": r,
        "pop_size": n,
        "hidden": h,
        "n_params": n_params(h, k),
        "world": {"scenario": None if arena is None else arena.scenario.name,
                  "objective": cfg.objective, "sensor_range": cfg.domain.sensor_range,
                  "n_inputs": k},
        "populations": {key: [r, n, *s] for key, s in _param_shapes(h, k).items()},
        "final_epoch": {"teams": int(result.final.members.shape[0]), "steps": cfg.steps},
        "summary": {
            "epochs": cfg.epochs,
            "wall_s": result.wall_s,
            "final_best_g": float(result.best_g[-1]),
            "final_mean_g": float(result.mean_g[-1]),
        },
    }


def populations_of(result: TrainResult) -> Populations:
    """Returns the final populations of ``result``, as :func:`load_populations` would."""
    return Populations(result.populations, result.config.hidden, _config_record(result))


def _curve_png(best: np.ndarray, mean: np.ndarray, title: str) -> bytes:
    # The object API (no pyplot): no global figure state, safe in any thread or test.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.0), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    epochs = np.arange(1, len(best) + 1)
    ax.plot(epochs, best, label="best team", lw=1.2)
    ax.plot(epochs, mean, label="mean team", lw=1.2)
    ax.set_xlabel("epoch")
    ax.set_ylabel("episode G")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def save_training(result: TrainResult, out_dir: str | os.PathLike, overwrite: bool = False
                  ) -> dict[str, Path]:
    """Writes a training run into ``out_dir``; returns the paths written, by file name.

    Refuses a non-empty folder (UserError) unless ``overwrite``, and a folder another
    process is writing into. The files are staged and moved into place together
    (rover_mj.io.Staging); ``config.json``, with each file's digest, is removed first and
    written last, so an interrupted save leaves the old run or a folder that does not load.
    """
    if not isinstance(result, TrainResult):
        raise ValueError(f"result must be a TrainResult, got {type(result).__name__}")
    with locked_out_dir(out_dir, overwrite=overwrite) as out:
        with Staging(out, "config.json") as stage:
            cfg, fin = result.config, result.final
            write_npz(stage.path("populations.npz"), **unpack(result.populations, cfg.hidden))
            w = fin.world
            write_npz(stage.path("final_epoch_performance.npz"), stepwise_g=fin.stepwise_g,
                      episode_g=fin.episode_g, fitness=fin.fitness, members=fin.members,
                      survivor=result.survivor, world_size=np.float64(w.size),
                      world_poi_xy=w.poi_xy, world_poi_value=w.poi_value,
                      world_target=np.int64(w.target), world_rover_xy=w.rover_xy,
                      world_rover_heading=w.rover_heading)
            text = io.StringIO()
            writer = csv.writer(text, lineterminator="\n")
            writer.writerow(["epoch", "best_g", "mean_g"])
            for e, (b, m) in enumerate(zip(result.best_g, result.mean_g, strict=True)):
                writer.writerow([e, repr(float(b)), repr(float(m))])
            write_text(stage.path("learning_curve.csv"), text.getvalue())
            title = f"{cfg.fitness} fitness, seed {result.seed}"
            with atomic_open(stage.path("learning_curve.png"), "wb") as f:
                f.write(_curve_png(result.best_g, result.mean_g, title))
            stage.commit(_config_record(result))
    return {name: out / name for name in FILES}


# Training holds the trajectories of every team of an epoch: refuse what cannot fit.
MAX_TRAJECTORY_CELLS = 200_000_000


def train_into(config: TrainConfig, seed: int, out_dir: str | os.PathLike, *,
               overwrite: bool = False, progress=None) -> tuple[TrainResult, dict[str, Path]]:
    """Trains ``config`` with ``seed`` (:func:`~rover_mj.learning.train`, ``progress`` its
    callback) and saves the run into ``out_dir`` (:func:`save_training`); returns (the
    result, the paths written). The folder is checked and locked before the training, so
    that a second writer is refused at once; a configuration whose epoch would not fit
    in memory is refused (ValueError) before anything is written."""
    d = config.domain
    cells = 2 * config.pop_size * (config.steps + 1) * d.n_rovers * (d.n_pois + config.hidden)
    if cells > MAX_TRAJECTORY_CELLS:
        raise ValueError(f"pop_size {config.pop_size} x steps {config.steps} x n_rovers "
                         f"{d.n_rovers} x (n_pois + hidden) is {cells:.3g} cells per epoch, "
                         f"more than the limit of {MAX_TRAJECTORY_CELLS:.0e}")
    with locked_out_dir(out_dir, overwrite=overwrite) as out:
        result = train(config, seed, progress=progress)
        paths = save_training(result, out, overwrite=overwrite)
    return result, paths


def _folder(out_dir: str | os.PathLike) -> Path:
    if str(out_dir) == "":  # Path("") would be the current folder
        raise ValueError("the training folder's path is empty")
    return Path(out_dir)


def _read_config(folder: Path) -> dict:
    path = folder / "config.json"
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{folder} is a file, not a training folder")
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: no such training folder")
    rec = read_marker(path, "a training folder")
    if not isinstance(rec, dict) or rec.get("format") != FORMAT:
        raise ValueError(f"{path}: not a rover_mj training configuration")
    if rec.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{path}: format_version {rec.get('format_version')!r} is not "
                         f"{FORMAT_VERSION} (written by another rover_mj; train again)")
    for key in ("n_rovers", "pop_size", "hidden", "train"):
        if key not in rec:
            raise ValueError(f"{path}: missing key {key!r}")
    for key in ("n_rovers", "pop_size", "hidden"):
        v = rec[key]
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{path}: {key} must be an int >= 1, got {v!r}")
    if not isinstance(rec["train"], dict):
        raise ValueError(f"{path}: 'train' must be an object, got {rec['train']!r}")
    try:
        cfg = TrainConfig.from_dict(rec["train"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: bad training configuration: {exc}") from None
    for key, value in (("n_rovers", cfg.domain.n_rovers), ("pop_size", cfg.pop_size),
                       ("hidden", cfg.hidden)):
        if rec[key] != value:
            raise ValueError(f"{path}: {key} is {rec[key]} but the training configuration "
                             f"says {value}")
    fin = rec.get("final_epoch")
    if not (isinstance(fin, dict) and all(
            isinstance(fin.get(k), int) and not isinstance(fin.get(k), bool) and fin[k] >= 1
            for k in ("teams", "steps"))):
        raise ValueError(f"{path}: 'final_epoch' must hold the ints 'teams' and 'steps' "
                         f">= 1, got {fin!r}")
    if not isinstance(rec.get("files"), dict):
        raise ValueError(f"{path}: records no file digests (written by an older rover_mj, "
                         f"or not by save_training); train again")
    return rec


def _read_npz(path: Path, rec: dict) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing")
    check_digest(path, rec, path.parent / "config.json")
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{path}: cannot be read (truncated or not an .npz): {exc}") from None


def load_populations(out_dir: str | os.PathLike) -> Populations:
    """Returns the final populations saved in ``out_dir`` by :func:`save_training`.

    A missing file raises FileNotFoundError, a truncated or mismatched one ValueError; the
    message names the file.
    """
    folder = _folder(out_dir)
    rec = _read_config(folder)
    r, n, h = rec["n_rovers"], rec["pop_size"], rec["hidden"]
    path = folder / "populations.npz"
    arrays = _read_npz(path, rec)
    expected = _param_shapes(h, TrainConfig.from_dict(rec["train"]).n_inputs)
    if set(arrays) != set(expected):
        raise ValueError(f"{path}: keys {sorted(arrays)} are not {sorted(expected)}")
    parts = []
    for key, shape in expected.items():
        a = arrays[key]
        if a.shape != (r, n) + shape or a.dtype != np.float64:
            raise ValueError(f"{path}: {key!r} is {a.dtype} {a.shape}; config.json "
                             f"(R={r}, N={n}, H={h}, {shape[-1]} inputs) needs float64 "
                             f"{(r, n) + shape}")
        parts.append(a.reshape(r, n, -1))
    genomes = np.concatenate(parts, axis=-1)
    if not np.all(np.isfinite(genomes)):
        raise ValueError(f"{path}: contains NaN or infinite weights")
    return Populations(genomes, h, rec)


def load_policies(out_dir: str | os.PathLike) -> tuple[Populations, DomainConfig]:
    """Returns (the final populations, their domain configuration) of a training folder
    (:func:`load_populations`): what a mission of its teams needs."""
    pops = load_populations(out_dir)
    return pops, pops.domain_config()


def load_final_performance(out_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """Returns the arrays of ``final_epoch_performance.npz`` (see the module doc), checked
    against ``config.json``."""
    folder = _folder(out_dir)
    rec = _read_config(folder)
    path = folder / "final_epoch_performance.npz"
    arrays = _read_npz(path, rec)
    b, t = rec["final_epoch"]["teams"], rec["final_epoch"]["steps"]
    r = rec["n_rovers"]
    want = {"stepwise_g": (b, t + 1), "episode_g": (b,),
            "fitness": (b, r), "members": (b, r), "survivor": (b, r)}
    for key, shape in want.items():
        if key not in arrays:
            raise ValueError(f"{path}: missing array {key!r}")
        if arrays[key].shape != shape:
            raise ValueError(f"{path}: {key!r} has shape {arrays[key].shape}; config.json "
                             f"needs {shape}")
        if arrays[key].dtype.kind not in "fiu":
            raise ValueError(f"{path}: {key!r} is {arrays[key].dtype}, not numbers")
    g = arrays["stepwise_g"]
    if not (np.all(np.isfinite(g)) and np.all(g >= 0)):
        bad = ~np.isfinite(g)
        raise ValueError(f"{path}: 'stepwise_g' must be finite and >= 0 (a team's G); it "
                         f"holds {int(bad.sum())} NaN or infinite and "
                         f"{int(np.sum(g[~bad] < 0))} negative values")
    return arrays


def load_training_record(out_dir: str | os.PathLike) -> np.ndarray:
    """Returns the final epoch's stepwise team G, (teams, T+1): the data set that defines
    the POMDP's observation thresholds."""
    return load_final_performance(out_dir)["stepwise_g"]
