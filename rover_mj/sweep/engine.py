"""Runs a sweep's trainings and cells as Ray tasks, each finished cell one atomic file.

Ray is an optional extra (``pip install 'rover_mj[ray]'``): by default a local Ray is
started for the run (``ray.init(num_cpus=workers)``, no dashboard) and shut down after
it; with ``address`` the tasks go to an existing cluster (``ray start --head`` on one
machine, ``ray start --address HEAD:6379`` on the others). The driver writes every
result: a cell's file appears whole when its task has finished, so a sweep killed
part-way leaves finished cells and no half-written one, and a rerun runs only the rest.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["MARKER_NAME", "RAY_MISSING", "CellStore", "import_ray", "ray_session", "run_tasks"]

MARKER_NAME = "summary.json"  # written last: the sweep's outputs are complete
RAY_MISSING = ("the sweep runs on Ray, which is not installed: pip install 'rover_mj[ray]' "
               "(or pip install 'ray>=2.9')")


def import_ray():
    """Returns the ray module, or raises UserError saying what to install."""
    from rover_mj.errors import UserError

    try:
        import ray
    except ModuleNotFoundError as exc:
        if exc.name != "ray":
            raise
        raise UserError(RAY_MISSING) from None
    return ray


@contextlib.contextmanager
def ray_session(workers: int | None, address: str | None) -> Iterator:
    """Yields ray, connected: to ``address``, or to a local Ray of ``workers`` CPUs started
    here and shut down on leaving (whatever happens)."""
    ray = import_ray()
    if ray.is_initialized():
        raise RuntimeError("Ray is already initialised in this process")
    kwargs = {"include_dashboard": False, "log_to_driver": False,
              "configure_logging": False}
    if address is None:
        ray.init(num_cpus=workers, **kwargs)
    else:
        try:
            ray.init(address=address, **kwargs)
        except ConnectionError as exc:
            raise ValueError(f"--address {address}: no Ray cluster there ({exc})") from None
    try:
        yield ray
    finally:
        ray.shutdown()


class CellStore:
    """The finished cells of a sweep folder: ``cells/<id>.json``, each written atomically
    with the cell's parameters, options and results."""

    def __init__(self, out: Path) -> None:
        self.dir = Path(out) / "cells"

    def path(self, cid: str) -> Path:
        return self.dir / f"{cid}.json"

    def get(self, cid: str, params: dict) -> dict | None:
        """Returns the stored result of cell ``cid`` if it is there, whole, and for the
        same parameters; else None."""
        p = self.path(cid)
        if not p.is_file():
            return None
        try:
            stored = json.loads(p.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            return None
        from rover_mj.io import to_json

        if to_json(stored.get("params")) != to_json(params):
            return None
        return stored

    def put(self, cid: str, record: dict) -> None:
        from rover_mj.io import write_json

        write_json(self.path(cid), record)


def run_tasks(ray, fn: Callable, jobs: list[tuple[str, tuple]], done: Callable,
              *, label: str, stream=None) -> None:
    """Runs ``fn(*args)`` as one Ray task per job ``(name, args)``; calls ``done(name,
    result)`` in the driver as each finishes, and prints a progress line: done / total,
    elapsed, ETA. A failed task stops the run (the finished ones are kept)."""
    stream = stream or sys.stdout
    if not jobs:
        return
    remote = ray.remote(num_cpus=1, max_retries=0)(fn)
    t0 = time.perf_counter()
    pending = {remote.remote(*args): name for name, args in jobs}
    total, n = len(jobs), 0
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            name = pending.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except ray.exceptions.RayTaskError as exc:
                cause = exc.cause if getattr(exc, "cause", None) is not None else exc
                if isinstance(cause, ValueError | OSError):
                    raise ValueError(f"{label} {name}: {cause}") from None
                raise
            done(name, result)
            n += 1
            elapsed = time.perf_counter() - t0
            eta = elapsed / n * (total - n)
            print(f"{label} {n}/{total} done ({name}), {elapsed:.1f} s elapsed, "
                  f"ETA {eta:.0f} s", file=stream, flush=True)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
