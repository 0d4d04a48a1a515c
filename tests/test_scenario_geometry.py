"""The scenario's geometry, checked when it is read: the impossible worlds are refused in
one line naming the file, the key path and why (exit 2), and the worlds just short of
impossible are accepted."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from rover_mj.cli import main
from rover_mj.domain.arena import ROVER_RADIUS, START_GAP
from rover_mj.scenario import ScenarioError, gallery, load_scenario, parse_scenario

WALLED_IN = """
[arena]
obstacles = [
  { centre = [80.0, 70.0], size = [22.0, 1.0] },
  { centre = [80.0, 90.0], size = [22.0, 1.0] },
  { centre = [70.0, 80.0], size = [1.0, 22.0] },
  { centre = [90.0, 80.0], size = [1.0, 22.0] },
]
"""
TWO_POIS = """
[pois]
points = [{ xy = [80.0, 80.0], value = 5.0 }, { xy = [20.0, 20.0], value = 3.0 }]
target = 0
"""

IMPOSSIBLE = [
    # a 20 m box over the whole start disc
    ("[arena]\nobstacles = [{ centre = [50.0, 50.0], size = [20.0, 20.0] }]",
     "team.start: the start disc (centre [50, 50], the default, radius 5 m) overlaps "
     "arena.obstacles[0]"),
    # a box over part of the start disc: some worlds would start a rover inside it
    ("[arena]\nobstacles = [{ centre = [50.0, 55.0], size = [4.0, 1.0] }]",
     "team.start: the start disc"),
    # fixed start poses inside a box (within its grown edge)
    ("[arena]\nobstacles = [{ centre = [20.0, 20.0], size = [10.0, 10.0] }]\n[team]\n"
     "count = 2\nposes = [{ xy = [60.0, 60.0] }, { xy = [25.2, 20.0] }]",
     "team.poses[1].xy: the pose [25.2, 20] overlaps arena.obstacles[0]"),
    # a blocked box appearing on top of the team, at t = 0 or t = 20
    ("[[mission.changes]]\nkind = 'blocked'\ntrigger = 0\n"
     "obstacle = { centre = [50.0, 50.0], size = [30.0, 30.0] }",
     "mission.changes[0].obstacle: grown by the rover's 0.26 m bumper, covers team.start"),
    ("[[mission.changes]]\nkind = 'blocked'\ntrigger = 20\n"
     "obstacle = { centre = [50.0, 50.0], size = [30.0, 30.0] }",
     "mission.changes[0].obstacle: grown by the rover's 0.26 m bumper, covers team.start"),
    # a blocked box larger than the arena
    ("[[mission.changes]]\nkind = 'blocked'\ntrigger = 20\n"
     "obstacle = { centre = [50.0, 50.0], size = [200.0, 200.0] }",
     "mission.changes[0].obstacle: covers the whole arena"),
    # a blocked box that, with the arena's walls, leaves no room
    ("[arena]\nobstacles = [{ centre = [25.0, 50.0], size = [50.0, 100.0] }]\n"
     "[team]\nstart = { centre = [75.0, 50.0], radius = 2.0 }\n"
     "[[mission.changes]]\nkind = 'blocked'\ntrigger = 20\n"
     "obstacle = { centre = [75.0, 50.0], size = [50.0, 100.0] }",
     "mission.changes[0].obstacle: covers the whole arena"),
    # a box reaching past the arena's edge
    ("[arena]\nobstacles = [{ centre = [5.0, 50.0], size = [30.0, 4.0] }]",
     "arena.obstacles[0]: reaches outside the 100 m arena (x from -10 to 20"),
    # a turned box whose corner reaches past the edge
    ("[arena]\nobstacles = [{ centre = [3.0, 30.0], size = [5.0, 5.0], yaw = 45.0 }]",
     "arena.obstacles[0]: reaches outside the 100 m arena"),
    ("[[mission.changes]]\nkind = 'blocked'\ntrigger = 20\n"
     "obstacle = { centre = [99.0, 20.0], size = [4.0, 4.0] }",
     "mission.changes[0].obstacle: reaches outside"),
    # five identical fixed poses; two poses just closer than the bumpers and the gap
    ("[team]\nposes = [" + ", ".join(["{ xy = [30.0, 30.0] }"] * 5) + "]",
     "team.poses[1].xy: is 0 m from team.poses[0]: fixed poses must be at least 0.54 m "
     "apart"),
    ("[team]\ncount = 2\nposes = [{ xy = [30.0, 30.0] }, { xy = [30.53, 30.0] }]",
     "team.poses[1].xy: is 0.53 m from team.poses[0]"),
    # the target inside a box, or walled in
    ("[arena]\nobstacles = [{ centre = [80.0, 80.0], size = [6.0, 6.0] }]\n" + TWO_POIS,
     "pois.points[0].xy: [80, 80] is inside arena.obstacles[0]: no rover can reach it"),
    (WALLED_IN + TWO_POIS,
     "pois.target: the target, pois.points[0], at [80, 80] is enclosed by the obstacles: "
     "no rover can come within its 4 m observation radius"),
    # a POI (not the target) walled in; a POI inside a blocked box
    (WALLED_IN + TWO_POIS.replace("target = 0", "target = 1"),
     "pois.points[0].xy: [80, 80] is enclosed"),
    (TWO_POIS + "[[mission.changes]]\nkind = 'blocked'\ntrigger = 20\n"
     "obstacle = { centre = [20.0, 20.0], size = [2.0, 2.0] }",
     "pois.points[1].xy: [20, 20] is inside mission.changes[0].obstacle"),
    # a random layout with part of its region walled in, or all of it inside a box
    (WALLED_IN, "arena.obstacles: part of the POI region is enclosed by the obstacles"),
    ("[arena]\nobstacles = [{ centre = [10.0, 10.0], size = [20.0, 20.0] }]\n"
     "[pois]\nregion = [2.0, 2.0, 18.0, 18.0]",
     "pois.region: the POI region lies inside the obstacles"),
    # a rover walled off from its team
    (WALLED_IN + "[team]\ncount = 2\nposes = [{ xy = [20.0, 20.0] }, { xy = [80.0, 80.0] }]",
     "team.poses[1].xy: the pose [80, 80] is walled off from team.poses[0]"),
]


@pytest.mark.parametrize(("text", "message"), IMPOSSIBLE)
def test_an_impossible_world_is_refused_naming_the_key_and_why(text, message):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(tomllib.loads(text), "world.toml")
    line = str(err.value)
    assert "\n" not in line
    assert line.startswith("world.toml: " + message), line


def test_the_refusal_is_one_line_with_exit_2(tmp_path, capsys):
    path = tmp_path / "box.toml"
    path.write_text(IMPOSSIBLE[0][0])
    png = str(tmp_path / "x.png")
    for command in (["scenario", "check", str(path)], ["scenario", "show", str(path), "-o", png],
                    ["mission", "--scenario", str(path), "--backend", "kinematic"]):
        assert main(command) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        assert f"{path}: team.start: the start disc" in err


POSSIBLE = [
    # walls that reach the arena's edge exactly (the walled scenario's)
    "[arena]\nobstacles = [{ centre = [30.0, 11.75], size = [1.0, 23.5] }]",
    # a box just clear of the start disc and the rovers' bumpers
    f"[arena]\nobstacles = [{{ centre = [50.0, {57.5 + ROVER_RADIUS + 1e-6!r}], "
    "size = [4.0, 5.0] }]",
    # poses exactly the bumpers and the gap apart
    f"[team]\ncount = 2\nposes = [{{ xy = [30.0, 30.0] }}, "
    f"{{ xy = [{30.0 + 2 * ROVER_RADIUS + START_GAP!r}, 30.0] }}]",
    # a target walled in, but within the observation radius of the rovers outside
    WALLED_IN + TWO_POIS.replace("[80.0, 80.0]", "[80.0, 72.0]"),
    # a walled-in room with a 1 m door: the free width (0.48 m) is enough
    WALLED_IN.replace("{ centre = [70.0, 80.0], size = [1.0, 22.0] }",
                      "{ centre = [70.0, 75.0], size = [1.0, 12.0] },\n"
                      "{ centre = [70.0, 86.0], size = [1.0, 8.0] }") + TWO_POIS,
    # a blocked box over part of the arena, away from the starts
    "[[mission.changes]]\nkind = 'blocked'\ntrigger = 0\n"
    "obstacle = { centre = [80.0, 80.0], size = [30.0, 30.0] }",
]


@pytest.mark.parametrize("text", POSSIBLE)
def test_a_world_just_short_of_impossible_is_accepted(text):
    sc = parse_scenario(tomllib.loads(text), "world.toml")
    sc.world(np.random.default_rng(0))


def test_the_gallery_passes_the_geometry_checks():
    for path in gallery():
        load_scenario(path)


def test_a_closed_door_closes_the_room():
    # the same room with a door narrower than a rover: its POI is refused
    closed = WALLED_IN.replace("{ centre = [70.0, 80.0], size = [1.0, 22.0] }",
                               "{ centre = [70.0, 75.2], size = [1.0, 12.0] },\n"
                               "{ centre = [70.0, 85.6], size = [1.0, 8.0] }") + TWO_POIS
    with pytest.raises(ScenarioError, match="pois.target: the target"):
        parse_scenario(tomllib.loads(closed), "world.toml")
