"""A scenario's mission.coupling: validated with its key path, carried to the training's
domain, the mission's configuration and the step's coupled G-hat (by hand)."""

from __future__ import annotations

import numpy as np
import pytest

from rover_mj.mission import Teams
from rover_mj.scenario import ScenarioError, load_scenario
from rover_mj.scenario.merge import experiment_spec

# Two POIs at fixed places; three rovers placed by hand; the target is POI 0 (value 6).
SCENARIO = """
[arena]
size = 40.0
[pois]
points = [{{ xy = [10.0, 10.0], value = 6.0 }}, {{ xy = [30.0, 30.0], value = 2.0 }}]
target = 0
[team]
count = 3
poses = [{{ xy = [20.0, 20.0], heading = 0.0 }}, {{ xy = [21.0, 20.0], heading = 0.0 }},
         {{ xy = [22.0, 20.0], heading = 0.0 }}]
[mission]
{coupling}
"""


def write(tmp_path, coupling: str):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(coupling=coupling))
    return path


@pytest.mark.parametrize("line", ["coupling = 0", "coupling = 4", "coupling = 1.5",
                                  'coupling = "two"'])
def test_a_coupling_outside_one_to_the_team_is_refused_with_its_key(tmp_path, line):
    path = write(tmp_path, line)
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert str(e.value).startswith(f"{path}: mission.coupling: ")
    assert "\n" not in str(e.value)


def test_coupling_reaches_the_domain_the_mission_and_the_step(tmp_path):
    path = write(tmp_path, "coupling = 2")
    scenario = load_scenario(path)
    assert scenario.coupling == 2 and scenario.domain().coupling == 2
    spec = experiment_spec({"scenario": str(path)}, policies="unused")
    assert spec.mission.coupling == 2
    assert load_scenario(write(tmp_path, "")).domain().coupling == 1  # the default

    world = scenario.world(np.random.default_rng(0))
    teams = Teams.from_worlds([world], 4.0, 1.0, "numpy", scenario.setting(),
                              coupling=scenario.coupling)
    target, other = world.poi_xy
    # Rovers 2 m and 3 m from the target, the third far: 6 / mean(2, 3) = 2.4.
    at = np.array([[target + [2.0, 0.0], target + [0.0, 3.0], other + [10.0, 0.0]]])
    g, g_hat = teams.evaluate(np.linalg.norm(at[:, :, None] - world.poi_xy, axis=-1))
    assert g_hat[0] == pytest.approx(6.0 / 2.5) and g[0] == pytest.approx(6.0 / 2.5)
    # One rover in range is not enough at coupling 2 (it would be 6 / 2 at coupling 1).
    at[0, 1] = target + [0.0, 5.0]
    d = np.linalg.norm(at[:, :, None] - world.poi_xy, axis=-1)
    assert teams.evaluate(d)[1][0] == 0.0
    alone = Teams.from_worlds([world], 4.0, 1.0, "numpy", scenario.setting(), coupling=1)
    assert alone.evaluate(d)[1][0] == pytest.approx(3.0)


def test_one_coupling_range_for_train_the_envs_and_the_scenario(tmp_path, capsys):
    import gymnasium as gym

    import rover_mj.envs  # noqa: F401
    from rover_mj.cli import main
    from rover_mj.domain import DomainConfig

    with pytest.raises(ValueError, match=r"coupling must be an int in \[1, n_rovers = 5\]"):
        DomainConfig(coupling=6)
    assert DomainConfig(coupling=5).coupling == 5
    with pytest.raises(ValueError, match=r"coupling must be an int in \[1, n_rovers = 3\]"):
        gym.make("rover_mj/RoverExploration-v0", n_rovers=3, coupling=4)
    out = tmp_path / "train"
    for argv, team in ((["--coupling", "6"], "5 rovers (--rovers)"),
                       (["--coupling", "3", "--rovers", "2"], "2 rovers (--rovers)"),
                       (["--coupling", "4", "--scenario", str(write(tmp_path, "coupling = 1"))],
                        "3 rovers (the scenario's team.count)")):
        assert main(["train", *argv, "--epochs", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.endswith(f"--coupling: must be at most the team's {team}: a POI needs that "
                            f"many rovers at once, got {argv[1]}"), err
        assert not out.exists()
    with pytest.raises(ScenarioError, match=r"mission.coupling: must be an integer in \[1, 3\]"):
        load_scenario(write(tmp_path, "coupling = 4"))


def test_the_missions_g_hat_is_coupled_by_hand(tmp_path):
    import dataclasses

    from rover_mj.mission import MissionConfig, make_backend, run_missions
    from rover_mj.mission.records import load_records, save_records

    scenario = load_scenario(write(tmp_path, "coupling = 2"))
    world = scenario.world(np.random.default_rng(0))
    config = dataclasses.replace(MissionConfig(duration=2, coupling=2), introspection=False)
    (rec,) = run_missions(make_backend("kinematic"), [world], lambda s: np.zeros(s.shape[:2]
                                                                                  + (2,)),
                          config, setting=scenario.setting())
    assert rec.coupling == 2
    # The target (value 6) at 5, 5, 5 m; then 2, 3, 9 m; then 1, 4.5, 0.5 m (radius 4).
    d = np.array([[5.0, 5.0, 5.0], [2.0, 3.0, 9.0], [1.0, 4.5, 0.5]])
    by_k = {1: 6 / 0.5, 2: 6 / 0.75, 3: 0.0}  # the best step of the k nearest, all in range
    for k, want in by_k.items():
        r = dataclasses.replace(rec, target_distance=d, coupling=k)
        assert r.g_hat == pytest.approx(want) and r.summary()["g_hat"] == r.g_hat
    save_records(tmp_path / "r.npz", [rec])
    assert load_records(tmp_path / "r.npz")[0].coupling == 2


def test_mission_and_experiment_print_the_coupled_g_hat(tmp_path, capsys):
    import json

    from rover_mj.cli import main

    path = write(tmp_path, "coupling = 2\nduration = 60")
    pol = tmp_path / "pol"
    assert main(["train", "--scenario", str(path), "--epochs", "2", "--pop", "4",
                 "--out", str(pol)]) == 0
    capsys.readouterr()
    assert main(["mission", "--scenario", str(path), "--policies", str(pol), "--backend",
                 "kinematic", "--json"]) == 0
    out = capsys.readouterr().out.splitlines()
    summary = json.loads(out[-1])
    assert f"  G-hat (eq. 5, coupling 2): {summary['g_hat']:.3f}" in out
    assert main(["experiment", "--scenario", str(path), "--policies", str(pol), "--backend",
                 "kinematic", "--teams", "2", "--out", str(tmp_path / "e"), "--json"]) == 0
    out = capsys.readouterr().out.splitlines()
    s = json.loads(out[-1])
    assert s["coupling"] == 2
    assert (f"  G-hat (eq. 5, coupling 2), team mean: {s['mean_g_hat']:.3f} with "
            f"introspection, {s['mean_g_hat_without']:.3f} without") in out
