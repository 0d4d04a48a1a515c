"""Detectors, the sweep's statistics, and rover-mj sweep on a local Ray (num_cpus=2)."""

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import RUN_TAG_VARIABLE, descendants

from rover_mj import cli
from rover_mj.mission import Introspection, IntrospectionConfig
from rover_mj.mission.calibration import stretch_scores
from rover_mj.mission.detectors import (
    ConformalDetector,
    CusumDetector,
    ThresholdDetector,
    conformal_patience,
)
from rover_mj.mission.statistics import median_interval, wilson

ROOT = Path(__file__).resolve().parents[1]
FIXED = ["--backend", "kinematic", "--duration", "40", "--teams", "2"]


# ---------------------------------------------------------------------------- detectors
def test_cusum_asks_after_h_over_k_steps_of_silence_and_starts_again():
    d = CusumDetector(2, k=0.25, h=2.5)
    asks = []
    for _ in range(25):
        d.update(d.ask(), np.array([0.0, 5.0]), None, None, np.array([True, True]))
        asks.append(d.ask().copy())
    asks = np.array(asks)
    assert np.flatnonzero(asks[:, 0]).tolist() == [9, 19]  # S = 0.25 t reaches 2.5 at t = 10
    assert not asks[:, 1].any()  # a scoring rover's statistic stays at 0


def test_threshold_waits_for_judging():
    d = ThresholdDetector(3, 0.5)
    d.update(None, None, np.array([0.1, 0.1, 0.9]), None, np.array([False, True, True]))
    assert d.ask().tolist() == [False, True, False]


def _runs(rng, n, steps=60, rovers=1):
    """Synthetic stepwise signals (n, steps, rovers): zero 60 % of the time."""
    return rng.exponential(1.0, (n, steps, rovers)) * (rng.random((n, steps, rovers)) > 0.6)


def _asks(signal, config, patience) -> bool:
    """Whether a team with the conformal detector at ``patience`` asks during the run
    ``signal`` (T+1, R): the mission's own Introspection layer."""
    layer = Introspection(signal.shape[1], config,
                          ConformalDetector(signal.shape[1], config.low_threshold, patience, 0.1))
    return any([layer.step(s) for s in signal])


def test_conformal_scores_by_hand_and_the_false_alarm_rate():
    rng = np.random.default_rng(5)
    config = IntrospectionConfig(window=3, low_threshold=0.2, high_threshold=0.5, grace=8)
    cal = _runs(rng, 39)
    cal[0, :5] = 0.0  # judged from its first positive step on
    cal[1] = 0.0  # never scores: judged from the grace's end on
    # Independently: each run's longest stretch of running averages (W = 3) below 0.2,
    # over the steps judged (from the first positive one, or the 8th at the latest).
    scores = []
    for r in cal[:, :, 0]:
        first = np.flatnonzero(r > 0)
        start = min(first[0] if first.size else len(r), 8)
        avg = [r[max(0, t - 2):t + 1].mean() for t in range(len(r))]
        best = cur = 0
        for a in avg[start:]:
            cur = cur + 1 if a < 0.2 else 0
            best = max(best, cur)
        scores.append(best)
    assert scores[1] == 60 - 8
    np.testing.assert_array_equal(stretch_scores(cal, config), scores)
    assert conformal_patience(scores, 0.1) == sorted(scores)[35]  # ceil(0.9 * 40) = 36
    assert conformal_patience(scores, 0.02) == math.inf  # ceil(0.98 * 40) = 40 > 39
    # The team asks with a patience below a run's score, and not at or above it.
    for run, score in zip(cal[:12], scores[:12], strict=True):
        assert not _asks(run, config, score)
        assert score == 0 or _asks(run, config, score - 1)
    # Fresh runs from the same source score higher, a false alarm, at most alpha of the
    # time (on average over calibrations): 300 calibrations of 39 runs, one fresh run each.
    all_scores = stretch_scores(_runs(rng, 300 * 40), config).reshape(300, 40)
    alarms = sum(c[-1] > conformal_patience(c[:-1], 0.1) for c in all_scores)
    assert alarms / 300 <= 0.1 + 2 * math.sqrt(0.1 * 0.9 / 300)


