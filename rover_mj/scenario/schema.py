"""A scenario as a frozen dataclass tree, and its validation from a TOML table.

Every key is optional and defaults to the paper's scenario (``assets/scenarios/paper.toml``
states them all); docs/scenarios.md documents each. A bad key is refused with one line
that names the file, the key's path and what is allowed::

    FILE: team.rovers[2].speed: must be a number in (0, 2], got 'fast'

:func:`parse_scenario` validates a table (a dict, as ``tomllib`` reads it) into a
:class:`Scenario`; :mod:`rover_mj.scenario.load` reads the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from rover_mj.checks import is_finite_real, is_int
from rover_mj.domain import DomainConfig
from rover_mj.domain.arena import ROVER_RADIUS, Arena, Obstacle, Patch
from rover_mj.errors import UserError
from rover_mj.learning.coevolution import PRESETS
from rover_mj.mission.changes import PAPER_CHANGES, Change, Setting
from rover_mj.mission.params import MAX_STEPS, PARAMS

from .geometry import geometry_problem
from .limits import MAX_POIS, limits_problem

__all__ = ["MAX_ROVERS", "Scenario", "ScenarioError", "parse_scenario"]

MAX_ROVERS = 64
MAX_SPEED = 2.0
# The flat mission parameters an [introspection] table may set (all but duration, which
# is [mission]'s, and those of the run: seed, backend, scenario, teams).
INTROSPECTION_KEYS = tuple(k for k, p in PARAMS.items() if p.scenario)


class ScenarioError(UserError, ValueError):
    """A scenario file that is not valid: the message is one line, ``FILE: PATH: what``."""


@dataclass(frozen=True)
class Pois:
    """The POIs: a fixed list (``points``: ((x, y), value) each) or a random layout of
    ``count`` POIs with values uniform in ``value_range``, uniform in ``region`` (x0, y0,
    x1, y1; None: the arena), at least ``min_spacing`` apart; ``target`` an index or
    "random" (uniform, as in the paper)."""

    count: int = 25
    value_range: tuple[float, float] = (1.0, 10.0)
    min_spacing: float = 0.0
    region: tuple[float, float, float, float] | None = None
    points: tuple[tuple[tuple[float, float], float], ...] | None = None
    target: int | str = "random"


@dataclass(frozen=True)
class Team:
    """The team: ``count`` rovers starting uniform in a disc (``start_centre``, None: the
    arena's centre; ``start_radius``) with uniform headings, or at ``poses`` ((x, y),
    heading in rad); each rover's top speed (m per 1 s step) and observation radius."""

    count: int = 5
    start_centre: tuple[float, float] | None = None
    start_radius: float = 5.0
    poses: tuple[tuple[tuple[float, float], float], ...] | None = None
    speed: tuple[float, ...] = (1.0,) * 5
    obs_radius: tuple[float, ...] = (4.0,) * 5


@dataclass(frozen=True)
class Policies:
    """The policies: a training folder (None: the command line's ``--policies``), the
    operator's for ``update = "policy"``, and how ``rover-mj train --scenario`` trains
    (``preset`` None: ``rover-mj train``'s default preset)."""

    folder: str | None = None
    update_folder: str | None = None
    preset: str | None = None
    epochs: int | None = None
    pop: int | None = None
    seed: int = 0
    objective: int = 0


