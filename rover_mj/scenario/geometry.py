"""Whether a scenario's world is one a rover can live in: its geometry, checked when the
file is read (docs/scenarios.md, "Geometry").

:func:`geometry_problem` returns the first thing wrong as (key path, why), or None:

- an obstacle (of the arena or of a ``blocked`` change) that reaches outside the arena: a
  rover sliding along it would leave the arena;
- a start disc or a fixed pose inside an obstacle grown by the rover's bumper radius, and
  fixed poses closer than two bumper radii (and the physics scene's gap): a rover would be
  thrown out of the obstacle, or the starts moved apart, at the first step;
- a fixed POI inside an obstacle; a POI region that lies wholly inside obstacles;
- a ``blocked`` obstacle that covers a start, or with the arena's obstacles the whole
  arena (a rover under it at its trigger is moved out to the nearest free point, so there
  must be one: :func:`rover_mj.domain.clearance.nearest_free`);
- obstacles that wall a rover off from the others, or a POI (the target too) off from
  every rover: no rover can come within the largest observation radius of it. A target
  never seen never triggers the paper's change and leaves G-hat 0 in both arms, so it is
  refused rather than warned of.

Reachability is decided on a grid of at most :data:`GRID` cells a side (0.1 m in the
paper's 100 m arena): a cell is free when its centre is outside every grown obstacle and
at least a bumper radius inside the walls; rovers move between free cells that share a
side. A passage narrower than about a cell and a half of free width counts as closed.
"""

from __future__ import annotations

import math

import numpy as np

from rover_mj.domain.arena import ROVER_RADIUS, START_GAP, Obstacle

__all__ = ["GRID", "geometry_problem"]

GRID = 1000
# Corners this far outside the arena (m) still count as on its edge (rounding).
_EDGE = 1e-9


def geometry_problem(scenario) -> tuple[str, str] | None:
    """Returns the first geometric problem of ``scenario`` (a
    :class:`rover_mj.scenario.Scenario`) as (key path, why), or None when there is none."""
    size, team, pois = scenario.size, scenario.team, scenario.pois
    static = [(f"arena.obstacles[{i}]", ob) for i, ob in enumerate(scenario.arena.obstacles)]
    late = [(f"mission.changes[{k}].obstacle", c.obstacle)
            for k, c in enumerate(scenario.changes) if c.kind == "blocked"]
    starts = _starts(scenario)
    points = [] if pois.points is None else [np.asarray(xy) for xy, _ in pois.points]
    for path, ob in static:
        if (why := _outside(ob, size)) is not None:
            return path, why
    for path, ob in static:
        if (hit := _covers_start(ob, starts)) is not None:
            return hit[0], (f"{hit[1]} overlaps {path} (grown by the rover's {ROVER_RADIUS} m "
                            "bumper): a rover would start inside it")
    if team.poses is not None:
        need = 2 * ROVER_RADIUS + START_GAP
        xy = np.array([p for p, _ in team.poses])
        for j in range(1, len(xy)):
            d = np.hypot(*(xy[:j] - xy[j]).T)
            i = int(d.argmin())
            if d[i] < need - _EDGE:
                return (f"team.poses[{j}].xy", f"is {d[i]:.3g} m from team.poses[{i}]: fixed "
                        f"poses must be at least {need:g} m apart (two {ROVER_RADIUS} m "
                        f"bumpers and a {START_GAP:g} m gap)")
    for path, ob in static + late if points else ():
        if (inside := _distance(ob, np.array(points), 0.0) <= 0.0).any():
            j = int(inside.argmax())
            return (f"pois.points[{j}].xy", f"{_xy(points[j])} is inside {path}: no rover can "
                    f"reach it")
    grid = _Grid(size)
    free = grid.free([ob for _, ob in static])
    for path, ob in late:
        if not (free & ~grid.covered([ob])).any():
            return path, ("covers the whole arena (with the arena's obstacles and the rover's "
                          f"{ROVER_RADIUS} m bumper): there is nowhere for a rover to be once "
                          "it appears")
        if (hit := _covers_start(ob, starts)) is not None:
            return path, (f"grown by the rover's {ROVER_RADIUS} m bumper, covers {hit[0]}, "
                          f"{hit[1]}: a blocked obstacle must leave the starts free")
        if (why := _outside(ob, size)) is not None:
            return path, why
    return _reachability(scenario, grid, free, starts, points)


