#!/usr/bin/env python
"""Learning curves of the tightly coupled domain: worlds x coupling x fitness x seeds.

Each (coupling, fitness, seed) is one ``rover-mj train`` run (the paper's preset with the
options below), saved as a training folder under ``--runs`` (a finished folder is kept and
read back, so an interrupted grid resumes, and the missions of docs/coupling.md read their
teams from it). Then writes:

- ``--csv``: per coupling, fitness and epoch, the mean team G (the mean over the epoch's
  2N teams) and the best team G, each as the mean over seeds with the half-width of a
  95 % Student-t interval;
- ``--figure``: the mean team G per epoch (10-epoch moving average), one panel per
  coupling, the mean over seeds with its 95 % interval;
- on stdout, the table of docs/coupling.md: final G (the mean team G over the last 10 %
  of the epochs, mean and 95 % interval over seeds) and the epochs each fitness's curve
  (seed mean, 10-epoch moving average) took to reach D's final G.

Usage: python scripts/coupling_curves.py [--grid full|quick|none | --quick]
[--couplings 1,2,3,4]
[--fitnesses global,difference,dpp,dpp_tie] [--seeds 5] [--epochs 500] [--pop 10]
[--steps 100] [--rovers 5] [--pois 4] [--size 70] [--obs-radius 4] [--start-radius 35]
[--workers 2] [--runs DIR] [--csv FILE] [--figure FILE] [--out DIR]

``--grid full`` (the default): the grid of worlds of docs/coupling.md's "D++ where D
already learns" (:data:`GRIDS`; rovers starting together or spread, few or many POIs,
teams of 5 and 10, coupling 2, 3, 4, 5 seeds, 500 epochs), one CSV and figure per world
and team size under ``--out``, then the grid's table on stdout and as ``--out``/grid.csv:
each cell's final G per fitness, whether D learns there (its final G above that of its
first 10 epochs, 95 % interval over seeds), each D++ rule minus D (Welch 95 % interval)
and the goal (not behind D where D learns, at least 1.5x D where D starves);
``--grid quick``: a reduced grid (2 worlds, 3 seeds, 300 epochs); ``--grid none``: one
world, the options' (the coupling grid of docs/coupling.md).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from learning_curves import mean_ci, smooth, t975  # noqa: E402  (the same interval, smoothing)

FITNESSES = ("global", "difference", "dpp", "dpp_tie", "dpp_best")
DEFAULT_FITNESSES = ("global", "difference", "dpp", "dpp_tie")
LABELS = {"global": "G", "difference": "D", "dpp": "D++", "dpp_tie": "D/D++ tie",
          "dpp_best": "D++ best n"}
COLOURS = {"global": "tab:orange", "difference": "tab:blue", "dpp": "tab:green",
           "dpp_tie": "tab:red", "dpp_best": "tab:purple"}


def config_for(args, coupling: int, fitness: str):
    from rover_mj.learning import PRESETS

    base = PRESETS["paper"]
    domain = dataclasses.replace(base.domain, n_rovers=args.rovers, n_pois=args.pois,
                                 size=args.size, obs_radius=args.obs_radius,
                                 start_radius=args.start_radius,
                                 coupling=coupling)
    return dataclasses.replace(base, domain=domain, epochs=args.epochs, pop_size=args.pop,
                               steps=args.steps, fitness=fitness)


def run_one(config_dict: dict, seed: int, folder: str) -> dict:
    """Trains one run into ``folder`` (or reads it back when it is complete); returns its
    curves and wall time."""
    import os

    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    from rover_mj.learning import TrainConfig, train_into

    out = Path(folder)
    if (out / "config.json").exists():
        return read_run(out)
    config = TrainConfig.from_dict(config_dict)
    train_into(config, seed, out, overwrite=True)
    return read_run(out)


def read_run(out: Path) -> dict:
    rows = list(csv.DictReader(io.StringIO((out / "learning_curve.csv").read_text())))
    meta = json.loads((out / "config.json").read_text())
    return {"mean_g": np.array([float(r["mean_g"]) for r in rows]),
            "best_g": np.array([float(r["best_g"]) for r in rows]),
            "wall_s": float(meta["summary"]["wall_s"])}


def first_reach(curve: np.ndarray, level: float) -> int | None:
    """The first epoch (1-based) at which ``curve`` is at or above ``level``, or None."""
    hit = np.flatnonzero(curve >= level)
    return int(hit[0]) + 1 if hit.size else None


# The grid of worlds (docs/coupling.md, "D++ where D already learns"): rovers starting
# together near the centre (start radius 5) or anywhere in the arena's disc; many POIs
# (25 on 100 x 100: the paper's kind of world) or few (4 on 70 x 70); teams of 5 and 10.
WORLDS = {
    "together-many": {"size": 100.0, "pois": 25, "start_radius": 5.0},
    "together-few": {"size": 70.0, "pois": 4, "start_radius": 5.0},
    "spread-many": {"size": 100.0, "pois": 25, "start_radius": 50.0},
    "spread-few": {"size": 70.0, "pois": 4, "start_radius": 35.0},
}
GRIDS = {
    # every world x teams of 5 and 10 x coupling 2, 3, 4 x G, D, D++, D/D++ tie x 5 seeds
    "full": {"worlds": tuple(WORLDS), "rovers": (5, 10), "couplings": "2,3,4",
             "fitnesses": DEFAULT_FITNESSES, "seeds": 5, "epochs": 500},
    # a reduced grid: two worlds, 3 seeds, 300 epochs
    "quick": {"worlds": ("together-many", "spread-few"), "rovers": (5, 10),
              "couplings": "2,3,4", "fitnesses": DEFAULT_FITNESSES, "seeds": 3,
              "epochs": 300},
}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", choices=[*GRIDS, "none"], default="full",
                    help="a grid of worlds (full; quick: the reduced grid of docs/coupling.md)"
                         " or none: the one world of the options below")
    ap.add_argument("--quick", action="store_true", help="the same as --grid quick")
    ap.add_argument("--couplings", default="1,2,3,4")
    ap.add_argument("--fitnesses", default=",".join(DEFAULT_FITNESSES))
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=500)
    ap.add_argument("--pop", type=int, default=10)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--rovers", type=int, default=5)
    ap.add_argument("--pois", type=int, default=4)
    ap.add_argument("--size", type=float, default=70.0)
    ap.add_argument("--obs-radius", type=float, default=4.0)
    ap.add_argument("--start-radius", type=float, default=35.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", default=None, help="training folders (renders/coupling_runs, "
                    "with --grid renders/coupling_grid)")
    ap.add_argument("--csv", default=None, help="with --grid none (docs/coupling_curves.csv);"
                    " a grid writes WORLD_Nrovers.csv beside its figures under --out")
    ap.add_argument("--figure", default=None, help="with --grid none "
                    "(docs/coupling_curves.png)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "coupling_grid"),
                    help="a grid's curves and figures")
    args = ap.parse_args()
    if args.quick:
        args.grid = "quick"
    if args.grid == "none":
        args.runs = args.runs or str(ROOT / "renders" / "coupling_runs")
        args.csv = args.csv or str(ROOT / "docs" / "coupling_curves.csv")
        args.figure = args.figure or str(ROOT / "docs" / "coupling_curves.png")
        run_world(args)
        return 0
    grid = GRIDS[args.grid]
    summary = {}
    runs = Path(args.runs or ROOT / "renders" / "coupling_grid")
    for name in grid["worlds"]:
        for rovers in grid["rovers"]:
            label = f"{name}_{rovers}rovers"
            world = argparse.Namespace(**vars(args))
            world.size, world.pois = WORLDS[name]["size"], WORLDS[name]["pois"]
            world.start_radius, world.rovers = WORLDS[name]["start_radius"], rovers
            world.couplings, world.fitnesses = grid["couplings"], ",".join(grid["fitnesses"])
            world.seeds, world.epochs = grid["seeds"], grid["epochs"]
            world.runs = str(runs / label)
            world.csv = str(Path(args.out) / f"{label}.csv")
            world.figure = str(Path(args.out) / f"{label}.png")
            print(f"\n## {label}: {name}, {rovers} rovers", flush=True)
            summary[(name, rovers)] = run_world(world)
    print_grid(summary, grid["fitnesses"], Path(args.out) / "grid.csv")
    return 0


# The first epochs, whose mean team G is D's starting level in :func:`d_learns`.
EARLY_EPOCHS = 10


def d_learns(final: np.ndarray, early: np.ndarray) -> bool:
    """Whether D learns: its final G is above its first epochs' G, per seed, by a 95 %
    interval that excludes 0."""
    m, h = mean_ci(final - early)
    return bool(m - h > 0)


def welch(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Returns (mean(a) - mean(b), half-width of its 95 % Welch interval)."""
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    if va + vb == 0:
        return float(a.mean() - b.mean()), 0.0
    df = (va + vb) ** 2 / (va ** 2 / (a.size - 1) + vb ** 2 / (b.size - 1))
    return float(a.mean() - b.mean()), float(t975(int(df)) * np.sqrt(va + vb))