@dataclass(frozen=True)
class Scenario:
    """A whole scenario (docs/scenarios.md). ``introspection`` holds the flat mission
    parameters it sets (:data:`rover_mj.mission.params.PARAMS` names), as sorted pairs."""

    name: str = "paper"
    description: str = ""
    size: float = 100.0
    arena: Arena = field(default_factory=Arena)
    pois: Pois = field(default_factory=Pois)
    team: Team = field(default_factory=Team)
    duration: int = 1000
    delta_min: float = 1.0
    changes: tuple[Change, ...] = PAPER_CHANGES
    introspection: tuple[tuple[str, object], ...] = ()
    policies: Policies = field(default_factory=Policies)
    source: str = "<defaults>"
    coupling: int = 1
    text: str = field(default="", compare=False, repr=False)  # the file's TOML, if read

    @property
    def n_rovers(self) -> int:
        return self.team.count

    @property
    def n_pois(self) -> int:
        return self.pois.count if self.pois.points is None else len(self.pois.points)

    def params(self) -> dict:
        """Returns the flat mission parameters the scenario sets: its duration and its
        introspection table's keys."""
        return {"duration": self.duration, **dict(self.introspection)}

    def setting(self) -> Setting:
        """Returns the mission's :class:`~rover_mj.mission.changes.Setting`: speeds and
        radii per rover (None where all are the paper's), changes and arena."""
        t = self.team
        speed = None if all(s == 1.0 for s in t.speed) else t.speed
        radius = None if len(set(t.obs_radius)) == 1 else t.obs_radius
        return Setting(speed, radius, self.changes, self.arena)

    def domain(self) -> DomainConfig:
        """Returns the DomainConfig the policies are trained in (``rover-mj train
        --scenario``): the arena's size, the team's and the POIs' counts, the start disc's
        radius, the value range and the largest observation radius. The rest of the
        world (layout, starts, obstacles, each rover's speed and radius) is the training
        world's (:mod:`rover_mj.learning.world`)."""
        lo, hi = (self.pois.value_range if self.pois.points is None else
                  (min(v for _, v in self.pois.points), max(v for _, v in self.pois.points)))
        return DomainConfig(size=self.size, n_rovers=self.n_rovers, n_pois=self.n_pois,
                            obs_radius=max(self.team.obs_radius), delta_min=self.delta_min,
                            start_radius=min(self.team.start_radius, self.size / 2),
                            value_low=lo, value_high=hi, coupling=self.coupling)

    def world(self, rng):
        """Returns a world of this scenario drawn with ``rng``
        (:func:`rover_mj.scenario.worlds.draw_world`)."""
        from .worlds import draw_world

        return draw_world(self, rng)


# ---------------------------------------------------------------------------------------
# Validation: each reader takes the value and its key path, returns the checked value or
# raises ScenarioError naming the path.


