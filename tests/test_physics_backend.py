"""PhysicsRovers: the interface of the kinematic twin, tracking, determinism, stability."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from rover_mj.domain import Backend, KinematicRovers, World, random_world
from rover_mj.physics import ROVER_RADIUS, PhysicsRovers
from rover_mj.physics.twin import compare_backends

# Measured with the default settings (timestep 0.01 s, 20 Hz) on 3 worlds x 40 steps x 5
# rovers of uniform random commands in [-1, 1]^2; the bounds add a margin for other
# seeds and machines; `rover-mj bench physics` measures them.
MEAN_STEP_ERROR_BOUND = 0.18  # measured 0.12 to 0.14 m
SMALL_TURN_ERROR_BOUND = 0.04  # |turn| < 45 degrees: measured 0.014 m
HEADING_ERROR_MEDIAN_BOUND = np.radians(12)  # measured 6 to 7 degrees
TWIN_GAP_STEP1_BOUND = 0.18  # mean after one step = the tracking error
TWIN_GAP_STEP40_BOUND = 6.0  # open loop, compounding: measured 2.8 to 3.6 m


def spaced_world(seed: int = 0, size: float = 100.0, n_rovers: int = 5) -> World:
    """A random world whose rovers start 2 m apart on a line, headings random."""
    rng = np.random.default_rng(seed)
    w = random_world(rng, n_rovers=n_rovers, size=size)
    xy = np.stack([size / 2 + 2.0 * (np.arange(n_rovers) - n_rovers // 2),
                   np.full(n_rovers, size / 2)], axis=1)
    return World(size, w.poi_xy, w.poi_value, w.target, xy, w.rover_heading)


def upright_cosine(backend: PhysicsRovers) -> np.ndarray:
    """(B, R) z component of each chassis' up axis, from qpos by joint name."""
    out = []
    for m, d in zip(backend.models, backend.datas, strict=True):
        adr = [m.joint(f"rover_{i}/root").qposadr[0] for i in range(backend.n_rovers)]
        q = np.stack([d.qpos[a + 3: a + 7] for a in adr])
        out.append(1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2))
    return np.stack(out)


def assert_healthy(backend: PhysicsRovers, size: float) -> None:
    for d in backend.datas:
        assert not d.warning.number.any(), d.warning.number
        assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
    assert np.all(upright_cosine(backend) > np.cos(np.radians(15)))
    xy = backend.positions
    # Soft contacts let a bumper pressed by the rovers behind it dent into a wall: by a
    # few millimetres at timestep 0.01 s, by up to 2.5 cm at 0.02 s; never more than 3 cm.
    assert np.all(xy > ROVER_RADIUS - 0.03) and np.all(xy < size - ROVER_RADIUS + 0.03)


def test_interface_matches_the_kinematic_twin():
    worlds = [spaced_world(0), spaced_world(1)]
    phys, kin = PhysicsRovers(), KinematicRovers()
    with pytest.raises(RuntimeError, match="reset"):
        phys.step(np.zeros((1, 5, 2)))
    phys.reset(worlds)
    kin.reset(worlds)
    # (On Python 3.11 the protocol check reads the properties, so only after reset.)
    assert isinstance(phys, Backend)
    assert phys.positions.shape == kin.positions.shape == (2, 5, 2)
    assert phys.headings.shape == kin.headings.shape == (2, 5)
    assert (phys.n_teams, phys.n_rovers) == (kin.n_teams, kin.n_rovers) == (2, 5)
    np.testing.assert_allclose(phys.positions, kin.positions, atol=1e-12)
    np.testing.assert_allclose(np.cos(phys.headings - kin.headings), 1.0, atol=1e-12)
    assert len(phys.models) == len(phys.datas) == 2
    with pytest.raises(RuntimeError, match="models"):
        _ = phys.model
    phys.positions[:] = -1.0  # a copy: the state is not writable through it
    assert np.all(phys.positions > 0)
    phys.reset(worlds[0])
    assert isinstance(phys.model, mujoco.MjModel) and isinstance(phys.data, mujoco.MjData)
    phys.step(np.zeros((1, 5, 2)))
    assert phys.time == pytest.approx(1.0)
    assert phys.data.time == pytest.approx(1.0)


