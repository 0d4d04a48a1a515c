"""The floor of a Python solve beside APPL's whole run on the two-state models.

    python scripts/pomdp_start.py --runs 9 --appl $(../shared/anchors/appl/build.sh)

Runs, interleaved, each in a fresh process measured from outside
(:func:`rover_mj.processes.run_measured`: wall and CPU seconds, peak RSS): ``python -c
pass``, ``import numpy``, ``import numba``, the imports of ``rover-mj pomdp solve``, a
9-state RockSample(2,1) solved on the compiled engine (numba's kernels loaded), and
``rover-mj pomdp solve`` and APPL's ``pomdpsol`` on Tiger and the expertise model with
their seconds to the gap of 1e-3. Prints the best and median of each over ``--runs``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

from rover_mj.pomdp import write_pomdp
from rover_mj.pomdp.appl import find_pomdpsol, parse_pomdpsol_output
from rover_mj.pomdp.examples import benchmark
from rover_mj.processes import run_measured

MODELS = ("tiger", "expertise")


def commands(tmp: Path, appl: str) -> dict[str, list[str]]:
    py = sys.executable
    cmds = {
        "python -c pass": [py, "-c", "pass"],
        "import numpy": [py, "-c", "import numpy"],
        "import numba": [py, "-c", "import numba"],
        "a solve's imports": [py, "-c", "from rover_mj.cli import build_parser; "
                              "build_parser('pomdp'); "
                              "from rover_mj.pomdp import read_pomdp, solve, write_policy"],
        "a 9-state compiled solve": [py, "-c", "from rover_mj.pomdp import solve; "
                                     "from rover_mj.pomdp.examples import rock_sample; "
                                     "solve(rock_sample(2, rocks=((1, 1),)))"],
    }
    for name in MODELS:
        model = tmp / f"{name}.pomdp"
        write_pomdp(benchmark(name), model)
        cmds[f"rover_mj {name}"] = [
            py, "-c", "import sys; from rover_mj.cli import main; sys.exit(main(sys.argv[1:]))",
            "pomdp", "solve", str(model), "-o", str(tmp / f"{name}.policy"), "--json"]
        cmds[f"APPL {name}"] = [appl, str(model), "--precision", "0.001",
                                "-o", str(tmp / f"{name}.appl.policy")]
    return cmds


def to_gap(name: str, stdout: str) -> float | None:
    if name.startswith("rover_mj"):
        return json.loads(stdout.strip().splitlines()[-1])["seconds_to_gap"]
    if name.startswith("APPL"):
        return parse_pomdpsol_output(stdout)["seconds"]
    return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=9, help="runs of each command")
    parser.add_argument("--appl", help="APPL's pomdpsol (default: $POMDPSOL, the PATH's)")
    args = parser.parse_args()
    appl = args.appl or find_pomdpsol()
    if appl is None or args.runs < 1:
        print("pomdp_start.py: needs --appl PATH (APPL's pomdpsol) and --runs >= 1",
              file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="rover_mj_start_") as tmp:
        cmds = commands(Path(tmp), appl)
        got: dict[str, list[tuple]] = {k: [] for k in cmds}
        for _ in range(args.runs):
            for name, cmd in cmds.items():
                done = run_measured(cmd, timeout=300.0)
                if done.returncode != 0:
                    print(f"{name} failed: {done.stderr.strip()[-300:]}", file=sys.stderr)
                    return 1
                got[name].append((done.seconds, done.cpu_seconds, done.peak_rss_mb,
                                  to_gap(name, done.stdout)))
    for name, runs in got.items():
        wall, cpu, peak, gap = (sorted(col) if col[0] is not None else None
                                for col in zip(*runs, strict=True))
        line = (f"{name:26s} wall {wall[0]:.3f} / {statistics.median(wall):.3f} s, cpu "
                f"{cpu[0]:.3f} / {statistics.median(cpu):.3f} s, peak median "
                f"{statistics.median(peak):.1f} MiB")
        if gap is not None:
            line += f", to the gap {gap[0]:.3f} / {statistics.median(gap):.3f} s"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
