"""What a scenario may hold at most, checked before anything else is read or validated.

The caps are chosen from measured run times (docs/scenarios.md, "Limits"): each keeps a
1000 s mission within a few times the paper's on either backend, and ``rover-mj scenario
check`` of the largest file allowed within a few seconds.
"""

from __future__ import annotations

__all__ = ["MAX_BYTES", "MAX_CHANGES", "MAX_OBSTACLES", "MAX_POIS", "MAX_TERRAIN",
           "limits_problem"]

MAX_BYTES = 1 << 20  # the file: 1 MiB of TOML
MAX_OBSTACLES = 256  # the arena's obstacles and the blocked changes' together
MAX_TERRAIN = 256
MAX_POIS = 1000
MAX_CHANGES = 256


def limits_problem(data) -> tuple[str, str] | None:
    """Returns (key path, why) for the first list of the table ``data`` (as ``tomllib``
    reads it) longer than its cap, or None. Values of the wrong type are left to the
    validation that follows."""
    if not isinstance(data, dict):
        return None
    arena, pois, mission = (data.get(k) if isinstance(data.get(k), dict) else {}
                            for k in ("arena", "pois", "mission"))
    changes = mission.get("changes") if isinstance(mission.get("changes"), list) else []
    blocked = sum(isinstance(c, dict) and c.get("kind") == "blocked" for c in changes)
    obstacles = arena.get("obstacles")
    n_obstacles = (len(obstacles) if isinstance(obstacles, list) else 0) + blocked
    for path, n, cap, what in (
            ("mission.changes", len(changes), MAX_CHANGES, "changes"),
            ("arena.obstacles", n_obstacles, MAX_OBSTACLES,
             "obstacles (the arena's and the blocked changes' together)"),
            ("arena.terrain", _length(arena.get("terrain")), MAX_TERRAIN, "terrain patches"),
            ("pois.points", _length(pois.get("points")), MAX_POIS, "POIs")):
        if n > cap:
            return path, f"holds {n} {what}; a scenario may hold at most {cap}"
    return None


def _length(value) -> int:
    return len(value) if isinstance(value, list) else 0
