"""MuJoCo's OpenGL back end, defaulted in one place: headless EGL unless the user chose.

MuJoCo reads ``MUJOCO_GL`` when ``mujoco`` is first imported, so every module of rover_mj
that imports mujoco (``rover_mj.physics``, ``rover_mj.render``) calls
:func:`default_mujoco_gl` before it does. Standard library only, so that calling it costs
nothing.
"""

from __future__ import annotations

import os

__all__ = ["DEFAULT_MUJOCO_GL", "default_mujoco_gl"]

#: Mesa's EGL renders off-screen, on the CPU where there is no GPU.
DEFAULT_MUJOCO_GL = "egl"


def default_mujoco_gl() -> str:
    """Sets ``MUJOCO_GL`` to :data:`DEFAULT_MUJOCO_GL` where it is unset (a user's choice,
    e.g. ``MUJOCO_GL=osmesa``, is kept) and returns the back end in use, in lower case."""
    os.environ.setdefault("MUJOCO_GL", DEFAULT_MUJOCO_GL)
    return os.environ["MUJOCO_GL"].lower().strip()