def _starts(scenario) -> list[tuple[str, np.ndarray, float, str]]:
    """(key path, centre, radius, words) of each start: the disc, or each fixed pose."""
    t, size = scenario.team, scenario.size
    if t.poses is not None:
        return [(f"team.poses[{i}].xy", np.asarray(xy, dtype=np.float64), 0.0,
                 f"the pose {_xy(xy)}") for i, (xy, _) in enumerate(t.poses)]
    default = t.start_centre is None
    centre = np.full(2, size / 2) if default else np.asarray(t.start_centre, dtype=np.float64)
    return [("team.start", centre, t.start_radius,
             f"the start disc (centre {_xy(centre)}{', the default' if default else ''}, "
             f"radius {t.start_radius:g} m)")]


def _covers_start(ob, starts) -> tuple[str, str] | None:
    """Returns (key path, words) of the first start that ``ob``, grown by the bumper,
    overlaps, or None."""
    centres = np.array([centre for _, centre, _, _ in starts])
    radii = np.array([radius for _, _, radius, _ in starts])
    hit = _distance(ob, centres, ROVER_RADIUS) < radii
    if hit.any():
        path, _, _, words = starts[int(hit.argmax())]
        return path, words
    return None


def _outside(ob, size: float) -> str | None:
    c = ob.corners()
    lo, hi = c.min(axis=0), c.max(axis=0)
    if lo.min() < -_EDGE * size or hi.max() > size * (1 + _EDGE):
        return (f"reaches outside the {size:g} m arena (x from {lo[0]:.3g} to {hi[0]:.3g}, y "
                f"from {lo[1]:.3g} to {hi[1]:.3g}): a rover sliding along it would leave the "
                f"arena; keep its corners inside [0, {size:g}]")
    return None


def _local(ob, p: np.ndarray) -> np.ndarray:
    """Returns points ``p`` (..., 2) in the obstacle's frame."""
    c, s = math.cos(ob.yaw), math.sin(ob.yaw)
    x, y = p[..., 0] - ob.centre[0], p[..., 1] - ob.centre[1]
    return np.stack([c * x + s * y, c * y - s * x], axis=-1)


def _distance(ob, p, grow: float) -> np.ndarray:
    """Returns the distances from points ``p`` (..., 2) to the obstacle's rectangle grown
    by ``grow`` on each side (the kinematic twin's footprint: square corners); negative
    inside."""
    a = np.abs(_local(ob, np.asarray(p, dtype=np.float64)))
    q = a - (np.asarray(ob.size) / 2 + grow)
    outside = np.hypot(*np.moveaxis(np.maximum(q, 0.0), -1, 0))
    return np.where(outside > 0, outside, q.max(axis=-1))


def _xy(p) -> str:
    return f"[{p[0]:g}, {p[1]:g}]"


