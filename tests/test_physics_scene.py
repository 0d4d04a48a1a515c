"""The MJCF models and the run-time scene: structure, names, cameras, MuJoCo warnings."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
import pytest

from rover_mj.domain import World, random_world
from rover_mj.physics import (
    ASSETS_DIR,
    POI_COLOR,
    ROVER_COLORS,
    ROVER_RADIUS,
    TARGET_COLOR,
    build_scene,
    build_spec,
    rover_color,
    rover_limits,
)
from rover_mj.physics.scene import separate_starts

ROVER_SCENE = ASSETS_DIR / "rover" / "scene.xml"
ARENA = ASSETS_DIR / "arena.xml"


def spaced_world(size: float = 100.0, n_rovers: int = 5, n_pois: int = 25, seed: int = 0):
    """A random world whose rovers are far apart, so no start is moved by the scene."""
    rng = np.random.default_rng(seed)
    w = random_world(rng, n_rovers=n_rovers, n_pois=n_pois, size=size)
    xy = np.stack([np.linspace(0.2, 0.8, n_rovers) * size, np.full(n_rovers, size / 2)], 1)
    return World(size, w.poi_xy, w.poi_value, w.target, xy, w.rover_heading)


def assert_no_warnings(data: mujoco.MjData) -> None:
    counts = {mujoco.mjtWarning(i).name: int(n) for i, n in enumerate(data.warning.number)}
    assert not any(counts.values()), counts


def random_ctrl_second(model: mujoco.MjModel, seed: int = 0) -> mujoco.MjData:
    """MuJoCo Menagerie's model test: a second of pseudorandom ctrl inside ctrlrange."""
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    lo, hi = model.actuator_ctrlrange.T
    for _ in range(round(1.0 / model.opt.timestep)):
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    return data


@pytest.mark.parametrize("path", [ROVER_SCENE, ARENA], ids=["rover_scene", "arena"])
def test_asset_files_load_and_step_without_warnings(path):
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    data = random_ctrl_second(model)
    assert_no_warnings(data)
    assert np.all(np.isfinite(data.qpos))


def test_velocity_actuators_are_within_the_explicit_stability_bound():
    # The (v, omega) actuators act through tendons over both wheels, which every MuJoCo
    # integrator but "discrete" integrates explicitly from 4.2 on (and the rover declares
    # Euler): each is stable while h kv J M^-1 J^T < 2, J its moment arm, at rest on the
    # floor; the margin is kept for the largest timestep the docs suggest (0.02 s).
    model = mujoco.MjModel.from_xml_path(str(ROVER_SCENE))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz,
                            data.moment_rowadr, data.moment_colind)
    for i, name in enumerate(["forward", "turn"]):
        assert model.actuator(i).name == name
        kv = model.actuator_gainprm[i, 0]
        assert kv == -model.actuator_biasprm[i, 2] > 0  # a velocity servo
        x = np.zeros((1, model.nv))
        mujoco.mj_solveM(model, data, x, moment[i][None])
        assert 0.02 * kv * moment[i] @ x[0] < 2.0, name


def test_rover_scene_home_keyframe_rests_on_its_wheels():
    model = mujoco.MjModel.from_xml_path(str(ROVER_SCENE))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_step(model, data, 100)  # one second at rest
    assert abs(data.qpos[2] - 0.08) < 2e-3  # axle height = wheel radius
    assert np.linalg.norm(data.qpos[:2]) < 1e-3
    touching = {model.geom(g).name for g in data.contact.geom[: data.ncon].ravel()}
    assert {"left_wheel", "right_wheel", "floor"} <= touching


def test_built_scene_steps_a_second_of_random_ctrl_without_warnings():
    model = build_scene(random_world(np.random.default_rng(1)))
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    data = random_ctrl_second(model, seed=1)
    assert_no_warnings(data)
    assert np.all(np.isfinite(data.qpos))