@pytest.mark.parametrize("rule", ["majority", "all"])
def test_conformal_scores_bound_the_team_rules(rule):
    config = IntrospectionConfig(window=2, low_threshold=0.3, high_threshold=0.5, grace=0,
                                 signal="local", team_rule=rule)
    runs = _runs(np.random.default_rng(2), 20, steps=40, rovers=3)
    for run, score in zip(runs, stretch_scores(runs, config), strict=True):
        assert not _asks(run, config, score)  # at the patience of the score: no alarm
        assert score == 0 or _asks(run, config, score - 1)  # the largest that asks


def test_wilson_and_median_interval_against_tables():
    p, lo, hi = wilson(5, 10)
    assert p == 0.5 and round(lo, 4) == 0.2366 and round(hi, 4) == 0.7634
    x = np.arange(10.0)[::-1]
    assert median_interval(x) == (4.5, 1.0, 8.0)  # n = 10: x_(2) and x_(9)
    assert median_interval([3.0]) == (3.0, 3.0, 3.0)
    assert all(math.isnan(v) for v in median_interval([]))


# ---------------------------------------------------------------------------- bad --set
@pytest.mark.parametrize("sets, words", [
    (["colour=1,2"], "unknown key"),
    (["seed="], "empty value list"),
    (["window=3,,4"], "empty value list"),
    (["window=0,5"], "--set window=0"),
    (["backend=kinematic,warp"], "--set backend=warp"),
    (["z_novice=0.5:0.5:0.5"], "summing to 1"),
])
def test_bad_set_is_one_line_exit_2(tmp_path, capsys, sets, words):
    argv = ["sweep", "--out", str(tmp_path / "s"), "--policies", str(tmp_path), *FIXED]
    for s in sets:
        argv += ["--set", s]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1
    assert not (tmp_path / "s").exists()


def test_without_ray_the_sweep_says_what_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails as if not installed
    assert cli.main(["sweep", "--out", str(tmp_path / "s"), "--policies", str(tmp_path),
                     *FIXED]) == 2
    assert "pip install 'rover_mj[ray]'" in capsys.readouterr().err


def test_ray_is_imported_only_when_a_sweep_runs():
    from conftest import modules_after

    assert modules_after("import rover_mj, rover_mj.cli, rover_mj.sweep.run; "
                         "rover_mj.cli.build_parser()", ["ray"]) == []


def test_a_ray_that_fails_to_start_is_one_line_and_its_words_are_kept(tmp_path, capfd,
                                                                      monkeypatch):
    import logging
    import tempfile

    from rover_mj.errors import UserError
    from rover_mj.sweep.engine import ray_session

    ray = pytest.importorskip("ray")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))

    def init(**kwargs):  # says things as Ray does: its C++ core on fd 2, its logger
        os.write(2, b"[2026-12-24 18:44:09,533 I 6106 6106] gcs_client.cc:1: no GCS\n")
        logging.getLogger("ray").warning("a warning of Ray's")
        raise RuntimeError("Failed to start the GCS.\n  See the log.")

    monkeypatch.setattr(ray, "init", init)
    with pytest.raises(UserError) as raised, ray_session(None, "auto"):
        pass
    log = next(tmp_path.glob("rover-mj-ray-*.log"))
    assert str(raised.value) == f"Ray failed: Failed to start the GCS. See the log. " \
                                f"(Ray's output: {log})"
    assert log.read_text() == "[2026-12-24 18:44:09,533 I 6106 6106] gcs_client.cc:1: " \
                              "no GCS\na warning of Ray's\n"
    assert capfd.readouterr() == ("", "")
    assert logging.getLogger("ray").handlers  # Ray's own handler is back

    monkeypatch.setattr(ray, "init", lambda **kwargs: os.write(2, b"started\n"))
    monkeypatch.setattr(ray, "shutdown", lambda: os.write(2, b"stopped\n"))
    with ray_session(None, "auto"):
        print("the sweep's own line", file=sys.stderr)
    assert capfd.readouterr() == ("", "the sweep's own line\n")
    assert list(tmp_path.glob("rover-mj-ray-*.log")) == [log]  # this one's is removed


