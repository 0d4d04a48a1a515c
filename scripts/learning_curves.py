#!/usr/bin/env python
"""Learning curves of difference, global and random fitness over several seeds, and what the
trained teams do on new worlds.

Writes ``renders/learning_curves.png`` (best and mean team G per epoch: mean over seeds with
a 95 % Student-t interval, each curve smoothed over a 10-epoch window) and
``renders/learning_curves.json``, and prints the final numbers:

- training: the best and the mean team G over the last 50 epochs of each run;
- new worlds: 15 test teams (sampled without replacement, as the mission does) of each
  run's final populations, each in its own new world for a 100-step episode: mean G; the
  same for teams of untrained (freshly initialised) networks;
- exploration: the same 15 teams and worlds for 1000 steps (a test mission's length):
  the fraction of missions in which some rover comes within r_POI of the world's target
  POI (the mission needs some teams to see the target).

Usage: python scripts/learning_curves.py [--seeds 5] [--epochs 1000] [--preset NAME]
[--out FILE.png]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FITNESSES = ("difference", "global", "random")
COLOURS = {"difference": "tab:blue", "global": "tab:orange", "random": "tab:grey",
           "untrained": "k"}
# Two-sided 95 % quantiles of Student's t, by degrees of freedom.
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262, 10: 2.228, 12: 2.179, 15: 2.131, 20: 2.086, 30: 2.042}


def t975(df: int) -> float:
    """Returns the 97.5 % quantile of Student's t (the nearest tabled df at or below)."""
    return T975[max(k for k in T975 if k <= df)] if df < 120 else 1.96