def test_every_element_is_named_and_rovers_are_prefixed():
    world = spaced_world(n_rovers=3, n_pois=4)
    m = build_scene(world)
    kinds = {
        "body": m.nbody, "joint": m.njnt, "geom": m.ngeom, "site": m.nsite,
        "actuator": m.nu, "tendon": m.ntendon, "camera": m.ncam, "light": m.nlight,
        "material": m.nmat,
    }
    for kind, n in kinds.items():
        names = [getattr(m, kind)(i).name for i in range(n)]
        # The world body is MuJoCo's own, always called "world".
        assert all(names), f"unnamed {kind}: {names}"
        assert len(set(names)) == len(names), f"duplicate {kind} names"
    for i in range(3):
        for name in ("chassis", "left_wheel", "right_wheel"):
            m.body(f"rover_{i}/{name}")
        for name in ("root", "left_wheel", "right_wheel"):
            m.joint(f"rover_{i}/{name}")
        for name in ("forward", "turn"):
            m.actuator(f"rover_{i}/{name}")
    for j in range(4):
        m.site(f"poi_{j}")
    m.camera("top")
    m.camera("oblique")


def test_rovers_start_at_their_world_poses():
    world = spaced_world()
    m = build_scene(world)
    d = mujoco.MjData(m)
    for i in range(world.n_rovers):
        adr = m.joint(f"rover_{i}/root").qposadr[0]
        x, y, z, w, qx, qy, qz = d.qpos[adr: adr + 7]
        assert (x, y) == pytest.approx(tuple(world.rover_xy[i]), abs=1e-12)
        assert z == pytest.approx(0.08)
        assert (qx, qy) == (0.0, 0.0)
        yaw = 2 * np.arctan2(qz, w)
        assert np.cos(yaw - world.rover_heading[i]) == pytest.approx(1.0, abs=1e-12)


def test_pois_are_non_colliding_sites_sized_by_value_and_target_is_distinct():
    world = spaced_world(n_pois=6, seed=3)
    base, per_value = 0.3, 0.1
    m = build_scene(world, poi_radius=(base, per_value), ring_radius=3.0)
    for j in range(world.n_pois):
        site = m.site(f"poi_{j}")
        assert site.size[0] == pytest.approx(base + per_value * world.poi_value[j])
        assert tuple(site.pos[:2]) == pytest.approx(tuple(world.poi_xy[j]))
        expected = TARGET_COLOR if j == world.target else POI_COLOR
        assert tuple(site.rgba) == pytest.approx(expected, abs=1e-6)
    # Sites never collide; make sure no POI slipped in as a geom.
    assert not any(m.geom(g).name.startswith(("poi", "target")) for g in range(m.ngeom))
    ring = [m.site(i) for i in range(m.nsite) if m.site(i).name.startswith("target_ring_")]
    assert len(ring) >= 16
    centre = world.poi_xy[world.target]
    # Each capsule's centre is the midpoint of a chord of the ring: at r cos(pi / n).
    for s in ring:
        dist = np.linalg.norm(s.pos[:2] - centre)
        assert dist == pytest.approx(3.0 * np.cos(np.pi / len(ring)), rel=1e-6)
        assert tuple(s.rgba) == pytest.approx(TARGET_COLOR, abs=1e-6)
    assert TARGET_COLOR != POI_COLOR


def test_rover_colours_are_distinct_and_kept_in_one_list():
    assert len(ROVER_COLORS) >= 5
    assert len(set(ROVER_COLORS)) == len(ROVER_COLORS)
    assert POI_COLOR not in ROVER_COLORS and TARGET_COLOR not in ROVER_COLORS
    assert all(len(c) == 4 and all(0 <= v <= 1 for v in c) for c in ROVER_COLORS)
    world = spaced_world(n_rovers=len(ROVER_COLORS) + 1, size=60.0)
    m = build_scene(world)
    body = [tuple(m.mat(f"rover_{i}/body").rgba) for i in range(world.n_rovers)]
    for i, rgba in enumerate(body):
        assert rgba == pytest.approx(rover_color(i), abs=1e-6)
    assert len(set(body[: len(ROVER_COLORS)])) == len(ROVER_COLORS)
    assert body[len(ROVER_COLORS)] == pytest.approx(body[0])  # cycles past the list


