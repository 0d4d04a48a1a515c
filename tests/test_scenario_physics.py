"""Scenarios on physics: every gallery scenario runs 50 physics steps with no MuJoCo
warning (its changes switched on half-way), and the twin and physics agree where the twin
models a scenario's physics: a wall stops a rover at the same place, a motor fault slows
a rover alike."""

from __future__ import annotations

import numpy as np
import pytest

from rover_mj.domain import World
from rover_mj.domain.arena import MAX_WHEEL_SPEED, ROVER_RADIUS, Arena, Obstacle
from rover_mj.mission import make_backend
from rover_mj.mission.changes import Setting
from rover_mj.scenario import gallery, load_scenario


@pytest.mark.parametrize("path", gallery(), ids=lambda p: p.stem)
def test_a_gallery_scenario_runs_50_physics_steps_without_warnings(path):
    sc = load_scenario(path)
    setting = sc.setting()
    backend = make_backend("physics", setting=setting)
    backend.reset([sc.world(np.random.default_rng(0))])
    rng = np.random.default_rng(1)
    for t in range(50):
        if t == 25:
            for k, c in enumerate(sc.changes):
                if c.kind == "fault":
                    backend.fault(0, c.rover, c.torque)
                elif c.kind == "blocked":
                    backend.show_obstacle(0, k)
        backend.step(rng.uniform(-1, 1, size=(1, sc.n_rovers, 2)))
    assert backend.warnings.tolist() == [0]
    m = backend.models[0]
    assert sum(m.geom(i).name.startswith("obstacle_") for i in range(m.ngeom)) == \
        len(setting.obstacles)
    if any(c.kind == "blocked" for c in sc.changes):
        g = m.geom(f"obstacle_{len(setting.obstacles) - 1}")
        assert g.contype[0] == 2 and g.rgba[3] == 1.0


def test_the_rovers_hardware_speed_is_the_twins_fault_scale():
    from rover_mj.physics.scene import ROVER_RADIUS as SCENE_RADIUS
    from rover_mj.physics.scene import rover_limits

    assert rover_limits()["forward"] == MAX_WHEEL_SPEED
    assert SCENE_RADIUS == ROVER_RADIUS


def drive(backend_name, setting, *, steps=10, fault=None, heading=0.0):
    world = World(40.0, [[35.0, 35.0]], [1.0], 0, [[10.0, 20.0]], [heading])
    b = make_backend(backend_name, setting=setting)
    b.reset([world])
    if fault is not None:
        b.fault(0, 0, fault)
    for _ in range(steps):
        b.step(np.array([[[1.0, 0.0]]]))
    return b.positions[0, 0]


@pytest.mark.parametrize("yaw", [0.0, 0.35])
def test_a_wall_stops_a_rover_at_the_same_place_on_both_backends(yaw):
    # A wall across the rover's path 5 m ahead, square or turned by 20 degrees.
    wall = Obstacle((15.5, 20.0), (1.0, 12.0), yaw)
    setting = Setting(arena=Arena(obstacles=(wall,)))
    twin = drive("kinematic", setting)
    phys = drive("physics", setting)
    free = drive("kinematic", Setting())
    assert free[0] == pytest.approx(20.0)

    def off_face(p):  # the centre's distance from the wall's face, in the wall's frame
        c, s = np.cos(yaw), np.sin(yaw)
        return -(c * (p[0] - 15.5) + s * (p[1] - 20.0)) - 0.5

    assert off_face(twin) == pytest.approx(ROVER_RADIUS, abs=1e-5)
    assert off_face(phys) == pytest.approx(ROVER_RADIUS, abs=0.05)
    if yaw == 0.0:
        assert twin.tolist() == pytest.approx([15.0 - ROVER_RADIUS, 20.0], abs=1e-5)
    # Turned, both slide along the wall the same way, about as far.
    assert np.linalg.norm(phys - twin) < 1.0  # turned: 5 s of pushing, slid 1.7 m and 1.0 m
    if yaw:
        assert twin[1] < 19.5 and phys[1] < 19.5


def test_a_faulted_rover_covers_less_distance_on_both_backends():
    for torque in (0.0, 0.2):
        for name in ("kinematic", "physics"):
            healthy = drive(name, Setting())[0] - 10.0
            faulted = drive(name, Setting(), fault=torque)[0] - 10.0
            assert healthy == pytest.approx(10.0, abs=0.3)
            assert faulted <= torque * MAX_WHEEL_SPEED * 10 + 0.3
            assert faulted < 0.5 * healthy
        twin = drive("kinematic", Setting(), fault=torque)[0] - 10.0
        phys = drive("physics", Setting(), fault=torque)[0] - 10.0
        assert abs(twin - phys) < 0.6


@pytest.mark.parametrize("name", ["kinematic", "physics"])
def test_a_rover_faulted_in_motion_stops_within_its_step(name):
    # At full speed when its motors die: on the next steps it moves less than the 5 % of
    # its command by which the team tells a stopped teammate (mission/adjust.py), and
    # the teammates beside it keep their speed.
    from rover_mj.mission.adjust import STOPPED

    world = World(40.0, [[35.0, 35.0]], [1.0], 0, [[10.0, 20.0], [10.0, 10.0]], [0.0, 0.0])
    b = make_backend(name, setting=Setting())
    b.reset([world])
    one = np.array([[[1.0, 0.0], [1.0, 0.0]]])
    for _ in range(3):
        b.step(one)
    b.fault(0, 0, 0.0)
    b.step(one)  # the step in which it brakes
    moves = []
    for _ in range(5):
        before = b.positions[0].copy()
        b.step(one)
        moves.append(np.hypot(*(b.positions[0] - before).T))
    moves = np.array(moves)
    assert moves[:, 0].max() < STOPPED * 1.0
    assert moves[:, 1].min() > 0.95
