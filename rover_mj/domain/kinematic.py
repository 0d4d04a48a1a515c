"""The kinematic twin: rovers that move exactly by the commanded displacement, batched."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from rover_mj.checks import real_array

from .arena import MAX_WHEEL_SPEED, ROVER_RADIUS, block_moves
from .clearance import clear_rovers
from .engine import DEFAULT_ENGINE, check_engine
from .state import to_world_frame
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
    dx, dy = to_world_frame(a[..., 0], a[..., 1], np.cos(heading), np.sin(heading))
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

    ``speed`` (R,): each rover's top speed, in metres per 1 s step: its clipped
    displacement is scaled by it (None: 1, the paper's). ``obstacles``
    (:class:`rover_mj.domain.arena.Obstacle`): rectangles that no rover's bumper enters
    (:func:`rover_mj.domain.arena.block_moves`); one with ``appears`` set is absent until
    :meth:`show_obstacle`. :meth:`fault` leaves a rover the top speed its weakened
    motors have on physics: the fraction of its torque kept times the hardware's
    :data:`rover_mj.domain.arena.MAX_WHEEL_SPEED`. With any of these the step runs in numpy.
    """

    def __init__(self, engine: str = DEFAULT_ENGINE, *, speed=None, obstacles=()) -> None:
        self.engine = check_engine(engine)
        self.xy: np.ndarray | None = None
        self.heading: np.ndarray | None = None
        self._size: np.ndarray | None = None
        self.speed = None if speed is None else np.asarray(speed, dtype=np.float64)
        self.obstacles = tuple(obstacles)
        # Each obstacle's box (K, 4: x0, y0, x1, y1) grown by the bumper: a move meets only
        # the obstacles whose box it reaches.
        self._boxes = np.array([np.concatenate([ob.corners().min(axis=0) - ROVER_RADIUS,
                                                ob.corners().max(axis=0) + ROVER_RADIUS])
                                for ob in self.obstacles]).reshape(-1, 4)
        self._cap: np.ndarray | None = None
        self._shown: np.ndarray | None = None

    def reset(self, worlds: World | list[World] | tuple[World, ...]) -> None:
        w = stack_worlds(worlds)
        self.xy = w["rover_xy"].copy()
        self.heading = w["rover_heading"].copy()
        self._size = w["size"]
        if self.speed is not None and self.speed.shape != (self.xy.shape[1],):
            raise ValueError(f"speed must have one value per rover ({self.xy.shape[1]}), "
                             f"got {self.speed.shape}")
        self._cap = None
        self._shown = np.array([[ob.appears is None for ob in self.obstacles]
                                for _ in range(self.xy.shape[0])], dtype=bool
                               ).reshape(self.xy.shape[0], len(self.obstacles))

    def fault(self, team: int, rover: int, torque: float) -> None:
        """Rover ``rover`` of team ``team`` moves from now on at most ``torque`` x
        MAX_WHEEL_SPEED metres a step (0: it stops), as its motors do on physics."""
        self._require()
        if self._cap is None:
            self._cap = np.full(self.xy.shape[:2], np.inf)
        self._cap[team, rover] = min(self._cap[team, rover], torque * MAX_WHEEL_SPEED)

    def show_obstacle(self, team: int, change: int) -> np.ndarray:
        """The obstacles that appear with change ``change`` are there from now on in team
        ``team``'s arena; the rovers they cover are moved out to the nearest free points
        (:func:`rover_mj.domain.clearance.clear_rovers`). Returns how far each rover of
        the team was moved (R,) (m; 0 for most)."""
        self._require()
        before = self.xy[team].copy()
        self._shown[team], self.xy[team] = clear_rovers(
            before, self.obstacles, self._shown[team], change, float(self._size[team]))
        return np.hypot(*(self.xy[team] - before).T)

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
        if self.speed is not None or self.obstacles or self._cap is not None:
            a = clip_displacements(displacements)
            if self.speed is not None:
                a = a * self.speed[:, None]
            if self._cap is not None:
                norm = np.hypot(a[..., 0], a[..., 1])
                a = a * np.where(norm > self._cap, self._cap / np.maximum(norm, 1e-300),
                                 1.0)[..., None]
            start = self.xy.copy()
            kinematic_step_unchecked(self.xy, self.heading, a, self._size[:, None, None])
            if self.obstacles:
                n, r = self.xy.shape[:2]
                p0, p1 = start.reshape(-1, 2), self.xy.reshape(-1, 2)
                # A move (and its slide) stays within its length of its start.
                reach = np.hypot(*(p1 - p0).T)[:, None]
                lo, hi, box = p0 - reach, p0 + reach, self._boxes
                near = ((lo[:, None, 0] <= box[None, :, 2]) & (hi[:, None, 0] >= box[None, :, 0])
                        & (lo[:, None, 1] <= box[None, :, 3]) & (hi[:, None, 1] >= box[None, :, 1]))
                active = np.repeat(self._shown, r, axis=0) & near  # (B R, K)
                self.xy[:] = block_moves(p0, p1, self.obstacles, active=active).reshape(n, r, 2)
                # A slide along a face is kept inside the arena too.
                np.clip(self.xy, 0.0, self._size[:, None, None], out=self.xy)
        elif self.engine == "numpy":
            kinematic_step_unchecked(self.xy, self.heading, clip_displacements(displacements),
                                     self._size[:, None, None])
        else:
            from .kernels import kinematic_step_batch

            kinematic_step_batch(self.xy, self.heading,
                                 np.ascontiguousarray(displacements, dtype=np.float64),
                                 self._size)
