"""Validation shared by the configuration dataclasses."""

from __future__ import annotations


def require(ok: bool, obj: object, field: str, allowed: str) -> None:
    """Raises ValueError naming ``field`` of ``obj``, its allowed range and its value."""
    if not ok:
        raise ValueError(f"{field} must be {allowed}, got {getattr(obj, field)!r}")


def is_int(x: object) -> bool:
    """True for an integer (Python or numpy), not a bool."""
    import numpy as np

    return isinstance(x, int | np.integer) and not isinstance(x, bool | np.bool_)


def is_finite_real(x: object) -> bool:
    """True for a finite real number (Python or numpy), not a bool, complex or string."""
    import math

    import numpy as np

    return (isinstance(x, int | float | np.integer | np.floating)
            and not isinstance(x, bool | np.bool_) and math.isfinite(x))
