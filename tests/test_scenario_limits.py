"""The limits of a scenario: each list's cap and the file's size, checked before anything
else; the largest file allowed passes the checks."""

from __future__ import annotations

import importlib.util
import tomllib
from pathlib import Path

import pytest

from rover_mj.cli import main
from rover_mj.scenario import ScenarioError, load_scenario, parse_scenario
from rover_mj.scenario.limits import (
    MAX_BYTES,
    MAX_CHANGES,
    MAX_OBSTACLES,
    MAX_POIS,
    MAX_TERRAIN,
)

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "largest_scenario.py"


def largest() -> str:
    spec = importlib.util.spec_from_file_location("largest_scenario", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.text()


def test_the_largest_file_allowed_passes_and_one_more_of_anything_is_refused(tmp_path, capsys):
    text = largest()
    assert len(text.encode()) == MAX_BYTES
    path = tmp_path / "largest.toml"
    path.write_text(text)
    assert main(["scenario", "check", str(path)]) == 0
    sc = load_scenario(path)
    blocked = sum(c.kind == "blocked" for c in sc.changes)
    assert len(sc.arena.obstacles) + blocked == MAX_OBSTACLES
    assert (len(sc.arena.terrain), sc.n_pois, len(sc.changes)) == (MAX_TERRAIN, MAX_POIS,
                                                                   MAX_CHANGES)
    capsys.readouterr()
    (tmp_path / "big.toml").write_text(text + "\n")
    assert main(["scenario", "check", str(tmp_path / "big.toml")]) == 2
    assert capsys.readouterr().err.strip().endswith(
        "big.toml: is larger than a scenario may be (1 MiB of TOML)")


BAD = {"centre": "nowhere"}  # refused by the checks that follow, if they ran first


@pytest.mark.parametrize(("data", "message"), [
    ({"arena": {"obstacles": [BAD] * (MAX_OBSTACLES + 1)}},
     "arena.obstacles: holds 257 obstacles (the arena's and the blocked changes' together); "
     "a scenario may hold at most 256"),
    ({"arena": {"obstacles": [BAD] * 200},
      "mission": {"changes": [{"kind": "blocked", "obstacle": BAD}] * 57}},
     "arena.obstacles: holds 257 obstacles"),
    ({"arena": {"terrain": [BAD] * (MAX_TERRAIN + 1)}},
     "arena.terrain: holds 257 terrain patches; a scenario may hold at most 256"),
    ({"pois": {"points": [BAD] * (MAX_POIS + 1)}},
     "pois.points: holds 1001 POIs; a scenario may hold at most 1000"),
    ({"mission": {"changes": [BAD] * (MAX_CHANGES + 1)}, "bad": 1},
     "mission.changes: holds 257 changes; a scenario may hold at most 256"),
])
def test_a_list_over_its_cap_is_refused_before_anything_else(data, message):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data, "s.toml")
    assert str(err.value).startswith("s.toml: " + message), str(err.value)


def test_200000_obstacles_are_refused_at_once(tmp_path, capsys):
    path = tmp_path / "huge.toml"
    path.write_text("[arena]\nobstacles = [\n" + "{ centre = [1.0, 1.0], size = [1.0, 1.0] },\n"
                    * 200_000 + "]\n")
    assert main(["scenario", "check", str(path)]) == 2
    assert "huge.toml: is larger than a scenario may be" in capsys.readouterr().err
    small = "[arena]\nobstacles = [" + "{ centre = [1, 1], size = [1, 1] }," * 300 + "]"
    with pytest.raises(ScenarioError, match="arena.obstacles: holds 300 obstacles"):
        parse_scenario(tomllib.loads(small), "s.toml")


@pytest.mark.parametrize("value", ["", "  ", 42, None.__class__])
def test_a_scenario_that_is_not_a_path_is_refused_in_words(value):
    with pytest.raises(ScenarioError, match="a scenario is the path of a TOML file, got"):
        load_scenario(value)
