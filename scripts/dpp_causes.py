#!/usr/bin/env python
"""Why the published D++ falls behind D where D already learns: one training per
candidate and seed in one world of coupling_curves.py's grid, and their final G.

Each candidate changes one thing against the published D++ (``--fitness dpp``) or D:

- ``dpp_best``: the best over n instead of the first improving n;
- ``unmet``: the copies join the counterfactual team only at the steps where the POI's
  coupling is not met by the team itself (a reading of some public implementations;
  measured here with the numpy reference patched into the training, not a fitness of
  rover_mj);
- ``tournament``: D and D++ with tournament selection instead of the elitist;
- ``sigma``: D and D++ with the mutation scale halved and doubled (0.05, 0.2);
- ``dpp_tie``: rover_mj's rule, for comparison.

Usage: python scripts/dpp_causes.py [--world together-many] [--rovers 5] [--coupling 3]
[--seeds 5] [--epochs 500] [--worlds 10] [--runs DIR]

Prints the table of docs/coupling.md ("Why"): final G (mean team G over the last 10 % of
the epochs) and the mean team G of the first 50 epochs, mean and 95 % Student-t interval
over the seeds, and the final G over D's; then what D++'s copies credit in a pool made of
the D- and D++-trained final parents (:func:`pool_figures`). Runs that the grid also
trains (the same world, fitness and seed) are read from ``--runs`` when present; one
training at a time.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from coupling_curves import WORLDS, config_for, read_run  # noqa: E402
from learning_curves import mean_ci  # noqa: E402

# (name, what it is, fitness, TrainConfig changes, patched copies)
CANDIDATES = (
    ("difference", "D (reference)", "difference", {}, False),
    ("dpp", "the published rule: copies at every step, first improving n", "dpp", {}, False),
    ("dpp_best", "best over n instead of the first improving n", "dpp_best", {}, False),
    ("unmet", "copies only at the steps where the coupling is not met", "dpp", {}, True),
    ("difference_tournament", "D, tournament selection", "difference",
     {"selection": "tournament"}, False),
    ("dpp_tournament", "D++, tournament selection", "dpp", {"selection": "tournament"},
     False),
    ("difference_sigma0.05", "D, mutation sigma 0.05", "difference", {"sigma": 0.05}, False),
    ("dpp_sigma0.05", "D++, mutation sigma 0.05", "dpp", {"sigma": 0.05}, False),
    ("difference_sigma0.2", "D, mutation sigma 0.2", "difference", {"sigma": 0.2}, False),
    ("dpp_sigma0.2", "D++, mutation sigma 0.2", "dpp", {"sigma": 0.2}, False),
    ("dpp_tie", "rover_mj's dpp_tie: D, D++ breaking D's ties", "dpp_tie", {}, False),
)


def unmet_copies_terms(rover_xy, poi_xy, poi_value, obs_radius, delta_min, coupling,
                       copies=0, *, engine="numpy"):
    """The coupled terms with the copies counted only at the steps where the team itself
    does not meet the POI's coupling (there the team's own term stands)."""
    from rover_mj.domain import (
        CoupledTerms,
        coupled_trajectory_terms,
        poi_terms,
        step_distances_unchecked,
    )

    terms = coupled_trajectory_terms(rover_xy, poi_xy, poi_value, obs_radius, delta_min,
                                     coupling, 0, engine=engine)
    d = step_distances_unchecked(rover_xy, poi_xy, delta_min)  # (B, T+1, R, P)
    value = np.asarray(poi_value)[..., None, :]
    team = poi_terms(d, value, obs_radius, coupling)  # (B, T+1, P)
    met = (team > 0)[..., None, :, :]  # (B, 1, T+1, P)
    alone = d[..., None, :, :, :]
    own = np.moveaxis(d, -2, -3)[..., None, :]  # (B, R_i, T+1, 1, P)
    n_rovers = d.shape[-2]
    whole = np.broadcast_to(alone, d.shape[:-3] + (n_rovers,) + d.shape[-3:])
    rows = []
    for n in range(1, copies + 1):
        step = poi_terms(np.concatenate([whole, np.repeat(own, n, axis=-2)], axis=-2),
                         value[..., None, :, :], obs_radius, coupling)  # (B, R_i, T+1, P)
        rows.append(np.where(met, team[..., None, :, :], step).max(axis=-2))
    with_copies = (np.stack(rows, axis=-3) if rows
                   else np.zeros(terms.without.shape[:-2] + (0,) + terms.without.shape[-2:]))
    return CoupledTerms(terms.best, terms.without, with_copies)


def pool_figures(folder: Path, worlds: int, seed: int) -> dict:
    """What D++'s copies credit in an epoch's pool made of a training's final parents
    (each with one mutation, as in training) over ``worlds`` fresh worlds: the share of
    the (team, rover) pairs with D > 0 (the rover is needed by a meeting), the share of
    those whose published D++ is not D, the share of the copies' gain G(z + (k-1) z_i) -
    G(z) at POIs the team does not meet, and the share of elitist survivors (the N best
    networks of each rover) that D++ keeps of D's."""
    from rover_mj.learning import TeamWeights, TrainConfig, load_populations
    from rover_mj.learning.coevolution import make_pool, rollout_epoch

    config = TrainConfig.from_dict(json.loads((folder / "config.json").read_text())["train"])
    dom, n = config.domain, config.pop_size
    parents = load_populations(folder).genomes
    rng = np.random.default_rng(seed)
    partnered = copied = unmet_gain = gain = kept = 0.0
    pairs = 0
    for _ in range(worlds):
        world = dom.random_world(rng)
        pool, members = make_pool(parents, config.sigma, rng)
        team = TeamWeights.from_pool(pool, members, config.hidden)
        terms, _, _ = rollout_epoch(world, team, config.steps, dom, config.engine, False,
                                    "dpp")
        d, dpp = terms.difference(), terms.dpp()
        has = d > 0
        pairs += d.size
        partnered += has.sum()
        copied += (has & (dpp != d)).sum()
        extra = np.maximum(terms.with_copies[:, -1] - terms.best[:, None, :], 0.0)
        gain += extra.sum()
        unmet_gain += (extra * (terms.best[:, None, :] == 0)).sum()
        r = d.shape[1]
        for fit in (d, dpp):
            pool_fit = np.empty((r, 2 * n))
            pool_fit[np.arange(r), members] = fit
            top = np.argsort(-pool_fit, axis=1, kind="stable")[:, :n]
            if fit is d:
                by_d = top
            else:
                kept += np.mean([np.isin(top[i], by_d[i]).mean() for i in range(r)])
    return {"partnered": partnered / pairs, "copied": copied / max(partnered, 1),
            "unmet_gain": unmet_gain / gain if gain else float("nan"),
            "kept": kept / worlds}


