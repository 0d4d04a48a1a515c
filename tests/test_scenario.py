"""Scenario files: the schema's validation with key paths, paper.toml against the default,
the CLI's check and show, and refusals with exit 2."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

from rover_mj.cli import main
from rover_mj.domain import DomainConfig
from rover_mj.mission.changes import PAPER_CHANGES
from rover_mj.scenario import (
    Scenario,
    ScenarioError,
    gallery,
    load_scenario,
    paper_path,
    parse_scenario,
)


def test_every_gallery_scenario_loads_and_draws_a_world():
    names = {p.stem for p in gallery()}
    assert {"paper", "scouts", "walled", "fault", "values", "blocked"} <= names
    for path in gallery():
        sc = load_scenario(path)
        w = sc.world(np.random.default_rng(3))
        assert (w.n_rovers, w.n_pois) == (sc.n_rovers, sc.n_pois)
        assert sc.params()["duration"] == sc.duration


def test_paper_toml_states_the_defaults():
    paper = load_scenario(paper_path())
    default = parse_scenario({}, "x")
    for f in dataclasses.fields(Scenario):
        if f.name not in ("source", "description", "introspection", "pois", "team", "text"):
            assert getattr(paper, f.name) == getattr(default, f.name), f.name
    assert paper.changes == PAPER_CHANGES
    assert paper.setting() == default.setting()
    # Every key is stated (the file documents the defaults).
    data = tomllib.loads(paper_path().read_text())
    assert set(data) == {"name", "description", "arena", "pois", "team", "mission",
                         "introspection", "policies"}
    assert paper.domain() == DomainConfig()


def test_paper_toml_draws_the_default_worlds_byte_for_byte():
    paper = load_scenario(paper_path())
    for seed in range(20):
        a = paper.world(np.random.default_rng(seed))
        b = DomainConfig().random_world(np.random.default_rng(seed))
        for name in ("poi_xy", "poi_value", "rover_xy", "rover_heading"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
        assert a.target == b.target


def test_a_scenario_draws_from_its_own_layout():
    sc = parse_scenario({"arena": {"size": 40.0},
                         "pois": {"count": 12, "min_spacing": 5.0, "region": [10, 0, 40, 20],
                                  "value_range": [2.0, 3.0], "target": 4},
                         "team": {"count": 3, "start": {"centre": [8.0, 30.0], "radius": 2.0}}})
    rng = np.random.default_rng(0)
    for _ in range(5):
        w = sc.world(rng)
        assert w.target == 4
        assert np.all((w.poi_xy[:, 0] >= 10) & (w.poi_xy[:, 0] <= 40) & (w.poi_xy[:, 1] <= 20))
        assert np.all((w.poi_value >= 2) & (w.poi_value <= 3))
        d = np.hypot(*(w.poi_xy[:, None] - w.poi_xy[None]).transpose(2, 0, 1))
        assert d[np.triu_indices(12, 1)].min() >= 5.0
        assert np.all(np.hypot(*(w.rover_xy - [8.0, 30.0]).T) <= 2.0)


def test_fixed_layouts_draw_nothing():
    sc = parse_scenario({"pois": {"points": [{"xy": [1, 2], "value": 3}, {"xy": [4, 5],
                                                                          "value": 6}],
                                  "target": 1},
                         "team": {"count": 2, "poses": [{"xy": [10, 10], "heading": 90},
                                                        {"xy": [20, 20]}]}})
    rng = np.random.default_rng(0)
    before = rng.bit_generator.state
    w = sc.world(rng)
    assert rng.bit_generator.state == before
    assert w.poi_xy.tolist() == [[1, 2], [4, 5]] and w.target == 1
    assert w.rover_heading[0] == pytest.approx(math.pi / 2)


# (the file's text, the key path the one-line refusal must name)
MALFORMED = [
    ("colour = 1", "colour: unknown key"),
    ("[arena]\nsize = 'big'", "arena.size: must be a number in [2, 1000], got 'big'"),
    ("[arena]\nsize = 1.0", "arena.size: must be a number"),
    ("[arena]\nwidth = 3", "arena.width: unknown key"),
    ("[[arena.obstacles]]\ncentre = [1, 2]", "arena.obstacles[0]: an obstacle needs"),
    ("[[arena.obstacles]]\ncentre = [1, 2]\nsize = [1, -1]", "arena.obstacles[0].size[1]"),
    ("[[arena.obstacles]]\ncentre = [1, 200]\nsize = [1, 1]", "arena.obstacles[0].centre[1]"),
    ("[[arena.obstacles]]\nshape = 'cone'\ncentre = [1, 2]\nsize = [1, 1]",
     "arena.obstacles[0].shape: must be one of 'box', 'wall'"),
    ("[[arena.terrain]]\ncentre = [1, 2]\nsize = [3, 3]\nfriction = 0",
     "arena.terrain[0].friction"),
    ("[[arena.terrain]]\nshape = 'disc'\ncentre = [1, 2]\nsize = [3, 3]\nfriction = 1",
     "arena.terrain[0].size: a disc has a radius"),
    ("[pois]\ncount = 0", "pois.count: must be an integer in [1, 1000], got 0"),
    ("[pois]\ncount = 2.5", "pois.count: must be an integer"),
    ("[pois]\nvalue_range = [5, 1]", "pois.value_range: must be [low, high]"),
    ("[pois]\nvalue_range = [1]", "pois.value_range: must be an array of 2 items"),
    ("[pois]\nregion = [10, 10, 5, 20]", "pois.region: must be [x0, y0, x1, y1]"),
    ("[pois]\ncount = 100\nmin_spacing = 20", "pois.min_spacing: is too large"),
    ("[pois]\ntarget = 25", "pois.target: must be \"random\" or a POI's index in [0, 24], "
                            "got 25"),
    ("[pois]\ntarget = 'nearest'", "pois.target: must be \"random\" or a POI's index"),
    ("[pois]\ncount = 3\npoints = [{xy = [1, 2], value = 1}]",
     "pois.count: goes with a random layout"),
    ("[pois]\npoints = [{xy = [1, 2], value = -1}]", "pois.points[0].value"),
    ("[team]\ncount = 0", "team.count: must be an integer in [1, 64], got 0"),
    ("[team]\ncount = 3\nrovers = [{}, {}, {speed = 'fast'}]",
     "team.rovers[2].speed: must be a number in (0, 2], got 'fast'"),
    ("[team]\ncount = 2\nrovers = [{}]", "team.rovers: must be an array of 2 items"),
    ("[team]\ncount = 1\nrovers = [{radius = 2}]", "team.rovers[0].radius: unknown key"),
    ("[team]\nobs_radius = 0", "team.obs_radius: must be a number in (0, 100]"),
    ("[team]\nstart = {centre = [2, 50], radius = 5}", "team.start: the start disc"),
    ("[team]\ncount = 2\nposes = [{xy = [0.1, 5]}, {xy = [5, 5]}]", "team.poses[0].xy[0]"),
    ("[mission]\nduration = 0", "mission.duration: must be an integer in [1, 1000000]"),
    ("[[mission.changes]]\nkind = 'explode'", "mission.changes[0].kind: must be one of"),
    ("[[mission.changes]]\nkind = 'target'\ntrigger = 'later'",
     "mission.changes[0].trigger: must be one of 'first_sight'"),
    ("[[mission.changes]]\nkind = 'values'\npois = [1]\nvalues = [1, 2]",
     "mission.changes[0].values: must be an array of 1 items"),
    ("[[mission.changes]]\nkind = 'values'\npois = [30]\nvalues = [1]",
     "mission.changes[0].pois[0]: must be an integer in [0, 24], got 30"),
    ("[[mission.changes]]\nkind = 'fault'\nrover = 5\ntrigger = 3",
     "mission.changes[0].rover: must be an integer in [0, 4], got 5"),
    ("[[mission.changes]]\nkind = 'fault'\ntorque = 1.0", "mission.changes[0].torque"),
    ("[[mission.changes]]\nkind = 'blocked'\ntrigger = 5", "mission.changes[0]: a blocked"),
    ("[[mission.changes]]\nkind = 'fault'\ntrigger = 5\npois = [1]",
     "mission.changes[0].pois: unknown key"),
    ("[[mission.changes]]\nkind = 'fault'\ntrigger = 50\n[[mission.changes]]\nkind = 'fault'"
     "\ntrigger = 10", "mission.changes[1].trigger: changes run in order"),
    ("[[mission.changes]]\nkind = 'fault'\ntrigger = 50\n[[mission.changes]]\nkind = 'target'",
     "mission.changes[1].trigger: first_sight is for the first change only"),
    ("[introspection]\ndetector = 'oracle'", "introspection.detector: must be one of"),
    ("[introspection]\nwindow = 0", "introspection.window: must be an integer in"),
    ("[introspection]\nlow = 0.5", "introspection.low: must satisfy 0 <= low < high"),
    ("[introspection]\nupdate = 'policy'\n[[mission.changes]]\nkind = 'fault'\ntrigger = 5",
     "introspection.update: 'policy' goes with target changes only"),
    ("[policies]\npreset = 'fast'", "policies.preset: must be one of"),
    ("[policies]\nfolder = ''", "policies.folder: must be a non-empty string"),
    ("arena = 3", "arena: must be a table, got 3"),
]


@pytest.mark.parametrize("text, where", MALFORMED)
def test_a_malformed_file_is_refused_naming_the_key(tmp_path, text, where):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    message = str(exc.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: {where}"), message


def test_not_toml_is_refused(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[arena\nsize = 3")
    with pytest.raises(ScenarioError, match="not a TOML file"):
        load_scenario(path)


def test_cli_check_and_show(tmp_path, capsys):
    assert main(["scenario", "check", str(paper_path())]) == 0
    assert "ok: paper" in capsys.readouterr().out
    out = tmp_path / "layout.png"
    walled = next(p for p in gallery() if p.stem == "walled")
    assert main(["scenario", "show", str(walled), "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv", [
    ["scenario", "check", "BAD"],
    ["scenario", "show", "BAD", "-o", "x.png"],
    ["mission", "--scenario", "BAD", "--policies", "nowhere"],
    ["experiment", "--scenario", "BAD", "--policies", "nowhere", "--out", "OUT"],
])
def test_cli_exit_2_on_a_bad_file(tmp_path, capsys, argv, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "BAD").write_text("[team]\ncount = 3\nrovers = [{}, {}, {speed = 'fast'}]")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert "BAD: team.rovers[2].speed: must be a number in (0, 2], got 'fast'" in err
    assert not (tmp_path / "OUT").exists() and not (tmp_path / "x.png").exists()


def test_terrain_is_refused_on_the_twin(tmp_path):
    from rover_mj.mission.backends import make_backend

    slippery = next(p for p in gallery() if p.stem == "slippery")
    with pytest.raises(ValueError, match="terrain patches are not modelled on the kinematic"):
        make_backend("kinematic", setting=load_scenario(slippery).setting())


def test_a_sweep_takes_scenarios_as_a_parameter():
    from rover_mj.commands.sweep import parse_sets
    from rover_mj.sweep.cells import cell_spec, expand

    walled, fault = (str(next(p for p in gallery() if p.stem == n)) for n in ("walled", "fault"))
    sets = parse_sets([f"scenario={walled},{fault}", "seed=1,2"])
    assert sets["scenario"] == [walled, fault]
    cells = expand({"backend": "kinematic", "teams": 3}, sets)
    specs = [cell_spec(c, "pol", None, None) for c in cells]
    assert [s.scenario.name for s in specs] == ["walled", "walled", "fault", "fault"]
    assert [s.seed for s in specs] == [1, 2, 1, 2]
    assert specs[2].scenario.changes[0].kind == "fault"
    # The scenario's settings stand for the parameters a cell does not name.
    assert specs[0].mission.duration == load_scenario(walled).duration


def test_train_and_experiment_with_a_scenario_from_the_command_line(tmp_path, capsys):
    import json

    sc = tmp_path / "small.toml"
    sc.write_text("""