def test_an_address_where_no_cluster_listens_is_one_line():
    from rover_mj.sweep.engine import ray_session

    pytest.importorskip("ray")
    address = f"127.0.0.1:{_free_port()}"  # Ray's driver would wait for it without end
    with pytest.raises(ValueError) as raised, ray_session(None, address):
        pass
    assert str(raised.value) == f"--address {address}: no Ray cluster there " \
                                "(Connection refused)"


# ---------------------------------------------------------------------------- on Ray
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "train"
    assert cli.main(["train", "--out", str(out), "--preset", "paper", "--epochs", "3",
                     "--pop", "6", "--seed", "3"]) == 0
    return out


@pytest.fixture(scope="module")
def policies(trained):
    pytest.importorskip("ray")
    return trained


def test_conformal_calibration_is_cached_deterministic_and_of_mission_length(
        trained, monkeypatch):
    import dataclasses

    from rover_mj.learning import load_policies
    from rover_mj.mission import MissionConfig, make_backend, run_missions
    from rover_mj.mission import calibration as cal
    from rover_mj.mission.experiment import test_setup

    pops, domain = load_policies(str(trained))
    config = MissionConfig(duration=50)
    shapes = []
    real = cal.stretch_scores
    monkeypatch.setattr(cal, "stretch_scores",
                        lambda s, c: shapes.append(np.shape(s)) or real(s, c))
    before = set((trained / "calibration").glob("*.json"))
    first = cal.cached_no_change_scores(trained, pops, domain, config, 4, 7)
    # Scores of 7 no-change runs of the mission's length: T + 1 = 51 steps each.
    assert shapes == [(7, 51, pops.n_rovers)] and len(first["scores"]) == 7
    (cached,) = set((trained / "calibration").glob("*.json")) - before
    # Independently: the first 7 missions of the calibration's generator in which the
    # target is never seen, and the team that asks below its score and not at it.
    rng = cal.calibration_rng(4)
    members = np.concatenate([pops.test_teams(rng, pops.pop_size) for _ in range(4)])
    worlds = [domain.random_world(rng) for _ in members]
    records = run_missions(make_backend("kinematic"), worlds,
                           lambda s: pops.team_actions(members, s), config,
                           introspection=False)
    unseen = [r for r in records if r.change_time is None][:7]
    assert len(unseen) == 7  # (within the first batch, for this training)
    for r, score in zip(unseen, first["scores"], strict=True):
        assert not _asks(r.signal, config.introspection_config, score)
        assert score == 0 or _asks(r.signal, config.introspection_config, score - 1)
    # Apart from the test worlds of the same seed.
    _, test_worlds = test_setup(pops, domain, 6, 4)
    assert not any(np.allclose(w.poi_xy, t.poi_xy) for w in worlds for t in test_worlds)
    # Read back from the cache, and the same when computed again (another batch order
    # cannot come in: the batches are fixed).
    assert cal.cached_no_change_scores(trained, pops, domain, config, 4, 7) == first
    assert len(shapes) == 1
    cached.unlink()
    assert cal.cached_no_change_scores(trained, pops, domain, config, 4, 7) == first
    # Another length or seed is another calibration.
    longer = cal.cached_no_change_scores(trained, pops, domain,
                                         dataclasses.replace(config, duration=80), 4, 7)
    assert shapes[-1] == (7, 81, pops.n_rovers) and longer != first
    assert cal.cached_no_change_scores(trained, pops, domain, config, 5, 7) != first
    assert len(set((trained / "calibration").glob("*.json")) - before) == 3


def test_a_cell_the_experiment_refuses_stops_the_sweep_before_it_runs(policies, tmp_path,
                                                                      capsys):
    out = tmp_path / "s"
    assert cli.main(["sweep", "--out", str(out), "--policies", str(policies), *FIXED,
                     "--set", "teams=2,7"]) == 2
    err = capsys.readouterr().err
    assert "teams must be in [1, 6]" in err and "teams=7" in err and err.count("\n") == 1
    assert not list((out / "cells").glob("*.json"))