def run_one(config_dict: dict, seed: int, folder: str, patched: bool) -> dict:
    import os

    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    from rover_mj.learning import TrainConfig, coevolution, train_into

    out = Path(folder)
    if not (out / "config.json").exists():
        if patched:
            coevolution.coupled_trajectory_terms = unmet_copies_terms
        train_into(TrainConfig.from_dict(config_dict), seed, out, overwrite=True)
    return read_run(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", choices=list(WORLDS), default="together-many")
    ap.add_argument("--rovers", type=int, default=5)
    ap.add_argument("--coupling", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=500)
    ap.add_argument("--pop", type=int, default=10)
    ap.add_argument("--worlds", type=int, default=10,
                    help="fresh worlds of the pool figures, per training")
    ap.add_argument("--runs", default=str(ROOT / "renders" / "coupling_grid"),
                    help="the grid's training folders (coupling_curves.py's --runs)")
    args = ap.parse_args()
    if args.seeds < 2 or args.epochs < 60 or not 2 <= args.coupling <= args.rovers:
        raise SystemExit("--seeds must be >= 2, --epochs >= 60, --coupling in 2..--rovers")
    w = WORLDS[args.world]
    world = argparse.Namespace(rovers=args.rovers, pois=w["pois"], size=w["size"],
                               obs_radius=4.0, start_radius=w["start_radius"],
                               epochs=args.epochs, pop=args.pop, steps=100)
    from rover_mj.processes import run_in_processes

    runs = Path(args.runs) / f"{args.world}_{args.rovers}rovers"
    if args.epochs != 500 or args.pop != 10:
        runs = runs / f"e{args.epochs}_pop{args.pop}"
    jobs, arglists = [], []
    for name, _, fitness, changes, patched in CANDIDATES:
        config = dataclasses.replace(config_for(world, args.coupling, fitness), **changes)
        stem = fitness if name in ("difference", "dpp", "dpp_best", "dpp_tie") else name
        for s in range(args.seeds):
            jobs.append((name, s))
            arglists.append((config.to_dict(), s, str(runs / f"k{args.coupling}_{stem}_s{s}"),
                             patched))
    results = dict(zip(jobs, run_in_processes(run_one, arglists, 1), strict=True))
    tail = max(1, args.epochs // 10)
    finals = {name: np.array([results[(name, s)]["mean_g"][-tail:].mean()
                              for s in range(args.seeds)]) for name, *_ in CANDIDATES}
    print(f"{args.world}, {args.rovers} rovers x {args.pop} networks, coupling "
          f"{args.coupling}, {args.epochs} epochs, {args.seeds} seeds: final G = mean team G"
          f" of the last {tail} epochs; mean and 95 % interval over seeds")
    print("| candidate | fitness | final G | first 50 epochs | final / D's |")
    print("|---|---|---|---|---|")
    d_final = finals["difference"].mean()
    for name, text, fitness, _, _ in CANDIDATES:
        m, h = mean_ci(finals[name])
        early = np.array([results[(name, s)]["mean_g"][:50].mean()
                          for s in range(args.seeds)])
        em, eh = mean_ci(early)
        print(f"| {text} | `{fitness}` | {m:.2f} +- {h:.2f} | {em:.2f} +- {eh:.2f} | "
              f"{m / d_final:.2f} |")
    print(f"\nan epoch's pool made of the final parents (one mutation each), {args.worlds} "
          "fresh worlds per training, mean and 95 % interval over seeds:")
    print("| parents trained with | (team, rover) with D > 0 | of those, D++ is not D | "
          "copies' gain at POIs the team does not meet | D's survivors that D++ keeps |")
    print("|---|---|---|---|---|")
    for fitness in ("difference", "dpp"):
        figs = [pool_figures(runs / f"k{args.coupling}_{fitness}_s{s}", args.worlds, 5000 + s)
                for s in range(args.seeds)]
        cells = [mean_ci(np.array([f[key] for f in figs]))
                 for key in ("partnered", "copied", "unmet_gain", "kept")]
        print(f"| {fitness} | " + " | ".join(f"{100 * m:.0f} +- {100 * h:.0f} %"
                                              for m, h in cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
