"""Worlds of the multi-rover exploration domain: POIs, their values, the target, rover starts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["World", "random_world", "stack_worlds"]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class World:
    """One world: a ``size x size`` square with the origin at a corner.

    Attributes:
        size: side of the square (metres).
        poi_xy: (P, 2) POI positions, inside ``[0, size]^2``.
        poi_value: (P,) POI values, positive.
        target: index of the mission's target POI in ``poi_xy``.
        rover_xy: (R, 2) rover start positions.
        rover_heading: (R,) rover start headings (radians, counter-clockwise from +x).
    """

    size: float
    poi_xy: np.ndarray
    poi_value: np.ndarray
    target: int
    rover_xy: np.ndarray
    rover_heading: np.ndarray

    def __post_init__(self) -> None:
        size = float(self.size)
        if not np.isfinite(size) or size <= 0:
            raise ValueError(f"size must be a positive finite number, got {self.size!r}")
        object.__setattr__(self, "size", size)
        for name in ("poi_xy", "poi_value", "rover_xy", "rover_heading"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        p, r = self.poi_xy, self.rover_xy
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 1:
            raise ValueError(f"poi_xy must have shape (P, 2) with P >= 1, got {p.shape}")
        if self.poi_value.shape != (p.shape[0],):
            raise ValueError(
                f"poi_value must have shape ({p.shape[0]},) to match poi_xy, "
                f"got {self.poi_value.shape}"
            )
        if r.ndim != 2 or r.shape[1] != 2 or r.shape[0] < 1:
            raise ValueError(f"rover_xy must have shape (R, 2) with R >= 1, got {r.shape}")
        if self.rover_heading.shape != (r.shape[0],):
            raise ValueError(
                f"rover_heading must have shape ({r.shape[0]},) to match rover_xy, "
                f"got {self.rover_heading.shape}"
            )
        for name in ("poi_xy", "poi_value", "rover_xy", "rover_heading"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{name} contains NaN or infinite values")
        if np.any(p < 0) or np.any(p > size):
            raise ValueError(f"poi_xy has POIs outside the world [0, {size}]^2")
        if np.any(r < 0) or np.any(r > size):
            raise ValueError(f"rover_xy has rovers outside the world [0, {size}]^2")
        if np.any(self.poi_value <= 0):
            raise ValueError("poi_value must be positive")
        target = int(self.target)
        if not 0 <= target < p.shape[0]:
            raise ValueError(f"target must be in [0, {p.shape[0] - 1}], got {self.target!r}")
        object.__setattr__(self, "target", target)

    @property
    def n_rovers(self) -> int:
        return self.rover_xy.shape[0]

    @property
    def n_pois(self) -> int:
        return self.poi_xy.shape[0]

    @property
    def target_xy(self) -> np.ndarray:
        """The target POI's position, shape (2,)."""
        return self.poi_xy[self.target]

    def target_mask(self) -> np.ndarray:
        """Boolean (P,) mask that is true at the target POI only."""
        mask = np.zeros(self.n_pois, dtype=bool)
        mask[self.target] = True
        return mask


def random_world(
    rng: np.random.Generator,
    *,
    n_rovers: int = 5,
    n_pois: int = 25,
    size: float = 100.0,
    start_radius: float = 5.0,
    value_range: tuple[float, float] = (1.0, 10.0),
) -> World:
    """Returns a random world as docs/design.md fixes it.

    POIs uniform in the square with values U[value_range]; the target is one of them,
    uniformly; rovers start uniform in a disc of ``start_radius`` around the centre with
    uniform headings.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if int(n_rovers) < 1:
        raise ValueError(f"n_rovers must be >= 1, got {n_rovers!r}")
    if int(n_pois) < 1:
        raise ValueError(f"n_pois must be >= 1, got {n_pois!r}")
    if not size > 0:
        raise ValueError(f"size must be > 0, got {size!r}")
    if not 0 <= start_radius <= size / 2:
        raise ValueError(f"start_radius must be in [0, size/2 = {size / 2}], got {start_radius!r}")
    lo, hi = value_range
    if not 0 < lo <= hi:
        raise ValueError(f"value_range must satisfy 0 < low <= high, got {value_range!r}")
    poi_xy = rng.uniform(0.0, size, size=(n_pois, 2))
    poi_value = rng.uniform(lo, hi, size=n_pois)
    target = int(rng.integers(n_pois))
    # Uniform in a disc: radius by the square root of a uniform variate.
    rad = start_radius * np.sqrt(rng.uniform(size=n_rovers))
    ang = rng.uniform(0.0, 2 * np.pi, size=n_rovers)
    rover_xy = size / 2 + np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=-1)
    heading = rng.uniform(-np.pi, np.pi, size=n_rovers)
    return World(size, poi_xy, poi_value, target, rover_xy, heading)


def stack_worlds(worlds: World | list[World] | tuple[World, ...]) -> dict[str, np.ndarray]:
    """Returns the worlds' arrays stacked along a leading team axis B.

    Keys: ``size`` (B,), ``poi_xy`` (B, P, 2), ``poi_value`` (B, P), ``target`` (B,),
    ``rover_xy`` (B, R, 2), ``rover_heading`` (B, R). All worlds must have the same R and P.
    """
    if isinstance(worlds, World):
        worlds = [worlds]
    worlds = list(worlds)
    if not worlds or not all(isinstance(w, World) for w in worlds):
        raise ValueError("worlds must be a World or a non-empty sequence of World")
    shapes = {(w.n_rovers, w.n_pois) for w in worlds}
    if len(shapes) != 1:
        raise ValueError(f"worlds must share rover and POI counts, got (R, P) in {sorted(shapes)}")
    return {
        "size": np.array([w.size for w in worlds]),
        "poi_xy": np.stack([w.poi_xy for w in worlds]),
        "poi_value": np.stack([w.poi_value for w in worlds]),
        "target": np.array([w.target for w in worlds]),
        "rover_xy": np.stack([w.rover_xy for w in worlds]),
        "rover_heading": np.stack([w.rover_heading for w in worlds]),
    }
