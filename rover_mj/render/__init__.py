"""Off-screen frames, overlays, MP4 and the paper's plots.

Rendering is headless: importing this package sets ``MUJOCO_GL=egl`` where it is unset
(:func:`rover_mj.gl.default_mujoco_gl`: a user's choice, e.g. ``MUJOCO_GL=osmesa``, is kept). Mesa's
EGL renders on the CPU on machines with no GPU (Debian packages ``libegl1`` and
``libgl1-mesa-dri``); ``osmesa`` (``libosmesa6``) is the fallback. MuJoCo reads the
variable when ``mujoco`` is first imported, so import ``rover_mj.render`` (or set the
variable) first; if ``mujoco`` came first, the renderer makes MuJoCo choose again before
it creates a context. When no context can be made, ``GLUnavailableError`` says which
package is missing.

- :class:`RenderConfig`: size, camera (``top``, ``oblique`` or ``chase``), the span filmed,
  speed-up, fps, look.
- :class:`MissionView`: frames of one ``MissionRecord``, trails on the floor, text above,
  timeline below; :class:`CameraRig` places the close cameras (``oblique`` frames the
  team, ``chase`` follows a rover), :func:`wheel_angles` rolls the wheels along the path.
- :func:`render_mission`, :func:`render_comparison` (both arms in one pass, or each in a
  process of its own), :func:`render_still`: MP4s (H.264, yuv420p) and PNGs, written
  atomically; :func:`hstack_videos` puts two MP4s side by side; :func:`probe_video` reads a
  video's format back.
- :func:`plot_running_average`, :func:`plot_paths`: the paper's Fig. 1 and Fig. 2.

The names above load their module when first used (PEP 562): the command line reads
``CAMERAS`` without loading MuJoCo.
"""

from __future__ import annotations

from rover_mj.gl import default_mujoco_gl
from rover_mj.lazy import lazy_names

default_mujoco_gl()  # before anything imports mujoco

_WHERE = {
    "GLUnavailableError": "_gl", "ensure_headless_gl": "_gl", "make_renderer": "_gl",
    "prefer_single_threaded_gl": "_gl",
    "CameraRig": "cameras", "wheel_angles": "cameras",
    "CAMERAS": "config", "RenderConfig": "config",
    "MissionView": "frames", "project": "frames", "set_rover_poses": "frames",
    "ROVER_RGB": "plots", "plot_paths": "plots", "plot_running_average": "plots",
    "save_figure": "plots",
    "Mp4Writer": "video", "hstack_videos": "video", "probe_video": "video",
    "render_comparison": "video", "render_mission": "video", "render_still": "video",
    "write_png": "video",
}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = lazy_names(__name__, _WHERE)
