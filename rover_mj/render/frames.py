"""Frames of a recorded mission: MuJoCo's off-screen view with trails, POIs and text.

A :class:`MissionView` builds the physics scene of the record's world
(``rover_mj.physics.build_spec``) with changes that are the renderer's own: the floor
carries a texture on which the trails are drawn (so MuJoCo draws the rovers, POIs and the
target ring over them, from any camera, in the floor's perspective); the ring around
the target is thicker and white (red marks requests here), of flat bars rather than
capsules; each rover's beacon disc is shown, larger, with a dark rim and a white heading
mark, in the ``top`` view; each wheel carries a white spoke, so that it is seen to turn,
and is drawn ``TYRE_SHOW_OFFSET`` further out, clear of the body that would hide it; no
shadows, reflections, skybox or anti-aliasing; an off-screen buffer the size of the
view. For ``top`` the lights add up to exactly 1 on surfaces facing up, so that colours
from above are those of the plots; for the close cameras (``oblique``, ``chase``: see
``rover_mj.render.cameras``) a low sun from the south-west lights the rovers' sides
unevenly, so that bodies read as solids. The floor is one plane of a few quads (MuJoCo's
default grid of fine quads costs most of a software-rendered frame; with directional
lights a flat floor is lit the same either way).

Each frame puts every rover at its recorded pose (the ``rover_<i>/root`` free joints,
interpolated between the 1 s steps), its wheels at the angles that rolling along that path
gives (``wheel_angles``), the close camera where its rig says, and calls ``mj_forward``,
so a mission recorded on either backend renders the same way.

Trails (the paper's Fig. 2): each rover's path so far in its colour, its intensity
rising from ``trail_min_intensity`` at the start of the mission to 1 at the present;
starts are marked x, and where the rovers were when the team asked for help is circled
in red.
"""

from __future__ import annotations

import math

import numpy as np

from ._gl import make_renderer
from .cameras import CameraRig, lerp_pose, lerp_steps, wheel_angles
from .config import RenderConfig
from .overlay import (
    ADJUST_RGB,
    CHANGE_RGB,
    DIM_RGB,
    REQUEST_RGB,
    TEXT_RGB,
    UPDATE_RGB,
    Timeline,
    draw_label,
    text_band,
)
from .texture import FloorTexture

__all__ = ["MissionView", "Playback", "build_render_model", "project", "rover_qpos_addresses",
           "set_rover_poses", "wheel_qpos_addresses"]

FLOOR_RGB = np.array([62, 66, 64], dtype=np.float64)
GRID_RGB = (76, 81, 78)
RING_THICKNESS = 0.2  # m, the radius of the target ring's capsules
RING_RGBA = (0.95, 0.95, 0.95, 1.0)
REQUEST_RING = 1.7  # m, radius of the red circle drawn where each rover was at a request
AMBIENT, HEADLIGHT = 0.45, 0.25  # the sun gives the rest of 1 (the top view)
# The close views: a sun low in the south-west (the direction its light travels), some
# highlights on the rovers, little ambient light, so that sides facing away are darker.
SUN_DIR = (0.45, 0.6, -0.66)
CLOSE_AMBIENT, CLOSE_HEADLIGHT, CLOSE_SUN, CLOSE_SPECULAR = 0.28, 0.22, 0.62, 0.3
FLOOR_QUADS = 4  # the floor plane's grid, per side: a few quads
FINE_GRID_TEXELS = 8.0  # texels per metre from which a 1 m grid is drawn on the floor
FINE_GRID_RGB = (68, 73, 70)
SPOKE_RGBA = (0.92, 0.92, 0.92, 1.0)
# The tyres are drawn this much further out than they are (m): the Kobuki-like body
# (0.25 m radius) hides wheels that sit 0.2 m from the centre. Drawing only; the
# physics' track is unchanged.
TYRE_SHOW_OFFSET = 0.06
BEACON_SCALE = 1.4  # the rovers' beacon discs, relative to the physics scene's
SHIFT = 4  # cv2's fixed-point bits for sub-texel positions


def rover_qpos_addresses(model, n_rovers: int) -> np.ndarray:
    """Returns (R,) the qpos index of each rover's free joint ``rover_<i>/root``."""
    return np.array([model.joint(f"rover_{i}/root").qposadr[0] for i in range(n_rovers)])


def wheel_qpos_addresses(model, n_rovers: int) -> np.ndarray:
    """Returns (R, 2) the qpos index of each rover's ``left_wheel`` and ``right_wheel``."""
    return np.array([[model.joint(f"rover_{i}/{side}_wheel").qposadr[0]
                      for side in ("left", "right")] for i in range(n_rovers)])


