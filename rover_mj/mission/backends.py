"""The backends a mission or an env runs on, by name, and the one factory that makes them."""

from __future__ import annotations

from rover_mj.domain import Backend, KinematicRovers

__all__ = ["BACKENDS", "check_backend", "make_backend"]

#: ``"kinematic"``: the domain's kinematic twin (:class:`rover_mj.domain.KinematicRovers`);
#: ``"physics"``: MuJoCo (:class:`rover_mj.physics.PhysicsRovers`), imported when asked for.
BACKENDS = ("kinematic", "physics")


def check_backend(name) -> str:
    """Returns ``name`` if it is one of :data:`BACKENDS`, or raises ValueError naming it."""
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {name!r}")
    return name


def make_backend(name: str, **kwargs) -> Backend:
    """Returns a fresh backend by name: ``kinematic`` or ``physics`` (kwargs go to it; the
    kinematic backend takes ``engine`` only)."""
    if check_backend(name) == "kinematic":
        unknown = sorted(set(kwargs) - {"engine"})
        if unknown:
            raise ValueError(f"the kinematic backend takes only engine=, got {unknown}")
        return KinematicRovers(**kwargs)
    from rover_mj.physics import PhysicsRovers

    return PhysicsRovers(**kwargs)