class _Ctx:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, what: str, value=None, *, show: bool = True):
        got = f", got {_show(value)}" if show else ""
        raise ScenarioError(f"{self.source}: {path}: {what}{got}")

    def table(self, value, path: str, keys: tuple[str, ...]) -> dict:
        if not isinstance(value, dict):
            self.fail(path, "must be a table", value)
        for k in value:
            if k not in keys:
                self.fail(f"{path}.{k}" if path else k,
                          f"unknown key; the keys{' of ' + path if path else ''} are "
                          f"{', '.join(keys)}", show=False)
        return value

    def number(self, value, path: str, lo: float, hi: float, *, lo_open=False,
               hi_open=False) -> float:
        ok = is_finite_real(value) and (lo < value if lo_open else lo <= value) and (
            value < hi if hi_open else value <= hi)
        if not ok:
            self.fail(path, f"must be a number in {'(' if lo_open else '['}{lo:g}, "
                            f"{hi:g}{')' if hi_open else ']'}", value)
        return float(value)

    def integer(self, value, path: str, lo: int, hi: int) -> int:
        if not (is_int(value) and lo <= value <= hi):
            self.fail(path, f"must be an integer in [{lo}, {hi}]", value)
        return int(value)

    def choice(self, value, path: str, options: tuple[str, ...]) -> str:
        if value not in options or not isinstance(value, str):
            self.fail(path, f"must be one of {', '.join(repr(o) for o in options)}", value)
        return value

    def string(self, value, path: str) -> str:
        if not isinstance(value, str) or not value.strip():
            self.fail(path, "must be a non-empty string", value)
        return value

    def array(self, value, path: str, n: int | None = None) -> list:
        if not isinstance(value, list) or (n is not None and len(value) != n):
            self.fail(path, "must be an array" + (f" of {n} items" if n is not None else ""),
                      value)
        return value

    def point(self, value, path: str, size: float, margin: float = 0.0
              ) -> tuple[float, float]:
        xy = self.array(value, path, 2)
        return tuple(self.number(v, f"{path}[{i}]", margin, size - margin)
                     for i, v in enumerate(xy))

    def region(self, value, path: str, size: float) -> tuple[float, float, float, float]:
        r = self.array(value, path, 4)
        x0, y0, x1, y1 = (self.number(v, f"{path}[{i}]", 0.0, size) for i, v in enumerate(r))
        if not (x0 < x1 and y0 < y1):
            self.fail(path, "must be [x0, y0, x1, y1] with x0 < x1 and y0 < y1", value)
        return (x0, y0, x1, y1)


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def parse_scenario(data: dict, source: str = "<scenario>") -> Scenario:
    """Returns the validated Scenario of the table ``data``; raises ScenarioError
    (``source: key.path: what``) at the first bad key."""
    c = _Ctx(source)
    if (problem := limits_problem(data)) is not None:
        c.fail(*problem, show=False)
    top = c.table(data, "", ("name", "description", "arena", "pois", "team", "mission",
                             "introspection", "policies"))
    name = c.string(top["name"], "name") if "name" in top else "paper"
    description = top.get("description", "")
    if not isinstance(description, str):
        c.fail("description", "must be a string", description)
    size, arena = _arena(c, top.get("arena", {}))
    pois = _pois(c, top.get("pois", {}), size)
    team = _team(c, top.get("team", {}), size)
    n_pois = pois.count if pois.points is None else len(pois.points)
    duration, delta_min, coupling, changes = _mission(c, top.get("mission", {}), size,
                                                      n_pois, team.count)
    intro = _introspection(c, top.get("introspection", {}), changes)
    policies = _policies(c, top.get("policies", {}), len(changes))
    scenario = Scenario(name, description, size, arena, pois, team, duration, delta_min,
                        changes, intro, policies, source, coupling)
    if (problem := geometry_problem(scenario)) is not None:
        c.fail(*problem, show=False)
    return scenario


def _obstacle(c: _Ctx, value, path: str, size: float) -> Obstacle:
    t = c.table(value, path, ("shape", "centre", "size", "yaw", "height"))
    if "shape" in t:
        c.choice(t["shape"], f"{path}.shape", ("box", "wall"))
    if "centre" not in t or "size" not in t:
        c.fail(path, "an obstacle needs centre = [x, y] and size = [length, width]",
               show=False)
    centre = c.point(t["centre"], f"{path}.centre", size)
    extent = c.array(t["size"], f"{path}.size", 2)
    extent = tuple(c.number(v, f"{path}.size[{i}]", 0.0, 2 * size, lo_open=True)
                   for i, v in enumerate(extent))
    yaw = math.radians(c.number(t.get("yaw", 0.0), f"{path}.yaw", -360.0, 360.0))
    height = c.number(t.get("height", 0.5), f"{path}.height", 0.0, 10.0, lo_open=True)
    return Obstacle(centre, extent, yaw, height)


