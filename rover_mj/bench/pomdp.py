"""SARSOP's seconds to a gap of 1e-3: against itself without speed-ups; APPL on a standard suite.

``--suite solver`` (the default). Models: Tiger (discount 0.95, uniform start), the
paper's expertise model (assets/pomdp/expertise.pomdp) and RockSample(4,4), whose
baseline is the same solver on the numpy engine (dense beliefs; ``SolverOptions(sparse=
False)``) instead of the sparse, compiled one. Baselines, run in the same process:

- ``plain``: SARSOP as published, no speed-ups: QMDP initial upper bound, sawtooth
  interpolation, fixed trial precision, no belief merging, no selective deep sampling;
- ``sawtooth``: every speed-up except the exact two-state convex hull, i.e. the upper
  bound APPL uses, which is what makes a long belief chain slow.

The figure is the time until the gap is reached (``seconds_to_gap``; what follows, the
final pruning, is reported apart). The fast solver's is the best of ``--repeat`` runs
(the machine is shared). APPL is not run here: ``--suite standard`` runs it beside.

``--suite standard``: the models of :data:`rover_mj.pomdp.examples.STANDARD_SUITE`
(Tiger, the expertise model and its strict variant, Hallway-like grids of Hallway's and
Hallway2's sizes, a Tag of TagAvoid's size, RockSample(4,4), (5,5), (5,7) and (7,8)),
each written as a ``.pomdp`` file and solved to ``--precision`` or for ``--budget``
seconds by ``rover-mj pomdp solve`` in a process of its own. Per model: the seconds to
the gap (or the gap at the budget), the bounds at the start belief, the sizes of the
vector set and belief tree, the memory the solver held, the seconds to read the file,
solve and write the policy, the whole run's seconds (process start included) and its
peak resident memory (both measured from outside the process, ``os.wait4``); and APPL's
``pomdpsol`` on the same file, beside, where it is installed
(:mod:`rover_mj.pomdp.appl`; ``--appl PATH`` names it), with its whole run's seconds and
peak measured the same way, and the ratios: rover_mj's whole run (wall and CPU seconds),
peak and vectors over APPL's, and how far each bound is ahead of APPL's. APPL's clock is
its CPU time (its --timeout too), ours the wall's: on a loaded machine APPL's run takes
longer than the budget and ours gets less CPU within it, which the CPU column shows.

Beside APPL, the interpreter's floor is measured first, each in a fresh process the same
way: ``python -c pass``, ``import numpy``, the imports of a solve (a two-state solve holds
little more) and a solve of a 9-state RockSample(2,1) on the compiled engine (numba and
its kernels loaded: what every model of more than two states holds before its own
memory). Per model the memory is then judged: the peak within 2x APPL's, or, where 2x
APPL's peak lies below the floor of the model's engine, what the solver holds (vectors,
bound points, beliefs, caches) at most APPL's whole peak. A model that reached the gap
also shows its whole solve (the final pruning included) over its time to the gap."""

from __future__ import annotations

SUITES = ("solver", "standard")


def run(*, suite: str, budget: float, models: str | None, no_appl: bool,
        precision: float, repeat: int, timeout: float, appl: str | None = None) -> dict:
    if suite == "standard":
        return run_standard(budget=budget, models=models, no_appl=no_appl,
                            precision=precision, appl=appl)
    return run_solver(precision=precision, repeat=repeat, timeout=timeout)


