"""rover-mj train and rover-mj bench train, through the CLI's main()."""

from __future__ import annotations

import json

import numpy as np

import rover_mj.learning as learning
from rover_mj.cli import main
from rover_mj.learning import load_populations

SMALL = ["--epochs", "3", "--pop", "4", "--rovers", "2", "--pois", "6", "--steps", "10",
         "--hidden", "5"]


def test_train_writes_the_run_and_refuses_a_second(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *SMALL, "--seed", "4", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert figures["files"] == sorted(learning.FILES)
    pops = load_populations(out)
    assert (pops.n_rovers, pops.pop_size, pops.hidden) == (2, 4, 5)
    cfg = pops.train_config()
    assert (cfg.epochs, cfg.steps, cfg.domain.n_pois, cfg.fitness) == (3, 10, 6, "difference")
    assert cfg.new_world_per_epoch and pops.config["seed"] == 4
    assert figures["final_best_g"] == pops.config["summary"]["final_best_g"]

    assert main(["train", "--out", str(out), *SMALL]) == 2
    assert "not empty" in capsys.readouterr().err
    assert main(["train", "--out", str(out), *SMALL, "--seed", "5", "--fixed-world",
                 "--fitness", "global", "--overwrite"]) == 0
    again = load_populations(out)
    assert not again.train_config().new_world_per_epoch
    assert again.train_config().fitness == "global"
    assert not np.array_equal(again.genomes, pops.genomes)


def test_train_rejects_bad_options(tmp_path, capsys):
    assert main(["train", "--out", str(tmp_path / "a"), "--pop", "0"]) == 2
    assert "--pop: must be an integer in [1," in capsys.readouterr().err
    assert main(["train", "--out", str(tmp_path / "b"), "--sigma", "-1"]) == 2
    assert "--sigma: must be a finite number in [0," in capsys.readouterr().err


def test_ctrl_c_during_training_writes_nothing(tmp_path, monkeypatch, capsys):
    real = learning.train

    def interrupted(config, seed, *, progress=None):
        def stop(epoch, best, mean):
            if epoch == 1:
                raise KeyboardInterrupt
        return real(config, seed, progress=stop)

    monkeypatch.setattr(learning.storage, "train", interrupted)  # what train_into calls
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), *SMALL]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists() or not list(out.iterdir())


def test_bench_train_runs_and_agrees_with_the_loop(capsys):
    assert main(["bench", "train", "--epochs", "2", "--numpy-epochs", "2",
                 "--baseline-epochs", "1", "--seconds", "0.01", "--hidden", "4",
                 "--world-epochs", "1", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert figures["speedup_vs_loop"] > 1
    world = figures["world"]  # the gallery's walled world against the open one
    assert world["obstacles"] == 6 and world["sensor_range"] == 10.0
    assert world["world_epoch_ms"] > 0 and world["open_epoch_ms"] > 0
    assert figures["compiled_vs_numpy"] > 1
    assert "episodes (one kernel call)" in figures["compiled_breakdown_ms"]
    # Torch and numpy round tanh differently in the last bit; a 100-step episode can grow
    # that, but not to anything visible.
    assert figures["baseline_max_abs_dg"] < 1e-6
    assert figures["baseline_max_abs_dd"] < 1e-6
    assert "state (quadrant_state_unchecked)" in figures["breakdown_ms"]