def _arena(c: _Ctx, value) -> tuple[float, Arena]:
    t = c.table(value, "arena", ("size", "obstacles", "terrain"))
    size = c.number(t.get("size", 100.0), "arena.size", 2.0, 1000.0)
    obstacles = tuple(_obstacle(c, o, f"arena.obstacles[{i}]", size)
                      for i, o in enumerate(c.array(t.get("obstacles", []),
                                                    "arena.obstacles")))
    terrain = []
    for i, p in enumerate(c.array(t.get("terrain", []), "arena.terrain")):
        path = f"arena.terrain[{i}]"
        pt = c.table(p, path, ("shape", "centre", "size", "radius", "yaw", "friction"))
        shape = c.choice(pt.get("shape", "rect"), f"{path}.shape", ("rect", "disc"))
        if "centre" not in pt or "friction" not in pt:
            c.fail(path, "a terrain patch needs centre = [x, y] and friction", show=False)
        centre = c.point(pt["centre"], f"{path}.centre", size)
        friction = c.number(pt["friction"], f"{path}.friction", 0.0, 5.0, lo_open=True)
        yaw = math.radians(c.number(pt.get("yaw", 0.0), f"{path}.yaw", -360.0, 360.0))
        if shape == "disc":
            if "size" in pt:
                c.fail(f"{path}.size", "a disc has a radius, not a size", show=False)
            radius = c.number(pt.get("radius"), f"{path}.radius", 0.0, size, lo_open=True)
            terrain.append(Patch("disc", centre, friction, radius=radius))
        else:
            if "radius" in pt:
                c.fail(f"{path}.radius", "a rect has a size, not a radius", show=False)
            ext = c.array(pt.get("size"), f"{path}.size", 2)
            ext = tuple(c.number(v, f"{path}.size[{j}]", 0.0, 2 * size, lo_open=True)
                        for j, v in enumerate(ext))
            terrain.append(Patch("rect", centre, friction, size=ext, yaw=yaw))
    return size, Arena(obstacles, tuple(terrain))


def _pois(c: _Ctx, value, size: float) -> Pois:
    t = c.table(value, "pois", ("count", "value_range", "min_spacing", "region", "points",
                                "target"))
    if "points" in t:
        for k in ("count", "value_range", "min_spacing", "region"):
            if k in t:
                c.fail(f"pois.{k}", "goes with a random layout, not with pois.points",
                       show=False)
        pts = c.array(t["points"], "pois.points")
        if not 1 <= len(pts) <= MAX_POIS:
            c.fail("pois.points", f"must hold 1 to {MAX_POIS} POIs", len(pts))
        points = []
        for i, p in enumerate(pts):
            pt = c.table(p, f"pois.points[{i}]", ("xy", "value"))
            if "xy" not in pt or "value" not in pt:
                c.fail(f"pois.points[{i}]", "a POI needs xy = [x, y] and value", show=False)
            points.append((c.point(pt["xy"], f"pois.points[{i}].xy", size),
                           c.number(pt["value"], f"pois.points[{i}].value", 0.0, 1e6,
                                    lo_open=True)))
        count, points = len(points), tuple(points)
        vr, spacing, region = (1.0, 10.0), 0.0, None
    else:
        points = None
        count = c.integer(t.get("count", 25), "pois.count", 1, MAX_POIS)
        vr = c.array(t.get("value_range", [1.0, 10.0]), "pois.value_range", 2)
        vr = tuple(c.number(v, f"pois.value_range[{i}]", 0.0, 1e6, lo_open=True)
                   for i, v in enumerate(vr))
        if vr[0] > vr[1]:
            c.fail("pois.value_range", "must be [low, high] with low <= high", list(vr))
        region = None if "region" not in t else c.region(t["region"], "pois.region", size)
        spacing = c.number(t.get("min_spacing", 0.0), "pois.min_spacing", 0.0, size / 2)
        if spacing > 0:
            w = size if region is None else min(region[2] - region[0], region[3] - region[1])
            # Hard-disc packing beyond about half the densest is slow to draw or impossible.
            if count * spacing ** 2 > 0.5 * (w + spacing) ** 2:
                c.fail("pois.min_spacing", f"is too large for {count} POIs in a region "
                       f"{w:g} m wide (count x spacing^2 must be at most half the region's "
                       f"area)", spacing)
    target = t.get("target", "random")
    if target != "random" and not (is_int(target) and 0 <= target < count):
        c.fail("pois.target", f"must be \"random\" or a POI's index in [0, {count - 1}]",
               target)
    return Pois(count, vr, spacing, region, points, target)


