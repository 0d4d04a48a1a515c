"""BatchedPhysicsRovers: B teams in one mujoco.batch, bit for bit each team stepped alone."""

from __future__ import annotations

import copy
import dataclasses
import pickle
import threading

import numpy as np
import pytest

pytest.importorskip("mujoco.batch", reason="mujoco.batch came with MuJoCo 3.17")

from rover_mj.domain import random_world  # noqa: E402
from rover_mj.domain.arena import Obstacle  # noqa: E402
from rover_mj.physics import BatchedPhysicsRovers, PhysicsRovers  # noqa: E402
from rover_mj.physics import batch as batch_module  # noqa: E402


def state(backend, b: int) -> tuple[np.ndarray, ...]:
    d = backend.datas[b]
    return d.qpos.copy(), d.qvel.copy(), d.qacc_warmstart.copy(), d.ctrl.copy()


def assert_same(x: tuple[np.ndarray, ...], y: tuple[np.ndarray, ...]) -> None:
    for u, v in zip(x, y, strict=True):
        assert np.array_equal(u, v)


@pytest.mark.parametrize(("threads", "per_call"), [(2, 16), (3, 1)])
def test_a_team_in_a_batch_is_the_team_stepped_alone_bit_for_bit(threads, per_call,
                                                                 monkeypatch):
    # Five teams: 1 and 3 share a world (team 3 follows team 1's commands for 2 steps,
    # then parts), so the batch steps subsets of its teams as well as all of them; on two
    # threads (teams 0, 2, 4 and 1, 3), or on three one team a call (team 3's simulation
    # then copied from another thread's batch).
    monkeypatch.setattr(batch_module, "TEAMS_PER_CALL", per_call)
    rng = np.random.default_rng(0)
    worlds = [random_world(rng) for _ in range(4)]
    worlds.insert(3, dataclasses.replace(worlds[1]))
    commands = rng.uniform(-1.5, 1.5, (4, 5, 5, 2))
    commands[:2, 3] = commands[:2, 1]
    batch = BatchedPhysicsRovers(threads=threads)
    batch.reset(worlds)
    alone = [PhysicsRovers() for _ in worlds]
    alone_batched = [BatchedPhysicsRovers(threads=1) for _ in worlds]
    for b, w in enumerate(worlds):
        alone[b].reset(w)
        alone_batched[b].reset(w)
    for k, a in enumerate(commands):
        batch.step(a)
        assert batch.leaders.tolist() == ([0, 1, 2, 1, 4] if k < 2 else [0, 1, 2, 3, 4])
        positions, headings = batch.positions, batch.headings
        for b in range(5):
            for one in (alone[b], alone_batched[b]):
                one.step(a[b: b + 1])
                assert np.array_equal(one.positions[0], positions[b])
                assert np.array_equal(one.headings[0], headings[b])
    for b in range(5):
        assert_same(state(alone[b], 0), state(batch, b))
        assert_same(state(alone_batched[b], 0), state(batch, b))
    assert batch.time == pytest.approx(4.0) and batch.warnings.tolist() == [0] * 5
    # The rovers did move: a batch that ignored its commands would pass nothing above.
    assert np.abs(batch.positions - np.stack([w.rover_xy for w in worlds])).max() > 1.0


def test_copies_and_pickles_step_as_the_original():
    rng = np.random.default_rng(1)
    worlds = [random_world(rng) for _ in range(3)]
    commands = rng.uniform(-1, 1, (4, 3, 5, 2))
    original = BatchedPhysicsRovers(threads=2)
    original.reset(worlds)
    original.step(commands[0])
    copies = [copy.deepcopy(original), pickle.loads(pickle.dumps(original))]
    reference = PhysicsRovers()
    reference.reset(worlds)
    reference.step(commands[0])
    for a in commands[1:]:
        for backend in (original, *copies, reference):
            backend.step(a)
    for b in range(3):
        for backend in (original, *copies):
            assert_same(state(backend, b), state(reference, b))
    # Each copy steps its own simulations: moving one leaves the others where they are.
    before = original.positions
    copies[0].step(np.ones((3, 5, 2)))
    assert np.array_equal(original.positions, before)
    assert not np.array_equal(copies[0].positions, before)
    # close ends the threads; a later step starts new ones and goes on as before.
    def pool_threads() -> int:
        return sum(t.name.startswith("rover_mj-physics") for t in threading.enumerate())

    before = pool_threads()
    for backend in (original, *copies):
        backend.close()
    assert pool_threads() <= before - 3  # one thread each (2 threads: the caller's + 1)
    original.step(commands[0])
    reference.step(commands[0])
    assert_same(state(original, 2), state(reference, 2))


