"""The floor texture on the GPU: whole uploads through MuJoCo, small parts through OpenGL.

``mujoco.mjr_uploadTexture`` sends the whole texture and rebuilds its mipmaps; a step of
the mission changes a few texels around each rover. Where mipmaps are not needed (the top
camera sees the floor at about one texel per pixel) the texture is sampled linearly
without them, and a step uploads only the rectangles that changed with
``glTexSubImage2D``. Without PyOpenGL, or if OpenGL refuses, every upload is whole.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

__all__ = ["FloorTexture"]


class FloorTexture:
    """Uploads ``array`` (n, n, 3) uint8, the model's texture ``tex_id``, for ``renderer``.

    ``mipmaps=False`` samples the texture linearly (cheaper per pixel, and part uploads);
    True keeps MuJoCo's trilinear mipmapping (for views that see the floor from afar).
    """

    def __init__(self, renderer, model, tex_id: int, array: np.ndarray, *,
                 mipmaps: bool) -> None:
        self._renderer, self._model, self._tex_id, self.array = renderer, model, tex_id, array
        self._gl = None
        if not mipmaps:
            try:
                from OpenGL import GL

                self._gl = GL
            except ImportError:  # pragma: no cover - PyOpenGL comes with mujoco's EGL
                self._gl = None
        self.part_uploads = 0

    def _current(self):
        r = self._renderer
        r.gl_context.make_current()
        return r.mjr_context

    def upload(self) -> None:
        """Uploads the whole texture."""
        import mujoco

        ctx = self._current()
        mujoco.mjr_uploadTexture(self._model, ctx, self._tex_id)
        if self._gl is not None:
            try:
                gl = self._gl
                gl.glBindTexture(gl.GL_TEXTURE_2D, int(ctx.texture[self._tex_id]))
                gl.glTexParameteri(gl.GL_TEXTURE_2D, gl.GL_TEXTURE_MIN_FILTER, gl.GL_LINEAR)
                gl.glBindTexture(gl.GL_TEXTURE_2D, 0)
            except Exception:  # noqa: BLE001 - any GL failure: MuJoCo's uploads only
                self._gl = None

    def upload_parts(self, rects: Iterable[tuple[int, int, int, int]]) -> None:
        """Uploads the rectangles (row0, row1, col0, col1) of the texture (half-open)."""
        if self._gl is None:
            self.upload()
            return
        gl = self._gl
        n = self.array.shape[0]
        ctx = self._current()
        try:
            gl.glBindTexture(gl.GL_TEXTURE_2D, int(ctx.texture[self._tex_id]))
            align = gl.glGetIntegerv(gl.GL_UNPACK_ALIGNMENT)
            gl.glPixelStorei(gl.GL_UNPACK_ALIGNMENT, 1)
            for r0, r1, c0, c1 in rects:
                r0, c0 = max(int(r0), 0), max(int(c0), 0)
                r1, c1 = min(int(r1), n), min(int(c1), n)
                if r1 <= r0 or c1 <= c0:
                    continue
                # Texture row k is the array's row k: MuJoCo uploads the rows in order.
                part = np.ascontiguousarray(self.array[r0:r1, c0:c1])
                gl.glTexSubImage2D(gl.GL_TEXTURE_2D, 0, c0, r0, c1 - c0, r1 - r0, gl.GL_RGB,
                                   gl.GL_UNSIGNED_BYTE, part)
                self.part_uploads += 1
            gl.glPixelStorei(gl.GL_UNPACK_ALIGNMENT, int(align))
            gl.glBindTexture(gl.GL_TEXTURE_2D, 0)
        except Exception:  # noqa: BLE001 - any GL failure: MuJoCo's uploads from now on
            self._gl = None
            self.upload()
