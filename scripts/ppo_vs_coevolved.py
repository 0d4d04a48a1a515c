#!/usr/bin/env python
"""PPO (Stable-Baselines3) on the kinematic twin against the coevolved team, on the same worlds.

Trains one PPO policy shared by all rovers, each rover an SB3 env credited with its own
difference reward (``RoverVecEnv(per_rover=True)``: the native vector env, no
subprocesses), for ``--minutes`` of wall-clock time. After every rollout the current policy
(deterministic actions) runs 100-step episodes in ``--eval-worlds`` fixed worlds; the
coevolved populations' first ``--teams`` test teams run in the same worlds. Writes
``renders/ppo_vs_coevolved.png`` (the PPO curve of mean G against training time and
environment steps, the coevolved teams' mean G as a line with its range) and
``renders/ppo_vs_coevolved.json``, and prints the final numbers.

Usage: python scripts/ppo_vs_coevolved.py --policies runs/train [--minutes 4] [--seed 0]
(make the policies with ``rover-mj train --out runs/train``; needs ``pip install rover_mj[sb3]``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EVAL_SEED = 10_000  # the evaluation worlds' seeds: EVAL_SEED + k, apart from training's


def evaluate(act, domain, n_worlds: int, steps: int) -> np.ndarray:
    """Returns the episode G (n_worlds,) of a controller ``act``: states (B, R, 8) to
    actions (B, R, 2), in the evaluation worlds."""
    from rover_mj.envs.gym_env import RoverExplorationVectorEnv

    venv = RoverExplorationVectorEnv(num_envs=n_worlds, max_episode_steps=steps,
                                     **domain.to_dict())
    obs, info = venv.reset(seed=[EVAL_SEED + k for k in range(n_worlds)])
    for _ in range(steps):
        obs, _, _, _, info = venv.step(act(obs))
    venv.close()
    return np.asarray(info["G"], dtype=np.float64)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policies", type=Path, default=Path("runs/train"),
                   help="training folder written by `rover-mj train` (runs/train)")
    p.add_argument("--minutes", type=float, default=4.0, help="PPO's training time (4)")
    p.add_argument("--teams", type=int, default=5, help="coevolved test teams (5)")
    p.add_argument("--num-envs", type=int, default=16, help="teams trained in parallel (16)")
    p.add_argument("--eval-worlds", type=int, default=10, help="evaluation worlds (10)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=ROOT / "renders" / "ppo_vs_coevolved.png")
    args = p.parse_args(argv)
    if not (args.policies / "config.json").is_file():
        print(f"ppo_vs_coevolved: no trained policies in {args.policies}/; make them with "
              f"`rover-mj train --out {args.policies}` or pass --policies DIR", file=sys.stderr)
        return 2
    if args.minutes <= 0 or args.teams < 1 or args.num_envs < 1 or args.eval_worlds < 1:
        p.error("--minutes must be > 0 and --teams, --num-envs, --eval-worlds >= 1")
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
    except ImportError:
        print("ppo_vs_coevolved: needs stable-baselines3: pip install 'rover_mj[sb3]'",
              file=sys.stderr)
        return 2

    sys.path.insert(0, str(ROOT))
    from rover_mj.envs.sb3 import RoverVecEnv
    from rover_mj.io import write_json
    from rover_mj.learning import load_populations
    from rover_mj.render.plots import save_figure

    torch.set_num_threads(1)
    pops = load_populations(args.policies)
    domain = pops.domain_config()
    steps = 100
    teams = pops.test_teams(np.random.default_rng(args.seed), min(args.teams, pops.pop_size))
    coevolved = np.array([evaluate(lambda s, m=m: pops.team_actions(
        np.tile(m, (len(s), 1)), s), domain, args.eval_worlds, steps).mean() for m in teams])

    venv = RoverVecEnv(num_envs=args.num_envs, per_rover=True, max_episode_steps=steps,
                       **domain.to_dict())
    venv.seed(args.seed)
    model = PPO("MlpPolicy", venv, n_steps=steps, batch_size=500, n_epochs=5,
                learning_rate=3e-4, gamma=0.99, ent_coef=0.0, seed=args.seed, verbose=0,
                device="cpu")

    def ppo_act(s: np.ndarray) -> np.ndarray:
        a, _ = model.predict(s.reshape(-1, s.shape[-1]).astype(np.float32), deterministic=True)
        return a.reshape(s.shape[:-1] + (2,))

    curve: list[tuple[float, int, float]] = [(0.0, 0, float(evaluate(
        ppo_act, domain, args.eval_worlds, steps).mean()))]
    start, budget = time.perf_counter(), 60.0 * args.minutes
    eval_time = [0.0]

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            return time.perf_counter() - start < budget + eval_time[0]

        def _on_rollout_end(self) -> None:
            t0 = time.perf_counter()
            g = float(evaluate(ppo_act, domain, args.eval_worlds, steps).mean())
            eval_time[0] += time.perf_counter() - t0
            elapsed = time.perf_counter() - start - eval_time[0]
            # Rover-steps over R: team env-steps, comparable to the coevolution's.
            curve.append((elapsed, self.num_timesteps // domain.n_rovers, g))

    model.learn(total_timesteps=10**9, callback=Evaluate())
    venv.close()
    t, env_steps, g = (np.array(c) for c in zip(*curve, strict=True))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(t / 60, g, color="tab:blue", label="PPO, shared policy, difference rewards")
    ax.axhline(coevolved.mean(), color="tab:green",
               label=f"coevolved teams (mean of {len(coevolved)}, range shaded)")
    ax.axhspan(coevolved.min(), coevolved.max(), color="tab:green", alpha=0.15)
    ax.set_xlabel("PPO training time (min, 2 shared CPU cores)")
    ax.set_ylabel(f"episode G, mean over {args.eval_worlds} worlds")
    ax.set_title(f"Kinematic twin, {steps}-step episodes; PPO saw {int(env_steps[-1]):,} "
                 f"team-steps")
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, args.out)
    result = {"ppo_final_G": float(g[-1]), "ppo_best_G": float(g.max()),
              "ppo_team_steps": int(env_steps[-1]), "ppo_minutes": float(t[-1] / 60),
              "coevolved_G": coevolved.tolist(), "coevolved_mean_G": float(coevolved.mean()),
              "eval_worlds": args.eval_worlds, "curve": {"seconds": t.tolist(),
                                                        "team_steps": env_steps.tolist(),
                                                        "G": g.tolist()}}
    write_json(args.out.with_suffix(".json"), result)
    print(f"PPO after {t[-1] / 60:.1f} min ({int(env_steps[-1]):,} team-steps): G = {g[-1]:.3f} "
          f"(best {g.max():.3f}); coevolved teams: G = {coevolved.mean():.3f} "
          f"(range {coevolved.min():.3f} to {coevolved.max():.3f}) on the same "
          f"{args.eval_worlds} worlds; plot: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
