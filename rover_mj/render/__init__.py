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
"""

from rover_mj.gl import default_mujoco_gl

default_mujoco_gl()  # before anything imports mujoco

from ._gl import (  # noqa: E402
    GLUnavailableError,
    ensure_headless_gl,
    make_renderer,
    prefer_single_threaded_gl,
)
from .cameras import CameraRig, wheel_angles  # noqa: E402
from .config import CAMERAS, RenderConfig  # noqa: E402
from .frames import MissionView, project, set_rover_poses  # noqa: E402
from .plots import ROVER_RGB, plot_paths, plot_running_average, save_figure  # noqa: E402
from .video import (  # noqa: E402
    Mp4Writer,
    hstack_videos,
    probe_video,
    render_comparison,
    render_mission,
    render_still,
    write_png,
)

__all__ = [
    "CAMERAS",
    "CameraRig",
    "GLUnavailableError",
    "MissionView",
    "Mp4Writer",
    "ROVER_RGB",
    "RenderConfig",
    "ensure_headless_gl",
    "hstack_videos",
    "make_renderer",
    "plot_paths",
    "plot_running_average",
    "prefer_single_threaded_gl",
    "probe_video",
    "project",
    "render_comparison",
    "render_mission",
    "render_still",
    "save_figure",
    "set_rover_poses",
    "wheel_angles",
    "write_png",
]
