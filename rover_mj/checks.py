"""Validation shared by the configuration dataclasses."""

from __future__ import annotations

# The largest seed: numpy's SeedSequence takes any int >= 0, the CLI and the
# specifications take those that fit in an int64.
SEED_MAX = 2**63 - 1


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


def real_array(x: object, what: str):
    """Returns ``x`` as a float64 array; raises ValueError naming ``what`` unless it holds
    real numbers (ints or floats: not bools, complex numbers, strings or objects)."""
    import numpy as np

    try:
        raw = np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be an array of real numbers, got {x!r}") from exc
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"{what} must hold real numbers (an int or float array), got dtype "
                         f"{raw.dtype}")
    return raw.astype(np.float64, copy=False)
