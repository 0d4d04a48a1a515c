"""rover-mj pomdp: solve a Cassandra .pomdp by SARSOP, and simulate a policy on a model."""

from __future__ import annotations

import time

from .options import floats, ints, seed

DEFAULT_TIMEOUT = 300.0  # seconds: without a limit a large model would run for hours
MAX_RUN_STEPS = 100_000_000  # --runs x --steps of pomdp simulate


def register(sub, common) -> None:
    p = sub.add_parser("pomdp", help="solve POMDPs (SARSOP) and simulate their policies")
    cmds = p.add_subparsers(dest="pomdp_command", metavar="COMMAND", required=True)

    s = cmds.add_parser(
        "solve", parents=[common], help="solve a .pomdp file into an APPL .policy file",
        description="Solve MODEL (Cassandra's .pomdp format) by SARSOP until the gap between "
                    "the upper and lower bound at the start belief is at most --precision, "
                    "and write the alpha vectors in APPL's .policy format.")
    s.add_argument("model", metavar="MODEL", help="the .pomdp file")
    s.add_argument("-o", "--out", metavar="OUT.policy",
                   help="where to write the policy (default: MODEL with .policy)")
    s.add_argument("--precision", type=floats(1e-12, 1e12), default=1e-3,
                   help="target gap at the start belief")
    s.add_argument("--timeout", type=floats(0, 86_400, lo_open=True),
                   default=DEFAULT_TIMEOUT, metavar="S",
                   help="stop after S seconds even if the gap is larger")
    s.add_argument("--max-memory", type=floats(0, 1e9, lo_open=True), default=None,
                   metavar="MB", help="stop once the solver holds more than MB MiB "
                                      "(vectors, bound points, beliefs); default no limit")
    s.set_defaults(func=run_solve)

    m = cmds.add_parser(
        "evaluate", aliases=["simulate"], parents=[common],
        help="simulate a policy: mean discounted return, against its lower bound",
        description="Run a policy on a model from its start belief (as APPL's pomdpeval "
                    "does) and print the mean discounted return with its 95 %% interval, "
                    "beside the policy's own value at the start belief (its lower bound).")
    m.add_argument("model", metavar="MODEL", help="the .pomdp file")
    m.add_argument("policy", metavar="POLICY", help="the .policy file (APPL's XML format)")
    m.add_argument("--runs", type=ints(2, 10_000_000), default=1000, help="independent runs")
    m.add_argument("--steps", type=ints(1, 10_000_000), default=200, help="steps per run")
    m.add_argument("--seed", type=seed, default=0, help="seed of the random generator")
    m.set_defaults(func=run_simulate)

    g = cmds.add_parser(
        "generate", parents=[common], help="write a benchmark model as a .pomdp file",
        description="Write one of the benchmark models built in code (the standard suite "
                    "of `rover-mj bench pomdp --suite standard`) in Cassandra's format, "
                    "for rover-mj pomdp solve or APPL's pomdpsol.")
    g.add_argument("name", metavar="NAME",
                   help="tiger, expertise, expertise-strict, hallway, hallway2, tag-avoid "
                        "or rocksample-N-K (N-K one of 4-4, 5-5, 5-7, 7-8, 11-11)")
    g.add_argument("-o", "--out", metavar="OUT.pomdp", required=True, help="file to write")
    g.set_defaults(func=run_generate)


