"""The solver's switches: each speed-up can be turned off (the bench measures what it buys)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SolverOptions"]


@dataclass(frozen=True)
class SolverOptions:
    """Switches for the solver's speed-ups (all on by default; the bench turns them off
    to measure what each buys). A bad value raises ValueError naming the field."""

    fib: bool = True  # start the upper bound from FIB (else from QMDP)
    hull_1d: bool = True  # exact convex-hull upper bound for two-state models
    deep_sampling: bool = True  # SARSOP's selective deep sampling with bins
    merge_beliefs: bool = True  # one tree node per distinct belief
    adaptive_precision: bool = True  # trial target follows the root gap
    # Two-state models: finish with backups across the whole simplex, so that the actions
    # are right between the beliefs a run can reach too. Off: it kept 3 to 20 times the
    # vectors and time, and changed no action at the expertise model's reachable beliefs.
    polish_1d: bool = False
    sparse: bool | None = None  # sparse beliefs and compiled loops (None: for S > 2)
    zeta: float = 0.5  # trial target = max(precision, zeta * root gap)
    n_bins: int = 5  # bins per feature for the value prediction
    max_depth: int = 100_000
    # Stop (with valid bounds) once the solver holds more than this many MiB of vectors,
    # points and beliefs; None for no limit.
    max_memory_mb: float | None = None

    def __post_init__(self) -> None:
        if self.max_memory_mb is not None and not self.max_memory_mb > 0:
            raise ValueError(f"max_memory_mb must be None or > 0, got {self.max_memory_mb!r}")
        if not 0.0 < self.zeta <= 1.0:
            raise ValueError(f"zeta must be in (0, 1], got {self.zeta!r}")
        if self.n_bins < 1:
            raise ValueError(f"n_bins must be >= 1, got {self.n_bins!r}")
        if self.max_depth < 1:
            raise ValueError(f"max_depth must be >= 1, got {self.max_depth!r}")
