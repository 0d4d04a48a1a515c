"""Solves benchmark models and checks each lower bound against a simulation of its policy.

    python scripts/check_pomdp_bounds.py rocksample-7-8 --budget 60 --runs 200

Prints, per model, the bounds at the start belief, the mean discounted return of the
policy over --runs runs of --steps steps with its 95 % interval, widened by the most the
cut at --steps can change a return, whether the lower bound lies inside, and whether
the bounds are consistent with it (the lower bound not above it, the upper not below).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rover_mj.pomdp import simulate, solve
from rover_mj.pomdp.examples import STANDARD_SUITE, benchmark
from rover_mj.pomdp.simulate import truncation_bound


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="*", default=list(STANDARD_SUITE))
    parser.add_argument("--budget", type=float, default=60.0, help="solver seconds")
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for name in args.models:
        model = benchmark(name)
        policy = solve(model, precision=1e-3, timeout=args.budget)
        t0 = time.perf_counter()
        result = simulate(model, policy, runs=args.runs, steps=args.steps,
                          rng=np.random.default_rng(args.seed))
        tail = truncation_bound(model, args.steps)
        lo, hi = result.mean - result.ci95 - tail, result.mean + result.ci95 + tail
        inside = lo <= policy.lower_bound <= hi
        # The policy earns at least its lower bound (it may earn more) and at most V*,
        # which the upper bound bounds: a bound on the wrong side of the interval is wrong.
        valid = policy.lower_bound <= hi and lo <= policy.upper_bound
        print(f"{name}: bounds [{policy.lower_bound:.4f}, {policy.upper_bound:.4f}] after "
              f"{policy.info['seconds']:.1f} s; simulated {result.mean:.4f} +- "
              f"{result.ci95:.4f} ({args.runs} runs x {args.steps} steps, tail {tail:.2g}); "
              f"lower bound inside: {inside}; bounds consistent with it: {valid}; "
              f"simulation {time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
