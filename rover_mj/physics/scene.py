"""MJCF scenes for one World, composed at run time with MjSpec: arena, rovers, POI markers.

The arena (``assets/arena.xml``) is resized to the world, one rover
(``assets/rover/rover.xml``) is attached per world rover at its start pose under the
prefix ``rover_<i>/``, and each POI becomes a flat, non-colliding disc site ``poi_<j>``
whose radius grows with its value; the target POI is red and circled by a ring of capsule
sites ``target_ring_<k>`` at the observation radius.

Names in a built model (the renderer, envs and tests rely on them):

====================  =============================================================
element               names
====================  =============================================================
bodies                ``rover_<i>/chassis``, ``rover_<i>/left_wheel``, ``rover_<i>/right_wheel``
joints                ``rover_<i>/root`` (free), ``rover_<i>/left_wheel``, ``rover_<i>/right_wheel``
tendons, actuators    ``rover_<i>/forward`` (ctrl v, m/s), ``rover_<i>/turn`` (ctrl omega, rad/s)
geoms                 ``floor``, ``wall_{south,north,west,east}``, ``rover_<i>/bumper``,
                      ``obstacle_<k>``, ``terrain_<k>``, ...
sites                 ``poi_<j>``, ``target_ring_<k>``, ``rover_<i>/centre``, ``rover_<i>/beacon``
cameras               ``top`` (sees the whole arena from above), ``oblique``
====================  =============================================================

Obstacles (:class:`rover_mj.domain.arena.Obstacle`) are static boxes that the rovers'
bumpers collide with, like the walls; one that appears with a mission change is built
with no collision and transparent, and :func:`show_obstacle` makes it solid. Terrain
patches are slabs 4 mm thick on the floor with their own friction: they outrank the
wheels (``priority`` 1), so the patch's friction is the wheel's there, and the casters
outrank them (priority 2), so the casters stay frictionless.

``rover_<i>/beacon`` is a 1 m disc in the rover's colour in site group 5, hidden by default:
a renderer that shows the whole 100 m arena can switch group 5 on so that the 0.5 m rovers
stay visible.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache

import mujoco
import numpy as np

from rover_mj.assets import ASSETS_DIR
from rover_mj.domain import DomainConfig, World
from rover_mj.domain.arena import ROVER_RADIUS, START_GAP

__all__ = [
    "ASSETS_DIR",
    "POI_COLOR",
    "ROVER_COLORS",
    "ROVER_RADIUS",
    "TARGET_COLOR",
    "build_scene",
    "build_spec",
    "look_at_quat",
    "rover_color",
    "rover_rgb",
    "rover_limits",
    "separate_starts",
    "show_obstacle",
    "terrain_rgba",
]

ROVER_XML = ASSETS_DIR / "rover" / "rover.xml"
ARENA_XML = ASSETS_DIR / "arena.xml"

# Distinct rover colours as RGBA floats (matplotlib's tab10 without its red, grey and olive,
# which are kept for the target, the walls and the POIs); rover i gets ROVER_COLORS[i % 7].
ROVER_COLORS: tuple[tuple[float, float, float, float], ...] = (
    (0.122, 0.467, 0.706, 1.0),  # blue
    (1.000, 0.498, 0.055, 1.0),  # orange
    (0.173, 0.627, 0.173, 1.0),  # green
    (0.580, 0.404, 0.741, 1.0),  # purple
    (0.090, 0.745, 0.812, 1.0),  # cyan
    (0.890, 0.467, 0.761, 1.0),  # pink
    (0.549, 0.337, 0.294, 1.0),  # brown
)
POI_COLOR: tuple[float, float, float, float] = (0.95, 0.80, 0.15, 1.0)
TARGET_COLOR: tuple[float, float, float, float] = (0.84, 0.15, 0.16, 1.0)

# ROVER_RADIUS (rover_mj.domain.arena): the bumper sphere's radius in rover.xml, the
# rover's footprint against walls and rovers.
# Terrain patches: thin slabs on the floor, their top this high (m).
PATCH_HALF_HEIGHT = 0.002
MIN_SIZE = 2.0
RING_SEGMENTS = 32


def rover_color(i: int) -> tuple[float, float, float, float]:
    """Returns rover ``i``'s RGBA colour (the fixed list, cycled past its end)."""
    return ROVER_COLORS[int(i) % len(ROVER_COLORS)]


