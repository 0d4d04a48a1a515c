"""APPL's ``pomdpsol`` (the SARSOP authors' C++ solver) as a baseline, when it is installed.

Nothing needs it: :func:`find_pomdpsol` returns None where ``pomdpsol`` is not on the
PATH (or named by ``$POMDPSOL``), and the benchmark then reports our solver alone. To
build it (APPL 0.96 from its public source; gcc 12 needs ``-fcommon``; on this project's
machines ``../shared/anchors/appl/build.sh`` builds it from a copy of that source)::

    git clone https://github.com/AdaCompNUS/sarsop && cd sarsop/src
    make CFLAGS="-O3 -fcommon" CXXFLAGS="-O3 -fcommon" pomdpsol
    export PATH=$PWD:$PATH

:func:`run_pomdpsol` solves a ``.pomdp`` file and reads the figures off the last row of
the progress table that ``pomdpsol`` prints (``Time |#Trial |#Backup |LBound |UBound
|Precision |#Alphas |#Beliefs``).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from rover_mj.processes import run_measured

__all__ = ["ApplError", "find_pomdpsol", "parse_pomdpsol_output", "run_pomdpsol"]

_COLUMNS = ("seconds", "trials", "backups", "lower_bound", "upper_bound", "gap", "vectors",
            "beliefs")


class ApplError(RuntimeError):
    """pomdpsol failed or printed nothing this module can read."""


def find_pomdpsol() -> str | None:
    """Returns the path of ``pomdpsol`` ($POMDPSOL, else the PATH's), or None."""
    named = os.environ.get("POMDPSOL")
    if named:
        return named if os.access(named, os.X_OK) else None
    return shutil.which("pomdpsol")


def parse_pomdpsol_output(text: str) -> dict:
    """Returns the figures of the last row of pomdpsol's progress table."""
    last = None
    for line in text.splitlines():
        fields = line.split()
        if len(fields) != len(_COLUMNS):
            continue
        try:
            values = [float(f) for f in fields]
        except ValueError:
            continue
        last = values
    if last is None:
        raise ApplError("pomdpsol printed no progress table")
    out = dict(zip(_COLUMNS, last, strict=True))
    for key in ("trials", "backups", "vectors", "beliefs"):
        out[key] = int(out[key])
    return out


def run_pomdpsol(model_path: str | Path, *, precision: float, timeout: float,
                 pomdpsol: str | None = None) -> dict:
    """Solves ``model_path`` with pomdpsol to ``precision`` or for ``timeout`` seconds and
    returns its figures (keys of :func:`parse_pomdpsol_output`, plus ``converged``, the
    whole run's ``total_seconds``, ``cpu_seconds`` and ``peak_rss_mb``)."""
    exe = pomdpsol or find_pomdpsol()
    if exe is None:
        raise ApplError("pomdpsol is not on the PATH")
    with tempfile.TemporaryDirectory(prefix="rover_mj_appl_") as tmp:
        cmd = [exe, "--precision", repr(float(precision)), "--timeout", repr(float(timeout)),
               "--output", str(Path(tmp) / "out.policy"), str(model_path)]
        try:
            done = run_measured(cmd, timeout=timeout + 120.0, cwd=tmp)
        except TimeoutError as exc:
            raise ApplError(f"pomdpsol ran past {timeout + 120:g} s") from exc
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
        raise ApplError(f"pomdpsol exited with status {done.returncode}: {tail[0]}")
    out = parse_pomdpsol_output(done.stdout)
    # its own gap column: the bounds it prints are rounded to 6 digits (Tiger's 19.3711 /
    # 19.3721 for a gap of 0.00098)
    out["converged"] = out["gap"] <= precision
    out["total_seconds"] = done.seconds  # the whole run: load, solve, write
    out["peak_rss_mb"] = done.peak_rss_mb
    # pomdpsol's clock, and so its --timeout and the seconds it prints, is its CPU time
    # (times()): on a loaded machine it runs longer than its budget in wall seconds.
    out["cpu_seconds"] = done.cpu_seconds
    return out
