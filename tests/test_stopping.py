"""Errors in worker processes, grids too large, and sweeps and experiments stopped by
Ctrl-C or kill -9: one line (exit 2, or 130 for a Ctrl-C) and no process left behind.

The processes of a run are found by an environment variable set for it alone (every
process it starts inherits it), from /proc.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import pickle
import pkgutil
import re
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from conftest import default_sigint

import rover_mj
from rover_mj import cli

ROOT = Path(__file__).resolve().parents[1]
TRAIN = ["--epochs", "2", "--pop", "4", "--rovers", "2", "--pois", "8", "--steps", "30",
         "--hidden", "6"]

SECONDS = r"(?:\d+ min )?\d+ s"  # a duration as rover_mj.progress writes it

pytestmark = pytest.mark.skipif(not Path("/proc/self/environ").exists(),
                                reason="lists processes from /proc")


# ---------------------------------------------------------------------------- errors
def project_exceptions() -> list[type[BaseException]]:
    """Every exception type that a module of rover_mj defines."""
    for module in pkgutil.walk_packages(rover_mj.__path__, "rover_mj."):
        importlib.import_module(module.name)
    found, todo = set(), [BaseException]
    while todo:
        for sub in todo.pop().__subclasses__():
            if sub not in found:
                found.add(sub)
                todo.append(sub)
    return sorted((t for t in found if t.__module__.startswith("rover_mj.")),
                  key=lambda t: (t.__module__, t.__qualname__))


# The arguments of the types whose __init__ takes more than a message.
ARGS = {"PomdpFormatError": ("expected a number, got 'x'", 3, "model.pomdp")}


def test_every_exception_of_rover_mj_pickles():
    types = project_exceptions()
    names = {t.__name__ for t in types}
    assert {"UserError", "OutputExistsError", "Interrupted", "PomdpFormatError",
            "PolicyFormatError"} <= names
    for t in types:
        exc = t(*ARGS.get(t.__name__, ("what is wrong",)))
        back = pickle.loads(pickle.dumps(exc))
        assert type(back) is t and str(back) == str(exc) and back.args == exc.args, t
        assert vars(back) == vars(exc), t


def test_an_error_raised_in_a_worker_process_is_the_one_it_raised(tmp_path):
    from rover_mj.pomdp import PomdpFormatError, read_pomdp
    from rover_mj.processes import run_in_processes

    bad = tmp_path / "bad.pomdp"
    bad.write_text("discount: 0.9\ngarbage\n")
    with pytest.raises(PomdpFormatError) as raised:
        run_in_processes(read_pomdp, [(bad,)], 1)
    assert raised.value.line == 2 and str(raised.value).startswith(f"{bad}:2: ")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("stopping") / "train"
    assert cli.main(["train", "--out", str(out), *TRAIN, "--seed", "1"]) == 0
    return out


def test_a_bad_model_is_refused_before_any_worker_starts(trained, tmp_path, capsys):
    bad = tmp_path / "bad.pomdp"
    bad.write_text("garbage\n")
    fixed = ["--policies", str(trained), "--backend", "kinematic", "--duration", "30",
             "--pomdp", str(bad)]
    assert cli.main(["mission", *fixed]) == 2  # in this process
    fixed += ["--teams", "2"]
    alone = capsys.readouterr().err.split("error: ", 1)[1]
    assert alone.startswith(f"{bad}:1: expected a statement")
    assert cli.main(["experiment", *fixed, "--out", str(tmp_path / "e"), "--workers", "2"]) == 2
    assert capsys.readouterr().err == f"rover-mj experiment: error: {alone}"
    sweep = ["sweep", *fixed, "--out", str(tmp_path / "s"), "--set", "seed=1,2"]
    assert cli.main(sweep) == 2
    assert capsys.readouterr().err == f"rover-mj sweep: error: {alone}"
    assert not (tmp_path / "e").exists() and not (tmp_path / "s").exists()
    assert cli.main([*sweep, "--set", "hazard=0.1"]) == 2  # a model and its variants
    assert "--pomdp gives the cells' expertise model" in capsys.readouterr().err
    assert cli.main([*sweep, "--detector", "cusum"]) == 2  # a model no cell would use
    assert capsys.readouterr().err.endswith("error: --pomdp goes with --detector pomdp\n")


def test_a_grid_beyond_the_limit_is_refused_at_once(tmp_path, capsys):
    from rover_mj.sweep.cells import MAX_CELLS

    values = ",".join(map(str, range(1000)))
    t0 = time.perf_counter()
    assert cli.main(["sweep", "--policies", str(tmp_path), "--out", str(tmp_path / "s"),
                     "--set", f"seed={values}", "--set", f"duration={values[2:]}"]) == 2
    assert time.perf_counter() - t0 < 10
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "1000 seed x 999 duration" in err
    assert f"999,000 cells, more than a sweep's limit of {MAX_CELLS:,}" in err
    assert not (tmp_path / "s").exists()


# ---------------------------------------------------------------------------- stopping
def started(pid: int) -> str | None:
    """The start time of process ``pid`` (None: gone, or a zombie)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return None if stat[0] == "Z" else stat[19]


