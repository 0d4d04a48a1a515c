"""One online mission: the target, the broadcast signal, introspection and the operator.

The names below load their module when first used (PEP 562), so that importing one
light module of the package (``rover_mj.mission.homing``'s distances, for the command
line's options) does not load them all.
"""

from __future__ import annotations

from rover_mj.lazy import lazy_names

_WHERE = {
    "BACKENDS": "backends", "check_backend": "backends", "make_backend": "backends",
    "Introspection": "introspection", "IntrospectionConfig": "introspection",
    "Operator": "introspection", "RunningAverage": "introspection", "observe": "introspection",
    "MissionConfig": "mission", "MissionRecord": "mission", "run_missions": "mission",
    "UPDATES": "step", "StepSignals": "step", "Teams": "step", "apply_changes": "step",
    "step_signals": "step", "team_state": "step",
}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = lazy_names(__name__, _WHERE)