def sweep(out, policies, *extra, workers=2):
    """Runs rover-mj sweep --json in this process; returns (its JSON, seconds)."""
    import contextlib
    import io

    buf = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(buf):
        status = cli.main(["sweep", "--out", str(out), "--policies", str(policies), *FIXED,
                           "--workers", str(workers), "--json", *extra])
    assert status == 0, buf.getvalue()
    return json.loads(buf.getvalue().strip().splitlines()[-1]), time.perf_counter() - t0


SETS = ["--set", "seed=0,1", "--set", "detector=pomdp,cusum,conformal", "--set",
        "request_penalty=-20,-5", "--set", "calibration_runs=5"]
FIGURES = ("asked_once", "asked_never", "asked_more_than_once", "request_counts",
           "requests_before_change", "target_seen", "seen_median_first_request_delay",
           "seen_fraction_rovers_reached", "figure_team", "mission", "seed")


def started_by_this_run(pid: int) -> bool:
    """Whether process ``pid`` inherited this test run's tag (tests/conftest.py's RUN_TAG):
    Ray processes of another run on the same machine are not this suite's to count."""
    try:
        environ = Path(f"/proc/{pid}/environ").read_bytes()
    except OSError:  # gone already, or not ours to read
        return False
    return f"{RUN_TAG_VARIABLE}={os.environ[RUN_TAG_VARIABLE]}".encode() in environ.split(b"\0")


def ray_processes(besides: int | None = None) -> set[int]:
    """This run's Ray processes, but those below process ``besides`` (a cluster's)."""
    out = subprocess.run(["pgrep", "-u", str(os.getuid()), "-f", "ray::|raylet|gcs_server"],
                         capture_output=True, text=True)
    return {p for p in map(int, out.stdout.split()) if started_by_this_run(p)} \
        - descendants(besides)


def assert_no_new_ray_processes(before: set[int], wait: float = 20.0,
                                besides: int | None = None) -> None:
    deadline = time.monotonic() + wait
    while (left := ray_processes(besides) - before) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not left, f"Ray processes left behind: {sorted(left)}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(policies):
    """(address, pid of its head) of a one-CPU Ray cluster started with ``ray start`` (in
    a temp dir of its own: a local ray.init does not find it) for this module's tests;
    once they are done it is stopped, and no Ray process may be left."""
    before = ray_processes()
    port = _free_port()
    temp = Path(f"/tmp/rmj{os.getpid()}")
    ray = str(Path(sys.executable).with_name("ray"))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # `ray start --head` refuses to start where there is no ~/.ray/auth_token yet (a
    # machine where Ray never ran, an empty HOME): it makes one first, as Ray says to.
    subprocess.run([ray, "get-auth-token", "--generate"], env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    head = subprocess.Popen([ray, "start", "--head", "--port", str(port), "--num-cpus", "1",
                             "--include-dashboard", "false", "--temp-dir", str(temp),
                             "--block", "--disable-usage-stats"],
                            env=env, stdout=subprocess.DEVNULL,
                            stderr=open(temp.with_suffix(".err"), "wb"),
                            start_new_session=True)
    try:
        # Up, or the test fails saying why (a driver would wait for it without end).
        deadline = time.monotonic() + 120
        while True:
            assert head.poll() is None, temp.with_suffix(".err").read_text()[-2000:]
            assert time.monotonic() < deadline, "ray start --head: no cluster after 120 s"
            with socket.socket() as s, __import__("contextlib").suppress(OSError):
                s.connect(("127.0.0.1", port))
                break
            time.sleep(0.2)
        yield f"127.0.0.1:{port}", head.pid
    finally:
        # SIGTERM to `ray start --block` alone: it stops its Ray and exits within seconds
        # (the same signal to its whole group leaves it waiting some 30 s).
        head.terminate()
        try:
            head.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()
        time.sleep(1)
        with __import__("contextlib").suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGKILL)
        import shutil

        shutil.rmtree(temp, ignore_errors=True)
        temp.with_suffix(".err").unlink(missing_ok=True)
    assert_no_new_ray_processes(before)