def run_standard(*, budget: float, models: str | None, no_appl: bool,
                 precision: float, appl: str | None = None) -> dict:
    import os
    import tempfile
    from pathlib import Path

    from rover_mj.pomdp import write_pomdp
    from rover_mj.pomdp.appl import ApplError, find_pomdpsol, run_pomdpsol
    from rover_mj.pomdp.examples import STANDARD_SUITE, benchmark

    names = STANDARD_SUITE if models is None else tuple(
        m.strip() for m in models.split(",") if m.strip())
    if not names:
        raise ValueError("--models must name at least one model")
    if appl is not None and not (os.path.isfile(appl) and os.access(appl, os.X_OK)):
        raise ValueError(f"--appl {appl}: not an executable file (APPL's pomdpsol)")
    models = {name: benchmark(name) for name in names}  # a bad name fails before any solve
    pomdpsol = None if no_appl else (appl or find_pomdpsol())
    appl_note = pomdpsol or "pomdpsol not on the PATH (rover_mj.pomdp.appl says how to build it)"
    print(f"pomdp standard suite: to a gap of {precision:g} or {budget:g} s per "
          f"model, each `rover-mj pomdp solve` end to end in its own process; APPL: "
          f"{appl_note}")
    out: dict = {"precision": precision, "budget": budget, "appl": pomdpsol,
                 "models": {}}
    if pomdpsol is not None:
        out["floors"] = floors = _floors(
            dense=any(m.n_states <= 2 for m in models.values()),
            sparse=any(m.n_states > 2 for m in models.values()))
        print("  the interpreter's floor, peak MiB / wall s: " + ", ".join(
            f"{FLOORS[k]} {v['peak_rss_mb']:.0f} / {v['total_seconds']:.2f}"
            for k, v in floors.items()), flush=True)
    print(f"  {'model':18s} {'S':>6s} {'A':>3s} {'O':>3s}  {'seconds':>8s} {'gap':>9s} "
          f"{'lower':>10s} {'upper':>10s} {'vectors':>7s} {'beliefs':>7s} {'MB':>6s}  "
          f"{'read':>6s} {'solve':>6s} {'write':>6s} {'total':>6s} {'cpu':>6s} "
          f"{'peakMB':>6s}")
    for name, model in models.items():
        with tempfile.TemporaryDirectory(prefix="rover_mj_bench_") as tmp:
            path = Path(tmp) / f"{name}.pomdp"
            write_pomdp(model, path)
            row = _solve_end_to_end(path, precision, budget)
            row.update(states=model.n_states, actions=model.n_actions,
                       observations=model.n_observations)
            secs = _seconds(row, budget)
            print(f"  {name:18s} {model.n_states:6d} {model.n_actions:3d} "
                  f"{model.n_observations:3d}  {secs} {row['gap']:9.2g} "
                  f"{row['lower_bound']:10.4f} {row['upper_bound']:10.4f} "
                  f"{row['vectors']:7d} {row['beliefs']:7d} {row['solver_mb']:6.1f}  "
                  f"{row['read_seconds']:6.2f} {row['solve_seconds']:6.2f} "
                  f"{row['write_seconds']:6.2f} {row['total_seconds']:6.2f} "
                  f"{row['cpu_seconds']:6.2f} {row['peak_rss_mb']:6.0f}", flush=True)
            if pomdpsol is not None:
                try:
                    theirs = run_pomdpsol(path, precision=precision, timeout=budget,
                                          pomdpsol=pomdpsol)
                except ApplError as exc:
                    theirs = {"error": str(exc)}
                row["appl"] = theirs
                if "error" in theirs:
                    print(f"  {'  APPL':18s} {theirs['error']}")
                else:
                    print(f"  {'  APPL pomdpsol':18s} {'':14s}  "
                          f"{_seconds(theirs, budget)} {theirs['gap']:9.2g} "
                          f"{theirs['lower_bound']:10.4f} {theirs['upper_bound']:10.4f} "
                          f"{theirs['vectors']:7d} {theirs['beliefs']:7d} {'':6s}  "
                          f"{'':6s} {'':6s} {'':6s} {theirs['total_seconds']:6.2f} "
                          f"{theirs['cpu_seconds']:6.2f} {theirs['peak_rss_mb']:6.0f}",
                          flush=True)
                    floor = floors["sparse_solve" if model.n_states > 2 else "imports"]
                    row["ratios"] = ratios = _ratios(row, theirs, floor["peak_rss_mb"])
                    print(f"  {'  rover_mj / APPL':18s} wall {ratios['wall']:.2f}x, cpu "
                          f"{ratios['cpu']:.2f}x, peak "
                          f"{ratios['peak_rss']:.2f}x, vectors {ratios['vectors']:.2f}x; "
                          f"lower {ratios['lower_ahead']:+.4f}, upper "
                          f"{ratios['upper_ahead']:+.4f} ahead: bounds at least APPL's: "
                          f"{'yes' if ratios['bounds_at_least'] else 'NO'}", flush=True)
                    print(f"  {'':18s} memory: {_memory_verdict(row, theirs, ratios)}"
                          + ("" if ratios["solve_over_gap"] is None else
                             f"; whole solve {ratios['solve_over_gap']:.2f}x its time "
                             f"to the gap"), flush=True)
        out["models"][name] = row
    return out