def verdict(rule: np.ndarray, d: np.ndarray, learns: bool) -> str:
    """The goal of docs/coupling.md for one rule in one cell: where D learns, not behind
    D (the 95 % interval of the difference reaches 0 or above); where D starves, at least
    1.5x D's mean."""
    if learns:
        diff, half = welch(rule, d)
        return "yes" if diff + half >= 0 else "NO (behind D)"
    if d.mean() == 0 and rule.mean() == 0:
        return "all 0"
    return "yes" if rule.mean() >= 1.5 * d.mean() else "NO (< 1.5x D)"


def print_grid(summary: dict, fitnesses, path: Path) -> None:
    """Prints the grid's table (docs/coupling.md) and writes it as ``path`` (CSV)."""
    from rover_mj.io import atomic_open

    rules = [f for f in fitnesses if f not in ("global", "difference")]
    head = ["world, team", "k", *(LABELS[f] for f in fitnesses), "D learns",
            *(f"{LABELS[f]} - D" for f in rules), *(f"{LABELS[f]}: goal" for f in rules)]
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["world", "rovers", "coupling", "fitness", "final_g", "final_g_ci95",
                "d_learns", "minus_d", "minus_d_ci95", "goal"])
    print("\nthe grid: final G (mean team G of the last 10 % of the epochs), mean +- 95 % "
          "interval over seeds; D learns: D's final G above its first "
          f"{EARLY_EPOCHS} epochs' (95 % interval); X - D: Welch 95 % interval; goal: not "
          "behind D where D learns, >= 1.5x D where D starves")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for (name, rovers), cells in summary.items():
        for k in sorted({k for k, _ in cells}):
            d = cells[(k, "difference")]
            learns = d_learns(d["final"], d["early"])
            row = [f"{name}, {rovers}", str(k)]
            for f in fitnesses:
                m, h = mean_ci(cells[(k, f)]["final"])
                row.append(f"{m:.2f} +- {h:.2f}")
                diff, half = welch(cells[(k, f)]["final"], d["final"])
                goal = verdict(cells[(k, f)]["final"], d["final"], learns) if f in rules else ""
                w.writerow([name, rovers, k, f, f"{m:.6g}", f"{h:.6g}", int(learns),
                            f"{diff:.6g}", f"{half:.6g}", goal])
            row.append("yes" if learns else "starves")
            for f in rules:
                diff, half = welch(cells[(k, f)]["final"], d["final"])
                row.append(f"{diff:+.2f} +- {half:.2f}")
            row += [verdict(cells[(k, f)]["final"], d["final"], learns) for f in rules]
            print("| " + " | ".join(row) + " |")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "w") as fh:
        fh.write(buf.getvalue())
    print(f"wrote {path}")


