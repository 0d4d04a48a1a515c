"""The standard benchmark models against hand-checked entries, the compiled kernels against
numpy, the solver's cached bounds against fresh ones, and the commands around them
(``bench pomdp --suite standard`` with a stand-in pomdpsol, ``pomdp evaluate``,
``pomdp generate``)."""

import json
import math
import os
import stat
import sys
import time

import numpy as np
import pytest

from rover_mj import cli
from rover_mj.pomdp import SolverOptions, kernels, read_pomdp, sarsop, solve
from rover_mj.pomdp.appl import parse_pomdpsol_output
from rover_mj.pomdp.examples import (
    STANDARD_LAYOUTS,
    benchmark,
    hallway,
    rock_sample,
    tag_avoid,
)
from rover_mj.pomdp.sarsop.lower import SparseVectors
from rover_mj.processes import run_measured


def _state(model, x, y, good):
    # good: the set of rocks that are good.
    bits = sum(1 << i for i in good)
    return model.states.index(f"x{x}y{y}r{bits:0{len(model.actions) - 5}b}")


def test_rock_sample_4_4_entries_by_hand():
    m = rock_sample(4, 4)
    assert (m.n_states, m.n_actions, m.n_observations) == (257, 9, 2)
    assert m.discount == 0.95 and not m.is_sparse
    start, rocks = STANDARD_LAYOUTS[4, 4]
    assert start == (0, 2) and rocks == ((3, 1), (2, 1), (1, 3), (1, 0))
    # The start belief: the rover at (0, 2), the 16 rock configurations equally likely.
    on = np.flatnonzero(m.start)
    assert len(on) == 16 and np.allclose(m.start[on], 1 / 16)
    assert all(m.states[s].startswith("x0y2") for s in on)
    north, south, east, west, sample = (m.action_index(a) for a in
                                        ("north", "south", "east", "west", "sample"))
    good, bad = m.observation_index("good"), m.observation_index("bad")
    # Sensing rock 0 at (3, 1) from (0, 2): distance sqrt(10), half-efficiency distance 20.
    s = _state(m, 0, 2, {0})
    eff = (1 + 2 ** (-math.sqrt(10) / 20)) / 2
    check0 = m.action_index("check-0")
    assert m.Z[check0, s, good] == pytest.approx(eff, abs=1e-15)
    assert m.Z[check0, _state(m, 0, 2, set()), bad] == pytest.approx(eff, abs=1e-15)
    # On the rock the sensor is exact; from the far corner it is close to a coin.
    assert m.Z[m.action_index("check-2"), _state(m, 1, 3, {2}), good] == 1.0
    far = (1 + 2 ** (-math.hypot(2, 3) / 20)) / 2  # rock 3 at (1, 0) from (3, 3)
    assert m.Z[m.action_index("check-3"), _state(m, 3, 3, set()), bad] == pytest.approx(far)
    # Moves and sample report "bad" whatever the state: no information.
    assert np.all(m.Z[:5, :, bad] == 1.0)
    # The exit: east from the last column pays 10 and ends; elsewhere east moves one cell.
    exit_state = m.states.index("exit")
    s = _state(m, 3, 1, {1, 2})
    assert m.R[east, s] == 10.0 and m.T[east, s, exit_state] == 1.0
    assert m.T[east, _state(m, 1, 1, {1}), _state(m, 2, 1, {1})] == 1.0
    assert m.terminal[exit_state] and m.terminal.sum() == 1
    # Illegal actions cost 100 and leave the rover where it is.
    for a, cell in ((north, (2, 3)), (south, (2, 0)), (west, (0, 1))):
        s = _state(m, *cell, {0})
        assert m.R[a, s] == -100.0 and m.T[a, s, s] == 1.0
    off_rock = _state(m, 0, 0, {0, 1})
    assert m.R[sample, off_rock] == -100.0 and m.T[sample, off_rock, off_rock] == 1.0
    # Sampling rock 1 at (2, 1): +10 and the rock turns bad if good, -10 if bad.
    s = _state(m, 2, 1, {1, 3})
    assert m.R[sample, s] == 10.0 and m.T[sample, s, _state(m, 2, 1, {3})] == 1.0
    s = _state(m, 2, 1, {3})
    assert m.R[sample, s] == -10.0 and m.T[sample, s, s] == 1.0