def mean_ci(x: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Returns (mean, half-width of the 95 % interval) over ``axis``."""
    n = x.shape[axis]
    half = t975(n - 1) * x.std(axis=axis, ddof=1) / np.sqrt(n) if n > 1 else 0 * x.mean(axis)
    return x.mean(axis=axis), half


def smooth(x: np.ndarray, w: int) -> np.ndarray:
    """Returns the trailing moving average over ``w`` epochs (shorter at the start)."""
    c = np.cumsum(np.insert(x, 0, 0.0, axis=-1), axis=-1)
    idx = np.arange(1, x.shape[-1] + 1)
    lo = np.maximum(idx - w, 0)
    return (c[..., idx] - c[..., lo]) / (idx - lo)


def evaluate(pops, seed: int, domain, mission_steps: int) -> dict:
    """Returns new-world G and target-seen fraction of 15 test teams of ``pops``."""
    from rover_mj.domain import closest_approach, global_reward
    from rover_mj.learning import rollout

    rng = np.random.default_rng(10_000 + seed)  # the same worlds for every fitness
    n = min(15, pops.pop_size)
    members = pops.test_teams(rng, n)
    worlds = [domain.random_world(rng) for _ in range(n)]

    def policy(s):
        return pops.team_actions(members, s)

    poi_xy = np.stack([w.poi_xy for w in worlds])
    poi_v = np.stack([w.poi_value for w in worlds])
    kw = {"obs_radius": domain.obs_radius, "delta_min": domain.delta_min}
    traj = rollout(policy, worlds, mission_steps, domain)
    g100 = global_reward(traj[:, :101], poi_xy, poi_v, **kw)
    target = np.stack([w.target_xy for w in worlds])[:, None, :]
    closest = closest_approach(traj, target, delta_min=domain.delta_min)[..., 0].min(axis=-1)
    return {"new_world_g": float(g100.mean()),
            "target_seen": float((closest <= domain.obs_radius).mean())}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=1000)
    ap.add_argument("--mission-steps", type=int, default=1000)
    ap.add_argument("--out", default=str(ROOT / "renders" / "learning_curves.png"))
    ap.add_argument("--preset", default=None,
                    help="training preset (default: rover-mj train's default)")
    args = ap.parse_args()
    if args.seeds < 2:
        raise SystemExit("--seeds must be >= 2 for an interval")
    if args.epochs < 1 or args.mission_steps < 100:
        raise SystemExit("--epochs must be >= 1 and --mission-steps >= 100")

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from rover_mj.io import atomic_open, write_json
    from rover_mj.learning import (
        DEFAULT_PRESET,
        PRESETS,
        Populations,
        init_genomes,
        populations_of,
        train,
    )

    base = dataclasses.replace(PRESETS[args.preset or DEFAULT_PRESET], epochs=args.epochs)
    dom = base.domain
    best = {f: [] for f in FITNESSES}
    mean = {f: [] for f in FITNESSES}
    evals = {f: [] for f in (*FITNESSES, "untrained")}
    walls = []
    for fitness in FITNESSES:
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            result = train(dataclasses.replace(base, fitness=fitness), seed)
            walls.append(result.wall_s)
            best[fitness].append(result.best_g)
            mean[fitness].append(result.mean_g)
            evals[fitness].append(evaluate(populations_of(result), seed, dom,
                                           args.mission_steps))
            print(f"{fitness:10s} seed {seed}: train {result.wall_s:5.1f} s, last-50 best "
                  f"{result.best_g[-50:].mean():6.2f} mean {result.mean_g[-50:].mean():6.2f}"
                  f" | new worlds G {evals[fitness][-1]['new_world_g']:6.2f}, target seen "
                  f"{evals[fitness][-1]['target_seen']:.2f}  ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    for seed in range(args.seeds):
        fresh = init_genomes(np.random.default_rng(20_000 + seed),
                             (dom.n_rovers, base.pop_size), base.hidden)
        untrained = Populations(fresh, base.hidden, {"train": base.to_dict()})
        evals["untrained"].append(evaluate(untrained, seed, dom, args.mission_steps))

    summary = {}
    for f in FITNESSES:
        b50 = np.array([x[-50:].mean() for x in best[f]])
        m50 = np.array([x[-50:].mean() for x in mean[f]])
        summary[f] = {"last50_best_g": mean_ci(b50), "last50_mean_g": mean_ci(m50)}
    for f in evals:
        summary.setdefault(f, {})
        for key in ("new_world_g", "target_seen"):
            summary[f][key] = mean_ci(np.array([e[key] for e in evals[f]]))
    plain = {f: {k: [float(v[0]), float(v[1])] for k, v in d.items()}
             for f, d in summary.items()}

    fig = Figure(figsize=(11, 4.2), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2, sharey=True)
    epochs = np.arange(1, args.epochs + 1)
    for ax, data, title in ((axes[0], best, "best team per epoch"),
                            (axes[1], mean, "mean team per epoch")):
        for f in FITNESSES:
            m, h = mean_ci(smooth(np.stack(data[f]), 10))
            ax.plot(epochs, m, color=COLOURS[f], lw=1.3, label=f"{f}")
            ax.fill_between(epochs, m - h, m + h, color=COLOURS[f], alpha=0.25, lw=0)
        ax.set_title(title)
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("episode G (10-epoch moving average)")
    axes[1].legend(title="fitness", loc="center right")
    fig.suptitle(f"Cooperative coevolution, {dom.n_rovers} rovers x {base.pop_size} networks, "
                 f"{dom.n_pois} POIs, {base.steps} steps: mean of {args.seeds} seeds, "
                 f"95 % interval", fontsize=10)
    fig.tight_layout()
    out = Path(args.out)
    with atomic_open(out, "wb") as fh:
        fig.savefig(fh, format="png")
    write_json(out.with_suffix(".json"), {"seeds": args.seeds, "epochs": args.epochs,
                                          "train_wall_s": walls, "summary": plain})

    print(f"\nfinal numbers, mean and 95 % interval over {args.seeds} seeds:")
    print(f"  {'':11s} {'best G (last 50)':>18s} {'mean G (last 50)':>18s} "
          f"{'new worlds G':>16s} {'target seen':>14s}")
    for f in (*FITNESSES, "untrained"):
        s = summary[f]
        cols = [f"{s[k][0]:8.2f} +- {s[k][1]:5.2f}" if k in s else f"{'-':>16s}"
                for k in ("last50_best_g", "last50_mean_g", "new_world_g")]
        ts = s["target_seen"]
        print(f"  {f:11s} {cols[0]:>18s} {cols[1]:>18s} {cols[2]:>16s} "
              f"{ts[0]:7.2f} +- {ts[1]:4.2f}")
    d, g, r = (summary[f]["last50_mean_g"][0] for f in FITNESSES)
    print(f"  mean team G: difference / global = {d / g:.2f}, difference / random = "
          f"{d / r:.1f}, global / random = {g / r:.1f}")
    print(f"wrote {out} and {out.with_suffix('.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
