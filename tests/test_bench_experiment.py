"""rover-mj bench experiment: the physics experiment against its floor and the numpy controller."""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np

from rover_mj.cli import main
from rover_mj.learning import PRESETS, train_into


def test_bench_experiment_times_both_engines_against_the_physics_floor(tmp_path, capsys):
    out = tmp_path / "policies"
    train_into(dataclasses.replace(PRESETS["paper"], epochs=2, pop_size=4), 0, out)
    originals = {name: getattr(mujoco, name) for name in ("mj_step", "mj_step1", "mj_step2")}
    assert main(["bench", "experiment", "--json", "--policies", str(out), "--teams", "2",
                 "--duration", "15", "--workers", "1", "--rounds", "1"]) == 0
    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    # MuJoCo's calls were timed inside one run of the experiment, and are MuJoCo's again.
    assert all(getattr(mujoco, name) is fn for name, fn in originals.items())
    assert 0 < figures["physics_seconds"] < figures["one_process_s"]
    assert figures["floor_s"] == figures["physics_seconds"]  # one worker
    for engine in ("compiled", "numpy"):
        (wall,) = figures["wall_s"][engine]
        assert wall == figures["best_s"][engine] > 0
        assert np.isclose(figures["over_floor"][engine], wall / figures["floor_s"])
    # The two engines and the timed run gave the same missions.
    assert figures["same_team_table"] is True