@pytest.mark.parametrize("size", [10.0, 100.0])
def test_arena_floor_and_walls_match_the_world(size):
    world = spaced_world(size=size)
    m = build_scene(world)
    floor = m.geom("floor")
    assert tuple(floor.pos[:2]) == pytest.approx((size / 2, size / 2))
    assert tuple(floor.size[:2]) == pytest.approx((size / 2, size / 2))
    inner = {
        "wall_south": m.geom("wall_south").pos[1] + m.geom("wall_south").size[1],
        "wall_north": m.geom("wall_north").pos[1] - m.geom("wall_north").size[1],
        "wall_west": m.geom("wall_west").pos[0] + m.geom("wall_west").size[0],
        "wall_east": m.geom("wall_east").pos[0] - m.geom("wall_east").size[0],
    }
    assert inner == pytest.approx({"wall_south": 0.0, "wall_north": size,
                                   "wall_west": 0.0, "wall_east": size})
    for name in inner:  # each wall spans its whole side, corners included
        g = m.geom(name)
        assert max(g.size[:2]) >= size / 2
    assert all(m.light_castshadow == 0)


@pytest.mark.parametrize("camera", ["top", "oblique"])
@pytest.mark.parametrize("size", [20.0, 100.0])
def test_cameras_see_the_whole_arena(camera, size):
    """Projects the floor's corners and the walls' tops with the camera's pose and fovy:
    all must be in front of the camera and inside a 4:3 (or wider) image."""
    m = build_scene(spaced_world(size=size))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    cam = m.camera(camera).id
    pos, rot = d.cam_xpos[cam], d.cam_xmat[cam].reshape(3, 3)
    tan_half = np.tan(np.radians(m.cam_fovy[cam]) / 2)
    for x, y, z in itertools.product((0.0, size), (0.0, size), (0.0, 0.5)):
        local = rot.T @ (np.array([x, y, z]) - pos)
        depth = -local[2]  # cameras look along their -z axis
        assert depth > 0
        assert abs(local[1]) / depth <= tan_half
        assert abs(local[0]) / depth <= tan_half * 4 / 3


def test_collision_bits_pair_only_what_must_touch():
    """Wheels and casters touch the floor, bumpers touch walls and other bumpers; nothing
    else can collide (visual geoms, POIs, wheels against walls or rovers)."""
    m = build_scene(spaced_world(n_rovers=2, n_pois=2))

    def role(g: int) -> str:
        name = m.geom(g).name.split("/")[-1]
        return {"left_wheel": "wheel", "right_wheel": "wheel", "rear_caster": "caster",
                "front_caster": "caster"}.get(name, name.split("_")[0])

    pairs = set()
    for g1, g2 in itertools.combinations(range(m.ngeom), 2):
        if m.geom_bodyid[g1] == m.geom_bodyid[g2]:
            continue
        if (m.geom_contype[g1] & m.geom_conaffinity[g2]) or (
                m.geom_contype[g2] & m.geom_conaffinity[g1]):
            pairs.add(tuple(sorted((role(g1), role(g2)))))
    assert pairs == {("caster", "floor"), ("floor", "wheel"), ("bumper", "wall"),
                     ("bumper", "bumper")}
    casters = [g for g in range(m.ngeom) if role(g) == "caster"]
    assert all(m.geom_condim[g] == 1 and m.geom_priority[g] > 0 for g in casters)


def test_rover_radius_and_limits_match_the_mjcf():
    m = mujoco.MjModel.from_xml_path(str(ROVER_SCENE))
    assert m.geom("bumper").size[0] == pytest.approx(ROVER_RADIUS)
    assert rover_limits() == {"forward": m.actuator("forward").ctrlrange[1],
                              "turn": m.actuator("turn").ctrlrange[1]}


