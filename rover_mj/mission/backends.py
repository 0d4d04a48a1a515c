"""The backends a mission or an env runs on, by name, and the one factory that makes them."""

from __future__ import annotations

from rover_mj.domain import Backend, KinematicRovers

__all__ = ["BACKENDS", "check_backend", "make_backend"]

#: ``"kinematic"``: the domain's kinematic twin (:class:`rover_mj.domain.KinematicRovers`);
#: ``"physics"``: MuJoCo (:class:`rover_mj.physics.PhysicsRovers`, or with ``batched=True``
#: :class:`rover_mj.physics.BatchedPhysicsRovers`), imported when asked for.
BACKENDS = ("kinematic", "physics")


def check_backend(name) -> str:
    """Returns ``name`` if it is one of :data:`BACKENDS`, or raises ValueError naming it."""
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {name!r}")
    return name


def make_backend(name: str, *, setting=None, batched: bool = False, **kwargs) -> Backend:
    """Returns a fresh backend by name: ``kinematic`` or ``physics`` (kwargs go to it; the
    kinematic backend takes ``engine`` only; ``batched`` physics steps its teams in native
    batches on every core, the same dynamics, where MuJoCo has ``mujoco.batch``), for the
    rover speeds, obstacles, terrain and faults of ``setting`` (a
    :class:`rover_mj.mission.changes.Setting`; None: the paper's). What the kinematic twin
    does not model (terrain) is refused with a ValueError."""
    extra = {}
    if setting is not None:
        extra = {"speed": setting.rover_speed, "obstacles": setting.obstacles}
    if check_backend(name) == "kinematic":
        unknown = sorted(set(kwargs) - {"engine"})
        if unknown:
            raise ValueError(f"the kinematic backend takes only engine=, got {unknown}")
        if setting is not None:
            setting.arena.check_twin()
        return KinematicRovers(**kwargs, **extra)
    from rover_mj.physics import HAVE_BATCH, BatchedPhysicsRovers, PhysicsRovers

    if setting is not None:
        extra["terrain"] = setting.arena.terrain
    if batched and HAVE_BATCH:
        return BatchedPhysicsRovers(**kwargs, **extra)
    if batched:  # an older MuJoCo: the same dynamics, one team after the other
        kwargs.pop("threads", None)
    return PhysicsRovers(**kwargs, **extra)
