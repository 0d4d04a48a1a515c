"""What an arena holds besides POIs: static obstacles and terrain patches, and how the
kinematic twin keeps rovers out of obstacles.

An obstacle is a rectangle (a box, or a wall: a long thin box) with its centre, its full
extents along its own axes and its yaw; a terrain patch is a rectangle or a disc of the
floor with its own friction. On physics both are geoms of the MJCF scene
(:mod:`rover_mj.physics.scene`); on the twin an obstacle is a region that a rover's centre
may not enter, the rectangle grown by the rover's bumper radius (:func:`block_moves`),
and terrain is not modelled (the twin refuses it: :func:`check_twin`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["MAX_WHEEL_SPEED", "ROVER_RADIUS", "START_GAP", "GAP", "Arena", "Obstacle", "Patch",
           "block_moves", "obstacle_table"]

# The rover's hardware top speed (m/s): the forward actuator's ctrlrange in
# assets/rover/rover.xml (a test holds them equal). A motor fault that keeps the fraction
# f of the torque leaves the rover f times this.
MAX_WHEEL_SPEED = 2.0
# The radius of a rover's bumper sphere (assets/rover/rover.xml): its footprint against
# obstacles and other rovers, on physics and on the twin.
ROVER_RADIUS = 0.26
# The gap the physics scene leaves between two rovers' bumpers at the start.
START_GAP = 0.02
# A rover stopped by an obstacle on the twin stays this far outside its grown rectangle.
GAP = 1e-6


@dataclass(frozen=True)
class Obstacle:
    """A static box: centre (x, y), full extents (along its own x and y) and yaw (rad).
    ``appears`` (None or a mission change's index): the obstacle of a ``blocked`` change,
    absent until it triggers."""

    centre: tuple[float, float]
    size: tuple[float, float]
    yaw: float = 0.0
    height: float = 0.5
    appears: int | None = None

    def corners(self) -> np.ndarray:
        """Returns the (4, 2) corners, counter-clockwise."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hx, hy = self.size[0] / 2, self.size[1] / 2
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        rot = np.array([[c, -s], [s, c]])
        return np.asarray(self.centre) + local @ rot.T


@dataclass(frozen=True)
class Patch:
    """A terrain patch: ``shape`` "rect" (centre, full extents ``size``, yaw) or "disc"
    (centre, ``radius``), with the friction coefficient of its surface."""

    shape: str
    centre: tuple[float, float]
    friction: float
    size: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True)
class Arena:
    """The obstacles and terrain patches of an arena (none: the paper's open square)."""

    obstacles: tuple[Obstacle, ...] = field(default_factory=tuple)
    terrain: tuple[Patch, ...] = field(default_factory=tuple)

    @property
    def empty(self) -> bool:
        return not self.obstacles and not self.terrain

    def check_twin(self) -> None:
        """Raises ValueError unless the kinematic twin models all of this arena."""
        if self.terrain:
            raise ValueError("terrain patches are not modelled on the kinematic twin (it "
                             "has no friction); run them on --backend physics")


def block_moves(start: np.ndarray, end: np.ndarray, obstacles, radius: float = ROVER_RADIUS,
                active: np.ndarray | None = None) -> np.ndarray:
    """Returns the ends (N, 2) of moves from ``start`` to ``end`` (N, 2) kept out of the
    ``obstacles`` grown by ``radius``: a move that would enter one stops where it meets
    it and slides along the face it met for the rest of its length (its component along
    the face); the slide is then stopped, not slid again, at any obstacle it meets.

    A start already inside a grown obstacle (which no move made here leaves) is pushed
    out through the nearest face. ``active`` (N, K) bool: which obstacles each move meets
    (None: all); a move is left bit for bit as it is by an obstacle it does not meet, so
    leaving those out changes nothing. Each move is computed alone, elementwise: the same
    for any N.
    """
    p = np.array(end, dtype=np.float64)
    p0 = np.asarray(start, dtype=np.float64)
    rows = None if active is None else np.asarray(active, dtype=bool)
    for slide in (True, False):
        for k, ob in enumerate(obstacles):
            if rows is None:
                p = _one(p0, p, ob, radius, slide)
            elif rows[:, k].any():
                p[rows[:, k]] = _one(p0[rows[:, k]], p[rows[:, k]], ob, radius, slide)
    return p


def _one(p0: np.ndarray, p1: np.ndarray, ob: Obstacle, radius: float, slide: bool
         ) -> np.ndarray:
    c, s = math.cos(ob.yaw), math.sin(ob.yaw)
    cx, cy = ob.centre
    h = np.array([ob.size[0] / 2 + radius, ob.size[1] / 2 + radius])

    def local(p):  # world -> the obstacle's frame, elementwise
        x, y = p[:, 0] - cx, p[:, 1] - cy
        return np.stack([c * x + s * y, c * y - s * x], axis=1)

    a, b = local(p0), local(p1)
    inside0 = (np.abs(a) < h).all(axis=1)
    if inside0.any():  # pushed out through the nearest face
        depth = h - np.abs(a[inside0])
        k = depth.argmin(axis=1)
        rows = np.arange(k.size)
        fixed = a[inside0].copy()
        fixed[rows, k] = np.sign(fixed[rows, k] + (fixed[rows, k] == 0)) * (h[k] + GAP)
        a[inside0] = fixed
    d = b - a
    # Liang-Barsky: the segment's entry into the slab of each axis.
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-h - a) / d
        t2 = (h - a) / d
    t_lo = np.where(d == 0, np.where(np.abs(a) < h, -np.inf, np.inf), np.minimum(t1, t2))
    t_hi = np.where(d == 0, np.where(np.abs(a) < h, np.inf, -np.inf), np.maximum(t1, t2))
    enter = t_lo.max(axis=1)
    leave = t_hi.min(axis=1)
    hit = (enter < leave) & (enter >= 0) & (enter <= 1)
    out = b.copy()
    if inside0.any():
        out[inside0 & ~hit] = np.where((np.abs(b[inside0 & ~hit]) < h).all(axis=1)[:, None],
                                       a[inside0 & ~hit], b[inside0 & ~hit])
    if hit.any():
        axis = t_lo[hit].argmax(axis=1)
        rows = np.arange(axis.size)
        contact = a[hit] + enter[hit, None] * d[hit]
        side = np.sign(d[hit][rows, axis])
        contact[rows, axis] = -side * (h[axis] + GAP)
        if slide:
            rest = (1 - enter[hit, None]) * d[hit]
            rest[rows, axis] = 0.0
            contact += rest
        out[hit] = contact
    world = np.stack([c * out[:, 0] - s * out[:, 1] + cx, s * out[:, 0] + c * out[:, 1] + cy],
                     axis=1)
    # A move that neither starts inside nor meets the obstacle is left exactly as it was
    # (not rotated into its frame and back): obstacles it does not meet change no bit.
    untouched = ~(inside0 | hit)
    world[untouched] = p1[untouched]
    return world


def obstacle_table(obstacles) -> np.ndarray:
    """Returns the obstacles (:class:`Obstacle`) as the compiled kernels take them
    (:mod:`rover_mj.domain.kernels`): (K, 6) float64 rows of centre x, y, cos and sin of
    the yaw, half extents."""
    out = np.empty((len(obstacles), 6))
    for k, ob in enumerate(obstacles):
        out[k] = (ob.centre[0], ob.centre[1], math.cos(ob.yaw), math.sin(ob.yaw),
                  ob.size[0] / 2, ob.size[1] / 2)
    return out