def test_tendons_map_wheel_speeds_to_v_and_omega():
    """Spin the wheels of a lifted rover at known rates: tendon rates are r/2 (wl + wr)
    and r/W (wr - wl), the units in which the actuators take ctrl."""
    m = mujoco.MjModel.from_xml_path(str(ROVER_SCENE))
    d = mujoco.MjData(m)
    wl, wr = 3.0, 7.0
    d.qvel[m.joint("left_wheel").dofadr[0]] = wl
    d.qvel[m.joint("right_wheel").dofadr[0]] = wr
    mujoco.mj_forward(m, d)
    r = m.geom("left_wheel").size[0]
    track = m.body("left_wheel").pos[1] - m.body("right_wheel").pos[1]
    assert d.ten_velocity[m.tendon("forward").id] == pytest.approx(r / 2 * (wl + wr))
    assert d.ten_velocity[m.tendon("turn").id] == pytest.approx(r / track * (wr - wl))


def test_build_spec_is_editable_then_compiles():
    spec = build_spec(spaced_world(n_rovers=2, n_pois=2), timestep=0.02)
    spec.worldbody.add_site(name="extra", pos=[1, 1, 1])
    m = spec.compile()
    assert m.opt.timestep == 0.02
    assert m.site("extra").id >= 0


def test_overlapping_starts_are_moved_apart_and_others_stay():
    xy = np.array([[50.0, 50.0], [50.1, 50.0], [50.0, 50.0], [60.0, 60.0]])
    out = separate_starts(xy, 100.0)
    dist = np.linalg.norm(out[:, None] - out[None], axis=-1) + np.eye(4) * 1e9
    assert dist.min() >= 2 * ROVER_RADIUS + 0.02 - 1e-9
    assert tuple(out[3]) == (60.0, 60.0)
    apart = np.array([[10.0, 10.0], [11.0, 10.0]])
    assert np.array_equal(separate_starts(apart, 100.0), apart)
    with pytest.raises(ValueError, match="world.rover_xy"):
        separate_starts(np.full((30, 2), 1.0), 2.0)


def test_scene_of_an_overlapping_world_starts_apart_without_warnings():
    w = World(10.0, [[1.0, 1.0]], [1.0], 0, [[5.0, 5.0], [5.01, 5.0], [5.0, 5.2]], [0, 1, 2])
    m = build_scene(w)
    d = mujoco.MjData(m)
    xy = d.qpos.reshape(3, 9)[:, :2]
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(3) * 1e9
    assert dist.min() >= 2 * ROVER_RADIUS
    mujoco.mj_step(m, d, 200)
    assert_no_warnings(d)
    assert np.abs(d.qvel).max() < 1e-2  # nothing was flung anywhere


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"timestep": 0.0}, "timestep"),
        ({"timestep": float("nan")}, "timestep"),
        ({"poi_radius": (0.0, 0.1)}, "poi_radius"),
        ({"poi_radius": (0.3,)}, "poi_radius"),
        ({"ring_radius": -1.0}, "ring_radius"),
        ({"rover_colors": [(1.0, 0.0, 0.0)]}, "rover_colors"),
        ({"rover_colors": [(2.0, 0.0, 0.0, 1.0)]}, "rover_colors"),
    ],
)
def test_bad_scene_options_raise_naming_them(kwargs, match):
    with pytest.raises(ValueError, match=match):
        build_scene(spaced_world(n_rovers=1, n_pois=1), **kwargs)


def test_bad_worlds_raise_naming_them():
    with pytest.raises(ValueError, match="world must be"):
        build_scene("not a world")
    tiny = World(1.0, [[0.5, 0.5]], [1.0], 0, [[0.5, 0.5]], [0.0])
    with pytest.raises(ValueError, match="world.size"):
        build_scene(tiny)
    in_wall = World(100.0, [[1.0, 1.0]], [1.0], 0, [[0.1, 50.0]], [0.0])
    with pytest.raises(ValueError, match="world.rover_xy"):
        build_scene(in_wall)


def test_physics_imports_nothing_above_it():
    """rover_mj.physics adds no module of torch, learning, missions, rendering or envs to
    what ``import rover_mj`` itself loads."""
    import subprocess
    import sys

    code = ("import sys, rover_mj; before = set(sys.modules); import rover_mj.physics; "
            "bad = sorted(m for m in set(sys.modules) - before if m.split('.')[0] == 'torch' "
            "or m.startswith(('rover_mj.learning', 'rover_mj.mission', 'rover_mj.render', "
            "'rover_mj.envs'))); print(bad); sys.exit(1 if bad else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
