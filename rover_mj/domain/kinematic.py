"""The kinematic twin: rovers that move exactly by the commanded displacement, batched."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from rover_mj.checks import real_array

from .engine import DEFAULT_ENGINE, check_engine
from .world import World, stack_worlds

__all__ = [
    "Backend",
    "KinematicRovers",
    "check_displacements",
    "clip_displacements",
    "kinematic_step_unchecked",
]


@runtime_checkable
class Backend(Protocol):
    """What missions, envs and tests need of a backend: kinematic or physics.

    ``reset`` takes a World or a sequence of B worlds; ``step`` takes body-frame
    displacements (B, R, 2) for one 1 s policy step; ``positions`` is (B, R, 2) and
    ``headings`` (B, R), read after every reset and step.
    """

    def reset(self, worlds) -> None: ...

    def step(self, displacements) -> None: ...

    @property
    def positions(self) -> np.ndarray: ...

    @property
    def headings(self) -> np.ndarray: ...


def check_displacements(displacements, shape: tuple[int, ...]) -> np.ndarray:
    """Returns ``displacements`` as float64 of ``shape``, or raises ValueError naming it."""
    a = real_array(displacements, "displacements")
    if a.shape != shape:
        raise ValueError(f"displacements must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("displacements contains NaN or infinite values")
    return a


def clip_displacements(a: np.ndarray) -> np.ndarray:
    """Returns ``a`` (..., 2) scaled down where needed so that every norm is at most 1."""
    with np.errstate(over="ignore"):
        norm = np.sqrt(a[..., 0] ** 2 + a[..., 1] ** 2)
    out = a / np.maximum(norm, 1.0)[..., None]
    big = np.isinf(norm) & np.isfinite(a).all(axis=-1)
    if big.any():  # beyond ~1e154 the squares overflow: a unit step along a, rescaled first
        b = a[big] / np.abs(a[big]).max(axis=-1, keepdims=True)
        out[big] = b / np.hypot(b[:, 0], b[:, 1])[:, None]
    return out


def kinematic_step_unchecked(xy: np.ndarray, heading: np.ndarray, a: np.ndarray, size
                             ) -> None:
    """Moves rovers in place by body-frame displacements ``a`` (..., R, 2), already clipped.

    xy (..., R, 2) and heading (..., R) are updated in place; size broadcasts against
    xy (a number, or (..., 1, 1) per team). Positions are clamped to ``[0, size]^2``; the
    heading becomes the direction of the commanded motion (unchanged for a zero one).
    """
    c, s = np.cos(heading), np.sin(heading)
    dx = c * a[..., 0] - s * a[..., 1]
    dy = s * a[..., 0] + c * a[..., 1]
    xy[..., 0] += dx
    xy[..., 1] += dy
    np.clip(xy, 0.0, size, out=xy)
    moved = (dx != 0) | (dy != 0)
    heading[...] = np.where(moved, np.arctan2(dy, dx), heading)


class KinematicRovers:
    """The kinematic backend, batched over B teams of R rovers.

    A step moves each rover by its body-frame displacement, rotated into the world frame,
    clipped to norm 1 and with positions clamped to ``[0, size]^2``; the heading becomes the
    direction of the commanded motion (unchanged for a zero displacement).

    ``engine``: ``"compiled"`` (the default) steps with
    :func:`rover_mj.domain.kernels.kinematic_step_batch`, ``"numpy"`` with
    :func:`kinematic_step_unchecked`; they agree to rounding (the C library's ``atan2``
    against numpy's).

    After :meth:`reset`, ``xy`` (B, R, 2) and ``heading`` (B, R) are the live state,
    updated in place by every step (hot loops read them without a copy; do not write
    them); ``positions`` and ``headings`` are copies.
    """

    def __init__(self, engine: str = DEFAULT_ENGINE) -> None:
        self.engine = check_engine(engine)
        self.xy: np.ndarray | None = None
        self.heading: np.ndarray | None = None
        self._size: np.ndarray | None = None

    def reset(self, worlds: World | list[World] | tuple[World, ...]) -> None:
        w = stack_worlds(worlds)
        self.xy = w["rover_xy"].copy()
        self.heading = w["rover_heading"].copy()
        self._size = w["size"]

    def _require(self) -> None:
        if self.xy is None:
            raise RuntimeError("call reset(worlds) before step() or reading the state")

    @property
    def positions(self) -> np.ndarray:
        self._require()
        return self.xy.copy()

    @property
    def headings(self) -> np.ndarray:
        self._require()
        return self.heading.copy()

    @property
    def n_teams(self) -> int:
        self._require()
        return self.xy.shape[0]

    @property
    def n_rovers(self) -> int:
        self._require()
        return self.xy.shape[1]

    def step(self, displacements) -> None:
        self._require()
        self.step_unchecked(check_displacements(displacements, self.xy.shape))

    def step_unchecked(self, displacements: np.ndarray) -> None:
        """Steps by float64 displacements (B, R, 2), not yet clipped, without checks."""
        if self.engine == "numpy":
            kinematic_step_unchecked(self.xy, self.heading, clip_displacements(displacements),
                                     self._size[:, None, None])
        else:
            from .kernels import kinematic_step_batch

            kinematic_step_batch(self.xy, self.heading,
                                 np.ascontiguousarray(displacements, dtype=np.float64),
                                 self._size)