def run_world(args) -> dict:
    """Trains and summarises the grid of couplings x fitnesses x seeds of one world;
    returns each (coupling, fitness)'s per-seed final G and first epochs' G."""
    couplings = [int(k) for k in args.couplings.split(",")]
    fitnesses = args.fitnesses.split(",")
    if args.seeds < 2 or args.epochs < 20 or not set(fitnesses) <= set(FITNESSES):
        raise SystemExit(f"--seeds must be >= 2, --epochs >= 20, --fitnesses in {FITNESSES}")

    from rover_mj.io import atomic_open
    from rover_mj.processes import run_in_processes

    jobs = [(k, f, s) for k in couplings for f in fitnesses for s in range(args.seeds)]
    arglists = [(config_for(args, k, f).to_dict(), s,
                 str(Path(args.runs) / f"k{k}_{f}_s{s}")) for k, f, s in jobs]
    t0 = time.perf_counter()
    results = run_in_processes(run_one, arglists, args.workers)
    print(f"{len(jobs)} trainings in {time.perf_counter() - t0:.0f} s wall "
          f"(sum of training walls {sum(r['wall_s'] for r in results):.0f} s)", flush=True)
    runs = {job: r for job, r in zip(jobs, results, strict=True)}

    tail = max(1, args.epochs // 10)
    epochs = np.arange(1, args.epochs + 1)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["coupling", "fitness", "epoch", "mean_g", "mean_g_ci95", "best_g",
                "best_g_ci95"])
    table, cells = [], {}
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(max(3.0 * len(couplings), 6.0), 2.8), dpi=80)
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(1, len(couplings), squeeze=False)[0])
    for ax, k in zip(axes, couplings, strict=True):
        curves = {}
        for f in fitnesses:
            mean = np.stack([runs[(k, f, s)]["mean_g"] for s in range(args.seeds)])
            best = np.stack([runs[(k, f, s)]["best_g"] for s in range(args.seeds)])
            m, h = mean_ci(mean)
            bm, bh = mean_ci(best)
            for e in range(args.epochs):
                w.writerow([k, LABELS[f], e + 1, f"{m[e]:.6g}", f"{h[e]:.6g}", f"{bm[e]:.6g}",
                            f"{bh[e]:.6g}"])
            sm, sh = mean_ci(smooth(mean, 10))
            curves[f] = sm
            ax.plot(epochs, sm, color=COLOURS[f], lw=1.2, label=LABELS[f])
            ax.fill_between(epochs, sm - sh, sm + sh, color=COLOURS[f], alpha=0.25, lw=0)
            final = mean[:, -tail:].mean(axis=1)
            cells[(k, f)] = {"final": final, "early": mean[:, :EARLY_EPOCHS].mean(axis=1)}
            table.append({"coupling": k, "fitness": LABELS[f], "final": mean_ci(final)})
        level = None
        if "difference" in fitnesses:
            d_final = np.stack([runs[(k, "difference", s)]["mean_g"]
                                for s in range(args.seeds)])[:, -tail:].mean()
            level = float(d_final)
        for row in table[-len(fitnesses):]:
            row["level"] = level
            f = next(x for x in fitnesses if LABELS[x] == row["fitness"])
            # D's final G of 0 is reached by any curve at epoch 1: no figure then.
            row["reach"] = first_reach(curves[f], level) if level else None
        ax.set_title(f"coupling {k}", fontsize=9)
        ax.set_xlabel("epoch", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean team G", fontsize=8)
    axes[-1].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"{args.rovers} rovers x {args.pop} networks, {args.pois} POIs, "
                 f"{args.size:g} x {args.size:g}, r_POI {args.obs_radius:g}, {args.steps} "
                 f"steps: mean of {args.seeds} seeds, 95 % interval", fontsize=8)
    fig.tight_layout()
    Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
    Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(Path(args.csv), "w") as fh:
        fh.write(buf.getvalue())
    with atomic_open(Path(args.figure), "wb") as fh:
        fig.savefig(fh, format="png")

    print(f"\nfinal mean team G (last {tail} epochs; mean and 95 % interval over "
          f"{args.seeds} seeds), epochs to reach D's final G:")
    print("| coupling | fitness | final G | epochs to D's final G |")
    print("|---|---|---|---|")
    for row in table:
        m, h = row["final"]
        reach = str(row["reach"]) if row.get("reach") else (
            "- (D's final G is 0)" if row["level"] == 0 else "never")
        print(f"| {row['coupling']} | {row['fitness']} | {m:.2f} +- {h:.2f} | {reach} |")
    for k in couplings:
        fin = {r["fitness"]: r["final"][0] for r in table if r["coupling"] == k}
        for other in ("D++", "D/D++ tie", "D++ best n"):
            if "D" in fin and other in fin and fin["D"] > 0:
                print(f"coupling {k}: {other} / D final G = {fin[other] / fin['D']:.2f}")
    print(f"wrote {args.csv} and {args.figure}")
    return cells


if __name__ == "__main__":
    sys.exit(main())