def set_rover_poses(model, data, addresses: np.ndarray, xy: np.ndarray,
                    heading: np.ndarray, wheel_addresses: np.ndarray | None = None,
                    wheels: np.ndarray | None = None) -> None:
    """Puts rover i at ``xy[i]`` (R, 2), upright with yaw ``heading[i]`` (R,), at its
    standing height, its wheels at ``wheels`` (R, 2) (left, right; rad) where given
    (``wheel_addresses`` from :func:`wheel_qpos_addresses`), else as they were; then runs
    ``mj_forward``."""
    import mujoco

    qpos = data.qpos
    if wheels is not None:
        qpos[wheel_addresses] = wheels
    qpos[addresses] = xy[:, 0]
    qpos[addresses + 1] = xy[:, 1]
    qpos[addresses + 2] = model.qpos0[addresses + 2]
    half = 0.5 * np.asarray(heading, dtype=np.float64)
    qpos[addresses + 3] = np.cos(half)
    qpos[addresses + 4] = 0.0
    qpos[addresses + 5] = 0.0
    qpos[addresses + 6] = np.sin(half)
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)


def project(model, data, camera: str, points: np.ndarray, width: int,
            height: int) -> np.ndarray:
    """Returns (..., 2) the (column, row) image position of world points (..., 3) in a
    ``width`` x ``height`` render of ``camera``: pixel (c, r) covers [c, c + 1) x [r, r + 1).
    """
    cid = model.camera(camera).id
    rot = data.cam_xmat[cid].reshape(3, 3)  # columns: camera x (right), y (up), z (back)
    v = (np.asarray(points, dtype=np.float64) - data.cam_xpos[cid]) @ rot
    f = 0.5 * height / math.tan(math.radians(model.cam_fovy[cid]) / 2)
    depth = -v[..., 2]
    return np.stack([0.5 * width + f * v[..., 0] / depth,
                     0.5 * height - f * v[..., 1] / depth], axis=-1)