def test_datas_and_models_changed_by_the_caller_are_loaded_at_the_next_step():
    world = random_world(np.random.default_rng(2))
    obstacle = Obstacle(centre=(10.0, 10.0), size=(2.0, 2.0), appears=0)
    backends = [BatchedPhysicsRovers(obstacles=[obstacle]), PhysicsRovers(obstacles=[obstacle])]
    for backend in backends:
        backend.reset([world, world])
        backend.step(np.full((2, 5, 2), 0.5))
        backend.datas[1].qpos[:2] = (10.0, 10.0)  # rover 0 of team 1 under the obstacle
        backend.models[0].opt.gravity[2] = -9.0
        assert np.array_equal(backend.positions[1, 0], (10.0, 10.0))
        backend.fault(0, 2, 0.25)
        moved = backend.show_obstacle(1, 0)
        assert moved[0] > 0.5 and not moved[1:].any()
        start = backend.positions[0]
        for _ in range(2):
            backend.step(np.ones((2, 5, 2)))
    for b in range(2):
        assert_same(state(backends[0], b), state(backends[1], b))
    # The weakened rover, at a quarter of its top speed, fell behind its neighbours.
    went = np.hypot(*(backends[0].positions[0] - start).T)
    assert went[2] < 0.5 * np.delete(went, 2).min()


def test_speed_noise_is_drawn_as_in_physics_rovers_and_instability_is_raised(monkeypatch):
    world = random_world(np.random.default_rng(3))
    commands = np.random.default_rng(4).uniform(-1, 1, (3, 1, 5, 2))
    runs = []
    for cls in (BatchedPhysicsRovers, PhysicsRovers):
        backend = cls(speed_noise=0.1, rng=np.random.default_rng(5))
        backend.reset(world)
        for a in commands:
            backend.step(a)
        runs.append(state(backend, 0))
    assert_same(*runs)
    # Three teams: the same noise whatever the threads and the groups of a call.
    teams = []
    for threads, per_call in ((1, 16), (2, 1)):
        monkeypatch.setattr(batch_module, "TEAMS_PER_CALL", per_call)
        backend = BatchedPhysicsRovers(speed_noise=0.1, rng=np.random.default_rng(5),
                                       threads=threads)
        backend.reset([world] * 3)
        for a in commands:
            backend.step(np.repeat(a, 3, axis=0))
        teams.append([state(backend, b) for b in range(3)])
    for b in range(3):
        assert_same(teams[0][b], teams[1][b])
    assert not np.array_equal(teams[0][0][0], teams[0][1][0])  # each team its own noise
    quiet = PhysicsRovers()
    quiet.reset(world)
    for a in commands:
        quiet.step(a)
    assert not np.array_equal(quiet.data.qpos, runs[0][0])
    backend = BatchedPhysicsRovers()
    backend.reset([world, world])
    backend.datas[1].qvel[:] = 1e12
    with pytest.raises(RuntimeError, match="team 1: the simulation became unstable"):
        backend.step(np.zeros((2, 5, 2)))
    assert backend.warnings[1] > 0 and backend.warnings[0] == 0


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "2"])
def test_bad_thread_counts_raise_naming_them(threads):
    with pytest.raises(ValueError, match="threads must be an int >= 1"):
        BatchedPhysicsRovers(threads=threads)


def test_bench_physics_times_the_batch_against_the_teams_one_by_one_and_the_floor():
    from rover_mj.bench.physics import batch_table

    rows, figures = batch_table([3], rovers=2, seed=0, seconds=0.03, options={})
    row = figures[3]
    assert row["floor_is_bit_identical"] is True  # the floor replays the batch's physics
    assert np.isclose(row["batched_over_alone"], row["batched_team_steps_per_s"]
                      / row["alone_team_steps_per_s"])
    assert np.isclose(row["time_over_floor_cores"], row["floor_team_steps_per_s"]
                      * row["cores"] / row["batched_team_steps_per_s"])
    assert len(rows) == 2 and rows[1].split()[:2] == ["3", "teams"]