def test_the_large_layouts_are_sparse_and_sized_by_the_rule():
    for (n, k), (start, rocks) in STANDARD_LAYOUTS.items():
        assert len(rocks) == k and len(set(rocks)) == k
        assert all(0 <= c < n for xy in rocks + (start,) for c in xy)
    m = rock_sample(7, 8)
    assert (m.n_states, m.n_actions, m.n_observations) == (12545, 13, 2)
    assert m.is_sparse and m.T.nnz == 13 * 12545
    with pytest.raises(ValueError, match="no published layout"):
        rock_sample(6, 6)
    with pytest.raises(ValueError, match="distinct"):
        rock_sample(3, rocks=((1, 1), (1, 1)))


def test_hallway_by_hand():
    m = hallway()
    assert (m.n_states, m.n_actions, m.n_observations) == (60, 5, 17)
    fwd, stay = m.action_index("forward"), m.action_index("stay")
    s = m.states.index("c1-1-east")  # the corridor's west end, facing east
    assert m.T[fwd, s, m.states.index("c2-1-east")] == pytest.approx(0.8)
    assert m.T[fwd, s, s] == pytest.approx(0.2)
    # Walls: ahead open, left (north) wall, behind (west) wall, right (south) open.
    z = m.Z[stay, s]
    walls = m.observation_index("walls0110")  # bits front, left, back, right from bit 0
    assert z[walls] == pytest.approx(0.95 ** 4)
    assert z.argmax() == walls and z[16] == 0.0
    # Into the goal (x 11, y 2) from above, facing south: reward 0.8, then a restart.
    above = m.states.index("c11-1-south")
    assert m.R[fwd, above] == pytest.approx(0.8)
    goal = m.states.index("c11-2-south")
    assert m.Z[stay, goal, 16] == 1.0
    np.testing.assert_allclose(m.T[stay, goal], m.start)
    assert m.start[goal] == 0.0 and np.count_nonzero(m.start) == 56


def test_hallway2_and_tag_avoid_by_hand():
    assert (benchmark("hallway2").n_states, benchmark("hallway2").n_observations) == (92, 17)
    m = tag_avoid()
    assert (m.n_states, m.n_actions, m.n_observations) == (870, 5, 30)
    T = m.dense_T()
    north, east, tag = m.action_index("north"), m.action_index("east"), m.action_index("tag")
    here = m.observation_index("here")
    # The robot at (0, 3), the floor's west end; the opponent two cells east, at (2, 3).
    s = m.states.index("r0-3o2-3")
    # East: the robot to (1, 3), -1; the opponent flees east to (3, 3) or south to (2, 4)
    # with 0.4 each (north is the wall, west comes closer), else stays
    assert m.R[east, s] == -1.0
    assert T[east, s, m.states.index("r1-3o3-3")] == pytest.approx(0.4)
    assert T[east, s, m.states.index("r1-3o2-4")] == pytest.approx(0.4)
    assert T[east, s, m.states.index("r1-3o2-3")] == pytest.approx(0.2)
    assert T[east, s].sum() == pytest.approx(1.0)
    assert m.Z[east, m.states.index("r1-3o2-3")].argmax() == m.observation_index("at1-3")
    # North into the wall: the robot stays, the opponent flees east (0.4) or south (0.4)
    assert T[north, s, m.states.index("r0-3o3-3")] == pytest.approx(0.4)
    assert T[north, s, m.states.index("r0-3o2-4")] == pytest.approx(0.4)
    # Tag: on the opponent's cell +10 and the run ends (tagged is terminal), else -10
    same = m.states.index("r2-3o2-3")
    assert m.R[tag, same] == 10.0 and T[tag, same, m.states.index("r2-3otagged")] == 1.0
    assert m.Z[tag, same, here] == 1.0 and m.R[tag, s] == -10.0
    assert m.terminal.sum() == 29 and m.terminal[m.states.index("r2-3otagged")]
    assert np.count_nonzero(m.start) == 29 * 29