def test_straight_ahead_moves_one_metre_and_zero_stays_put():
    world = spaced_world(2)
    phys = PhysicsRovers()
    phys.reset(world)
    xy0, h0 = phys.positions[0], phys.headings[0]
    phys.step(np.tile([1.0, 0.0], (1, 5, 1)))
    d = phys.positions[0] - xy0
    forward = d[:, 0] * np.cos(h0) + d[:, 1] * np.sin(h0)
    lateral = -d[:, 0] * np.sin(h0) + d[:, 1] * np.cos(h0)
    assert np.all(np.abs(forward - 1.0) <= 0.05), forward
    assert np.all(np.abs(lateral) <= 0.01), lateral
    # Straight within 5 degrees: the start from rest lifts a wheel for a moment, and the
    # converged dynamics (Euler at 0.5 ms, or RK4) turn these rovers by 1-3.4 degrees in
    # this first second; MuJoCo before 4.2 damped it to under 1 by a spurious inertia.
    assert np.all(np.cos(phys.headings[0] - h0) > np.cos(np.radians(5)))
    # A zero command brakes and holds: no drift beyond the stop.
    phys.step(np.zeros((1, 5, 2)))
    xy1 = phys.positions[0]
    phys.step(np.zeros((1, 5, 2)))
    assert np.abs(phys.positions[0] - xy1).max() < 1e-3


def test_tracking_error_over_random_commands_is_bounded():
    errors, headings, turns = [], [], []
    for seed in range(3):
        rng = np.random.default_rng(10 + seed)
        world = random_world(rng)
        gaps = compare_backends(world, rng.uniform(-1, 1, (40, 1, 5, 2)))
        errors.append(gaps["step_error"].ravel())
        headings.append(gaps["heading_error"].ravel())
        turns.append(gaps["turn"].ravel())
    err, head, turn = map(np.concatenate, (errors, headings, turns))
    small = turn < np.radians(45)
    print(f"\ntracking: mean {err.mean():.4f} m, p95 {np.quantile(err, 0.95):.3f} m, "
          f"|turn| < 45 deg: {err[small].mean():.4f} m, heading median "
          f"{np.degrees(np.median(head)):.2f} deg")
    assert err.mean() <= MEAN_STEP_ERROR_BOUND
    assert err[small].mean() <= SMALL_TURN_ERROR_BOUND
    assert np.median(head) <= HEADING_ERROR_MEDIAN_BOUND
    # Sharp turns cost more than gentle ones: the error grows with the turn.
    assert err[turn > np.radians(135)].mean() > err[small].mean()


def test_twin_gap_step_by_step_is_measured_and_bounded():
    rng = np.random.default_rng(7)
    worlds = [spaced_world(7), spaced_world(8)]
    gaps = compare_backends(worlds, rng.uniform(-1, 1, (40, 2, 5, 2)))
    gap = gaps["gap"].mean(axis=(1, 2))  # (T,) mean over teams and rovers
    print("\ntwin gap (m) after steps 1, 5, 10, 20, 40: "
          + ", ".join(f"{gap[t - 1]:.3f}" for t in (1, 5, 10, 20, 40)))
    # Both start from the same poses, so after one step the gap is the tracking error.
    np.testing.assert_allclose(gaps["gap"][0], gaps["step_error"][0], atol=1e-12)
    assert gap[0] <= TWIN_GAP_STEP1_BOUND
    assert gap[-1] <= TWIN_GAP_STEP40_BOUND
    assert gap[-1] > gap[0]  # open loop, the trajectories drift apart


def test_same_world_and_commands_are_bit_identical_and_noise_follows_the_seed():
    world = random_world(np.random.default_rng(3))
    commands = np.random.default_rng(4).uniform(-1, 1, (100, 1, 5, 2))

    def run(seed=None, noise=0.0):
        rng = None if seed is None else np.random.default_rng(seed)
        phys = PhysicsRovers(speed_noise=noise, rng=rng)
        phys.reset(world)
        for a in commands:
            phys.step(a)
        assert phys.time == pytest.approx(100.0)
        return phys.data.qpos.copy()

    base = run()
    assert np.array_equal(base, run())
    noisy = run(seed=5, noise=0.05)
    assert np.array_equal(noisy, run(seed=5, noise=0.05))
    assert not np.array_equal(noisy, run(seed=6, noise=0.05))
    assert not np.array_equal(noisy, base)