def build_render_model(world, config: RenderConfig, obs_radius: float, *,
                       buffer_height: int | None = None):
    """Returns the MjModel that a MissionView renders: ``world``'s physics scene with the
    floor texture ``trail_floor`` (one texture over the whole floor), a thicker target
    ring, each rover's beacon outlined and marked with its heading (site group 5), and an
    off-screen buffer of the view's size (``buffer_height`` overrides its height)."""
    import mujoco

    from rover_mj.physics import build_spec

    cfg = config
    spec = build_spec(world, poi_radius=cfg.poi_radius, ring_radius=obs_radius,
                      obstacles=tuple(cfg.obstacles), terrain=tuple(cfg.terrain))
    spec.visual.global_.offwidth = cfg.width
    spec.visual.global_.offheight = buffer_height or cfg.view_height
    spec.visual.quality.offsamples = cfg.samples
    head = spec.visual.headlight
    sun = spec.light("sun")
    if cfg.camera == "top":
        # Lights that add up to 1 on a surface facing up, without highlights: from above,
        # the floor, trails, POIs and rovers show exactly their colours (those of the plots).
        head.ambient, head.diffuse, head.specular = [AMBIENT] * 3, [HEADLIGHT] * 3, [0.0] * 3
        sun.diffuse, sun.specular = [1.0 - AMBIENT - HEADLIGHT] * 3, [0.0] * 3
    else:
        head.ambient, head.diffuse = [CLOSE_AMBIENT] * 3, [CLOSE_HEADLIGHT] * 3
        head.specular = [0.0] * 3
        sun.dir = list(SUN_DIR)
        sun.diffuse, sun.specular = [CLOSE_SUN] * 3, [CLOSE_SPECULAR] * 3
    floor = spec.geom("floor")
    floor.size = [floor.size[0], floor.size[1], float(world.size) / (2 * FLOOR_QUADS)]
    spec.worldbody.add_camera(name="chase", fovy=45.0)  # placed each frame, as is oblique
    n = cfg.texels
    floor_tex = spec.add_texture(name="trail_floor", type=mujoco.mjtTexture.mjTEXTURE_2D,
                                 width=n, height=n, nchannel=3)
    floor_tex.data = bytes(n * n * 3)
    ground = spec.material("ground")
    textures = list(ground.textures)
    textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "trail_floor"
    ground.textures = textures
    ground.texrepeat = [1.0, 1.0]
    ground.texuniform = False
    ground.specular = 0.0  # lit per vertex: a highlight on a plane of few quads smears
    cylinder, box = mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_BOX
    for k in range(_count_sites(spec, "target_ring_")):
        # White, not the target's red: red marks the requests for help in these frames.
        # Square bars along the capsules' axes: a capsule has hundreds of triangles.
        ring = spec.site(f"target_ring_{k}")
        ring.type = box
        ring.size = [RING_THICKNESS, RING_THICKNESS, 0.0]
        ring.rgba = list(RING_RGBA)
    for i in range(world.n_rovers):
        for side, sign in (("left", 1.0), ("right", -1.0)):
            # A spoke from the hub to the rim on the wheel's outer face (one-fold, so
            # that its turning reads without ambiguity).
            wheel = spec.body(f"rover_{i}/{side}_wheel")
            tyre = spec.geom(f"rover_{i}/{side}_tyre")
            tyre.pos = [0.0, sign * TYRE_SHOW_OFFSET, 0.0]
            r, half_w = float(tyre.size[0]), float(tyre.size[1])
            wheel.add_geom(name=f"rover_{i}/{side}_spoke", type=box, group=2, contype=0,
                           conaffinity=0, density=0.0, rgba=list(SPOKE_RGBA),
                           size=[0.42 * r, 0.004, 0.12 * r],
                           pos=[0.5 * r, sign * (TYRE_SHOW_OFFSET + half_w + 0.002), 0.0])
        chassis = spec.body(f"rover_{i}/chassis")
        beacon = spec.site(f"rover_{i}/beacon")
        # Larger than the physics beacon, with a dark rim under it and a white heading
        # mark on it: rovers stand out from their own trails and show where they face.
        r, z = BEACON_SCALE * float(beacon.size[0]), float(beacon.pos[2])
        beacon.size = [r, float(beacon.size[1]), 0.0]
        chassis.add_site(name=f"rover_{i}/beacon_rim", type=cylinder, group=5,
                         size=[1.3 * r, 0.002, 0.0], pos=[0.0, 0.0, z - 0.006],
                         rgba=[0.05, 0.05, 0.05, 1.0])
        chassis.add_site(name=f"rover_{i}/heading_mark", type=box, group=5,
                         size=[0.4 * r, 0.12 * r, 0.002], pos=[0.75 * r, 0.0, z + 0.006],
                         rgba=[1.0, 1.0, 1.0, 1.0])
    return spec.compile()


class Playback:
    """A recorded mission in a render model at any moment: the world's MuJoCo model
    (:func:`build_render_model`) and its data, with :meth:`place` putting each rover at
    its pose at mission time ``t`` (linear between steps, headings the short way round)
    and its wheels rolled along the path. :class:`MissionView` films it; ``rover-mj
    view`` plays it in MuJoCo's viewer."""

    def __init__(self, record, config: RenderConfig) -> None:
        import mujoco

        self.record = record
        self.duration = record.positions.shape[0] - 1
        self.n_rovers = record.positions.shape[1]
        self.model = model = build_render_model(record.world, config, record.obs_radius)
        self.data = mujoco.MjData(model)
        self._addresses = rover_qpos_addresses(model, self.n_rovers)
        self._wheel_addresses = wheel_qpos_addresses(model, self.n_rovers)
        track = 2 * abs(float(model.body("rover_0/left_wheel").pos[1]))
        radius = float(model.geom("rover_0/left_wheel").size[0])
        self._wheels = wheel_angles(record.positions, record.headings, track, radius)

    def pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Returns (xy (R, 2), heading (R,)) at mission time ``t``."""
        return lerp_pose(self.record.positions, self.record.headings, t)

    def place(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Puts the rovers (and their wheels) at their poses of mission time ``t`` in the
        model's data; returns those poses, as :meth:`pose`."""
        xy, heading = self.pose(t)
        set_rover_poses(self.model, self.data, self._addresses, xy, heading,
                        self._wheel_addresses, lerp_steps(self._wheels, t))
        return xy, heading