def _ratios(ours: dict, appl: dict, floor_mb: float) -> dict:
    """rover_mj's whole run, peak and vectors over APPL's; by how much each bound is
    ahead of APPL's (higher lower, lower upper), and whether both are at least as good;
    the memory: the solver's own (MiB held) over APPL's peak, and whether 2x APPL's peak
    lies below ``floor_mb``, the peak of our process before any model; where the gap was
    reached, the whole solve over its time to the gap (else None)."""
    lower = ours["lower_bound"] - appl["lower_bound"]
    upper = appl["upper_bound"] - ours["upper_bound"]
    # APPL prints its bounds to 6 significant digits: ahead within that rounding counts
    tol = 5e-6 * max(1.0, abs(appl["lower_bound"]), abs(appl["upper_bound"]))
    peak = ours["peak_rss_mb"] / appl["peak_rss_mb"]
    held = ours["solver_mb"] / appl["peak_rss_mb"]
    below_floor = 2.0 * appl["peak_rss_mb"] < floor_mb
    return {"wall": ours["total_seconds"] / appl["total_seconds"],
            "cpu": ours["cpu_seconds"] / max(appl["cpu_seconds"], 1e-9),
            "peak_rss": peak, "held": held, "floor_mb": floor_mb,
            "vectors": ours["vectors"] / max(appl["vectors"], 1),
            "lower_ahead": lower, "upper_ahead": upper,
            "bounds_at_least": bool(lower >= -tol and upper >= -tol),
            "memory_met": bool(peak <= 2.0 or below_floor and held <= 1.0),
            "two_x_below_floor": bool(below_floor),
            "solve_over_gap": (ours["solve_seconds"] / max(ours["seconds"], 1e-9)
                               if ours["converged"] else None)}


def _memory_verdict(ours: dict, appl: dict, ratios: dict) -> str:
    # One line: the peak within 2x APPL's, or why not and what the solver itself holds.
    if ratios["peak_rss"] <= 2.0:
        return f"peak within 2x APPL's ({ratios['peak_rss']:.2f}x)"
    mb = ours["solver_mb"]
    held = (f"held {mb:.1f} MiB" if mb >= 0.1 else f"held {mb * 1024:.1f} KiB") + (
        f", {ratios['held']:.3f}x APPL's peak of {appl['peak_rss_mb']:.0f} MiB")
    if ratios["two_x_below_floor"]:
        return (f"2x APPL's peak ({2 * appl['peak_rss_mb']:.0f} MiB) is below the floor "
                f"({ratios['floor_mb']:.0f} MiB); {held}: "
                f"{'at most APPL' if ratios['held'] <= 1.0 else 'NOT within'}")
    return f"peak NOT within 2x APPL's ({ratios['peak_rss']:.2f}x); {held}"


#: What each floor measures (``_floors``).
FLOORS = {"python": "`python -c pass`", "numpy": "`import numpy`",
          "imports": "a solve's imports", "sparse_solve": "a 9-state sparse solve"}


def _floors(*, dense: bool, sparse: bool) -> dict:
    """The peak RSS and wall seconds of our process before any model's own memory, each
    run in a fresh process and measured from outside: the interpreter, numpy, the
    imports of ``pomdp solve`` (``dense``), and (``sparse``) a solve on the compiled
    engine of a 9-state RockSample(2,1), which loads numba and its kernels."""
    import sys
    import tempfile
    from pathlib import Path

    from rover_mj.pomdp import write_pomdp
    from rover_mj.pomdp.examples import rock_sample
    from rover_mj.processes import run_measured

    codes = {"python": "pass", "numpy": "import numpy"}
    if dense:
        codes["imports"] = ("from rover_mj.cli import build_parser; build_parser('pomdp'); "
                            "from rover_mj.pomdp import read_pomdp, solve, write_policy")
    out = {}
    for key, code in codes.items():
        done = run_measured([sys.executable, "-c", code], timeout=600.0)
        if done.returncode != 0:
            raise RuntimeError(f"{FLOORS[key]} failed: {done.stderr.strip()[-500:]}")
        out[key] = {"peak_rss_mb": done.peak_rss_mb, "total_seconds": done.seconds}
    if sparse:
        with tempfile.TemporaryDirectory(prefix="rover_mj_bench_") as tmp:
            path = Path(tmp) / "rocksample-2-1.pomdp"
            write_pomdp(rock_sample(2, rocks=((1, 1),)), path)
            row = _solve_end_to_end(path, 1e-3, 60.0)
        out["sparse_solve"] = {k: row[k] for k in ("peak_rss_mb", "total_seconds")}
    return out