def rover_rgb(n: int) -> np.ndarray:
    """Returns the RGB colours in [0, 1] of rovers 0..n-1, (n, 3): :func:`rover_color`'s,
    for drawings and plots."""
    return np.array([rover_color(i)[:3] for i in range(n)], dtype=np.float64).reshape(n, 3)


@lru_cache(maxsize=1)
def rover_limits() -> dict[str, float]:
    """Returns the rover's hardware speed limits from its MJCF: the upper ends of the
    ``forward`` (m/s) and ``turn`` (rad/s) actuators' ctrlrange."""
    m = mujoco.MjModel.from_xml_path(str(ROVER_XML))
    return {name: float(m.actuator(name).ctrlrange[1]) for name in ("forward", "turn")}


def _yaw_quat(theta: float) -> list[float]:
    return [math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)]


def look_at_quat(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Returns the quaternion of a camera at ``pos`` looking at ``target`` with +z world up.

    MuJoCo cameras look along their -z axis with +y up in the image.
    """
    z = pos - target
    z = z / np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.stack([x, y, z], axis=1).ravel())
    return quat


def _check_options(timestep: float, poi_radius: Sequence[float], ring_radius: float,
                   rover_colors: Sequence[Sequence[float]]) -> None:
    if not (np.isfinite(timestep) and 0 < timestep <= 0.05):
        raise ValueError(f"timestep must be in (0, 0.05] seconds, got {timestep!r}")
    pr = np.asarray(poi_radius, dtype=np.float64)
    if pr.shape != (2,) or not np.all(np.isfinite(pr)) or pr[0] <= 0 or pr[1] < 0:
        raise ValueError(
            f"poi_radius must be (base > 0, per_value >= 0) in metres, got {poi_radius!r}")
    if not (np.isfinite(ring_radius) and ring_radius > 0):
        raise ValueError(f"ring_radius must be > 0 metres, got {ring_radius!r}")
    colors = np.asarray(rover_colors, dtype=np.float64)
    if colors.ndim != 2 or colors.shape[0] < 1 or colors.shape[1] != 4 or not (
            np.all(colors >= 0) and np.all(colors <= 1)):
        raise ValueError("rover_colors must be a non-empty sequence of RGBA values in [0, 1]")


def _check_world(world: World) -> None:
    if not isinstance(world, World):
        raise ValueError(f"world must be a rover_mj.domain.World, got {type(world).__name__}")
    if world.size < MIN_SIZE:
        raise ValueError(f"world.size must be >= {MIN_SIZE} m to hold a rover, got {world.size}")
    lo, hi = ROVER_RADIUS, world.size - ROVER_RADIUS
    xy = world.rover_xy
    if np.any(xy < lo) or np.any(xy > hi):
        raise ValueError(
            f"world.rover_xy must lie in [{lo}, {hi}]^2 (a rover's bumper, radius "
            f"{ROVER_RADIUS} m, inside the walls of the {world.size} m arena)")


def separate_starts(xy: np.ndarray, size: float, *, radius: float = ROVER_RADIUS,
                    gap: float = START_GAP, max_iter: int = 500) -> np.ndarray:
    """Returns (R, 2) start positions moved apart where bumpers of ``radius`` overlap.

    Random worlds start five rovers in a 5 m disc, so two of them overlap in about one world
    in seven; MuJoCo would resolve that overlap by a violent push on the first step. Each
    overlapping pair is pushed apart along its centre line, half each, until all centres are
    at least 2 radius + gap apart, staying inside the walls. Rovers that do not overlap stay
    exactly where they are. Raises ValueError when no such placement is found.
    """
    xy = np.array(xy, dtype=np.float64)
    r = xy.shape[0]
    need = 2 * radius + gap
    lo, hi = radius + gap / 2, size - radius - gap / 2
    # A fixed direction for coincident rovers, different for each pair (deterministic).
    i, j = np.triu_indices(r, 1)
    fallback = np.zeros((r, r, 2))
    ang = np.arange(i.size) * 2.399963  # the golden angle
    fallback[i, j] = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    fallback[j, i] = -fallback[i, j]
    for _ in range(max_iter):
        delta = xy[:, None, :] - xy[None, :, :]
        dist = np.hypot(delta[..., 0], delta[..., 1])
        np.fill_diagonal(dist, np.inf)
        overlap = np.maximum(need - dist, 0.0)
        if overlap.max() <= 1e-9:
            return xy
        unit = np.where(dist[..., None] > 1e-12, delta / np.maximum(dist, 1e-12)[..., None],
                        fallback)
        # Slightly more than half of each overlap, so the iteration ends rather than creeps.
        xy += 0.55 * (overlap[..., None] * unit).sum(axis=1)
        np.clip(xy, lo, hi, out=xy)
    raise ValueError(
        f"world.rover_xy: cannot place {r} rovers of radius {radius} m without overlap in "
        f"a {size} m arena near the given starts")


def _resize_arena(spec: mujoco.MjSpec, size: float) -> None:
    half = size / 2
    spec.stat.center = [half, half, 0.0]
    spec.stat.extent = size
    floor = spec.geom("floor")
    floor.pos = [half, half, 0.0]
    floor.size = [half, half, 0.1]
    # One checker square (half a texture) per 5 m.
    spec.material("ground").texrepeat = [size / 10, size / 10]
    wall = spec.geom("wall_south")
    t, h = wall.size[1], wall.size[2]
    for name, pos, extent in (
        ("wall_south", (half, -t, h), (half + 2 * t, t, h)),
        ("wall_north", (half, size + t, h), (half + 2 * t, t, h)),
        ("wall_west", (-t, half, h), (t, half + 2 * t, h)),
        ("wall_east", (size + t, half, h), (t, half + 2 * t, h)),
    ):
        g = spec.geom(name)
        g.pos = list(pos)
        g.size = list(extent)
    top = spec.camera("top")
    # The image's short side (fovy) spans the arena plus 5 %.
    top.pos = [half, half, 1.05 * half / math.tan(math.radians(top.fovy) / 2)]
    top.quat = [1.0, 0.0, 0.0, 0.0]
    oblique = spec.camera("oblique")
    # Far enough back that the near corners fit a 4:3 image.
    eye = np.array([half, -0.55 * size, 0.9 * size])
    oblique.pos = eye
    oblique.quat = look_at_quat(eye, np.array([half, 0.45 * size, 0.0]))
    spec.light("sun").pos = [half, half, size]


def _add_pois(spec: mujoco.MjSpec, world: World, poi_radius: Sequence[float],
              ring_radius: float) -> None:
    base, per_value = float(poi_radius[0]), float(poi_radius[1])
    body = spec.worldbody
    for j in range(world.n_pois):
        x, y = world.poi_xy[j]
        is_target = j == world.target
        body.add_site(
            name=f"poi_{j}", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[base + per_value * float(world.poi_value[j]), 0.01, 0.0],
            pos=[x, y, 0.012 if is_target else 0.011], group=0,
            rgba=list(TARGET_COLOR if is_target else POI_COLOR))
    tx, ty = world.target_xy
    ang = np.linspace(0.0, 2 * np.pi, RING_SEGMENTS + 1)
    pts = np.stack([tx + ring_radius * np.cos(ang), ty + ring_radius * np.sin(ang)], axis=1)
    thickness = 0.035 * ring_radius
    for k in range(RING_SEGMENTS):
        (x0, y0), (x1, y1) = pts[k], pts[k + 1]
        body.add_site(
            name=f"target_ring_{k}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[x0, y0, 0.03, x1, y1, 0.03], size=[thickness, 0.0, 0.0], group=0,
            rgba=list(TARGET_COLOR))


def _add_arena_features(spec: mujoco.MjSpec, obstacles, terrain) -> None:
    body = spec.worldbody
    for k, ob in enumerate(obstacles):
        hidden = ob.appears is not None
        body.add_geom(
            name=f"obstacle_{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[ob.size[0] / 2, ob.size[1] / 2, ob.height / 2],
            pos=[ob.centre[0], ob.centre[1], ob.height / 2], quat=_yaw_quat(ob.yaw),
            contype=0 if hidden else 2, conaffinity=0, condim=1, group=0,
            material="wall", rgba=[0.55, 0.52, 0.48, 0.0 if hidden else 1.0])
    for k, p in enumerate(terrain):
        disc = p.shape == "disc"
        size = [p.radius, PATCH_HALF_HEIGHT, 0.0] if disc else \
            [p.size[0] / 2, p.size[1] / 2, PATCH_HALF_HEIGHT]
        body.add_geom(
            name=f"terrain_{k}",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER if disc else mujoco.mjtGeom.mjGEOM_BOX,
            size=size, pos=[p.centre[0], p.centre[1], 0.0], quat=_yaw_quat(p.yaw),
            contype=1, conaffinity=0, condim=3, priority=1,
            friction=[p.friction, 0.005, 0.0001], group=0,
            rgba=list(terrain_rgba(p.friction)))


def terrain_rgba(friction: float) -> tuple[float, float, float, float]:
    """Returns a terrain patch's colour: blue-grey (ice) for low friction, brown (mud)
    for high."""
    f = min(max(friction / 2.0, 0.0), 1.0)
    return (0.55 + 0.2 * f, 0.65 - 0.25 * f, 0.80 - 0.55 * f, 1.0)


def show_obstacle(model: mujoco.MjModel, k: int) -> None:
    """Makes obstacle ``k`` of a built scene solid and opaque (a ``blocked`` change)."""
    g = model.geom(f"obstacle_{k}").id
    model.geom_contype[g] = 2
    model.geom_rgba[g, 3] = 1.0


def build_spec(
    world: World,
    *,
    timestep: float = 0.01,
    poi_radius: Sequence[float] = (0.25, 0.075),
    ring_radius: float = DomainConfig.obs_radius,
    rover_colors: Sequence[Sequence[float]] = ROVER_COLORS,
    obstacles: Sequence = (),
    terrain: Sequence = (),
) -> mujoco.MjSpec:
    """Returns the uncompiled MjSpec of ``world``'s scene (see the module docstring).

    Args:
        world: the World; its size sets the arena, its rovers and POIs are placed as given,
            except that rovers whose bumpers would overlap are first moved apart
            (``separate_starts``). Rover starts must keep the bumper inside the walls
            (ValueError otherwise).
        timestep: the physics timestep in seconds, in (0, 0.05].
        poi_radius: (base, per_value): a POI's disc has radius base + per_value * value (m).
        ring_radius: the radius of the ring around the target POI (m); by default the
            observation radius r_POI of docs/design.md, so the ring shows where it is seen.
        rover_colors: RGBA colours, rover i gets ``rover_colors[i % len(rover_colors)]``.
        obstacles, terrain: the arena's :class:`rover_mj.domain.arena.Obstacle` and
            :class:`rover_mj.domain.arena.Patch` (the module docstring).
    """
    _check_world(world)
    _check_options(timestep, poi_radius, ring_radius, rover_colors)
    spec = mujoco.MjSpec.from_file(str(ARENA_XML))
    spec.modelname = "rover_mj"
    spec.option.timestep = float(timestep)
    _resize_arena(spec, world.size)
    _add_pois(spec, world, poi_radius, ring_radius)
    _add_arena_features(spec, obstacles, terrain)
    rover = mujoco.MjSpec.from_file(str(ROVER_XML))
    # The scene's options win; matching them first keeps attach from warning of a conflict.
    rover.option.timestep = spec.option.timestep
    rover.option.integrator = spec.option.integrator
    rover.option.disableflags = spec.option.disableflags
    # Attach copies, so one parsed rover serves every rover of the scene.
    spec.copy_during_attach = True
    colors = [tuple(float(c) for c in rgba) for rgba in rover_colors]
    starts = separate_starts(world.rover_xy, world.size)
    for i in range(world.n_rovers):
        x, y = starts[i]
        frame = spec.worldbody.add_frame(pos=[x, y, 0.0],
                                         quat=_yaw_quat(float(world.rover_heading[i])))
        spec.attach(rover, prefix=f"rover_{i}/", frame=frame)
        rgba = list(colors[i % len(colors)])
        spec.material(f"rover_{i}/body").rgba = rgba
        spec.site(f"rover_{i}/beacon").rgba = rgba
    return spec


def build_scene(world: World, **options) -> mujoco.MjModel:
    """Returns the compiled MjModel of ``world``'s scene; ``options`` are build_spec's."""
    return build_spec(world, **options).compile()