[arena]
size = 30.0
obstacles = [{ centre = [20.0, 15.0], size = [1.0, 10.0] }]
[pois]
count = 4
[team]
count = 3
start = { centre = [10.0, 15.0], radius = 2.0 }
rovers = [{ speed = 1.5 }, {}, { obs_radius = 6.0 }]
[mission]
duration = 40
[[mission.changes]]
kind = "fault"
trigger = 10
rover = 0
[introspection]
window = 5
[policies]
epochs = 3
pop = 4
""")
    pol = tmp_path / "pol"
    assert main(["train", "--scenario", str(sc), "--out", str(pol), "--json"]) == 0
    trained = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert trained["epochs"] == 3
    config = json.loads((pol / "config.json").read_text())
    domain = config.get("domain") or config["train"]["domain"]
    assert (domain["n_rovers"], domain["n_pois"], domain["size"]) == (3, 4, 30.0)
    out = tmp_path / "exp"
    assert main(["experiment", "--scenario", str(sc), "--policies", str(pol), "--backend",
                 "kinematic", "--teams", "2", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["scenario"] == str(sc)
    assert summary["mission"]["duration"] == 40
    assert summary["mission"]["introspection_config"]["window"] == 5
    # A flag given with a value other than its default wins over the scenario.
    assert main(["mission", "--scenario", str(sc), "--policies", str(pol), "--backend",
                 "kinematic", "--duration", "12", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["change_time"] == 10
    # Policies of another team size are refused, naming the key.
    other = tmp_path / "other.toml"
    other.write_text("[team]\ncount = 4\n")
    assert main(["experiment", "--scenario", str(other), "--policies", str(pol), "--teams",
                 "2", "--out", str(tmp_path / "x")]) == 2
    assert "team.count: the scenario's team has 4 rovers" in capsys.readouterr().err


def test_the_experiment_table_speaks_of_a_change_other_than_the_target(tmp_path, capsys):
    import numpy as np

    from rover_mj.mission.records import load_records

    sc = tmp_path / "values.toml"
    sc.write_text("""
