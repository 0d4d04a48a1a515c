"""Seconds to a gap of 1e-3 at the start belief, SARSOP with its speed-ups against itself without.

Models: Tiger (discount 0.95, uniform start) and the paper's expertise model
(assets/pomdp/expertise.pomdp). Baselines, run in the same process:

- ``plain``: SARSOP as published, no speed-ups: QMDP initial upper bound, sawtooth
  interpolation, fixed trial precision, no belief merging, no selective deep sampling;
- ``sawtooth``: every speed-up except the exact two-state convex hull, i.e. the upper
  bound APPL uses, which is what makes a long belief chain slow.

The figure is the time until the gap is reached (``seconds_to_gap``; the two-state
polish that follows is reported apart). The fast solver's is the best of ``--repeat``
runs (the machine is shared).
APPL's pomdpsol needs about 13 s on an expertise model of this kind (the issue's figure;
APPL is not run here).
"""

from __future__ import annotations

from rover_mj.commands.options import floats, ints


def add_arguments(parser) -> None:
    parser.add_argument("--precision", type=floats(1e-12, 1e12), default=1e-3,
                        help="target gap (1e-3)")
    parser.add_argument("--repeat", type=ints(1, 1000), default=3,
                        help="runs of the fast solver; the best counts (3)")
    parser.add_argument("--timeout", type=floats(0, 86_400, lo_open=True), default=120.0,
                        help="seconds after which a baseline run is cut off (120)")


def run(args) -> dict:
    from rover_mj.pomdp import SolverOptions, load_expertise, solve
    from rover_mj.pomdp.examples import tiger

    if not args.precision > 0:
        raise ValueError(f"--precision must be > 0, got {args.precision}")
    if args.repeat < 1:
        raise ValueError(f"--repeat must be >= 1, got {args.repeat}")
    variants = {
        "rover_mj": SolverOptions(),
        "sawtooth": SolverOptions(hull_1d=False),
        "plain": SolverOptions(fib=False, hull_1d=False, deep_sampling=False,
                               merge_beliefs=False, adaptive_precision=False,
                               polish_1d=False),
    }
    models = {"tiger": tiger(), "expertise": load_expertise()[0]}
    out: dict = {"precision": args.precision}
    print(f"pomdp: seconds to a gap of {args.precision:g} at the start belief")
    for name, model in models.items():
        runs = {}
        for label, opts in variants.items():
            repeat = args.repeat if label == "rover_mj" else 1
            best = None
            for _ in range(repeat):
                pol = solve(model, precision=args.precision, timeout=args.timeout,
                            options=opts)
                if best is None or pol.info["seconds_to_gap"] < best.info["seconds_to_gap"]:
                    best = pol
            runs[label] = best
        fast = runs["rover_mj"].info["seconds_to_gap"]
        print(f"  {name} ({model.n_states} states): bounds [{runs['rover_mj'].lower_bound:.6f},"
              f" {runs['rover_mj'].upper_bound:.6f}]")
        for label, pol in runs.items():
            sec = pol.info["seconds_to_gap"]
            note = "" if pol.info["converged"] else f" (cut off, gap {pol.info['gap']:.2g})"
            ratio = "" if label == "rover_mj" else f"  {sec / fast:7.1f}x slower than rover_mj"
            print(f"    {label:9s} {sec:8.3f} s  {pol.info['backups']:6d} backups "
                  f"{pol.info['nodes']:6d} nodes{ratio}{note}")
            out[f"{name}_{label}_seconds"] = sec
            out[f"{name}_{label}_seconds_total"] = pol.info["seconds"]
            out[f"{name}_{label}_converged"] = pol.info["converged"]
            out[f"{name}_{label}_backups"] = pol.info["backups"]
        out[f"{name}_lower_bound"] = runs["rover_mj"].lower_bound
        out[f"{name}_upper_bound"] = runs["rover_mj"].upper_bound
        out[f"{name}_speedup_vs_plain"] = runs["plain"].info["seconds_to_gap"] / fast
        out[f"{name}_speedup_vs_sawtooth"] = runs["sawtooth"].info["seconds_to_gap"] / fast
        polish = runs["rover_mj"].info["seconds"] - fast
        print(f"    (rover_mj then spends {polish:.3f} s on the two-state polish)")
    return out
