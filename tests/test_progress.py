"""rover_mj.progress: lines in a log, nothing for short stages, the switch."""

from __future__ import annotations

import io
import re

from rover_mj.progress import Progress, format_seconds


def test_lines_in_a_log_say_done_total_elapsed_and_the_rest():
    out = io.StringIO()
    with Progress(4, "train", "epochs", stream=out, every=0.0, quiet=0.0) as bar:
        for k in range(4):
            bar.update(1, f"best G {k}.0")
    lines = out.getvalue().splitlines()
    assert len(lines) == 4  # one per update; the last is the end: not written again
    # No estimate until the rate is known: the first unit holds the one-off work.
    assert re.fullmatch(r"train: 1/4 epochs, \d+ s \(best G 0\.0\)", lines[0])
    assert re.fullmatch(r"train: 2/4 epochs, \d+ s, about \d+ s left \(best G 1\.0\)",
                        lines[1])
    assert re.fullmatch(r"train: 4/4 epochs, \d+ s \(best G 3\.0\)", lines[-1])


def test_the_estimate_leaves_out_the_first_unit(monkeypatch):
    """A first epoch of 600 s (compiling) and then 2 s each: the rest is 2 s an epoch."""
    import rover_mj.progress as progress

    clock = [1000.0]
    monkeypatch.setattr(progress.time, "perf_counter", lambda: clock[0])
    monkeypatch.setenv("ROVER_MJ_PROGRESS", "lines")
    out = io.StringIO()
    bar = Progress(1000, "train", "epochs", stream=out, every=0.0, quiet=0.0)
    clock[0] += 600
    bar.update()
    assert bar.remaining() is None
    for _ in range(9):
        clock[0] += 2
        bar.update()
    assert bar.remaining() == 2 * 990  # (18 s / 9 epochs) x 990 epochs
    lines = out.getvalue().splitlines()
    assert lines[0] == "train: 1/1000 epochs, 10 min 00 s"
    assert lines[-1] == "train: 10/1000 epochs, 10 min 18 s, about 33 min 00 s left"
    bar.every = 60.0
    clock[0] += 1
    bar.update()  # no line: within a minute of the last
    bar.close()  # stopped part-way: the count as it stands, once
    assert out.getvalue().splitlines()[len(lines):] == [
        "train: 11/1000 epochs, 10 min 19 s, about 31 min 19 s left"]  # 19 s / 10 x 989


def test_a_short_stage_prints_nothing_and_the_switch_turns_it_off(monkeypatch):
    out = io.StringIO()
    with Progress(100, "video", "frames", stream=out, every=5.0) as bar:
        bar.update(100)
    assert out.getvalue() == ""
    monkeypatch.setenv("ROVER_MJ_PROGRESS", "0")
    with Progress(3, "video", "frames", stream=out, every=0.0, quiet=0.0) as bar:
        bar.update(3)
    assert out.getvalue() == "" and bar.done == 3


def test_format_seconds():
    assert [format_seconds(x) for x in (0.4, 42, 119.6, 200, 7199, 33800)] == [
        "0 s", "42 s", "2 min 00 s", "3 min 20 s", "119 min 59 s", "9 h 23 min"]
