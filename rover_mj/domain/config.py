"""The domain's parameters as one validated, frozen configuration."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from rover_mj.checks import is_finite_real, is_int, require

from .world import World, random_world

__all__ = ["DomainConfig"]


@dataclass(frozen=True)
class DomainConfig:
    """Parameters of the rover domain; defaults are docs/design.md's.

    ``coupling`` k: a POI counts at a step only when at least k rovers observe it then
    (the tightly coupled domain, docs/coupling.md); 1 is the paper's domain.
    ``sensor_range``: 0, the paper's 8-number state; > 0, the state also holds the obstacle
    sensor of that range (:func:`rover_mj.domain.state.obstacle_state`, 12 numbers).

    A bad value raises ValueError naming the field and its allowed range.
    """

    size: float = 100.0
    n_rovers: int = 5
    n_pois: int = 25
    obs_radius: float = 4.0
    delta_min: float = 1.0
    start_radius: float = 5.0
    value_low: float = 1.0
    value_high: float = 10.0
    coupling: int = 1
    sensor_range: float = 0.0

    def __post_init__(self) -> None:
        def need(ok: bool, field: str, allowed: str) -> None:
            require(ok, self, field, allowed)

        num = is_finite_real
        need(num(self.size) and self.size > 0, "size", "a finite number > 0")
        need(is_int(self.n_rovers) and self.n_rovers >= 1, "n_rovers", "an int >= 1")
        need(is_int(self.n_pois) and self.n_pois >= 1, "n_pois", "an int >= 1")
        need(num(self.obs_radius) and self.obs_radius > 0, "obs_radius", "a finite number > 0")
        need(num(self.delta_min) and self.delta_min > 0, "delta_min", "a finite number > 0")
        need(num(self.start_radius) and 0 <= self.start_radius <= self.size / 2,
             "start_radius", "in [0, size / 2]")
        need(num(self.value_low) and self.value_low > 0, "value_low", "a finite number > 0")
        need(num(self.value_high) and self.value_high >= self.value_low, "value_high",
             "a finite number >= value_low")
        # The rovers a POI needs at once: more than the team would make every reward 0.
        need(is_int(self.coupling) and 1 <= self.coupling <= self.n_rovers, "coupling",
             f"an int in [1, n_rovers = {self.n_rovers}]")
        need(num(self.sensor_range) and self.sensor_range >= 0, "sensor_range",
             "a finite number >= 0")

    def random_world(self, rng: np.random.Generator) -> World:
        """Returns a random world with these parameters."""
        return random_world(
            rng,
            n_rovers=self.n_rovers,
            n_pois=self.n_pois,
            size=self.size,
            start_radius=self.start_radius,
            value_range=(self.value_low, self.value_high),
        )

    def to_dict(self) -> dict:
        return asdict(self)