def _team(c: _Ctx, value, size: float) -> Team:
    t = c.table(value, "team", ("count", "start", "poses", "speed", "obs_radius", "rovers"))
    count = c.integer(t.get("count", 5), "team.count", 1, MAX_ROVERS)
    centre, radius = None, 5.0
    if "start" in t:
        if "poses" in t:
            c.fail("team.start", "goes with random starts, not with team.poses", show=False)
        st = c.table(t["start"], "team.start", ("centre", "radius"))
        if "centre" in st:
            centre = c.point(st["centre"], "team.start.centre", size)
        radius = c.number(st.get("radius", 5.0), "team.start.radius", 0.0, size / 2)
        cx, cy = centre if centre is not None else (size / 2, size / 2)
        if min(cx, cy, size - cx, size - cy) < radius + ROVER_RADIUS:
            c.fail("team.start", f"the start disc (radius {radius:g} m, plus the rover's "
                   f"{ROVER_RADIUS} m) must lie inside the {size:g} m arena", show=False)
    elif radius + ROVER_RADIUS > size / 2:
        radius = max(size / 2 - ROVER_RADIUS - 0.01, 0.0)  # a small arena: a smaller disc
    poses = None
    if "poses" in t:
        ps = c.array(t["poses"], "team.poses", count)
        poses = []
        for i, p in enumerate(ps):
            pt = c.table(p, f"team.poses[{i}]", ("xy", "heading"))
            if "xy" not in pt:
                c.fail(f"team.poses[{i}]", "a pose needs xy = [x, y]", show=False)
            xy = c.point(pt["xy"], f"team.poses[{i}].xy", size, ROVER_RADIUS)
            heading = c.number(pt.get("heading", 0.0), f"team.poses[{i}].heading", -360.0,
                               360.0)
            poses.append((xy, math.radians(heading)))
        poses = tuple(poses)
    speed = c.number(t.get("speed", 1.0), "team.speed", 0.0, MAX_SPEED, lo_open=True)
    if "obs_radius" not in t and size < 4.0:
        c.fail("team.obs_radius", f"the default, 4 m, is larger than the {size:g} m arena: "
               f"set team.obs_radius (at most {size:g})", show=False)
    obs = c.number(t.get("obs_radius", 4.0), "team.obs_radius", 0.0, size, lo_open=True)
    speeds, radii = [speed] * count, [obs] * count
    if "rovers" in t:
        rs = c.array(t["rovers"], "team.rovers", count)
        for i, r in enumerate(rs):
            path = f"team.rovers[{i}]"
            rt = c.table(r, path, ("speed", "obs_radius"))
            if "speed" in rt:
                speeds[i] = c.number(rt["speed"], f"{path}.speed", 0.0, MAX_SPEED,
                                     lo_open=True)
            if "obs_radius" in rt:
                radii[i] = c.number(rt["obs_radius"], f"{path}.obs_radius", 0.0, size,
                                    lo_open=True)
    return Team(count, centre, radius, poses, tuple(speeds), tuple(radii))