class _Grid:
    """The arena's cell centres, for the reachability checks."""

    def __init__(self, size: float) -> None:
        self.n = GRID
        self.cell = size / self.n
        self.size = size
        self.c = (np.arange(self.n) + 0.5) * self.cell

    def covered(self, obstacles) -> np.ndarray:
        """(n, n) [ix, iy]: the cells whose centre is inside any of ``obstacles`` grown by
        the bumper. Each obstacle covers a run of cells in each column (it is convex):
        its ends are marked and summed along the columns, so the cost is the columns it
        spans, not its area."""
        n, cell = self.n, self.cell
        marks = np.zeros((n, n + 1), dtype=np.int32)
        for ob in obstacles:
            grown = Obstacle(ob.centre, (ob.size[0] + 2 * ROVER_RADIUS,
                                         ob.size[1] + 2 * ROVER_RADIUS), ob.yaw).corners()
            x0, x1 = grown[:, 0].min(), grown[:, 0].max()
            cols = np.arange(max(math.floor(x0 / cell - 0.5) + 1, 0),
                             min(math.ceil(x1 / cell - 0.5), n))
            if not cols.size:
                continue
            x = self.c[cols]
            lo, hi = np.full(x.shape, np.inf), np.full(x.shape, -np.inf)
            for p, q in zip(grown, np.roll(grown, -1, axis=0), strict=True):
                if p[0] == q[0]:
                    continue
                on = (x >= min(p[0], q[0])) & (x <= max(p[0], q[0]))
                y = p[1] + (x - p[0]) * (q[1] - p[1]) / (q[0] - p[0])
                lo = np.where(on, np.minimum(lo, y), lo)
                hi = np.where(on, np.maximum(hi, y), hi)
            ok = lo < hi
            first = np.clip(np.floor(lo[ok] / cell - 0.5) + 1, 0, n).astype(int)
            last = np.clip(np.ceil(hi[ok] / cell - 0.5), 0, n).astype(int)
            np.add.at(marks, (cols[ok], first), 1)
            np.add.at(marks, (cols[ok], last), -1)
        return np.cumsum(marks, axis=1)[:, :n] > 0

    def free(self, obstacles) -> np.ndarray:
        """(n, n): the cells a rover's centre may be in, outside ``obstacles``."""
        inner = (self.c >= ROVER_RADIUS) & (self.c <= self.size - ROVER_RADIUS)
        return inner[:, None] & inner[None, :] & ~self.covered(obstacles)

    def index(self, p) -> tuple[int, int]:
        i = np.clip((np.asarray(p) / self.cell).astype(int), 0, self.n - 1)
        return int(i[0]), int(i[1])

    def point(self, i: int, j: int) -> np.ndarray:
        return np.array([self.c[i], self.c[j]])

    def reach(self, free: np.ndarray, seed: tuple[int, int]) -> np.ndarray:
        """(n, n): the free cells joined to ``seed`` by free cells sharing a side."""
        out = np.zeros_like(free)
        if not free[seed]:
            return out
        out[seed] = True
        count = 1
        while True:
            out = _spread(free, out)
            out = _spread(free.T, out.T).T
            now = int(out.sum())
            if now == count:
                return out
            count = now

    def seen(self, reach: np.ndarray, radius: float) -> np.ndarray:
        """(n, n): the cells within about ``radius`` of a cell of ``reach`` (an octagon,
        on cells pooled so that it takes at most 40 dilations; it errs towards seen)."""
        b = max(1, math.ceil(radius / self.cell / 40))
        m = -(-self.n // b)
        pad = np.zeros((m * b, m * b), dtype=bool)
        pad[:self.n, :self.n] = reach
        pooled = pad.reshape(m, b, m, b).any(axis=(1, 3))
        steps = math.ceil(radius / (self.cell * b)) + 1
        for k in range(steps):
            grown = pooled.copy()
            grown[1:] |= pooled[:-1]
            grown[:-1] |= pooled[1:]
            grown[:, 1:] |= pooled[:, :-1]
            grown[:, :-1] |= pooled[:, 1:]
            if k % 2:  # the diagonals every other step: an octagon, close to the disc
                grown[1:, 1:] |= pooled[:-1, :-1]
                grown[:-1, :-1] |= pooled[1:, 1:]
                grown[1:, :-1] |= pooled[:-1, 1:]
                grown[:-1, 1:] |= pooled[1:, :-1]
            pooled = grown
        return np.repeat(np.repeat(pooled, b, axis=0), b, axis=1)[:self.n, :self.n]


def _spread(free: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """Returns ``reach`` grown along each row of ``free`` to the whole runs of free cells
    it touches."""
    f = np.ascontiguousarray(free).ravel()
    before = np.zeros_like(f)
    before[1:] = f[:-1]
    before[::free.shape[1]] = False  # a row starts a run
    run = np.cumsum(f & ~before) - 1
    hit = np.zeros(max(int(run[-1]) + 1, 1), dtype=bool)
    hit[run[np.ascontiguousarray(reach).ravel() & f]] = True
    return (f & hit[np.maximum(run, 0)]).reshape(free.shape)


def _reachability(scenario, grid: _Grid, free, starts, points) -> tuple[str, str] | None:
    first = starts[0]
    reach = grid.reach(free, grid.index(first[1]))
    for path, centre, _, words in starts[1:]:
        if not reach[grid.index(centre)]:
            return path, (f"{words} is walled off from {first[0]} by the obstacles: that "
                          f"rover could never join the others")
    radius = max(scenario.team.obs_radius)
    pois = scenario.pois
    tol = grid.cell * math.sqrt(0.5)
    seen = grid.seen(reach, radius + tol) if points else None
    for j, p in enumerate(points):
        if not seen[grid.index(p)]:
            target = pois.target == j
            return ("pois.target" if target else f"pois.points[{j}].xy",
                    f"{'the target, pois.points[' + str(j) + '], at ' if target else ''}"
                    f"{_xy(p)} is enclosed by the obstacles: no rover can come within its "
                    f"{radius:g} m observation radius (on a {grid.cell:.2g} m grid)")
    if pois.points is not None:
        return None
    x0, y0, x1, y1 = (0.0, 0.0, scenario.size, scenario.size) if pois.region is None \
        else pois.region
    inside = ((grid.c >= x0) & (grid.c <= x1))[:, None] & ((grid.c >= y0) & (grid.c <= y1))
    path = "pois.region" if pois.region is not None else "arena.obstacles"
    if not (inside & free).any():
        return path, "the POI region lies inside the obstacles: every POI drawn there " \
            "would be inside one"
    lost = inside & free & ~reach
    if lost.any():
        lost &= ~grid.seen(reach, radius + tol)
        if lost.any():
            i, j = (int(v[0]) for v in np.nonzero(lost))
            return path, (f"part of the POI region is enclosed by the obstacles (near "
                          f"{_xy(np.round(grid.point(i, j), 2))}): a POI drawn there could "
                          f"not be seen by any rover within {radius:g} m")
    return None