def run_solve(args) -> dict:
    import sys

    from rover_mj.io import check_input_file, check_output_file
    from rover_mj.memory import resident
    from rover_mj.pomdp import SolverOptions, read_pomdp, solve, write_policy

    model_path = check_input_file(args.model, "MODEL")
    out = check_output_file(args.out if args.out is not None
                            else model_path.with_suffix(".policy"), "-o")
    if out.exists() and out.samefile(model_path) or out.absolute() == model_path.absolute():
        raise ValueError(f"-o {out} is the model itself; name another file for the policy")
    # Each part's seconds, and the process's peak resident memory after each (the peak is
    # the whole process's, as /usr/bin/time would report it: it only grows).
    before = resident()
    t0 = time.perf_counter()
    model = read_pomdp(model_path)
    t1 = time.perf_counter()
    read = resident()
    policy = solve(model, precision=args.precision, timeout=args.timeout,
                   options=SolverOptions(max_memory_mb=args.max_memory))
    t2 = time.perf_counter()
    solved = resident()
    write_policy(policy, out, model_name=model_path.name)
    seconds = {"read_seconds": t1 - t0, "solve_seconds": t2 - t1,
               "write_seconds": time.perf_counter() - t2}
    peak = resident()["peak_mb"]
    memory = {"rss_at_start_mb": before["rss_mb"], "rss_with_model_mb": read["rss_mb"],
              "peak_after_read_mb": read["peak_mb"], "peak_after_solve_mb": solved["peak_mb"],
              "file_mapped_mb": solved["file_mb"]}
    info = policy.info
    if info["converged"]:
        state = "reached"
    elif info["stopped"] == "memory":
        state = f"NOT reached (memory limit {args.max_memory:g} MiB)"
    else:
        state = f"NOT reached (timeout {args.timeout:g} s)"
    print(f"{model_path.name}: {model.n_states} states, {model.n_actions} actions, "
          f"{model.n_observations} observations")
    print(f"  bounds at the start belief [{policy.lower_bound:.6f}, {policy.upper_bound:.6f}]"
          f", gap {info['gap']:.3g}, precision {args.precision:g} {state}")
    held = {k[len("memory_"):-len("_bytes")]: v / 2**20 for k, v in info.items()
            if k.startswith("memory_") and k != "memory_bytes"}
    print(f"  {len(policy)} vectors, {info['trials']} trials, {info['backups']} backups, "
          f"{info['memory_bytes'] / 2**20:.1f} MiB held ("
          + ", ".join(f"{k} {v:.1f}" for k, v in held.items()) + ") -> " + str(out))
    print(f"  read {seconds['read_seconds']:.2f} s, solve {seconds['solve_seconds']:.2f} s, "
          f"write {seconds['write_seconds']:.2f} s; peak resident memory {peak:.0f} MiB")
    llvm = ", numba's LLVM the largest" if "numba" in sys.modules else ""  # sparse solves
    print(f"  resident MiB: {memory['rss_at_start_mb']:.0f} at the start (Python, numpy, "
          f"the toolkit), {memory['rss_with_model_mb']:.0f} with the model read; the peak "
          f"{memory['peak_after_read_mb']:.0f} after reading, "
          f"{memory['peak_after_solve_mb']:.0f} after solving, {peak:.0f} after writing; "
          f"{memory['file_mapped_mb']:.0f} of it mapped from files (shared libraries{llvm})")
    return {"lower_bound": policy.lower_bound, "upper_bound": policy.upper_bound,
            "gap": info["gap"], "converged": info["converged"], "seconds": info["seconds"],
            "seconds_to_gap": info["seconds_to_gap"],
            "vectors": len(policy), "trials": info["trials"], "backups": info["backups"],
            "beliefs": info["nodes"], "stopped": info["stopped"],
            "memory_mb": info["memory_bytes"] / 2**20, "memory_held_mb": held,
            "peak_rss_mb": peak, **memory, **seconds, "policy": str(out)}


def run_simulate(args) -> dict:
    import numpy as np

    from rover_mj.io import check_input_file
    from rover_mj.pomdp import read_policy, read_pomdp, simulate
    from rover_mj.pomdp.simulate import truncation_bound

    if args.runs * args.steps > MAX_RUN_STEPS:
        raise ValueError(f"--runs x --steps is {args.runs * args.steps:.3g}, more than the "
                         f"limit of {MAX_RUN_STEPS:.0e}")
    model = read_pomdp(check_input_file(args.model, "MODEL"))
    policy = read_policy(check_input_file(args.policy, "POLICY"), n_states=model.n_states,
                         n_actions=model.n_actions)
    result = simulate(model, policy, runs=args.runs, steps=args.steps,
                      rng=np.random.default_rng(args.seed))
    value = policy.value(model.start)
    # Cutting runs at --steps moves a return by at most this much.
    tail = truncation_bound(model, args.steps)
    print(f"mean discounted return {result.mean:.4f} +- {result.ci95:.4f} "
          f"(95 % interval, {result.runs} runs of {result.steps} steps, seed {args.seed})")
    where = ("inside" if result.mean - result.ci95 - tail <= value <= result.mean
             + result.ci95 + tail else "OUTSIDE")
    print(f"policy's value at the start belief {value:.4f}: {where} the interval "
          f"(widened by {tail:.2g} for the cut at {args.steps} steps)")
    out = result.to_dict()
    out["seed"] = args.seed
    out["policy_value_at_start"] = value
    out["truncation_bound"] = tail
    out["value_inside_interval"] = where == "inside"
    return out


def run_generate(args) -> dict:
    from rover_mj.io import check_output_file
    from rover_mj.pomdp import write_pomdp
    from rover_mj.pomdp.examples import benchmark

    model = benchmark(args.name)
    out = check_output_file(args.out, "-o")
    write_pomdp(model, out, comment=f"{args.name}, written by rover-mj pomdp generate")
    print(f"{args.name}: {model.n_states} states, {model.n_actions} actions, "
          f"{model.n_observations} observations -> {out}")
    return {"name": args.name, "states": model.n_states, "actions": model.n_actions,
            "observations": model.n_observations, "path": str(out)}
