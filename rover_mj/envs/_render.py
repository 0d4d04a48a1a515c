"""Frames for the envs' ``render()``: a top-down drawing, or MuJoCo's camera for physics;
and the window of ``render_mode="human"``.

At the default 480 x 480 both draw each rover as a disc about 14 pixels across in its
colour, with a black heading mark, over its trail: the physics view adds these markers
to MuJoCo's scene of the ``top`` camera (the 0.5 m rovers themselves would be 2 pixels
across in a 100 m arena), the top-down drawing draws them with OpenCV.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from rover_mj.domain import World

__all__ = ["Frames", "HumanWindow", "TopDown"]

MARKER_PX = 7  # the rovers' marker radius in pixels, either view
MAX_TRAIL_SEGMENTS = 600  # per rover in the physics view; longer trails are subsampled

class TopDown:
    """Draws one team from above: POIs sized by value, the target circled, rovers, trails.

    Trails fade in with time, as in the paper's Fig. 2. y points up in the image.
    """

    def __init__(self, width: int, height: int) -> None:
        self.width, self.height = int(width), int(height)
        self.trail: list[np.ndarray] = []  # the positions (R, 2) at each step so far

    def reset(self, positions: np.ndarray) -> None:
        self.trail = [positions.copy()]

    def record(self, positions: np.ndarray) -> None:
        self.trail.append(positions.copy())

    def frame(self, world: World, positions: np.ndarray, headings: np.ndarray,
              obs_radius: float) -> np.ndarray:
        """Returns the picture, (height, width, 3) uint8, of rovers (R, 2) with headings (R,)."""
        import cv2

        from rover_mj.physics import rover_rgb

        w, h = self.width, self.height
        scale = np.array([w, h]) / world.size

        def px(xy: np.ndarray) -> np.ndarray:
            p = np.asarray(xy) * scale
            return np.stack([p[..., 0], h - 1 - p[..., 1]], axis=-1).round().astype(np.int32)

        img = np.full((h, w, 3), 245, dtype=np.uint8)
        vmax = float(world.poi_value.max())
        for xy, v in zip(px(world.poi_xy), world.poi_value, strict=True):
            cv2.circle(img, tuple(int(c) for c in xy), int(2 + 5 * v / vmax), (90, 90, 90), -1,
                       cv2.LINE_AA)
        target = tuple(int(c) for c in px(world.target_xy))
        cv2.circle(img, target, max(3, int(obs_radius * scale[0])), (0, 0, 0), 2, cv2.LINE_AA)
        colors = (rover_rgb(world.n_rovers) * 255).round().astype(int)
        trail = px(np.stack(self.trail)) if len(self.trail) > 1 else None
        for i, color in enumerate(colors):
            bg = np.array([245, 245, 245])
            if trail is not None:
                n = len(trail)
                for k in range(1, n):  # intensity grows with time
                    c = bg + (color - bg) * (0.2 + 0.8 * k / (n - 1))
                    cv2.line(img, tuple(map(int, trail[k - 1, i])), tuple(map(int, trail[k, i])),
                             tuple(int(x) for x in c), 1, cv2.LINE_AA)
            p = px(positions[i])
            reach = 1.6 * MARKER_PX / scale[0]
            tip = px(positions[i] + reach * np.array([np.cos(headings[i]), np.sin(headings[i])]))
            cv2.circle(img, tuple(map(int, p)), MARKER_PX, tuple(int(x) for x in color), -1,
                       cv2.LINE_AA)
            cv2.line(img, tuple(map(int, p)), tuple(map(int, tip)), (0, 0, 0), 2, cv2.LINE_AA)
        return img


class Frames:
    """The ``render()`` of one team of an :class:`rover_mj.envs.core.EpisodeBatch`: drawn or
    filmed."""

    def __init__(self, config, backend) -> None:
        self.config = config
        self.backend = backend
        self.top_down = TopDown(config.width, config.height)
        self._renderer = None

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_renderer": None}  # a GL context: a copy opens its own

    def reset(self, episodes, team: int) -> None:
        self.top_down.reset(episodes.positions[team])

    def record(self, episodes, team: int) -> None:
        self.top_down.record(episodes.positions[team])

    def frame(self, episodes, team: int) -> np.ndarray:
        if self.config.backend == "physics":
            return self._physics_frame(episodes, team)
        return self.top_down.frame(episodes.worlds[team], episodes.positions[team],
                                   episodes.headings[team], self.config.domain.obs_radius)

    def _physics_frame(self, episodes, team: int) -> np.ndarray:
        import mujoco  # after rover_mj.physics (the backend), which defaulted MUJOCO_GL

        model, data = self.backend.models[team], self.backend.datas[team]
        if self._renderer is None or self._renderer.model is not model:  # a new scene
            self.close()
            self._renderer = mujoco.Renderer(model, self.config.height, self.config.width)
        self._renderer.update_scene(data, camera="top")
        # The top camera's image height spans the arena plus 5 % (physics.scene).
        m_per_px = 1.05 * episodes.worlds[team].size / self.config.height
        self._add_markers(self._renderer.scene, episodes.positions[team],
                          episodes.headings[team], m_per_px, _light_gain(model))
        return self._renderer.render().copy()

    def _add_markers(self, scene, xy: np.ndarray, heading: np.ndarray, m_per_px: float,
                     gain: float) -> None:
        """Adds to ``scene`` each rover's trail, a disc in its colour and a heading mark;
        colours divided by ``gain``, the light on a surface facing up."""
        import mujoco

        from rover_mj.physics import rover_rgb

        colors = rover_rgb(len(xy)) / gain
        trail = np.stack(self.top_down.trail)  # (T+1, R, 2)
        trail = trail[::-(-len(trail) // MAX_TRAIL_SEGMENTS)] if len(trail) > 1 else trail
        eye, radius = np.eye(3).ravel(), MARKER_PX * m_per_px
        free = scene.maxgeom - scene.ngeom

        def add(kind, size, pos, rgba) -> mujoco.MjvGeom | None:
            nonlocal free
            if free <= 0:
                return None
            g = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float), eye,
                                np.asarray(rgba, np.float32))
            g.specular, g.shininess, g.reflectance = 0.0, 0.0, 0.0
            scene.ngeom += 1
            free -= 1
            return g

        n = len(trail)
        for i, color in enumerate(colors):
            for k in range(1, n):  # intensity grows with time, as in the top-down view
                alpha = 0.25 + 0.75 * k / (n - 1)
                g = add(mujoco.mjtGeom.mjGEOM_LINE, (0, 0, 0), (0, 0, 0), (*color, alpha))
                if g is not None:
                    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, 2.0,
                                         np.append(trail[k - 1, i], 0.05),
                                         np.append(trail[k, i], 0.05))
        for i, color in enumerate(colors):
            add(mujoco.mjtGeom.mjGEOM_CYLINDER, (radius, 0.01, 0), (*xy[i], 0.5), (*color, 1))
            g = add(mujoco.mjtGeom.mjGEOM_LINE, (0, 0, 0), (0, 0, 0), (0, 0, 0, 1))
            if g is not None:
                tip = xy[i] + 1.6 * radius * np.array([np.cos(heading[i]), np.sin(heading[i])])
                mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, 3.0,
                                     np.append(xy[i], 0.52), np.append(tip, 0.52))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _light_gain(model) -> float:
    """Returns the light on a surface facing up, seen from above: the headlight's ambient
    and diffuse and every light's ambient and diffuse (the arena's sun points down)."""
    head = model.vis.headlight
    return float(head.ambient[0] + head.diffuse[0] + model.light_ambient[:, 0].sum()
                 + model.light_diffuse[:, 0].sum())


def has_display() -> bool:
    """Whether a window can be opened: on Linux, DISPLAY or WAYLAND_DISPLAY is set."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class HumanWindow:
    """The window of ``render_mode="human"``: each frame shown in a matplotlib figure.

    The window opens at the first :meth:`show`; with no display, or no interactive
    matplotlib backend, that raises RuntimeError saying so.
    """

    def __init__(self, title: str) -> None:
        self.title = title
        self._figure = self._image = None

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_figure": None, "_image": None}  # a copy opens its own

    def show(self, frame: np.ndarray) -> None:
        if self._figure is None:
            self._open(frame)
        else:
            self._image.set_data(frame)
        import matplotlib.pyplot as plt

        self._figure.canvas.draw_idle()
        plt.pause(0.001)

    def _open(self, frame: np.ndarray) -> None:
        if not has_display():
            raise RuntimeError("render_mode='human' needs a display and there is none "
                               "(DISPLAY and WAYLAND_DISPLAY are unset): use "
                               "render_mode='rgb_array', or run under a virtual display "
                               "such as xvfb-run")
        import matplotlib
        import matplotlib.pyplot as plt
        from matplotlib.backends import BackendFilter, backend_registry

        backend = matplotlib.get_backend()
        if backend.lower() in backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE):
            raise RuntimeError(f"render_mode='human' needs an interactive matplotlib backend, "
                               f"got {backend!r}: install tkinter (or PyQt) and unset "
                               f"MPLBACKEND, or use render_mode='rgb_array'")
        h, w = frame.shape[:2]
        self._figure = plt.figure(self.title, figsize=(w / 100, h / 100), dpi=100)
        ax = self._figure.add_axes((0, 0, 1, 1))
        ax.set_axis_off()
        self._image = ax.imshow(frame)
        plt.show(block=False)

    def close(self) -> None:
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = self._image = None
