"""A ``blocked`` obstacle that appears on rovers: each rover it covers is moved out to the
nearest free point at its trigger, the same on both backends, and the mission's record
says how far; no step is longer than the rover's top speed allows plus that move."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rover_mj.domain import World
from rover_mj.domain.arena import MAX_WHEEL_SPEED, ROVER_RADIUS, Arena, Obstacle
from rover_mj.domain.clearance import clear_rovers, nearest_free
from rover_mj.mission import MissionConfig, make_backend, run_missions
from rover_mj.mission.changes import Change, Setting

# Three rovers 5 m apart drive east at 1 m a step; at t = 6 a box appears over them.
BOX = Obstacle((16.5, 20.0), (6.0, 14.0))
TRIGGER = 6


def grown_faces(p):
    """The nearest point outside BOX grown by the bumper, by hand: through each face."""
    x0, x1 = 16.5 - 3.0 - ROVER_RADIUS, 16.5 + 3.0 + ROVER_RADIUS
    y0, y1 = 20.0 - 7.0 - ROVER_RADIUS, 20.0 + 7.0 + ROVER_RADIUS
    options = [(p[0] - x0, (x0, p[1])), (x1 - p[0], (x1, p[1])),
               (p[1] - y0, (p[0], y0)), (y1 - p[1], (p[0], y1))]
    return min(options)


def inside_grown(p, tol=0.0):
    return (abs(p[..., 0] - 16.5) < 3.0 + ROVER_RADIUS - tol) & \
        (abs(p[..., 1] - 20.0) < 7.0 + ROVER_RADIUS - tol)


@pytest.mark.parametrize("backend", ["kinematic", "physics"])
def test_a_blocked_box_on_the_rovers_moves_them_out_to_the_nearest_free_point(backend):
    setting = Setting(changes=(Change("blocked", at=TRIGGER, obstacle=BOX),),
                      arena=Arena(obstacles=(Obstacle((35.0, 5.0), (2.0, 2.0)),)))
    world = World(40.0, [[35.0, 35.0]], [1.0], 0, [[10.0, 15.0], [10.0, 20.0], [10.0, 25.0]],
                  [0.0, 0.0, 0.0])
    config = dataclasses.replace(MissionConfig(duration=12), introspection=False)
    b = make_backend(backend, setting=setting)
    (rec,) = run_missions(b, [world], lambda s: np.tile([1.0, 0.0], s.shape[:2] + (1,)),
                          config, setting=setting)
    pos, moved = rec.positions, rec.moved_out
    before = pos[TRIGGER]
    assert inside_grown(before).all()  # the box appeared on all three
    # The record: how far each rover was moved, at the trigger only, by hand.
    by_hand = np.array([grown_faces(p)[0] for p in before])
    assert moved[TRIGGER] == pytest.approx(by_hand, abs=1e-5)
    assert np.delete(moved, TRIGGER, axis=0).max() == 0.0
    # Two go out through the south and north faces, the middle one through the west face.
    assert (moved[TRIGGER, [0, 2]] < moved[TRIGGER, 1]).all()
    # No step longer than the top speed allows plus that move; never inside the box again.
    step = np.hypot(*(pos[1:] - pos[:-1]).T).T  # (T, R)
    top = 1.0 if backend == "kinematic" else MAX_WHEEL_SPEED
    assert (step <= top + moved[:-1] + 1e-9).all(), step.max()
    assert not inside_grown(pos[TRIGGER + 1:], tol=0.05).any()
    assert ((pos >= 0) & (pos <= 40.0)).all()
    if backend == "physics":
        assert b.warnings.tolist() == [0]
        # Set down where the twin puts it: it drives on east, blocked only by the box.
        assert step[TRIGGER, 1] == pytest.approx(moved[TRIGGER, 1], abs=0.3)


def test_the_nearest_free_point_against_a_dense_search():
    rng = np.random.default_rng(5)
    for _ in range(40):
        obstacles = [Obstacle(tuple(rng.uniform(2, 18, 2)), tuple(rng.uniform(0.5, 8, 2)),
                              rng.uniform(-3, 3)) for _ in range(rng.integers(1, 5))]
        p = rng.uniform(0, 20, 2)
        q = nearest_free(p, obstacles, 20.0)
        g = np.stack(np.meshgrid(*[np.linspace(ROVER_RADIUS, 20 - ROVER_RADIUS, 400)] * 2),
                     axis=-1).reshape(-1, 2)
        free = np.ones(len(g), dtype=bool)
        for ob in obstacles:
            c, s = np.cos(ob.yaw), np.sin(ob.yaw)
            for pts, out in ((g, free), (q[None], None)):
                d = pts - ob.centre
                local = np.stack([c * d[:, 0] + s * d[:, 1], c * d[:, 1] - s * d[:, 0]], 1)
                hit = (np.abs(local) < np.array(ob.size) / 2 + ROVER_RADIUS).all(axis=1)
                if out is None:
                    assert not hit[0]  # q is free
                else:
                    free &= ~hit
        best = np.hypot(*(g[free] - p).T).min()
        assert np.hypot(*(q - p)) <= best + 1e-9  # none of the search's free points nearer
        assert np.hypot(*(q - p)) >= best - 20 / 399  # and within its spacing


def test_two_rovers_under_one_box_are_set_down_apart():
    box = Obstacle((10.0, 10.0), (4.0, 4.0), appears=0)
    xy = np.array([[8.5, 10.0], [8.6, 10.0], [30.0, 30.0]])  # both nearest the west face
    shown, out = clear_rovers(xy, (box,), np.array([False]), 0, 40.0)
    assert shown.tolist() == [True]
    assert out[2].tolist() == [30.0, 30.0]
    assert np.hypot(*(out[0] - out[1])) >= 2 * ROVER_RADIUS
    assert out[0] == pytest.approx([10.0 - 2.0 - ROVER_RADIUS, 10.0], abs=1e-5)


def test_an_obstacle_a_move_does_not_meet_changes_no_bit():
    from rover_mj.domain import KinematicRovers
    from rover_mj.domain.arena import block_moves

    rng = np.random.default_rng(2)
    obstacles = [Obstacle(tuple(rng.uniform(5, 95, 2)), tuple(rng.uniform(0.5, 6, 2)),
                          rng.uniform(-3, 3)) for _ in range(60)]
    start = rng.uniform(0, 100, (400, 2))
    end = start + rng.uniform(-1.5, 1.5, (400, 2))
    every = block_moves(start, end, obstacles)
    far = block_moves(start, end, obstacles[:30] + [Obstacle((500.0, 500.0), (1.0, 1.0))]
                      + obstacles[30:])
    assert every.tobytes() == far.tobytes()
    met = (every != end).any(axis=1)
    assert 0 < met.sum() < len(end)  # some moves met an obstacle, the others kept their bits
    assert every[~met].tobytes() == end[~met].tobytes()
    # The twin meets only the obstacles within each move's length: the same bits as
    # every obstacle met, by hand (the rotated, clipped step, then block_moves).
    from rover_mj.domain.kinematic import clip_displacements, kinematic_step_unchecked

    world = World(100.0, [[1.0, 1.0]], [1.0], 0, start[:8], np.zeros(8))
    twin = KinematicRovers(obstacles=obstacles)
    twin.reset([world])
    xy, heading = start[:8].copy()[None], np.zeros((1, 8))
    blocked = 0
    for _ in range(300):
        a = rng.uniform(-1, 1, (1, 8, 2)) + [0.6, 0.3]  # a drift, so that rovers meet some
        twin.step(a)
        p0 = xy.copy()
        kinematic_step_unchecked(xy, heading, clip_displacements(a), 100.0)
        free = xy[0].copy()
        xy[0] = np.clip(block_moves(p0[0], xy[0], obstacles), 0.0, 100.0)
        blocked += int((xy[0] != np.clip(free, 0, 100)).any(axis=1).sum())
        assert twin.positions.tobytes() == xy.tobytes()
    assert blocked > 0
