"""Off-screen rendering on MuJoCo's public GL API: headless by default, with a clear error.

:class:`OffscreenRenderer` holds its own ``GLContext`` (of the MUJOCO_GL back end's public
module, ``mujoco.egl`` ...) and ``MjrContext``, so code that uploads textures uses them
without reaching into ``mujoco.Renderer``'s private attributes.
"""

from __future__ import annotations

import importlib
import os
import sys

import numpy as np

from rover_mj.errors import UserError
from rover_mj.gl import default_mujoco_gl

__all__ = ["GLUnavailableError", "OffscreenRenderer", "ensure_headless_gl", "make_renderer",
           "prefer_single_threaded_gl"]

# What Debian / Ubuntu must have installed for each MUJOCO_GL back end.
_PACKAGES = {
    "egl": "libegl1 and libgl1-mesa-dri (Mesa's EGL renders on the CPU when there is no GPU)",
    "osmesa": "libosmesa6",
}


class GLUnavailableError(UserError, RuntimeError):
    """No OpenGL context could be made for off-screen rendering."""


def ensure_headless_gl() -> str:
    """Returns the MUJOCO_GL back end in use, after defaulting it to ``egl`` where unset.

    MuJoCo picks its GL back end when ``mujoco`` is first imported. If that happened before
    MUJOCO_GL was set (mujoco then chose GLFW, which needs a display), the choice is made
    again here, before any context exists.
    """
    wanted = default_mujoco_gl()
    chooser = sys.modules.get("mujoco.rendering.classic.gl_context")
    if chooser is not None and getattr(chooser, "_MUJOCO_GL", wanted) != wanted:
        importlib.reload(chooser)
    return wanted


def prefer_single_threaded_gl() -> None:
    """Asks Mesa's llvmpipe (the CPU renderer behind EGL without a GPU) for one rasterizer
    thread in this process, unless ``LP_NUM_THREADS`` is already set. For processes that
    render side by side: each would otherwise start a thread per core, and the threads of
    several processes contend (on 2 cores, a top frame cost 11.8 ms of CPU with one thread
    against 17.4 ms with two). Call it before this process's first GL context."""
    os.environ.setdefault("LP_NUM_THREADS", "1")


def gl_error_message(backend: str, error: BaseException) -> str:
    """Returns the message for a failed GL context: what failed and which packages to install."""
    fix = _PACKAGES.get(backend)
    if fix is None:
        advice = (f"MUJOCO_GL={backend!r} needs a display; for headless rendering unset it "
                  "(rover_mj then uses egl) or set MUJOCO_GL=egl")
    else:
        advice = (f"on Debian/Ubuntu install {fix} (apt-get install "
                  f"{'libosmesa6' if backend == 'osmesa' else 'libegl1 libgl1-mesa-dri'})")
        if backend == "egl":
            advice += "; or set MUJOCO_GL=osmesa with libosmesa6 installed"
    return (f"could not create an OpenGL context for off-screen rendering with "
            f"MUJOCO_GL={backend} ({type(error).__name__}: {error}); {advice}")


class OffscreenRenderer:
    """Renders ``model``'s scene into (height, width, 3) uint8 RGB arrays, off-screen.

    ``gl_context`` (make it current before any GL call) and ``mjr_context`` are public.
    """

    def __init__(self, model, height: int, width: int, backend: str):
        import mujoco

        buffer = (model.vis.global_.offwidth, model.vis.global_.offheight)
        if width > buffer[0] or height > buffer[1]:
            raise ValueError(f"a {width} x {height} image is larger than the model's "
                             f"off-screen buffer {buffer[0]} x {buffer[1]} (<global "
                             f"offwidth/offheight> in its <visual>)")
        self.model, self.height, self.width = model, int(height), int(width)
        self.gl_context = self.mjr_context = None
        module = {"egl": "mujoco.egl", "osmesa": "mujoco.osmesa"}.get(backend, "mujoco.glfw")
        self.gl_context = importlib.import_module(module).GLContext(self.width, self.height)
        self.gl_context.make_current()
        self.mjr_context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.mjr_context)
        self.scene = mujoco.MjvScene(model, maxgeom=10_000)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._pixels = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def update_scene(self, data, camera: str | int = -1, scene_option=None) -> None:
        """Updates the scene from ``data`` as seen by ``camera`` (a name or an id; -1: the
        free camera)."""
        import mujoco

        cam = self._camera
        cam_id = self.model.camera(camera).id if isinstance(camera, str) else int(camera)
        if cam_id == -1:
            mujoco.mjv_defaultFreeCamera(self.model, cam)
        else:
            cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, cam_id
        mujoco.mjv_updateScene(self.model, data, scene_option or self._option, None, cam,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)

    def render(self, *, out: np.ndarray | None = None) -> np.ndarray:
        """Returns the image of the scene, top row first (into ``out`` if given)."""
        import mujoco

        if self.mjr_context is None:
            raise RuntimeError("render after close")
        self.gl_context.make_current()
        mujoco.mjr_render(self._rect, self.scene, self.mjr_context)
        mujoco.mjr_readPixels(self._pixels, None, self._rect, self.mjr_context)
        if out is None:
            out = np.empty_like(self._pixels)
        np.copyto(out, self._pixels[::-1])  # OpenGL's rows run bottom-up
        return out

    def close(self) -> None:
        """Frees the MjrContext and then the GL context; closing twice is harmless."""
        if self.mjr_context is not None:
            self.gl_context.make_current()
            self.mjr_context.free()
            self.mjr_context = None
        if self.gl_context is not None:
            self.gl_context.free()
            self.gl_context = None

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_renderer(model, height: int, width: int) -> OffscreenRenderer:
    """Returns an :class:`OffscreenRenderer` for ``model`` of ``height`` x ``width`` pixels.

    Raises GLUnavailableError, naming the missing Debian package, when no GL context can be
    made.
    """
    backend = ensure_headless_gl()
    try:
        import mujoco  # noqa: F401

        return OffscreenRenderer(model, height, width, backend)
    except ValueError:
        raise  # a size beyond the model's off-screen buffer: the caller's mistake
    except Exception as exc:  # ImportError, RuntimeError, mujoco.FatalError, GLError, ...
        raise GLUnavailableError(gl_error_message(backend, exc)) from exc
