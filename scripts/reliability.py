"""Prints the reliability table of docs/reliability.md: the CLI over the bad-input cases of
tests/test_reliability.py, in-process, each classified.

    PYTHONPATH=. python scripts/reliability.py

A case is refused cleanly when it exits 2 with one line on stderr, no traceback, and
nothing created or changed; a traceback is any exception escaping main() or a traceback
printed; a hang is a refusal slower than HANG_S. (The interruption cases, and their data
loss count, are tests/test_interruption.py's.)
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import test_reliability as t  # noqa: E402

from rover_mj import cli  # noqa: E402


def main() -> int:
    counts = {"tried": 0, "refused cleanly": 0, "tracebacks": 0, "hangs": 0, "other": 0}
    with tempfile.TemporaryDirectory() as tmp:
        with contextlib.redirect_stdout(io.StringIO()):
            paths = t.make_inputs(Path(tmp))
        os.chdir(paths["root"])
        for case in t.CASES:
            before = t.snapshot(paths["root"])
            err, out = io.StringIO(), io.StringIO()
            t0 = time.perf_counter()
            traceback = False
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
                try:
                    code = cli.main(t.fill(case, paths))
                except BaseException:  # noqa: BLE001 - counted, not raised
                    code, traceback = None, True
            seconds = time.perf_counter() - t0
            text = err.getvalue()
            traceback = traceback or "Traceback" in text + out.getvalue()
            counts["tried"] += 1
            if traceback:
                counts["tracebacks"] += 1
            elif seconds >= t.HANG_S:
                counts["hangs"] += 1
            elif (code == 2 and len(text.splitlines()) == 1
                  and t.snapshot(paths["root"]) == before):
                counts["refused cleanly"] += 1
            else:
                counts["other"] += 1
                print(f"not refused cleanly: {' '.join(case)} -> {code} {text!r}",
                      file=sys.stderr)
        os.chdir(ROOT)
    print("| " + " | ".join(counts) + " |")
    print("|" + "---:|" * len(counts))
    print("| " + " | ".join(str(v) for v in counts.values()) + " |")
    return 0 if counts["refused cleanly"] == counts["tried"] else 1


if __name__ == "__main__":
    sys.exit(main())