def _random_batch(rng, S, Q, width):
    idx, val, ptr = [], [], [0]
    for _ in range(Q):
        k = int(rng.integers(0, width + 1))
        sup = np.sort(rng.choice(S, size=k, replace=False))
        idx.append(sup)
        val.append(rng.random(k))
        ptr.append(ptr[-1] + k)
    return (np.concatenate(idx).astype(np.int64), np.concatenate(val),
            np.array(ptr, dtype=np.int64))


def test_kernels_match_numpy():
    rng = np.random.default_rng(0)
    S, A, N, P = 40, 3, 25, 30
    idx, val, ptr = _random_batch(rng, S, 12, 8)
    X = np.zeros((12, S))
    for q in range(12):
        X[q, idx[ptr[q]:ptr[q + 1]]] = val[ptr[q]:ptr[q + 1]]
    G = rng.normal(size=(N, S))
    GT = np.zeros((S, 64))
    GT[:, :N] = G.T
    for first in (0, 10, N):
        lo, best = kernels.lower_values(idx, val, ptr, GT, first, N)
        vals = X @ G[first:].T
        if first == N:
            assert np.all(lo == -np.inf)
            continue
        np.testing.assert_allclose(lo, vals.max(axis=1), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(best, first + vals.argmax(axis=1))
    # The sawtooth: points are beliefs with a value below the corners' plane.
    Qfib = rng.normal(size=(S, A)) + 5
    corner = rng.random(S) + 3
    p_idx, p_val, p_ptr = _random_batch(rng, S, P, 3)
    B = np.zeros((P, S))
    for i in range(P):
        B[i, p_idx[p_ptr[i]:p_ptr[i + 1]]] = p_val[p_ptr[i]:p_ptr[i + 1]]
    keep = B.sum(axis=1) > 0
    values = B @ corner - rng.random(P)
    gap = np.zeros(P)
    kernels.point_offsets(p_idx, p_val, p_ptr, P, corner, values, gap)
    np.testing.assert_allclose(gap, values - B @ corner)
    head, chain = np.full(S, -1), np.full(P, -1)
    for i in np.flatnonzero(keep):
        first = p_idx[p_ptr[i]]
        chain[i], head[first] = head[first], i
    scratch = np.zeros(S)
    fib, saw = kernels.upper_parts(idx, val, ptr, Qfib, corner, p_idx, p_val, p_ptr, gap,
                                   head, chain, scratch)
    assert not scratch.any()
    np.testing.assert_allclose(fib, (X @ Qfib).max(axis=1))
    ref = X @ corner
    for q in range(12):
        for i in np.flatnonzero(keep):
            on = B[i] > 0
            if np.all(X[q, on] > 0):
                ref[q] = min(ref[q], X[q] @ corner + (X[q, on] / B[i, on]).min() * gap[i])
    np.testing.assert_allclose(saw, ref, rtol=1e-12)
    # The same sawtooth from points given one by one.
    saw2 = np.full(12, np.inf)
    kernels.points_saw(idx, val, ptr, np.flatnonzero(keep), corner, p_idx, p_val, p_ptr, gap,
                       saw2, scratch)
    np.testing.assert_allclose(saw2, ref, rtol=1e-12)


def test_cached_bounds_equal_fresh_ones():
    model = rock_sample(3, rocks=((0, 2), (2, 1)))
    solver = sarsop.SparseSolver(model, 1e-3, SolverOptions(), timeout=30)
    policy = solver.run()
    engine = solver.engine
    assert policy.info["converged"] and engine.vectors.epoch >= 0
    for node in solver.tree.nodes[::3]:
        idx, val = node.b
        X = kernels.expand(idx, val, engine.t_ptr, engine.t_ind, engine.t_dat, engine.Z,
                           engine.scratch, engine.mark)[:3]
        if node.successor_cache is None:
            continue
        X = engine.live_rows(X)[1]  # the cache holds the successors that can happen
        _, lo_c, best_c, up_c = engine.batch_values(node.successor_cache, *X)
        _, lo_f, best_f, up_f = engine.batch_values(None, *X)
        np.testing.assert_allclose(lo_c, lo_f, atol=1e-12)
        # A cached upper bound may be looser (corners fell since), never below the fresh.
        assert np.all(up_c >= up_f - 1e-12) and np.all(up_f >= lo_f - 1e-9)


def test_solver_reports_memory_and_sizes():
    policy = solve(rock_sample(4, 4), precision=1e-3, timeout=60)
    info = policy.info
    assert info["converged"] and info["vectors"] == len(policy)
    assert 0 < info["memory_bytes"] < 50 * 2**20 and info["nodes"] > 100


PROGRESS = """\
 Time   |#Trial |#Backup |LBound    |UBound    |Precision  |#Alphas |#Beliefs
-------------------------------------------------------------------------------
 0       0       0        -20        92.8206    112.821     4        1
 0.5     12      51       {lo}    {hi}    0.0009     23       125
-------------------------------------------------------------------------------
"""


def test_parse_pomdpsol_output():
    got = parse_pomdpsol_output("Loading ...\n" + PROGRESS.format(lo="19.3713", hi="19.3722"))
    assert got == {"seconds": 0.5, "trials": 12, "backups": 51, "lower_bound": 19.3713,
                   "upper_bound": 19.3722, "gap": 0.0009, "vectors": 23, "beliefs": 125}
    with pytest.raises(RuntimeError, match="no progress table"):
        parse_pomdpsol_output("error: cannot read file")


def test_bench_standard_suite_with_a_stand_in_pomdpsol(tmp_path, capsys, monkeypatch):
    # A stand-in for APPL's pomdpsol: checks its arguments and prints a progress table.
    fake = tmp_path / "pomdpsol"
    fake.write_text("#!/bin/sh\n"
                    "case \"$*\" in *--precision*--timeout*--output*.pomdp) ;; "
                    "*) echo bad args >&2; exit 3;; esac\n"
                    "cat <<'EOF'\n" + PROGRESS.format(lo="19.3713", hi="19.3722") + "EOF\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.delenv("POMDPSOL", raising=False)
    assert cli.main(["bench", "pomdp", "--suite", "standard", "--models",
                     "tiger,rocksample-4-4", "--budget", "30", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["appl"] == str(fake)
    rs = out["models"]["rocksample-4-4"]
    assert rs["states"] == 257 and rs["converged"] and rs["gap"] <= 1e-3
    assert rs["lower_bound"] <= rs["upper_bound"] and rs["vectors"] > 0
    # Each model ran as `pomdp solve` in its own process: its stages and its peak memory.
    stages = rs["read_seconds"] + rs["solve_seconds"] + rs["write_seconds"]
    assert min(rs["read_seconds"], rs["solve_seconds"], rs["write_seconds"]) > 0
    assert stages < rs["total_seconds"] and rs["peak_rss_mb"] > 20
    assert 0 < rs["memory_held_mb"]["vectors"] < rs["solver_mb"] < rs["peak_rss_mb"]
    assert 0 < rs["file_mapped_mb"] < rs["peak_rss_mb"]
    assert rs["appl"]["lower_bound"] == 19.3713 and rs["appl"]["converged"]
    # APPL's whole run, measured from outside as ours is: a shell script, a few MB
    assert 0 < rs["appl"]["total_seconds"] < rs["total_seconds"]
    assert 0 < rs["appl"]["peak_rss_mb"] < 20
    assert out["models"]["tiger"]["lower_bound"] == pytest.approx(19.37, abs=0.01)
    # The ratios: ours over APPL's, and how far each of our bounds is ahead of APPL's
    ratios = rs["ratios"]
    assert ratios["wall"] == pytest.approx(rs["total_seconds"] / rs["appl"]["total_seconds"])
    assert 0 < rs["cpu_seconds"] and 0 <= rs["appl"]["cpu_seconds"] < rs["cpu_seconds"]
    assert ratios["cpu"] == pytest.approx(rs["cpu_seconds"] / max(rs["appl"]["cpu_seconds"],
                                                                  1e-9))
    assert ratios["peak_rss"] == pytest.approx(rs["peak_rss_mb"] / rs["appl"]["peak_rss_mb"])
    assert ratios["vectors"] == pytest.approx(rs["vectors"] / 23)
    assert ratios["lower_ahead"] == pytest.approx(rs["lower_bound"] - 19.3713)
    assert ratios["upper_ahead"] == pytest.approx(19.3722 - rs["upper_bound"])
    # RockSample(4,4) ends near 19.01, far below the stand-in's 19.37: not at least APPL's
    assert ratios["bounds_at_least"] is False
    # The floors, each a fresh process: each adds to the one before (numba's kernels most)
    floors = {k: v["peak_rss_mb"] for k, v in out["floors"].items()}
    assert set(floors) == {"python", "numpy", "imports", "sparse_solve"}
    assert 5 < floors["python"] < floors["numpy"] < floors["imports"] \
        < floors["sparse_solve"] <= rs["peak_rss_mb"]
    assert out["models"]["tiger"]["peak_rss_mb"] >= floors["imports"]
    # The memory against APPL's: what the solver holds over APPL's peak, and whether 2x
    # APPL's peak lies below the floor of the model's engine (the sparse solve's here)
    appl_peak = rs["appl"]["peak_rss_mb"]
    assert ratios["held"] == pytest.approx(rs["solver_mb"] / appl_peak)
    assert ratios["floor_mb"] == floors["sparse_solve"]
    assert ratios["two_x_below_floor"] is (2 * appl_peak < floors["sparse_solve"])
    assert ratios["memory_met"] is (ratios["peak_rss"] <= 2 or ratios["two_x_below_floor"]
                                    and rs["solver_mb"] <= appl_peak)
    # The whole solve (its final pruning too) takes at least its time to the gap
    assert ratios["solve_over_gap"] == pytest.approx(rs["solve_seconds"] / rs["seconds"])
    assert ratios["solve_over_gap"] >= 1.0
    assert out["models"]["tiger"]["ratios"]["floor_mb"] == floors["imports"]
    # --appl names pomdpsol, whatever the PATH holds
    monkeypatch.setenv("PATH", os.environ["PATH"].split(os.pathsep, 1)[1])
    assert cli.main(["bench", "pomdp", "--suite", "standard", "--models", "tiger",
                     "--budget", "30", "--appl", str(fake), "--json"]) == 0
    got = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert got["appl"] == str(fake) and "ratios" in got["models"]["tiger"]
    assert set(got["floors"]) == {"python", "numpy", "imports"}  # no sparse model
    assert cli.main(["bench", "pomdp", "--suite", "standard", "--models", "tiger",
                     "--appl", str(tmp_path / "none")]) == 2
    assert "--appl" in capsys.readouterr().err
    assert cli.main(["bench", "pomdp", "--suite", "standard", "--models", "nope"]) == 2
    assert "unknown benchmark model 'nope'" in capsys.readouterr().err


def test_a_measured_command_reports_its_own_peak_memory_and_stops_at_its_timeout():
    big = run_measured([sys.executable, "-c", "b = bytearray(150 * 2**20); b[::4096] = "
                        "b'x' * len(b[::4096]); print('done')"], timeout=60)
    assert big.returncode == 0 and big.stdout == "done\n" and big.peak_rss_mb > 150
    # the next, small child's peak is its own, not the largest child's so far
    small = run_measured([sys.executable, "-c", "import sys; sys.exit(3)"], timeout=60)
    assert small.returncode == 3 and small.peak_rss_mb < 100 and small.seconds > 0
    # its CPU seconds: a second of a busy loop counts, a second of sleep does not
    busy = run_measured([sys.executable, "-c", "import time\nt = time.process_time()\n"
                         "while time.process_time() - t < 1.0: pass\ntime.sleep(1.0)"],
                        timeout=60)
    assert 1.0 <= busy.cpu_seconds < busy.seconds and busy.seconds >= 2.0
    t0 = time.perf_counter()
    with pytest.raises(TimeoutError, match="ran past 0.5 s"):
        run_measured([sys.executable, "-c", "import time; time.sleep(30)"], timeout=0.5)
    assert time.perf_counter() - t0 < 10


def test_generate_and_evaluate(tmp_path, capsys):
    path = tmp_path / "rs.pomdp"
    assert cli.main(["pomdp", "generate", "rocksample-4-4", "-o", str(path)]) == 0
    model, built = read_pomdp(path), benchmark("rocksample-4-4")
    np.testing.assert_array_equal(model.dense_T(), built.T)
    np.testing.assert_array_equal(model.R, built.R)
    np.testing.assert_allclose(model.Z, built.Z, rtol=0, atol=0)
    policy = tmp_path / "rs.policy"
    assert cli.main(["pomdp", "solve", str(path), "-o", str(policy)]) == 0
    capsys.readouterr()
    assert cli.main(["pomdp", "evaluate", str(path), str(policy), "--runs", "3000",
                     "--steps", "120", "--seed", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    # The mean return agrees with the policy's own value (its lower bound at b0).
    assert out["value_inside_interval"]
    assert abs(out["mean"] - out["policy_value_at_start"]) <= out["ci95"] + \
        out["truncation_bound"]
    assert cli.main(["pomdp", "generate", "rocksample-6-6", "-o", str(path)]) == 2


def test_memory_limit_stops_with_valid_bounds(tmp_path, capsys):
    model = rock_sample(5, 5)
    policy = solve(model, precision=1e-6, timeout=60,
                   options=SolverOptions(max_memory_mb=2))
    info = policy.info
    assert info["stopped"] == "memory" and not info["converged"]
    # It stopped at the first check past the limit: within one check's growth of it.
    assert info["memory_bytes"] < 8 * 2**20
    assert policy.lower_bound <= policy.upper_bound
    assert abs(policy.value(model.start) - policy.lower_bound) < 1e-9
    with pytest.raises(ValueError, match="max_memory_mb"):
        SolverOptions(max_memory_mb=0)
    path = tmp_path / "t.pomdp"
    assert cli.main(["pomdp", "generate", "tiger", "-o", str(path)]) == 0
    assert cli.main(["pomdp", "solve", str(path), "--max-memory", "-1"]) == 2


@pytest.mark.parametrize("engine", ["sparse", "dense"])
def test_pruned_vector_set_is_closed_under_successors(engine):
    # Each kept vector must be the backup of kept vectors: then the policy that acts by
    # the best vector earns at least the set's value at every belief (a pruned successor
    # once let RockSample(7,8)'s lower bound sit 1.4 above its simulated return). Both
    # engines prune by the same rule on models of more than two states (two-state models
    # keep the whole upper surface instead: test_two_state_policy_is_minimal); each
    # vector is rebuilt here from its plan.
    model = rock_sample(3, rocks=((0, 2), (2, 1)))
    build = sarsop.DenseSolver if engine == "dense" else sarsop.SparseSolver
    solver = build(model, 1e-3, SolverOptions())
    vectors = solver.engine.vectors
    dropped = []
    prune = solver.prune

    def counted():
        before = vectors.n
        prune()
        dropped.append(before - vectors.n)

    solver.prune = counted
    policy = solver.run()
    assert policy.info["converged"] and sum(dropped) > 0
    G = policy.vectors
    succ = np.stack(vectors.plans.successors)
    assert len(succ) == len(G) == len(vectors.plans.actions)
    assert succ.min() >= 0 and succ.max() < len(G)
    np.testing.assert_array_equal(succ[:model.n_actions].T, np.arange(model.n_actions)[None]
                                  .repeat(model.n_observations, axis=0))
    T, Z, R, g = model.dense_T(), model.Z, model.R, model.discount
    for i in range(model.n_actions, len(G), 7):
        a = vectors.plans.actions[i]
        alpha = R[a] + g * T[a] @ (Z[a] * G[succ[i]].T).sum(axis=1)
        alpha[model.terminal] = 0.0
        np.testing.assert_allclose(alpha, G[i], rtol=0, atol=1e-9)


# APPL 0.96's pomdpsol on the same files, to a gap of 1e-3 (measured beside rover_mj on
# the 2-core AMD EPYC, docs/pomdp.md): the vectors of its policy.
APPL_VECTORS = {"tiger": 5, "expertise": 424}


@pytest.mark.parametrize("name", ["tiger", "expertise"])
def test_two_state_policy_is_minimal(name):
    # A two-state model's pruning keeps the vectors on the upper surface over the whole
    # simplex. Checked independently: (1) every pruning keeps the set's value at every
    # belief, on a grid and at every crossing of two vectors; (2) the policy is minimal:
    # each vector is the only best one on some piece of the arrangement of all the
    # vectors' lines (brute force over all crossings); (3) no more vectors than APPL's
    # policy; (4) the policy earns its value: at every belief of a grid, the set's value
    # is at most one step of the policy that acts by the best vector, then the set's
    # value again (the Bellman inequality that makes the set a lower bound of the
    # policy's return), within 1e-9.
    model = benchmark(name)
    solver = sarsop.DenseSolver(model, 1e-3, SolverOptions())
    vectors = solver.engine.vectors
    x = np.linspace(0.0, 1.0, 20001)
    B = np.stack([1 - x, x], axis=1)
    lost = []
    prune = solver.prune

    def checked():
        before = vectors.view.copy()
        prune()
        after = vectors.view
        grid = np.concatenate([x, crossings(before)])
        P = np.stack([1 - grid, grid], axis=1)
        lost.append(float(((P @ before.T).max(axis=1) - (P @ after.T).max(axis=1)).max()))

    solver.prune = checked
    policy = solver.run()
    assert policy.info["converged"] and len(lost) >= 2
    assert max(lost) < 1e-9
    G = policy.vectors
    # (2): the pieces of the arrangement are between consecutive crossings
    cuts = np.unique(np.concatenate([[0.0, 1.0], crossings(G)]))
    mid = (cuts[:-1] + cuts[1:]) / 2
    V = np.stack([1 - mid, mid], axis=1) @ G.T
    top = np.sort(V, axis=1)
    alone = top[:, -1] - (top[:, -2] if len(G) > 1 else -np.inf) > 1e-12
    assert set(np.argmax(V, axis=1)[alone]) == set(range(len(G)))
    # (3)
    assert len(G) <= APPL_VECTORS[name]
    # (4)
    T, Z, R, g = model.dense_T(), model.Z, model.R, model.discount
    value = (B @ G.T).max(axis=1)
    a = policy.actions_for(B)
    step = (B * R[a]).sum(axis=1)
    for o in range(model.n_observations):
        X = np.einsum("ns,nst->nt", B, T[a]) * Z[a, :, o]
        step += g * (X @ G.T).max(axis=1)  # p(o) times the set's value at the successor
    assert (value - step).max() < 1e-9
    assert abs(policy.value(model.start) - policy.lower_bound) < 1e-12


def crossings(G):
    """x = b[1] in (0, 1) where two of the vectors (lines over x) are worth the same."""
    c, m = G[:, 0], G[:, 1] - G[:, 0]
    i, j = np.triu_indices(len(G), 1)
    dm = m[j] - m[i]
    ok = dm != 0
    xc = (c[i][ok] - c[j][ok]) / dm[ok]
    return xc[(xc > 0) & (xc < 1)]


def test_vector_store_grows_and_shrinks_in_place():
    # Against a plain list of the same vectors: growing (several times), pruning and the
    # final shrink keep every vector; the buffer is never more than 1.5x the vectors
    # (plus the first 64) and the final matrix is a view of it, not a copy.
    rng = np.random.default_rng(5)
    S, A = 37, 3
    store = SparseVectors(rng.normal(size=(A, S)), 2)
    ref = [store.GT[:, i].copy() for i in range(A)]
    for _ in range(500):
        alpha = rng.normal(size=S)
        store.add(alpha, 0, np.zeros(2, dtype=np.int64))
        ref.append(alpha)
        assert store.buf.size <= S * max(64 + store.n, 1.5 * store.n + 1)
    np.testing.assert_array_equal(store.GT[:, :store.n].T, ref)
    kept = np.concatenate([np.arange(A), np.arange(A, store.n, 3)])
    store.keep(kept)
    ref = [ref[k] for k in kept]
    G = store.matrix()
    np.testing.assert_array_equal(G, ref)
    assert store.buf.size == S * len(ref) and np.shares_memory(G, store.buf)
