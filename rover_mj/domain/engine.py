"""Which implementation runs the hot loops: the numpy reference or the compiled kernels."""

from __future__ import annotations

__all__ = ["DEFAULT_ENGINE", "ENGINES", "check_engine"]

#: ``"numpy"``: the reference, batched numpy, documents the maths. ``"compiled"``: the
#: numba kernels of :mod:`rover_mj.domain.kernels` and :mod:`rover_mj.learning.kernels`,
#: compiled on first use and cached on disk.
ENGINES = ("numpy", "compiled")

#: What the training, the envs and the missions run by default.
DEFAULT_ENGINE = "compiled"


def check_engine(engine) -> str:
    """Returns ``engine`` if it is one of :data:`ENGINES`, or raises ValueError naming it."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    return engine
