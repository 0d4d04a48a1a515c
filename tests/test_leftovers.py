"""Nothing left behind: train and experiment killed (SIGKILL) or stopped (SIGTERM, to the
command or to its process group as ``timeout`` sends it) leave no empty output folder and
no staging folder that the next run does not remove; SIGTERM is said in one line, as a
Ctrl-C is; no leaked-semaphore warning; a refused sweep creates nothing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import alive, descendants
from conftest import spawn_cli as spawn

from rover_mj import cli
from rover_mj.commands.experiment import load_summary
from rover_mj.io import locked_out_dir, sibling_staging
from rover_mj.learning import FILES as TRAIN_FILES
from rover_mj.learning import load_populations

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["--pop", "20", "--rovers", "2", "--pois", "8", "--steps", "30", "--hidden", "6"]
LONG_TRAIN = ["--epochs", "100000", *SMALL]
LONG_EXPERIMENT = ["--backend", "kinematic", "--duration", "1000", "--teams", "20"]


@pytest.fixture(scope="module")
def policies(tmp_path_factory):
    out = tmp_path_factory.mktemp("leftovers") / "policies"
    assert cli.main(["train", "--out", str(out), "--epochs", "3", *SMALL]) == 0
    return out


def staged(out: Path):
    side = sibling_staging(out)
    return lambda: side.is_dir() and any(side.iterdir())


def running(out: Path):
    return sibling_staging(out).is_dir


def workers(out: Path, proc):
    """The resource tracker and two workers, once the run holds its folder, for a second
    (a worker killed while it starts may say so in a traceback of its own)."""
    since = []

    def cond() -> bool:
        if not (sibling_staging(out).is_dir() and len(descendants(proc.pid)) >= 3):
            return False
        since.append(time.monotonic())
        return since[-1] - since[0] > 1.0

    return cond


def test_killed_or_stopped_runs_leave_nothing_the_next_run_does_not_remove(
        policies, tmp_path):
    jobs = []  # (name, args, moment, how)
    for name, how in (("train_kill", "kill"), ("train_term", "term"),
                      ("train_group", "group")):
        jobs.append((name, ["train", *LONG_TRAIN], running, how))
    jobs.append(("train_kill_staged", ["train", "--epochs", "40", *SMALL], staged, "kill"))
    for name, how in (("exp_kill", "kill"), ("exp_term", "term"), ("exp_group", "group")):
        jobs.append((name, ["experiment", "--policies", str(policies), *LONG_EXPERIMENT,
                            "--workers", "2"], workers, how))
    live = []
    for name, args, moment, how in jobs:
        out = tmp_path / name
        proc = spawn([*args, "--out", str(out)])
        cond = moment(out, proc) if moment is workers else moment(out)
        live.append((name, out, proc, cond, how))
    pending, fired = list(live), {}
    end = time.monotonic() + 150
    while pending and time.monotonic() < end:
        for job in list(pending):
            name, out, proc, cond, how = job
            if proc.poll() is not None:
                pending.remove(job)
            elif cond():
                fired[name] = descendants(proc.pid)
                if how == "group":
                    os.killpg(proc.pid, signal.SIGTERM)
                else:
                    os.kill(proc.pid, signal.SIGKILL if how == "kill" else signal.SIGTERM)
                pending.remove(job)
        time.sleep(0.002)
    for name, out, proc, _, how in live:
        try:
            _, err = proc.communicate(timeout=60)  # the tracker's stderr is the same pipe
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            raise
        err = err.decode()
        assert name in fired, f"{name} ended before its moment: {err}"
        assert "leaked" not in err and "Traceback" not in err, (name, err)
        said = [line for line in err.strip().splitlines() if ": " not in line
                or not line.split(": ", 1)[1][:1].isdigit()]  # not the progress lines
        if how == "kill":
            assert proc.returncode == -signal.SIGKILL
        else:  # stopped as a Ctrl-C stops it
            assert proc.returncode == 143, (name, proc.returncode, err)
            assert said == [f"rover-mj {name.split('_')[0].replace('exp', 'experiment')}: "
                            "interrupted"], (name, err)
        wait = time.monotonic() + 10
        while any(alive(k) for k in fired[name]) and time.monotonic() < wait:
            time.sleep(0.05)
        assert not [k for k in fired[name] if alive(k)], f"{name}: a process outlived it"
        # No output folder at all: nothing was committed, and no empty one was made.
        assert not out.exists(), (name, sorted(p.name for p in out.iterdir()))
        side = sibling_staging(out)
        if how != "kill":
            assert not side.exists(), name  # stopped: it cleaned up after itself
    # The next run into the folder takes over what a killed run left, and removes it.
    for name in ("train_kill", "train_kill_staged"):
        out = tmp_path / name
        assert sibling_staging(out).is_dir()
        assert cli.main(["train", "--out", str(out), "--epochs", "2", *SMALL]) == 0
        assert sorted(p.name for p in out.iterdir()) == sorted(TRAIN_FILES)
        assert not sibling_staging(out).exists()
        load_populations(out)
    out = tmp_path / "exp_kill"
    assert cli.main(["experiment", "--policies", str(policies), "--out", str(out),
                     "--backend", "kinematic", "--duration", "20", "--teams", "2"]) == 0
    assert not sibling_staging(out).exists()
    load_summary(out)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_new_folder_is_locked_before_it_exists(tmp_path, capsys):
    out = tmp_path / "new"
    with locked_out_dir(out, overwrite=False) as held:
        assert held == out and not out.exists()
        lock = f"""
import sys
from rover_mj.io import locked_out_dir
try:
    with locked_out_dir({str(out)!r}, overwrite=True):
        print("took it")
except Exception as exc:
    print(exc)
"""
        got = subprocess.run([sys.executable, "-c", lock], capture_output=True, text=True,
                             env=dict(os.environ, PYTHONPATH=str(ROOT)), check=True)
        assert got.stdout.strip() == f"{out}: another rover-mj process is writing into " \
                                     "this folder"
    assert not out.exists() and not sibling_staging(out).exists()


def test_a_refused_sweep_creates_nothing(policies, tmp_path, capsys):
    bad = tmp_path / "box.toml"
    bad.write_text("[arena]\nobstacles = [{ centre = [50.0, 50.0], size = [20.0, 20.0] }]\n")
    out = tmp_path / "sweep"
    assert cli.main(["sweep", "--set", f"scenario={bad}", "--policies", str(policies),
                     "--out", str(out)]) == 2
    assert "team.start: the start disc" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["box.toml"]