def test_sweep_product_resume_determinism_and_experiment_alone(policies, cluster, tmp_path,
                                                               capsys):
    before = ray_processes(besides=cluster[1])
    first, t_first = sweep(tmp_path / "a", policies, *SETS)
    # The product: 2 seeds x (pomdp x 2 penalties + cusum and conformal, which no penalty
    # touches).
    cells = first["cells"]
    assert first["cached"] == 0 and len(cells) == 8
    assert sorted((c["seed"], c["detector"], c.get("request_penalty")) for c in cells) == \
        sorted([(s, "pomdp", r) for s in (0, 1) for r in (-20.0, -5.0)]
               + [(s, d, None) for s in (0, 1) for d in ("cusum", "conformal")])
    assert len(list((tmp_path / "a" / "cells").glob("*.json"))) == 8
    rows = (tmp_path / "a" / "teams.csv").read_text().splitlines()
    assert len(rows) == 1 + 8 * 2
    for name in ("cells.csv", "tradeoff.png", "sweep_seed.png", "sweep_detector.png",
                 "summary.json"):
        assert (tmp_path / "a" / name).is_file()
    # A cell is rover-mj experiment alone with the same options.
    cell = next(c for c in cells if c["seed"] == 1 and c["detector"] == "conformal")
    assert cell["mission"]["detector"]["calibration_runs"] == 5
    capsys.readouterr()
    assert cli.main(["experiment", "--out", str(tmp_path / "alone"), "--policies",
                     str(policies), *FIXED, "--seed", "1", "--detector", "conformal",
                     "--calibration-runs", "5", "--workers", "2", "--json"]) == 0
    alone = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in FIGURES:
        assert cell[key] == alone[key], key
    # A rerun reuses every cell, in well under half the time.
    again, t_again = sweep(tmp_path / "a", policies, *SETS)
    assert again["cached"] == 8 and t_again < t_first / 2
    assert [c["request_counts"] for c in again["cells"]] == \
        [c["request_counts"] for c in cells]
    # One worker (a one-CPU cluster started with `ray start`, by --address) gives the same
    # cells, in the same order, calibrations included.
    import shutil

    shutil.rmtree(policies / "calibration")
    one, _ = sweep(tmp_path / "b", policies, *SETS, "--address", cluster[0])
    assert one["cached"] == 0
    def same(c, folder):  # but the time taken and the folder of the solved POMDPs
        return json.dumps({k: v for k, v in c.items() if k != "seconds"}).replace(
            str(tmp_path / folder), "DIR")

    assert [same(c, "b") for c in one["cells"]] == [same(c, "a") for c in cells]
    assert_no_new_ray_processes(before, besides=cluster[1])  # the local Rays are gone


def test_sweep_killed_part_way_resumes_on_a_cluster(policies, cluster, tmp_path):
    # (A local Ray of a killed sweep ends with it: tests/test_stopping.py.)
    address, head = cluster
    out = tmp_path / "k"
    argv = [sys.executable, "-m", "rover_mj.cli", "sweep", "--out", str(out), "--policies",
            str(policies), *FIXED, "--duration", "1500", "--address", address, "--set",
            "seed=0,1,2,3,4,5", "--json"]  # cells of ~1 s: the kill comes between two
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not list((out / "cells").glob("*.json")) and time.monotonic() < deadline:
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
        with __import__("contextlib").suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    done = [json.loads(p.read_text()) for p in (out / "cells").glob("*.json")]  # all whole
    assert 1 <= len(done) < 6 and not (out / "summary.json").exists()
    result, _ = sweep(out, policies, "--duration", "1500", "--set", "seed=0,1,2,3,4,5",
                      "--address", address)
    assert result["cached"] == len(done) and len(result["cells"]) == 6
    assert [c["seed"] for c in result["cells"]] == list(range(6))
    cells = [json.loads(p.read_text()) for p in (out / "cells").glob("*.json")]
    assert len(cells) == 6 and all(c["params"]["backend"] == "kinematic" for c in cells)