[arena]
size = 30.0
[pois]
count = 4
[team]
count = 3
start = { centre = [15.0, 15.0], radius = 2.0 }
[mission]
duration = 40
[[mission.changes]]
kind = "values"
trigger = 12
pois = [0, 1, 2, 3]
values = [0, 0, 9, 9]
[policies]
epochs = 3
pop = 4
""")
    pol = tmp_path / "pol"
    assert main(["train", "--scenario", str(sc), "--out", str(pol)]) == 0
    out = tmp_path / "exp"
    capsys.readouterr()
    assert main(["experiment", "--scenario", str(sc), "--policies", str(pol), "--backend",
                 "kinematic", "--teams", "3", "--out", str(out), "--save-records"]) == 0
    printed = capsys.readouterr().out.splitlines()
    records = load_records(out / "records.npz")  # with introspection, then without
    with_, without = records[:3], records[3:]
    assert [r.change_time for r in records] == [12] * 6
    share = [np.mean([r.on_objective[-1] for r in arm]) for arm in (with_, without)]
    assert "  first change: values at t = 12 s, in 3 of 3 teams" in printed
    assert (f"  rovers on the new objective at the end: {100 * share[0]:.0f} % with "
            f"introspection, {100 * share[1]:.0f} % without") in printed
    assert not any("target" in line for line in printed), printed  # not what changed
    lines = (out / "teams.md").read_text().splitlines()
    head = [x.strip() for x in lines[0].strip("|").split("|")]
    assert head[:4] == ["team", "members", "change", "change_time"]
    assert not any("target" in x or "reached" in x for x in head)
    at = {k: head.index(k) for k in ("rovers_on_objective_end",
                                     "rovers_on_objective_end_without")}
    for line, a, b in zip(lines[2:], with_, without, strict=True):
        cells = [x.strip() for x in line.strip("|").split("|")]
        assert cells[2:4] == ["values", "12"]
        assert int(cells[at["rovers_on_objective_end"]]) == a.on_objective[-1].sum()
        assert int(cells[at["rovers_on_objective_end_without"]]) == b.on_objective[-1].sum()