def test_the_controllers_engines_drive_the_same_physics():
    # 100 s of the backend on each engine of the waypoint controller: on a machine where
    # numpy's cos, sin and hypot are the C library's (the controller's tests tell), the
    # same states to the last bit; elsewhere a second, the same to rounding (rounding
    # apart, contacts make trajectories part).
    from test_physics_control import elementwise_functions_agree

    exact = elementwise_functions_agree(np.random.default_rng(11))
    world = random_world(np.random.default_rng(9))
    commands = np.random.default_rng(10).uniform(-1.2, 1.2, (100 if exact else 1, 1, 5, 2))
    runs = []
    for engine in ("compiled", "numpy"):
        phys = PhysicsRovers(engine=engine)
        assert phys.controller.engine == engine
        phys.reset(world)
        for a in commands:
            phys.step(a)
        runs.append((phys.data.qpos.copy(), phys.data.qvel.copy(), phys.data.ctrl.copy()))
    for ours, ref in zip(*runs, strict=True):
        if exact:
            assert np.array_equal(ours, ref)
        else:
            np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-9)
    assert np.abs(runs[0][0][:2] - world.rover_xy[0]).max() > 0.5  # the rovers moved


def test_teams_in_a_batch_step_as_they_would_alone():
    worlds = [spaced_world(11), spaced_world(12)]
    commands = np.random.default_rng(0).uniform(-1, 1, (5, 2, 5, 2))
    both = PhysicsRovers()
    both.reset(worlds)
    for a in commands:
        both.step(a)
    for b in range(2):
        alone = PhysicsRovers()
        alone.reset(worlds[b])
        for a in commands:
            alone.step(a[b: b + 1])
        assert np.array_equal(alone.data.qpos, both.datas[b].qpos)


def test_teams_sharing_a_world_and_commands_are_simulated_once_and_part_exactly():
    # Teams 0, 1 and 3 share a world; team 1 follows team 0's commands for 3 steps, then
    # parts; team 3 never does. Each must end as it would alone, bit for bit.
    w, other = spaced_world(13), spaced_world(14)
    worlds = [w, w, other, dataclasses.replace(w)]
    rng = np.random.default_rng(1)
    commands = rng.uniform(-1, 1, (6, 4, 5, 2))
    commands[:, 3] = commands[:, 0]
    commands[:3, 1] = commands[:3, 0]
    batch = PhysicsRovers()
    batch.reset(worlds)
    steps = []
    for k, a in enumerate(commands):
        batch.step(a)
        steps.append((batch.positions.copy(), batch.headings.copy()))
        if k == 1:  # teams 1 and 3 are still inside team 0's simulation
            assert batch.leaders.tolist() == [0, 0, 2, 0]
    assert batch.leaders.tolist() == [0, 1, 2, 0]
    for b in range(4):
        alone = PhysicsRovers()
        alone.reset(worlds[b])
        for k, a in enumerate(commands):
            alone.step(a[b: b + 1])
            assert np.array_equal(alone.positions[0], steps[k][0][b])
            assert np.array_equal(alone.headings[0], steps[k][1][b])
        assert np.array_equal(alone.data.qpos, batch.datas[b].qpos)
        assert np.array_equal(alone.data.qvel, batch.datas[b].qvel)
    assert batch.leaders.tolist() == [0, 1, 2, 3]  # reading datas gave each its own
    assert batch.warnings.tolist() == [0, 0, 0, 0]


def test_a_thousand_seconds_of_five_rovers_under_random_commands():
    rng = np.random.default_rng(2024)
    world = random_world(rng)
    phys = PhysicsRovers()
    phys.reset(world)
    commands = rng.uniform(-1, 1, (1000, 1, 5, 2))
    for t, a in enumerate(commands):
        phys.step(a)
        if t % 100 == 99:
            assert_healthy(phys, world.size)
    assert phys.time == pytest.approx(1000.0)
    assert_healthy(phys, world.size)