def marked(mark: str) -> set[tuple[int, str]]:
    """The live processes (pid, start time) whose environment holds ``mark``."""
    found = set()
    for name in filter(str.isdigit, os.listdir("/proc")):
        try:
            env = Path(f"/proc/{name}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if mark.encode() in env and (t := started(int(name))) is not None:
            found.add((int(name), t))
    return found


def below(pid: int) -> set[tuple[int, str]]:
    """The live processes (pid, start time) below ``pid``, from /proc/PID/task/*/children
    (a Ray agent's environment was seen to read empty: its mark alone may miss it)."""
    found, todo = set(), [pid]
    while todo:
        p = todo.pop()
        for kids in Path(f"/proc/{p}/task").glob("*/children"):
            try:
                text = kids.read_text()
            except OSError:
                continue
            for k in map(int, text.split()):
                if (t := started(k)) is not None and (k, t) not in found:
                    found.add((k, t))
                    todo.append(k)
    return found


def alive(procs: set[tuple[int, str]]) -> dict[int, str]:
    """Those of ``procs`` still alive: pid -> command line."""
    out = {}
    for pid, t in procs:
        if started(pid) == t:
            with contextlib.suppress(OSError):
                out[pid] = Path(f"/proc/{pid}/cmdline").read_bytes().replace(
                    b"\0", b" ").decode(errors="replace")[:80]
    return out


def takes_sigint(pid: int) -> bool:
    """Whether process ``pid`` does not ignore SIGINT now (/proc/PID/status): a command
    ignores it for the moment it starts its worker processes (a Ctrl-C then is lost:
    rover_mj.processes.run_in_processes)."""
    with contextlib.suppress(OSError):
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigIgn:"):
                return not int(line.split()[1], 16) >> (signal.SIGINT - 1) & 1
    return False


def start(tmp_path: Path, args: list[str], env: dict) -> tuple[subprocess.Popen, str]:
    """Starts ``rover-mj ARGS`` in a process group of its own (as a shell starts a job),
    with the variables ``env`` besides this process's; returns it and the mark of its
    processes."""
    mark = f"ROVER_MJ_TEST_RUN={uuid.uuid4().hex}"
    env = {**os.environ, **env, "PYTHONPATH": str(ROOT),
           mark.split("=")[0]: mark.split("=")[1]}
    proc = subprocess.Popen([sys.executable, "-m", "rover_mj.cli", *args], env=env,
                            stdout=open(tmp_path / "stdout", "wb"),
                            stderr=open(tmp_path / "stderr", "wb"), start_new_session=True,
                            preexec_fn=default_sigint)
    return proc, mark


def wait_until(cond, proc: subprocess.Popen, timeout: float = 120) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert proc.poll() is None, (proc.returncode, proc.args)
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def stop(proc: subprocess.Popen, mark: str, how: str) -> int:
    """Stops ``proc`` as ``how`` says: "ctrl-c" (SIGINT to its process group, as a
    terminal sends it) or "kill -9" (SIGKILL to it alone); returns its status after
    checking that none of its processes (those below it then, and any with its mark) is
    alive a few seconds later."""
    ours = below(proc.pid)
    assert len(ours) >= 2  # its workers
    if how == "ctrl-c":
        os.killpg(proc.pid, signal.SIGINT)
    else:
        os.kill(proc.pid, signal.SIGKILL)
    try:
        status = proc.wait(60)
        end = time.monotonic() + 5
        while (left := alive(ours | marked(mark))) and time.monotonic() < end:
            time.sleep(0.1)
        assert not left, f"processes left behind: {left}"
    finally:
        for pid in alive(ours | marked(mark)):
            os.kill(pid, signal.SIGKILL)
    return status


@pytest.mark.parametrize("how", ["ctrl-c", "kill -9"])
def test_a_stopped_sweep_leaves_no_process_and_says_what_it_kept(trained, tmp_path, how,
                                                                first_start):
    import shutil

    from rover_mj.pomdp.expertise import EXPERTISE_MODEL

    pytest.importorskip("ray")
    out = tmp_path / "s"
    # Enough cells that the sweep is still running when its first progress line shows
    # (5 s in), on a fast machine too: 6 ended in under 5 s on one.
    n = 24
    model = shutil.copy(EXPERTISE_MODEL, tmp_path / "model.pomdp")  # the cells' --pomdp
    proc, mark = start(tmp_path, [
        "sweep", "--out", str(out), "--policies", str(trained), "--backend", "kinematic",
        "--duration", "1500", "--teams", "2", "--workers", "1",
        "--set", "seed=" + ",".join(map(str, range(n))), "--pomdp", str(model)],
        first_start)  # Ray's first start on a machine: its own lines stay off stderr
    # Stopped once the progress shows (in a log: a line every 5 s as cells finish).
    wait_until(lambda: "sweep: " in (tmp_path / "stderr").read_text(), proc)
    status = stop(proc, mark, how)
    kept = [json.loads(p.read_text()) for p in (out / "cells").glob("*.json")]  # all whole
    assert 1 <= len(kept) < n and not (out / "summary.json").exists()
    assert kept[0]["summary"]["mission"]["detector"]["pomdp"] == str(model)
    assert (tmp_path / "stdout").read_text() == \
        f"sweep: {n} cells, 0 complete, {n} to run on a local Ray (--workers 1)\n"
    *progress, last = (tmp_path / "stderr").read_text().splitlines()
    if how == "ctrl-c":
        assert status == 130
        assert not list((tmp_path / "tmp").glob("rover-mj-ray-*"))  # Ray's words, removed
        assert last == (f"rover-mj sweep: interrupted: {len(kept)} of {n} cells are complete "
                        f"under {out / 'cells'}; the same command runs the rest")
    else:
        assert status == -signal.SIGKILL
        progress.append(last)
    assert progress and all(
        (m := re.fullmatch(rf"sweep: (\d+)/{n} cells, {SECONDS}(, about {SECONDS} left)?", x))
        and 1 <= int(m[1]) < n for x in progress), progress


@pytest.mark.parametrize("how", ["ctrl-c", "kill -9"])
def test_a_stopped_experiment_leaves_no_worker(trained, tmp_path, how, first_start):
    proc, mark = start(tmp_path, [
        "experiment", "--out", str(tmp_path / "e"), "--policies", str(trained), "--backend",
        "kinematic", "--duration", "1500", "--teams", "4", "--workers", "2"], first_start)
    # Stopped as soon as both workers exist (the resource tracker, 2 workers) and the
    # command takes a Ctrl-C again: still starting (importing), the moment at which a
    # worker that takes the Ctrl-C prints a traceback.
    wait_until(lambda: len(below(proc.pid)) >= 3 and takes_sigint(proc.pid), proc)
    status = stop(proc, mark, how)
    if how == "ctrl-c":
        assert status == 130
        *progress, last = (tmp_path / "stderr").read_text().splitlines()
        assert last == "rover-mj experiment: interrupted"
        assert all(x.startswith("experiment: ") for x in progress), progress
    else:
        assert status == -signal.SIGKILL
    assert not (tmp_path / "e" / "summary.json").exists()
