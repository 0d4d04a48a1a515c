"""train and experiment interrupted (SIGINT, SIGKILL) at several moments, and two writers
into one folder.

After any interruption the output folder holds either the old complete result or nothing
that loads as complete; a later --overwrite leaves no leftovers; no process outlives the
killed parent; a second writer is refused at once.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest
from conftest import alive, descendants
from conftest import spawn_cli as spawn

from rover_mj import cli
from rover_mj.commands.experiment import FILES as EXPERIMENT_FILES
from rover_mj.commands.experiment import load_summary
from rover_mj.learning import FILES as TRAIN_FILES
from rover_mj.learning import load_populations

ROOT = Path(__file__).resolve().parents[1]
TRAIN = ["--epochs", "60", "--pop", "6", "--rovers", "2", "--pois", "8", "--steps", "30",
         "--hidden", "6"]
EXPERIMENT = ["--backend", "kinematic", "--duration", "40", "--teams", "4"]


def wait_for(cond, timeout: float, proc: subprocess.Popen) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.002)
    return False


# Moments to interrupt at, as conditions on the output folder (or the process tree).
def started(out, proc):
    return True


def staging(out, proc):
    return (out / ".incomplete").exists()


def staged_png(out, proc):
    d = out / ".incomplete"
    return d.exists() and any(p.suffix in (".png", ".tmp") for p in d.iterdir())


def committing_train(out, proc):
    return not (out / "config.json").exists()


def committing_experiment(out, proc):
    return not (out / "summary.json").exists()


def run_all(jobs, timeout=120):
    """Starts every job, interrupts each at its moment, returns (job, rc, stderr, kids)."""
    live = [(spawn(args), out, moment, sig, delay) for args, out, moment, sig, delay in jobs]
    results = []
    pending = list(live)
    end = time.monotonic() + timeout
    fired: dict[int, set[int]] = {}
    t0 = {id(j): time.monotonic() for j in pending}
    while pending and time.monotonic() < end:
        for job in list(pending):
            proc, out, moment, sig, delay = job
            if proc.poll() is not None:
                pending.remove(job)
                continue
            if time.monotonic() - t0[id(job)] >= delay and moment(out, proc):
                fired[proc.pid] = descendants(proc.pid)
                os.kill(proc.pid, sig)
                pending.remove(job)
        time.sleep(0.001)
    for proc, out, moment, sig, _ in live:
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            raise
        results.append((out, moment.__name__, sig, proc.returncode, err.decode(),
                        fired.get(proc.pid, set())))
    return results


def no_leftovers(out: Path, names) -> None:
    assert sorted(p.name for p in out.iterdir()) == sorted(names)


@pytest.fixture(scope="module")
def old_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("interrupt")
    ref = root / "reference"  # what the interrupted train would write if left alone
    assert cli.main(["train", "--out", str(ref), *TRAIN, "--seed", "7"]) == 0
    return root, load_populations(ref).genomes


PROGRESS = re.compile(r"^[\w ()-]+: \d+/\d+ [\w-]+, ")  # rover_mj.progress's lines


def workers_started(out, proc):
    return len(descendants(proc.pid)) >= 3  # the resource tracker and two workers


def test_train_and_experiment_interrupted_leave_the_old_result_or_nothing(old_runs):
    root, new_genomes = old_runs
    policies = root / "reference"
    old_train = root / "old_train"
    assert cli.main(["train", "--out", str(old_train), *TRAIN, "--seed", "1"]) == 0
    old_exp = root / "old_experiment"
    assert cli.main(["experiment", "--policies", str(policies), "--out", str(old_exp),
                     *EXPERIMENT, "--workers", "1", "--seed", "3"]) == 0
    old_summary = load_summary(old_exp)
    jobs = []
    for i, (moment, sig, workers) in enumerate([
            (workers_started, signal.SIGKILL, "2"), (staging, signal.SIGINT, "1"),
            (committing_experiment, signal.SIGKILL, "1")]):
        out = root / f"exp{i}"
        shutil.copytree(old_exp, out)
        jobs.append((["experiment", "--policies", str(policies), "--out", str(out),
                      *EXPERIMENT, "--workers", workers, "--overwrite"], out, moment, sig,
                     0.5 if moment is workers_started else 0))
    for i, (moment, sig, delay) in enumerate([
            (started, signal.SIGINT, 0.3), (staging, signal.SIGINT, 0),
            (staging, signal.SIGKILL, 0),
            (staged_png, signal.SIGKILL, 0), (committing_train, signal.SIGKILL, 0)]):
        out = root / f"train{i}"
        shutil.copytree(old_train, out)
        jobs.append((["train", "--out", str(out), *TRAIN, "--seed", "7", "--overwrite"],
                     out, moment, sig, delay))
    old_genomes = load_populations(old_train).genomes

    outcomes = []
    for out, moment, sig, rc, err, kids in run_all(jobs):
        if moment != "workers_started":  # a worker that lost its parent mid-start may say so
            assert "Traceback" not in err, err
        if sig == signal.SIGINT and rc != 0:
            # 130 from main(), -SIGINT from an interrupt during the first imports.
            assert rc in (130, -signal.SIGINT) and err.strip().endswith("interrupted"), err
            # One line says it, after any progress lines (a line every few seconds in a log).
            said = [line for line in err.strip().splitlines() if not PROGRESS.match(line)]
            assert len(said) == 1, err
        if moment == "workers_started":
            assert len(kids) >= 3, "the pool's workers were never seen"
        end = time.monotonic() + 10
        while any(alive(k) for k in kids) and time.monotonic() < end:
            time.sleep(0.05)
        assert not [k for k in kids if alive(k)], "a process outlived its killed parent"

        if out.name.startswith("train"):
            try:
                genomes = load_populations(out).genomes
            except (FileNotFoundError, ValueError):
                outcomes.append("nothing")
            else:
                same_old = np.array_equal(genomes, old_genomes)
                assert same_old or np.array_equal(genomes, new_genomes), (moment, sig)
                outcomes.append("old" if same_old else "new")
            # A later --overwrite finishes the job and leaves no leftovers of the killed run.
            assert cli.main(["train", "--out", str(out), *TRAIN, "--seed", "7",
                             "--overwrite"]) == 0
            no_leftovers(out, TRAIN_FILES)
            assert np.array_equal(load_populations(out).genomes, new_genomes)
        else:
            try:
                summary = load_summary(out)
            except (FileNotFoundError, ValueError):
                outcomes.append("nothing")
            else:
                assert summary["seed"] in (3, 0), (moment, sig)
                if summary["seed"] == 3:
                    assert summary == old_summary
                outcomes.append("old" if summary["seed"] == 3 else "new")
            assert cli.main(["experiment", "--policies", str(policies), "--out", str(out),
                             *EXPERIMENT, "--workers", "1", "--overwrite"]) == 0
            no_leftovers(out, EXPERIMENT_FILES + ("summary.json",))
            assert load_summary(out)["seed"] == 0
    assert "old" in outcomes  # some interruptions landed before the commit


LOCK = """
import sys, time
from rover_mj.io import locked_out_dir
with locked_out_dir(sys.argv[1], overwrite=True):
    print("locked", flush=True)
    time.sleep(60)
