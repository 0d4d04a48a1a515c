"""Runs a sweep's trainings and cells as Ray tasks, each finished cell one atomic file.

Ray is an optional extra (``pip install 'rover_mj[ray]'``): by default a local Ray is
started for the run (``ray.init(num_cpus=workers)``, no dashboard) and shut down after
it; with ``address`` the tasks go to an existing cluster (``ray start --head`` on one
machine, ``ray start --address HEAD:6379`` on the others), which is left as it was. The
driver writes every result: a cell's file appears whole when its task has finished, so a
sweep killed part-way leaves finished cells and no half-written one, and a rerun runs only
the rest.

A local Ray ends with the sweep, whatever ends it: its processes take no Ctrl-C of the
terminal's (the sweep takes it, and shuts Ray down), and a watcher in a session of its
own (:mod:`.reaper`) kills whatever of that Ray is left once the sweep is gone, even by
SIGKILL. Ray's own processes would otherwise outlive a killed sweep by a minute or more.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["MARKER_NAME", "RAY_MISSING", "CellStore", "import_ray", "ray_session", "run_tasks"]

MARKER_NAME = "summary.json"  # written last: the sweep's outputs are complete
RAY_MISSING = ("the sweep runs on Ray, which is not installed: pip install 'rover_mj[ray]' "
               "(or pip install 'ray>=2.9')")
# The environment variable that marks the processes of a local Ray (see .reaper).
RAY_MARK = "ROVER_MJ_SWEEP_RAY"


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
def _reaped() -> Iterator[str | None]:
    """Starts the reaper (:mod:`.reaper`); yields the NAME=TOKEN that marks the processes
    it ends once this block is left or this process is gone (None where there is no
    /proc: nothing is reaped)."""
    import secrets
    import subprocess

    if not os.path.isdir("/proc"):
        yield None
        return
    entry = f"{RAY_MARK}={os.getpid()}-{secrets.token_hex(8)}"
    reaper = subprocess.Popen([sys.executable, "-I", str(Path(__file__).with_name("reaper.py")),
                               entry], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                              start_new_session=True)
    try:
        yield entry
    finally:
        reaper.stdin.close()  # the reaper ends what is left of the Ray, then exits
        with contextlib.suppress(subprocess.TimeoutExpired):
            reaper.wait(timeout=30)


@contextlib.contextmanager
def _marked(entry: str | None) -> Iterator[None]:
    """Sets the environment variable NAME=TOKEN of ``entry`` while the block runs."""
    if entry is None:
        yield
        return
    name, _, token = entry.partition("=")
    os.environ[name] = token
    try:
        yield
    finally:
        del os.environ[name]


@contextlib.contextmanager
def _ray_log() -> Iterator[Callable]:
    """Keeps Ray's own words off the terminal while the block runs: the records of its
    Python loggers go to a file of their own, and so does this process's stderr while the
    function this yields runs (``quiet(f, *args)``: Ray's C++ core writes lines there
    before its log files are open, such as the one that says it made ``~/.ray/auth_token``
    on its first start). A failure of ``f`` is one line naming the file, which is kept;
    the file is removed at the end otherwise."""
    import logging
    import tempfile

    from rover_mj.errors import USER_ERRORS, UserError

    fd, name = tempfile.mkstemp(prefix="rover-mj-ray-", suffix=".log")
    log = os.fdopen(fd, "a")
    logger = logging.getLogger("ray")
    handlers, propagate = logger.handlers[:], logger.propagate
    logger.handlers, logger.propagate = [logging.StreamHandler(log)], False
    failed = False

    def quiet(f: Callable, *args, **kwargs):
        nonlocal failed
        sys.stderr.flush()
        log.flush()
        saved = os.dup(2)
        os.dup2(log.fileno(), 2)
        try:
            return f(*args, **kwargs)
        except (KeyboardInterrupt, *USER_ERRORS):
            raise
        except Exception as exc:
            failed = True
            raise UserError(f"Ray failed: {' '.join(str(exc).split()) or type(exc).__name__} "
                            f"(Ray's output: {name})") from exc
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)

    try:
        yield quiet
    finally:
        logger.handlers, logger.propagate = handlers, propagate
        log.close()
        if not failed:
            with contextlib.suppress(OSError):
                os.remove(name)


def _check_listening(address: str) -> None:
    """Raises ValueError where nothing listens at ``address`` (HOST:PORT): Ray's driver
    would wait for a cluster there without end."""
    import socket

    host, sep, port = address.rpartition(":")
    if "://" in address or not sep or not port.isdigit():
        return  # another form of address (ray://, auto): Ray's to judge
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=10).close()
    except OSError as exc:
        raise ValueError(f"--address {address}: no Ray cluster there "
                         f"({exc.strerror or exc})") from None


@contextlib.contextmanager
def ray_session(workers: int | None, address: str | None) -> Iterator:
    """Yields ray, connected: to ``address``, or to a local Ray of ``workers`` CPUs started
    here and ended on leaving, or with this process (whatever ends it). Ray's own log lines
    stay off the terminal (:func:`_ray_log`); its failure to start is one line."""
    from rover_mj.processes import sigint_blocked

    ray = import_ray()
    if ray.is_initialized():
        raise RuntimeError("Ray is already initialised in this process")
    kwargs = {"include_dashboard": False, "log_to_driver": False,
              "configure_logging": False}
    with _ray_log() as quiet:
        if address is not None:
            _check_listening(address)
            try:
                quiet(ray.init, address=address, **kwargs)
            except ConnectionError as exc:
                raise ValueError(f"--address {address}: no Ray cluster there ({exc})") from None
            try:
                yield ray
            finally:
                quiet(ray.shutdown)
            return
        with _reaped() as entry:
            try:
                # Ray's processes start with the mark, and with SIGINT blocked: a Ctrl-C at
                # the terminal (which signals the whole process group) reaches this process
                # only, which shuts them down; one during the start is taken after it.
                with _marked(entry), sigint_blocked():
                    quiet(ray.init, num_cpus=workers, **kwargs)
                yield ray
            finally:
                quiet(ray.shutdown)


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
              *, label: str) -> None:
    """Runs ``fn(*args)`` as one Ray task per job ``(name, args)``, two per CPU of the
    cluster at a time; calls ``done(name, result)`` in the driver as each finishes, and
    shows how many are done (:class:`rover_mj.progress.Progress`, of LABELs). A failed
    task stops the run (the finished ones are kept); an error of the user's
    (a rover_mj.errors.UserError or OSError: the task marks its checks' ValueErrors,
    rover_mj.errors.marked_checks) that a task raised is one line naming the job."""
    from rover_mj.errors import UserError
    from rover_mj.progress import Progress

    if not jobs:
        return
    remote = ray.remote(num_cpus=1, max_retries=0)(fn)
    todo = iter(jobs)
    pending: dict = {}

    def submit() -> None:
        room = 2 * max(1, int(ray.cluster_resources().get("CPU", 1))) - len(pending)
        for name, args in itertools.islice(todo, max(0, room)):
            pending[remote.remote(*args)] = name

    # The tasks still running when this stops (an error, a Ctrl-C) end with the driver's
    # job, when ray_session shuts Ray down: no ray.cancel, whose race with a task that
    # finishes at that moment can abort the driver (Ray 2.61's task_manager.cc check).
    with Progress(len(jobs), "sweep", f"{label}s") as bar:
        submit()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            name = pending.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except ray.exceptions.RayTaskError as exc:
                cause = exc.cause if getattr(exc, "cause", None) is not None else exc
                if isinstance(cause, UserError | OSError):
                    raise ValueError(f"{label} {name}: {cause}") from None
                raise
            done(name, result)
            bar.update()
            submit()