def _solve_end_to_end(path, precision: float, budget: float) -> dict:
    """Runs ``rover-mj pomdp solve`` on the file in a fresh process (so that its peak
    resident memory is its own) and returns its figures: the read, solve and write
    seconds, the whole run's (process start included), the peak RSS, bounds and sizes."""
    import json
    import sys

    from rover_mj.processes import run_measured

    policy = path.with_suffix(".policy")
    cmd = [sys.executable, "-c", "import sys; from rover_mj.cli import main; "
           "sys.exit(main(sys.argv[1:]))", "pomdp", "solve", str(path), "-o", str(policy),
           "--precision", repr(precision), "--timeout", repr(budget), "--json"]
    done = run_measured(cmd, timeout=budget + 600.0)
    if done.returncode != 0:
        raise RuntimeError(f"pomdp solve {path.name} failed ({done.returncode}): "
                           f"{done.stderr.strip()[-500:]}")
    got = json.loads(done.stdout.strip().splitlines()[-1])
    row = {k: got[k] for k in ("converged", "lower_bound", "upper_bound", "gap", "vectors",
                               "beliefs", "backups", "read_seconds", "solve_seconds",
                               "write_seconds", "memory_held_mb", "file_mapped_mb")}
    row["seconds"] = got["seconds_to_gap"] if got["converged"] else got["seconds"]
    row["solver_mb"] = got["memory_mb"]
    row["total_seconds"] = done.seconds
    row["cpu_seconds"] = done.cpu_seconds
    row["peak_rss_mb"] = done.peak_rss_mb  # measured from outside, as APPL's is
    return row


def _seconds(row: dict, budget: float) -> str:
    # The seconds to the gap, or "> budget" where it was not reached.
    return f"{row['seconds']:8.2f}" if row["converged"] else f"{'>' + format(budget, 'g'):>8s}"


def run_solver(*, precision: float, repeat: int, timeout: float) -> dict:
    from rover_mj.pomdp import SolverOptions, load_expertise, solve
    from rover_mj.pomdp.examples import rock_sample, tiger

    if not precision > 0:
        raise ValueError(f"--precision must be > 0, got {precision}")
    if repeat < 1:
        raise ValueError(f"--repeat must be >= 1, got {repeat}")
    variants = {
        "rover_mj": SolverOptions(),
        "sawtooth": SolverOptions(hull_1d=False),
        "plain": SolverOptions(fib=False, hull_1d=False, deep_sampling=False,
                               merge_beliefs=False, adaptive_precision=False),
    }
    # RockSample(4,4): the sparse, compiled engine against the numpy one (dense beliefs).
    engines = {"rover_mj": SolverOptions(), "numpy": SolverOptions(sparse=False)}
    models = {"tiger": (tiger(), variants), "expertise": (load_expertise()[0], variants),
              "rocksample-4-4": (rock_sample(4, 4), engines)}
    out: dict = {"precision": precision}
    print(f"pomdp: seconds to a gap of {precision:g} at the start belief")
    for name, (model, model_variants) in models.items():
        runs = {}
        for label, opts in model_variants.items():
            best = None
            for _ in range(repeat if label == "rover_mj" else 1):
                pol = solve(model, precision=precision, timeout=timeout,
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
        for label in runs:
            if label != "rover_mj":
                out[f"{name}_speedup_vs_{label}"] = runs[label].info["seconds_to_gap"] / fast
        if model.n_states == 2:
            after = runs["rover_mj"].info["seconds"] - fast
            print(f"    (rover_mj then spends {after:.3f} s on the final pruning)")
    return out