"""


def test_a_second_writer_is_refused_at_once(old_runs, capsys):
    root, _ = old_runs
    out = root / "locked"
    holder = subprocess.Popen([sys.executable, "-c", LOCK, str(out)], stdout=subprocess.PIPE,
                              env=dict(os.environ, PYTHONPATH=str(ROOT)))
    try:
        assert holder.stdout.readline().strip() == b"locked"
        for args in (["train", "--out", str(out), *TRAIN],
                     ["experiment", "--policies", str(root / "reference"), "--out", str(out),
                      *EXPERIMENT]):
            t0 = time.perf_counter()
            assert cli.main(args) == 2
            assert time.perf_counter() - t0 < 5
            err = capsys.readouterr().err
            assert "another rover-mj process is writing into this folder" in err
            assert len(err.splitlines()) == 1
        assert not out.exists()  # a new folder appears with its files, not before
    finally:
        holder.kill()
        holder.wait()
    assert cli.main(["train", "--out", str(out), *TRAIN]) == 0  # the lock went with it


def test_a_ctrl_c_while_an_npz_is_written_is_taken_once_it_is_whole(tmp_path, monkeypatch):
    # The moment of a train that was interrupted while saving: SIGINT inside zipfile's
    # constructor, after it holds the file and before it is whole (where it makes its
    # lock), which left an object that its finaliser cannot close.
    import gc
    import threading
    import zipfile

    from rover_mj.io import write_npz

    def lock():
        os.kill(os.getpid(), signal.SIGINT)
        return threading.RLock()

    unraisable = []
    monkeypatch.setattr(zipfile, "threading", types.SimpleNamespace(RLock=lock))
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    # Python's own Ctrl-C handler, as at a terminal: a suite run as a background job starts
    # with SIGINT ignored, and an ignored Ctrl-C is (rightly) dropped.
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            write_npz(tmp_path / "a.npz", x=np.arange(3))
    finally:
        signal.signal(signal.SIGINT, before)
    gc.collect()
    assert [u.exc_value for u in unraisable] == [] and list(tmp_path.iterdir()) == []


def test_an_interrupt_raised_inside_generated_code_still_ends_with_the_commands_status(
        tmp_path):
    # A KeyboardInterrupt that leaves code run by exec() of a string (as a dataclass's
    # generated methods are, while modules import in a command's first moments) is noted
    # by CPython as unhandled; under ``python -m`` such a note made the interpreter kill
    # itself by SIGINT after the command had said "interrupted" and returned its status.
    (tmp_path / "probe.py").write_text("""
import argparse, sys
from rover_mj import cli

class Parser:
    def parse_args(self, argv):
        return argparse.Namespace(command="train",
                                  func=lambda args: exec("raise KeyboardInterrupt"))

cli.build_parser = lambda first=None: Parser()
sys.exit(cli.main(["train"]))
""")
    got = subprocess.run([sys.executable, "-m", "probe"], cwd=tmp_path, capture_output=True,
                         text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=60)
    assert (got.returncode, got.stderr.strip()) == (130, "rover-mj train: interrupted")