def _mission(c: _Ctx, value, size: float, n_pois: int, n_rovers: int):
    t = c.table(value, "mission", ("duration", "delta_min", "coupling", "changes"))
    duration = c.integer(t.get("duration", 1000), "mission.duration", 1, MAX_STEPS)
    delta_min = c.number(t.get("delta_min", 1.0), "mission.delta_min", 0.0, size,
                         lo_open=True)
    # The rovers a POI needs at once (docs/coupling.md); more than the team never counts.
    coupling = c.integer(t.get("coupling", 1), "mission.coupling", 1, n_rovers)
    if "changes" not in t:
        return duration, delta_min, coupling, PAPER_CHANGES
    changes = []
    last = -1
    for i, ch in enumerate(c.array(t["changes"], "mission.changes")):
        path = f"mission.changes[{i}]"
        keys = {"target": (), "values": ("pois", "values"), "fault": ("rover", "torque"),
                "blocked": ("obstacle", "region")}
        if not isinstance(ch, dict) or "kind" not in ch:
            c.fail(path, "a change is a table with a kind (target, values, fault or "
                   "blocked)", show=False)
        kind = c.choice(ch["kind"], f"{path}.kind", tuple(keys))
        c.table(ch, path, ("kind", "trigger") + keys[kind])
        trigger = ch.get("trigger", "first_sight")
        if isinstance(trigger, str):
            c.choice(trigger, f"{path}.trigger", ("first_sight",))
            at = None
            if i > 0:
                c.fail(f"{path}.trigger", "first_sight is for the first change only; later "
                       "changes trigger at a time (an integer step)", trigger)
        else:
            at = c.integer(trigger, f"{path}.trigger", 0, duration)
            if at < last:
                c.fail(f"{path}.trigger", f"changes run in order: must be >= the previous "
                       f"change's {last}", at)
            last = at
        fields: dict = {}
        if kind == "values":
            if "pois" not in ch or "values" not in ch:
                c.fail(path, "a values change needs pois = [index, ...] and values = "
                       "[value, ...]", show=False)
            pois = c.array(ch["pois"], f"{path}.pois")
            fields["pois"] = tuple(c.integer(p, f"{path}.pois[{j}]", 0, n_pois - 1)
                                   for j, p in enumerate(pois))
            vals = c.array(ch["values"], f"{path}.values", len(pois))
            fields["values"] = tuple(c.number(v, f"{path}.values[{j}]", 0.0, 1e6)
                                     for j, v in enumerate(vals))
        elif kind == "fault":
            fields["rover"] = c.integer(ch.get("rover", 0), f"{path}.rover", 0, n_rovers - 1)
            fields["torque"] = c.number(ch.get("torque", 0.0), f"{path}.torque", 0.0, 1.0,
                                        hi_open=True)
        elif kind == "blocked":
            if "obstacle" not in ch:
                c.fail(path, "a blocked change needs obstacle = {centre, size}", show=False)
            fields["obstacle"] = _obstacle(c, ch["obstacle"], f"{path}.obstacle", size)
            if "region" in ch:
                fields["region"] = c.region(ch["region"], f"{path}.region", size)
        changes.append(Change(kind, at, **fields))
    if not changes:
        c.fail("mission.changes", "must hold at least one change", [])
    return duration, delta_min, coupling, tuple(changes)


def _introspection(c: _Ctx, value, changes) -> tuple:
    t = c.table(value, "introspection", INTROSPECTION_KEYS)
    out = {}
    for k, v in t.items():
        try:
            out[k] = PARAMS[k].check(v)
        except ValueError:
            c.fail(f"introspection.{k}", f"must be {PARAMS[k].what()}", v)
    low = out.get("low", PARAMS["low"].default_value())
    if low >= out.get("high", PARAMS["high"].default_value()) or low < 0:
        c.fail("introspection.low", "must satisfy 0 <= low < high", low)
    if out.get("update") == "policy" and any(ch.kind != "target" for ch in changes):
        c.fail("introspection.update", "'policy' goes with target changes only (its "
               "networks are trained for a single target)", "policy")
    return tuple(sorted(out.items()))


def _policies(c: _Ctx, value, n_changes: int) -> Policies:
    t = c.table(value, "policies", ("folder", "update_folder", "preset", "epochs", "pop",
                                    "seed", "objective"))
    folder = None if "folder" not in t else c.string(t["folder"], "policies.folder")
    update = None if "update_folder" not in t else c.string(t["update_folder"],
                                                             "policies.update_folder")
    preset = None if "preset" not in t else c.choice(t["preset"], "policies.preset",
                                                      tuple(PRESETS))
    epochs = None if "epochs" not in t else c.integer(t["epochs"], "policies.epochs", 1,
                                                      1_000_000)
    pop = None if "pop" not in t else c.integer(t["pop"], "policies.pop", 1, 10_000)
    seed = c.integer(t.get("seed", 0), "policies.seed", 0, 2**63 - 1)
    # The objective the policies train for: after this many of the changes (0: before).
    objective = c.integer(t.get("objective", 0), "policies.objective", 0, n_changes)
    return Policies(folder, update, preset, epochs, pop, seed, objective)
