"""rover-mj view: a clear error without a display; under Xvfb (where installed) it plays.
rover-mj mission --render with each camera."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from rover_mj.cli import main
from rover_mj.commands.view import events

TINY = ["--epochs", "2", "--pop", "3", "--rovers", "2", "--pois", "6", "--steps", "10",
        "--hidden", "4"]


def test_without_a_display_it_says_so_in_one_line(monkeypatch, capsys, tmp_path):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", "--policies", str(tmp_path), "--team", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no display" in err[0] and "xvfb-run" in err[0]


def test_bad_speed_is_refused(capsys, tmp_path):
    assert main(["view", "--policies", str(tmp_path), "--speed", "0"]) == 2
    assert "--speed" in capsys.readouterr().err


def test_events_in_order_of_time():
    from test_render import make_record

    rec = make_record(np.zeros((40, 2, 2)) + 30.0, 0.0, requests=[12, 30], update_time=13,
                      change_time=9)
    assert events(rec) == [(9, "the target is first observed"), (12, "the team asks for help"),
                           (13, "the operator's update arrives"), (30, "the team asks for help")]


@pytest.fixture(scope="module")
def tiny_policies(tmp_path_factory):
    out = tmp_path_factory.mktemp("view") / "pol"
    assert main(["train", "--out", str(out), *TINY]) == 0
    return out


def test_mission_renders_with_the_chase_camera(tiny_policies, tmp_path, capsys):
    from rover_mj.render import probe_video

    path = tmp_path / "m.mp4"
    assert main(["mission", "--policies", str(tiny_policies), "--team", "1", "--duration",
                 "4", "--render", str(path), "--camera", "chase", "--rover", "1"]) == 0
    assert "(chase camera)" in capsys.readouterr().out
    assert probe_video(path)["frames"] == 8 + 1 + 64  # every 0.5 s, the end, 2 s held
    assert main(["mission", "--policies", str(tiny_policies), "--render", str(path),
                 "--camera", "chase", "--rover", "2"]) == 2  # a 2-rover team
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rover must be in [0, 1]" in err[0]


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run is not installed")
def test_plays_a_mission_under_xvfb(tiny_policies):
    out = tiny_policies
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run(
        ["xvfb-run", "-a", sys.executable, "-m", "rover_mj.cli", "view", "--policies",
         str(out), "--team", "1", "--duration", "30", "--speed", "300", "--exit-at-end",
         "--rover", "1", "--json"], capture_output=True, text=True, env=env, timeout=120,
        check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["duration"] == 30 and result["played_to"] == 30.0
    assert "t =   30 s: the mission ends" in proc.stdout