class MissionView:
    """Frames of one recorded mission (a ``MissionRecord``) from one camera.

    ``frame(t)`` returns the (height, width, 3) uint8 RGB frame at mission time ``t`` (s):
    the line of text on top, MuJoCo's view, the timeline below. One ``mujoco.Renderer``
    is made at construction and reused; ``close()`` frees it.
    """

    def __init__(self, record, config: RenderConfig | None = None, *,
                 label: str | None = None) -> None:
        import mujoco

        from rover_mj.physics import look_at_quat, rover_rgb

        self.config = cfg = config or RenderConfig()
        self.record = record
        world = record.world
        self.duration = record.positions.shape[0] - 1
        self.n_rovers = record.positions.shape[1]
        if record.positions.shape != (self.duration + 1, world.n_rovers, 2):
            raise ValueError(f"record.positions must be (T+1, {world.n_rovers}, 2), got "
                             f"{record.positions.shape}")
        self.label = label or ("with introspection" if record.introspection
                               else "without introspection")
        self.size = float(world.size)

        if cfg.rover is not None and cfg.rover >= self.n_rovers:
            raise ValueError(f"rover must be in [0, {self.n_rovers - 1}], got {cfg.rover}")
        self.playback = Playback(record, cfg)
        self.model = model = self.playback.model
        self.data = self.playback.data
        self.rig = None
        self._look_at = look_at_quat
        if cfg.camera != "top":
            self._cam_id = model.camera(cfg.camera).id
            self.rig = CameraRig(record.positions, record.headings, cfg.camera,
                                 rover=cfg.rover, fovy=float(model.cam_fovy[self._cam_id]),
                                 aspect=cfg.width / cfg.view_height)
        self._tex_id = model.texture("trail_floor").id
        adr, n = int(model.tex_adr[self._tex_id]), cfg.texels
        self._tex = model.tex_data[adr:adr + n * n * 3].reshape(n, n, 3)

        self.renderer = self._gpu_floor = None
        self.option = mujoco.MjvOption()
        if cfg.camera == "top":
            # From straight above every element is a flat disc or bar at a known place:
            # drawn with OpenCV from the same model (TopView), no GL needed.
            mujoco.mj_forward(model, self.data)
            self._top = TopView(model, self.data, cfg, world, record.obs_radius)
        else:
            self._top = None
            self.renderer = make_renderer(model, cfg.view_height, cfg.width)
            # The close cameras see the floor magnified near, a few texels a pixel far:
            # no mipmaps, so part uploads.
            self._gpu_floor = FloorTexture(self.renderer, model, self._tex_id, self._tex,
                                           mipmaps=False)
            flags = self.renderer.scene.flags
            for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_FOG",
                         "mjRND_HAZE"):
                flags[getattr(mujoco.mjtRndFlag, flag)] = 0

        self.rover_rgb = rover_rgb(self.n_rovers) * 255
        self._texel_scale = cfg.texels / self.size
        self._floor = self._draw_floor()
        # Every recorded position in cv2's fixed-point texel coordinates, (R, T+1, 2),
        # contiguous per rover as cv2 wants.
        self._trail_px = np.ascontiguousarray(self._texels(record.positions).swapaxes(0, 1))
        self._requests = np.asarray(record.requests, dtype=np.int64)
        self._drawn_step, self._drawn_bin = -1, -1
        self._trail_texels = max(1, int(round(cfg.trail * self._texel_scale)))
        self._rover_color = [tuple(int(v) for v in rgb.round()) for rgb in self.rover_rgb]
        self.timeline = Timeline(cfg.width, cfg.timeline, record.running_average.mean(axis=1),
                                 record.change_time, record.requests, record.update_time)
        self._frame = np.zeros((cfg.height, cfg.width, 3), np.uint8)

    # -- the floor ---------------------------------------------------------------------

    def _texels(self, xy: np.ndarray) -> np.ndarray:
        """World (..., 2) to fixed-point texel positions (..., 2): the texture's row 0 is
        the arena's north edge (y = size), texel centres at half-integers."""
        s = self._texel_scale
        col = np.asarray(xy)[..., 0] * s - 0.5
        row = (self.size - np.asarray(xy)[..., 1]) * s - 0.5
        return np.round(np.stack([col, row], axis=-1) * (1 << SHIFT)).astype(np.int32)

    def _draw_floor(self) -> np.ndarray:
        """Returns the floor texture without trails: the ground, a 10 m grid, the starts."""
        import cv2

        n = self.config.texels
        floor = np.empty((n, n, 3), np.uint8)
        floor[:] = FLOOR_RGB.astype(np.uint8)
        if self._texel_scale >= FINE_GRID_TEXELS:  # close views: a 1 m grid shows motion
            for k in range(1, int(self.size) + 1):
                c = int(round(k * self._texel_scale - 0.5))
                floor[:, c:c + 1] = FINE_GRID_RGB
                floor[n - 1 - c:n - c, :] = FINE_GRID_RGB
        wide = max(1, int(round(0.06 * self._texel_scale)))  # 10 m lines, >= 6 cm
        for k in range(1, int(self.size // 10) + 1):
            c = int(round(k * 10 * self._texel_scale - 0.5))
            floor[:, c:c + wide] = GRID_RGB
            floor[max(n - c - wide, 0):n - c, :] = GRID_RGB
        start = self._texels(self.record.positions[0]) >> SHIFT
        arm = max(2, int(round(1.2 * self._texel_scale)))
        thick = max(1, int(round(0.3 * self._texel_scale)))
        for (c, r), rgb in zip(start, self.rover_rgb, strict=True):
            color = tuple(int(v) for v in rgb)
            cv2.line(floor, (c - arm, r - arm), (c + arm, r + arm), color, thick, cv2.LINE_AA)
            cv2.line(floor, (c - arm, r + arm), (c + arm, r - arm), color, thick, cv2.LINE_AA)
        return floor

    def _intensity_bin(self, step: int) -> int:
        """Returns the trail-intensity bin of ``step``: bins split the mission in equal
        spans, and a trail is recoloured only when a new bin begins."""
        return min(self.config.trail_bins - 1, step * self.config.trail_bins
                   // max(self.duration, 1))

    def _draw_request_rings(self, steps: np.ndarray) -> list[tuple[int, int, int, int]]:
        """Circles, in red on the floor, where each rover was at each of ``steps``; returns
        the texel rectangles drawn on."""
        import cv2

        radius = REQUEST_RING * self._texel_scale
        ring = max(1, int(round(0.35 * self._texel_scale)))
        reach = int(math.ceil(radius)) + ring + 2
        rects = []
        for p in self._trail_px[:, steps].reshape(-1, 2):
            cv2.circle(self._tex, (int(p[0]), int(p[1])), int(round(radius * (1 << SHIFT))),
                       REQUEST_RGB, ring, cv2.LINE_AA, SHIFT)
            c, r = int(p[0]) >> SHIFT, int(p[1]) >> SHIFT
            rects.append((r - reach, r + reach + 1, c - reach, c + reach + 1))
        return rects

    def _draw_trails(self, step: int) -> None:
        """Brings the floor texture to ``step`` (trails, request circles) and uploads it.

        Within an intensity bin only the newest segments are drawn, in full intensity,
        over what is there, and only the texels they touch are uploaded; when a new bin
        begins (or time goes back) the floor is drawn again with every older bin dimmer:
        segments of bin b, when the present is in bin c, have intensity
        lo + (1 - lo) (b + 1) / (c + 1).
        """
        import cv2

        cfg = self.config
        tex = self._tex
        width = self._trail_texels
        now = self._intensity_bin(step)
        if now != self._drawn_bin or step < self._drawn_step:
            tex[:] = self._floor
            lo = cfg.trail_min_intensity
            intensity = lo + (1 - lo) * np.arange(1, now + 2) / (now + 1)  # (now + 1,)
            colors = FLOOR_RGB + (self.rover_rgb[:, None] - FLOOR_RGB) * intensity[:, None]
            colors = colors.round().astype(int)  # (R, now + 1, 3)
            edges = [min(step, (b * self.duration) // cfg.trail_bins) for b in range(now + 1)]
            edges.append(step)
            # Older bins first, so that newer trails lie on top as when drawn one by one.
            # OpenCV draws one colour per call: one call per rover and bin.
            for b in range(now + 1):
                for i in range(self.n_rovers):
                    pts = self._trail_px[i, edges[b]:edges[b + 1] + 1]
                    if len(pts) > 1:
                        cv2.polylines(tex, [pts], False, tuple(colors[i, b].tolist()), width,
                                      cv2.LINE_AA, SHIFT)
            self._draw_request_rings(self._requests[self._requests <= step])
            if self._gpu_floor is not None:
                self._gpu_floor.upload()
        elif step > self._drawn_step:
            first = max(self._drawn_step, 0)
            rects = []
            pad = width // 2 + 2  # the line's half width and its anti-aliased edge
            for i in range(self.n_rovers):
                pts = self._trail_px[i, first:step + 1]
                cv2.polylines(tex, [pts], False, self._rover_color[i], width, cv2.LINE_AA,
                              SHIFT)
                lo, hi = pts.min(axis=0) >> SHIFT, pts.max(axis=0) >> SHIFT
                rects.append((lo[1] - pad, hi[1] + pad + 2, lo[0] - pad, hi[0] + pad + 2))
            new = self._requests[(self._requests > self._drawn_step) & (self._requests <= step)]
            rects += self._draw_request_rings(new)
            if self._gpu_floor is not None:
                self._gpu_floor.upload_parts(rects)
        self._drawn_step, self._drawn_bin = step, now

    # -- frames ------------------------------------------------------------------------

    def pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Returns (xy (R, 2), heading (R,)) at mission time ``t``, interpolated linearly
        between recorded steps (headings the short way round)."""
        return self.playback.pose(t)

    def render_view(self, t: float, out: np.ndarray | None = None) -> np.ndarray:
        """Returns MuJoCo's view (view_height, width, 3) at mission time ``t``, trails
        included, without the text and timeline."""
        step = min(int(math.floor(max(t, 0.0))), self.duration)
        if self._top is not None:
            if step != self._drawn_step:
                self._draw_trails(step)
                self._top.set_floor(self._tex)
            return self._top.draw(*self.pose(t), out)
        if self.rig is not None:  # before the poses: placing them runs mj_forward
            eye, target = self.rig.pose(t, self.pose(t)[0])
            self.model.cam_pos[self._cam_id] = eye
            self.model.cam_quat[self._cam_id] = self._look_at(eye, target)
        self.playback.place(t)
        if step != self._drawn_step:
            self._draw_trails(step)
        self.renderer.update_scene(self.data, camera=self.config.camera,
                                   scene_option=self.option)
        return self.renderer.render(out=out)

    def frame(self, t: float) -> np.ndarray:
        """Returns the frame (height, width, 3) uint8 RGB at mission time ``t`` (s); the
        array is reused by the next call."""
        cfg = self.config
        out = self._frame
        band, view_end = cfg.band, cfg.band + cfg.view_height
        view = out[band:view_end]
        self.render_view(t, out=view)
        step = min(int(math.floor(max(t, 0.0))), self.duration)
        text_band(out[:band], self._text(step))
        self.timeline.draw(out[view_end:], min(max(t, 0.0), self.duration))
        line_height = max(10, round(cfg.view_height * 15 / 410))
        draw_label(view, self._legend(step), line_height=line_height)
        alerts = self._alerts(t)
        if alerts:
            draw_label(view, alerts, corner="right", line_height=line_height + 2, boxed=True)
        return out

    def _text(self, step: int) -> list[tuple[str, tuple[int, int, int]]]:
        rec = self.record
        p = rec.p_novice[step]
        belief = f"P(novice) {np.mean(p):.2f}" if np.all(np.isfinite(p)) else "P(novice) -"
        n_asked = int(np.count_nonzero(self._requests <= step))
        pieces = [
            (f"t {step:d} s", TEXT_RGB),
            (f"avg G {float(rec.running_average[step].mean()):.3f}", TEXT_RGB),
            (belief, TEXT_RGB if rec.introspection else DIM_RGB),
            (f"requests {n_asked}", REQUEST_RGB if n_asked else DIM_RGB),
        ]
        adjusted = sum(t <= step for t in rec.adjust_times)
        if adjusted:
            pieces.append((f"adjusted itself {adjusted}", ADJUST_RGB))
        if rec.update_time is not None and step >= rec.update_time:
            pieces.append((self._update_label().lower(), UPDATE_RGB))
        return pieces

    def _update_label(self) -> str:
        """What the operator's answer is: networks the operator replanned for the new
        objective (update ``replan``), or the paper's update of what the rovers see."""
        return "REPLANNED NETWORKS RECEIVED" if self.record.replan_seconds else \
            "UPDATE RECEIVED"

    def _legend(self, step: int) -> list[tuple[str, tuple[int, int, int]]]:
        rec = self.record
        seen = rec.change_time is not None and step >= rec.change_time
        lines = [(self.label, TEXT_RGB),
                 ("target seen" if seen else "target not seen", CHANGE_RGB if seen else DIM_RGB),
                 ("x  start", DIM_RGB)]
        if np.any(self._requests <= step):
            lines.append(("o  asked for help", REQUEST_RGB))
        return lines

    def _alerts(self, t: float) -> list[tuple[str, tuple[int, int, int]]]:
        """Returns the alerts lit at time ``t``: a request, the team's own adjustment or
        the update in the last ``flash`` video seconds."""
        window = self.config.flash * self.config.speedup
        rec = self.record
        out = []
        if np.any((self._requests <= t) & (t < self._requests + window)):
            out.append(("ASKING FOR HELP", REQUEST_RGB))
        if any(a <= t < a + window for a in rec.adjust_times):
            out.append(("ADJUSTING ITSELF", ADJUST_RGB))
        if rec.update_time is not None and rec.update_time <= t < rec.update_time + window:
            out.append((self._update_label(), UPDATE_RGB))
        return out

    def close(self) -> None:
        """Frees the renderer and its GL context."""
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def __enter__(self) -> MissionView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


BACKGROUND_RGB = (0, 0, 0)  # beyond the walls, as MuJoCo's view shows it from above


class TopView:
    """The ``top`` camera's view drawn with OpenCV: the floor texture (trails), the walls,
    the POIs, the target ring and the rovers' beacons, each where MuJoCo's pinhole puts it
    (:func:`project`) and in the model's own colours, with the rovers' heading marks.

    From straight above every element is flat, so a drawing is the picture; a software-GL
    frame costs about ten times as much.
    """

    def __init__(self, model, data, config: RenderConfig, world, ring_radius: float) -> None:
        self.width, self.height = config.width, config.view_height
        size = float(model.geom("floor").size[0]) * 2
        centre = model.geom("floor").pos[:2]
        corners = np.array([[centre[0] - size / 2, centre[1] + size / 2, 0.0],
                            [centre[0] + size / 2, centre[1] - size / 2, 0.0]])
        (c0, r0), (c1, r1) = project(model, data, "top", corners, self.width, self.height)
        # Straight down: x maps to columns and y to rows, each by a scale and an offset.
        self.scale = (c1 - c0) / size
        self.origin = np.array([c0 - self.scale * (centre[0] - size / 2),
                                r0 + self.scale * (centre[1] + size / 2)])
        self.floor_box = (round(c0), round(r0), round(c1), round(r1))
        self._static = np.empty((self.height, self.width, 3), np.uint8)
        self.walls = [self._box(model, data, model.geom(f"wall_{side}").id)
                      for side in ("south", "north", "west", "east")]
        self.wall_rgb = _rgb(model.mat_rgba[int(model.geom("wall_south").matid[0])])
        # Terrain patches, then obstacles (an appearing one, transparent, as an outline).
        self.features = [self._feature(model, data, g) for g in range(model.ngeom)
                         if model.geom(g).name.startswith(("terrain_", "obstacle_"))]
        sites = [model.site(f"poi_{j}") for j in range(len(world.poi_value))]
        self.pois = [(data.site_xpos[site.id][:2].copy(), float(site.size[0]), _rgb(site.rgba))
                     for site in sites]
        self.target = np.asarray(world.target_xy, dtype=np.float64)
        self.ring_radius = float(ring_radius)
        beacon = model.site("rover_0/beacon")
        self.beacon_radius = float(beacon.size[0])
        self.beacon_rgb = [_rgb(model.site(f"rover_{i}/beacon").rgba)
                           for i in range(world.n_rovers)]
        self.rim_rgb = _rgb(model.site("rover_0/beacon_rim").rgba)
        self.rim_radius = float(model.site("rover_0/beacon_rim").size[0])
        mark = model.site("rover_0/heading_mark")
        self.mark = (float(mark.pos[0]), float(mark.size[0]), float(mark.size[1]))

    def px(self, xy: np.ndarray) -> np.ndarray:
        """World (..., 2) to cv2's fixed-point pixel positions (..., 2)."""
        xy = np.asarray(xy, dtype=np.float64)
        p = np.stack([self.origin[0] + self.scale * xy[..., 0] - 0.5,
                      self.origin[1] - self.scale * xy[..., 1] - 0.5], axis=-1)
        return np.round(p * (1 << SHIFT)).astype(np.int32)

    def _box(self, model, data, gid: int) -> np.ndarray:
        half = model.geom_size[gid, :2]
        centre = data.geom_xpos[gid, :2]
        return self.px(np.array([centre - half, centre + half]))

    def _feature(self, model, data, gid: int):
        """(is terrain, is a disc, pixel corners or (centre, radius), rgb, filled) of an
        arena feature: a terrain patch or an obstacle."""
        terrain = model.geom(gid).name.startswith("terrain_")
        xy = data.geom_xpos[gid, :2]
        rgba = model.geom_rgba[gid]
        filled = float(rgba[3]) > 0
        rgb = _rgb(rgba) if model.geom_matid[gid] < 0 else \
            _rgb(model.mat_rgba[int(model.geom_matid[gid])])
        if model.geom_type[gid] == 5:  # mjGEOM_CYLINDER: a disc
            return terrain, True, (self.px(xy), float(model.geom_size[gid, 0])), rgb, filled
        hx, hy = model.geom_size[gid, :2]
        rot = data.geom_xmat[gid].reshape(3, 3)[:2, :2]
        corners = xy + np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]) @ rot.T
        return terrain, False, self.px(corners), rgb, filled

    def set_floor(self, texture: np.ndarray) -> None:
        """Draws the static layer again with the floor ``texture`` (trails) under it."""
        import cv2

        out = self._static
        out[:] = BACKGROUND_RGB
        c0, r0, c1, r1 = self.floor_box
        ca, ra, cb, rb = max(c0, 0), max(r0, 0), min(c1, self.width), min(r1, self.height)
        if cb > ca and rb > ra:
            scaled = cv2.resize(texture, (c1 - c0, r1 - r0), interpolation=cv2.INTER_LINEAR)
            out[ra:rb, ca:cb] = scaled[ra - r0:rb - r0, ca - c0:cb - c0]
        for lo, hi in self.walls:
            cv2.rectangle(out, tuple(lo.tolist()), tuple(hi.tolist()), self.wall_rgb, -1,
                          cv2.LINE_AA, SHIFT)
        one = 1 << SHIFT
        if self.features:
            # Terrain at half opacity over the trails, then obstacles opaque (an appearing
            # one outlined).
            layer = out.copy()
            for terrain, disc, shape, rgb, _ in self.features:
                if terrain and disc:
                    cv2.circle(layer, tuple(shape[0].tolist()),
                               int(round(shape[1] * self.scale * one)), rgb, -1,
                               cv2.LINE_AA, SHIFT)
                elif terrain:
                    cv2.fillConvexPoly(layer, shape, rgb, cv2.LINE_AA, SHIFT)
            cv2.addWeighted(out, 0.5, layer, 0.5, 0.0, dst=out)
            for terrain, _, shape, rgb, filled in self.features:
                if not terrain and filled:
                    cv2.fillConvexPoly(out, shape, rgb, cv2.LINE_AA, SHIFT)
                elif not terrain:
                    cv2.polylines(out, [shape], True, rgb, 1, cv2.LINE_AA, SHIFT)
        for xy, radius, rgb in self.pois:
            cv2.circle(out, tuple(self.px(xy).tolist()), int(round(radius * self.scale * one)),
                       rgb, -1, cv2.LINE_AA, SHIFT)
        # The ring of bars of RING_THICKNESS half-width around the target, white.
        cv2.circle(out, tuple(self.px(self.target).tolist()),
                   int(round(self.ring_radius * self.scale * one)), _rgb(RING_RGBA),
                   max(1, int(2 * RING_THICKNESS * self.scale)), cv2.LINE_AA, SHIFT)

    def draw(self, xy: np.ndarray, heading: np.ndarray, out: np.ndarray | None) -> np.ndarray:
        """Returns the view (height, width, 3) with the rovers at ``xy`` (R, 2) facing
        ``heading`` (R,), written into ``out`` where given."""
        import cv2

        if out is None:
            out = np.empty_like(self._static)
        out[:] = self._static
        one, s = 1 << SHIFT, self.scale
        centres = self.px(xy)
        offset, half_len, half_w = self.mark
        for i, (c, rgb) in enumerate(zip(centres, self.beacon_rgb, strict=True)):
            centre = tuple(c.tolist())
            cv2.circle(out, centre, int(round(self.rim_radius * s * one)), self.rim_rgb, -1,
                       cv2.LINE_AA, SHIFT)
            cv2.circle(out, centre, int(round(self.beacon_radius * s * one)), rgb, -1,
                       cv2.LINE_AA, SHIFT)
            u = np.array([math.cos(heading[i]), math.sin(heading[i])])
            a = self.px(xy[i] + (offset - half_len) * u)
            b = self.px(xy[i] + (offset + half_len) * u)
            cv2.line(out, tuple(a.tolist()), tuple(b.tolist()), (255, 255, 255),
                     max(1, int(round(2 * half_w * s))), cv2.LINE_AA, SHIFT)
        return out


def _rgb(rgba) -> tuple[int, int, int]:
    """An MjModel rgba in [0, 1] (alpha ignored) as 0..255 ints."""
    return tuple(int(round(255 * min(max(float(v), 0.0), 1.0)))
                 for v in np.ravel(rgba)[:3])


def _count_sites(spec, prefix: str) -> int:
    return sum(1 for s in spec.sites if s.name.startswith(prefix))