def crowded_run(seconds: int, **kwargs) -> tuple[PhysicsRovers, int, int]:
    """Five rovers in a 4 m arena, waypoints allowed up to the walls, in phases of 20 s:
    8 s straight on (into walls), 6 s aimed at the centre (into each other), 6 s random.
    Returns the backend and the counts of steps that ended with rover-wall and rover-rover
    contacts."""
    rng = np.random.default_rng(99)
    size = 4.0
    xy = np.array([[1.0, 1.0], [3.0, 1.0], [2.0, 2.0], [1.0, 3.0], [3.0, 3.0]])
    world = World(size, [[2.0, 2.0]], [1.0], 0, xy, rng.uniform(-np.pi, np.pi, 5))
    phys = PhysicsRovers(margin=0.02, **kwargs)
    phys.reset(world)
    m, d = phys.model, phys.data
    walls = {m.geom(f"wall_{s}").id for s in ("south", "north", "west", "east")}
    bumpers = {m.geom(f"rover_{i}/bumper").id for i in range(5)}
    wall_hits = rover_hits = 0
    for t in range(seconds):
        phase = t % 20
        if phase < 8:
            a = np.tile([1.0, 0.0], (5, 1))
        elif phase < 14:
            to_centre = size / 2 - phys.positions[0]
            c, s = np.cos(phys.headings[0]), np.sin(phys.headings[0])
            a = np.stack([c * to_centre[:, 0] + s * to_centre[:, 1],
                          -s * to_centre[:, 0] + c * to_centre[:, 1]], axis=-1)
        else:
            a = rng.uniform(-1, 1, (5, 2))
        phys.step(a[None])
        pairs = set(map(frozenset, d.contact.geom[: d.ncon].tolist()))
        wall_hits += any(p & walls for p in pairs)
        rover_hits += any(len(p & bumpers) == 2 for p in pairs)
        assert_healthy(phys, size)
    return phys, wall_hits, rover_hits


@pytest.mark.parametrize("options", [{}, {"timestep": 0.02, "control_rate": 10.0}],
                         ids=["default", "fast"])
def test_rovers_driving_into_walls_and_each_other_stay_stable(options):
    _, wall_hits, rover_hits = crowded_run(150, **options)
    # The scenario must really make them collide.
    assert wall_hits > 30 and rover_hits > 10, (wall_hits, rover_hits)


def test_bad_commands_raise_naming_the_argument():
    phys = PhysicsRovers()
    phys.reset(spaced_world(0))
    with pytest.raises(ValueError, match="displacements"):
        phys.step(np.zeros((1, 4, 2)))
    with pytest.raises(ValueError, match="displacements"):
        phys.step(np.zeros((5, 2)))
    bad = np.zeros((1, 5, 2))
    bad[0, 2, 1] = np.nan
    with pytest.raises(ValueError, match="displacements"):
        phys.step(bad)
    bad[0, 2, 1] = np.inf
    with pytest.raises(ValueError, match="displacements"):
        phys.step(bad)
    assert phys.time == 0.0  # nothing was stepped


def test_bad_worlds_raise_naming_them():
    phys = PhysicsRovers()
    with pytest.raises(ValueError, match="worlds"):
        phys.reset([spaced_world(0), spaced_world(0, n_rovers=3)])
    with pytest.raises(ValueError, match="worlds"):
        phys.reset([])
    in_wall = World(100.0, [[1.0, 1.0]], [1.0], 0, [[50.0, 99.9]], [0.0])
    with pytest.raises(ValueError, match="world.rover_xy"):
        phys.reset(in_wall)
    with pytest.raises(ValueError, match="world.size"):
        phys.reset(World(1.5, [[1.0, 1.0]], [1.0], 0, [[0.75, 0.75]], [0.0]))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"timestep": 0.03}, "timestep"),
        ({"timestep": -0.01}, "timestep"),
        ({"control_rate": 7.0}, "control_rate"),
        ({"control_rate": 1000.0}, "control_rate"),
        ({"max_speed": 5.0}, "max_speed"),
        ({"max_turn_rate": 50.0}, "max_turn_rate"),
        ({"max_speed": -1.0}, "max_speed"),
        ({"speed_noise": 0.1}, "rng"),
        ({"speed_noise": -0.1}, "speed_noise"),
        ({"k_distnace": 3.0}, "k_distnace"),
        ({"scene_options": {"timestep": 0.02}}, "timestep"),
        ({"engine": "fast"}, "engine"),
    ],
)
def test_bad_options_raise_naming_them(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PhysicsRovers(**kwargs)


def test_bench_physics_runs_and_reports_ratios(capsys):
    from rover_mj.cli import main

    assert main(["bench", "physics", "--json", "--rovers", "2", "--min-seconds", "0.03",
                 "--tracking-steps", "2", "--teams"]) == 0  # the batch: test_physics_batch
    import json

    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("policy_step_ms", "bare_replay_ms", "overhead_vs_replay", "real_time_factor",
                "step_error_mean_m", "twin_gap_final_mean_m"):
        assert np.isfinite(figures[key]), key
    assert figures["substeps_per_policy_step"] == 100
    # The baseline replays the very physics of the policy step, bit for bit.
    assert figures["replay_is_bit_identical"] is True
    assert figures["compiled_controller_speedup"] > 0
    assert figures["policy_step_ms"] > 0 and figures["real_time_factor"] > 0
    assert "batched" not in figures
