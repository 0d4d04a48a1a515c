"""Worker processes that neither take the terminal's Ctrl-C nor outlive their parent.

A Ctrl-C at a terminal sends SIGINT to every process of the foreground process group: to
the command and to every worker it started. Processes started inside
:func:`sigint_blocked` (by ``subprocess``: Ray's) inherit a blocked SIGINT, and those of
:func:`run_in_processes` ignore it, so only the command takes it (and stops its workers,
saying so in one line); :func:`exit_with_parent` makes a worker exit when its parent is
gone, however it was killed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence

__all__ = ["STOPS", "Measured", "check_stop", "exit_with_parent", "quiet_resource_tracker",
           "run_in_processes", "run_measured", "sigint_blocked", "sigint_deferred"]


# The stop signals (SIGINT, SIGTERM) the running command took, recorded by its handler
# (rover_mj.cli). A KeyboardInterrupt that code in between swallows (a SIGTERM in the
# first moments of a training, while its kernels load, was lost in 2 of 40 tries) is
# raised again at the next check (:func:`check_stop`).
STOPS: list[int] = []


def check_stop() -> None:
    """Raises KeyboardInterrupt where the command took a stop signal that has not ended it:
    called where long work reports progress (:class:`rover_mj.progress.Progress`)."""
    if STOPS:
        raise KeyboardInterrupt


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def sigint_blocked() -> Iterator[None]:
    """Blocks SIGINT in this thread while the block runs: the threads, and the processes
    that ``subprocess`` starts inside inherit the block and never take a Ctrl-C
    (multiprocessing's spawned ones do not: :func:`run_in_processes`). A Ctrl-C that comes
    during the block is taken when it ends. Does nothing off the main thread (Python
    takes signals there only)."""
    if not _main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """Takes a Ctrl-C (or a SIGTERM) that comes while the block runs when the block has
    ended, as the handler in place before it would have (KeyboardInterrupt by default for
    SIGINT): the block is not stopped midway. Unlike :func:`sigint_blocked` it holds
    whichever thread the signal reaches (numba's and BLAS's threads do not block it). Does
    nothing off the main thread."""
    if not _main_thread():
        yield
        return
    taken: list[tuple[int, object]] = []
    previous = {sig: signal.signal(sig, lambda signum, frame: taken.append((signum, frame)))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if taken:
            sig, frame = taken[0]
            if previous[sig] == signal.SIG_DFL:
                os.kill(os.getpid(), sig)
            elif callable(previous[sig]):
                previous[sig](sig, frame)


def exit_with_parent(parent: int, stop=None, interval: float = 0.2) -> None:
    """Makes this (worker) process exit as soon as process ``parent`` is gone (a dead
    parent's children are re-parented), or the event ``stop`` is set: a worker pool's
    processes otherwise outlive a parent killed by SIGKILL, and finish their work after
    the parent stopped. Starts a daemon thread that polls both."""

    def gone() -> bool:
        return os.getppid() != parent or (stop is not None and stop.is_set())

    def watch() -> None:
        while not gone():
            time.sleep(interval)
        os._exit(1)

    if gone():
        os._exit(1)
    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _worker_init(parent: int, stop, initializer, initargs) -> None:
    # The command alone takes a Ctrl-C or a SIGTERM sent to its whole process group
    # (``timeout`` sends one), and stops its workers.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    exit_with_parent(parent, stop)
    if initializer is not None:
        initializer(*initargs)


def run_in_processes(fn: Callable, arglists: Sequence[tuple], workers: int, *,
                     initializer: Callable | None = None, initargs: tuple = (),
                     tick: Callable[[], None] | None = None) -> list:
    """Returns ``[fn(*args) for args in arglists]``, each call in one of ``workers``
    fresh (spawned) processes: no forked torch or GL state. ``initializer(*initargs)``
    runs first in each worker (its arguments may be values shared by multiprocessing's
    spawn context); ``tick()`` runs here about once a second while the calls run, and
    after the last. The workers take no Ctrl-C and die with this process; when a call
    raises, or a Ctrl-C stops this process, they are stopped at once and the exception
    propagates (an exception from a worker is the one it raised: rover_mj's exceptions
    pickle)."""
    import concurrent.futures as cf
    import multiprocessing

    quiet_resource_tracker()
    ctx = multiprocessing.get_context("spawn")
    stop = ctx.Event()
    pool = cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init,
                                  initargs=(os.getpid(), stop, initializer, initargs))
    try:
        # The workers start at the first submissions; a spawned process does not inherit
        # a blocked signal but does an ignored one (a Ctrl-C in these milliseconds is lost).
        default = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
        try:
            futures = [pool.submit(fn, *args) for args in arglists]
        finally:
            if default is not None:
                signal.signal(signal.SIGINT, default)
        running = set(futures)
        while running:
            done, running = cf.wait(running, timeout=1.0, return_when=cf.FIRST_EXCEPTION)
            if tick is not None:
                tick()
            for f in done:
                f.result()  # raises the first call's exception
        return [f.result() for f in futures]
    except BaseException:
        stop.set()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


# The spawn context's semaphores are named, and multiprocessing's resource tracker (a
# process of its own) unlinks those its parent left when the parent is gone. After a
# SIGKILL of the command it does so with a "leaked semaphore objects" warning of no use
# to the user (nothing is left): the tracker starts with the interpreter's -W options.
_TRACKER_QUIET = "ignore::UserWarning:multiprocessing.resource_tracker"


def quiet_resource_tracker() -> None:
    """Starts multiprocessing's resource tracker, when this process starts it, without its
    warning of semaphores a killed parent left (it removes them)."""
    import sys

    if _TRACKER_QUIET not in sys.warnoptions:
        sys.warnoptions.append(_TRACKER_QUIET)


@dataclasses.dataclass(frozen=True)
class Measured:
    """A finished command: its exit status, output, wall seconds, peak resident memory
    (MiB, the kernel's own account of that one process, as /usr/bin/time's) and CPU
    seconds (user and system, that process's and its waited-for children's)."""

    returncode: int
    stdout: str
    stderr: str
    seconds: float
    peak_rss_mb: float
    cpu_seconds: float


# A small process between the caller and the command: a child's peak (ru_maxrss) counts
# the image it was forked from, so a command forked from a large process (a test run, a
# benchmark that solved before) would report that process's size as its own peak.
_LAUNCHER = """\
import os, sys
pid = os.fork()
if pid == 0:
    try:
        os.execvp(sys.argv[2], sys.argv[2:])
    finally:
        os._exit(127)
_, status, usage = os.wait4(pid, 0)
with open(sys.argv[1], "w") as f:
    f.write(f"{usage.ru_maxrss} {usage.ru_utime + usage.ru_stime!r}")
sys.exit(os.waitstatus_to_exitcode(status) % 256)
"""


def run_measured(cmd: Sequence[str], *, timeout: float, cwd=None) -> Measured:
    """Runs ``cmd`` to its end and measures it: wall seconds, its CPU seconds and its
    peak resident memory as the kernel counts them for that process alone (``os.wait4``
    in a small launcher, as /usr/bin/time does). Past ``timeout`` seconds it is killed and
    TimeoutError raised."""
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory(prefix="rover_mj_measured_") as tmp:
        usage = os.path.join(tmp, "maxrss")
        with open(os.path.join(tmp, "out"), "w+") as out, \
                open(os.path.join(tmp, "err"), "w+") as err:
            t0 = time.perf_counter()
            proc = subprocess.Popen([sys.executable, "-S", "-E", "-c", _LAUNCHER, usage,
                                     *cmd], stdout=out, stderr=err, cwd=cwd,
                                    start_new_session=True)
            try:  # its own session: a Ctrl-C or the timeout here ends it and the command
                returncode = proc.wait(timeout=timeout)
            except BaseException as exc:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                if isinstance(exc, subprocess.TimeoutExpired):
                    raise TimeoutError(f"{cmd[0]} ran past {timeout:g} s") from None
                raise
            seconds = time.perf_counter() - t0
            out.seek(0)
            err.seek(0)
            stdout, stderr = out.read(), err.read()
        with open(usage) as f:
            peak_kb, cpu = f.read().split()
    return Measured(returncode, stdout, stderr, seconds, int(peak_kb) / 1024, float(cpu))
