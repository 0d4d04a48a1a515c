"""The CLI on bad input: every case exits 2 with one line on stderr, no traceback, and
creates nothing. In-process (cli.main), so the whole table runs in seconds.

``python scripts/reliability.py`` runs the same cases and prints docs/reliability.md's
reliability table.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from rover_mj import cli
from rover_mj.io import file_digest

SMALL = ["--epochs", "3", "--pop", "4", "--rovers", "2", "--pois", "6", "--steps", "10",
         "--hidden", "5"]
HANG_S = 10  # a refusal that takes longer counts as a hang
NUMERIC_BAD = ["-1", "0", "nan", "inf", "1e12", "100000000000000000000000", "x", ""]


def unwritable_dir(tmp: Path) -> Path:
    """A folder nobody here may write in: a read-only one, or a sysfs one for root."""
    if os.geteuid() == 0:
        return Path("/sys/kernel")
    d = tmp / "readonly"
    d.mkdir()
    d.chmod(0o500)
    return d


@pytest.fixture(scope="module")
def paths(tmp_path_factory):
    return make_inputs(tmp_path_factory.mktemp("bad_input"))


def make_inputs(root: Path) -> dict:
    """Writes the good and bad inputs the cases refer to into ``root``; returns their
    paths by the names the cases use."""
    run = root / "run"
    assert cli.main(["train", "--out", str(run), *SMALL]) == 0
    other = root / "other"
    assert cli.main(["train", "--out", str(other), *SMALL, "--seed", "1"]) == 0

    def variant(name, edit_config=None, edit_record=None, files=None):
        d = root / name
        shutil.copytree(run, d)
        for fname, data in (files or {}).items():
            (d / fname).write_bytes(data(d / fname))
        rec = json.loads((d / "config.json").read_text())
        if edit_record is not None:
            with np.load(d / "final_epoch_performance.npz") as z:
                arrays = {k: z[k] for k in z.files}
            edit_record(arrays)
            np.savez(d / "final_epoch_performance.npz", **arrays)
            rec["files"]["final_epoch_performance.npz"] = file_digest(
                d / "final_epoch_performance.npz")
        if edit_config is not None:
            edit_config(rec)
        (d / "config.json").write_text(json.dumps(rec))
        return d

    def set_nan(a):
        a["stepwise_g"][0, 3] = np.nan

    def set_negative(a):
        a["stepwise_g"][1, 2] = -1.0

    corrupt = {
        "truncated_npz": variant("truncated_npz", files={
            "populations.npz": lambda p: p.read_bytes()[:100]}),
        "foreign_npz": variant("foreign_npz", files={
            "populations.npz": lambda p: (other / "populations.npz").read_bytes()}),
        "string_number": variant("string_number", lambda r: r["train"]["domain"].update(
            size="big")),
        "six_rovers": variant("six_rovers", lambda r: r.update(n_rovers=6)),
        "no_final_epoch": variant("no_final_epoch", lambda r: r.pop("final_epoch")),
        "final_epoch_text": variant("final_epoch_text", lambda r: r["final_epoch"].update(
            steps="ten")),
        "value_high_inf": variant("value_high_inf", lambda r: r["train"]["domain"].update(
            value_high=float("inf"))),
        "no_digests": variant("no_digests", lambda r: r.pop("files")),
        "train_not_dict": variant("train_not_dict", lambda r: r.update(train=5)),
        "nan_record": variant("nan_record", edit_record=set_nan),
        "negative_record": variant("negative_record", edit_record=set_negative),
    }
    (root / "truncated_json").mkdir()
    (root / "truncated_json" / "config.json").write_text('{"format": "rover')
    corrupt["truncated_json"] = root / "truncated_json"
    corrupt["no_config"] = root / "no_config"
    shutil.copytree(run, corrupt["no_config"])
    (corrupt["no_config"] / "config.json").unlink()

    from rover_mj.pomdp import solve, write_policy
    from rover_mj.pomdp.cassandra import write_pomdp
    from rover_mj.pomdp.examples import tiger

    model = root / "tiger.pomdp"
    write_pomdp(tiger(), model)
    policy = root / "tiger.policy"
    write_policy(solve(tiger(), precision=1e-2), policy)
    text = model.read_text()
    bad_models = {
        "garbage": "discount: 0.9\nstates: 2\n@\n",
        "huge_reward": text + "R: * : * : * : * 1e308\n",
        "discount_one": text.replace("discount: 0.95", "discount: 1.0"),
        "empty": "",
    }
    for name, body in bad_models.items():
        (root / f"{name}.pomdp").write_text(body)
    (root / "binary.pomdp").write_bytes(b"\xff\xfe\x00\x01" * 10)
    (root / "truncated.policy").write_text(policy.read_text()[:80])
    (root / "model_named.policy").write_text(text)
    (root / "file.txt").write_text("a file\n")
    (root / "folder").mkdir()
    return {"root": root, "run": run, "model": model, "policy": policy,
            "file": root / "file.txt", "dir": root / "folder",
            "new": root / "new_out", "ro": unwritable_dir(root), **corrupt}


def fill(args, p):
    return [a.format(**{k: str(v) for k, v in p.items()}) for a in args]


def cases():
    c = []

    def add(cmd, *bad):
        for b in bad:
            c.append(cmd + b)

    # train: every numeric flag, then the output folder.
    base = ["train", "--out", "{new}", *SMALL]
    for flag in ("--epochs", "--pop", "--rovers", "--pois", "--steps", "--hidden"):
        add(base, *[[flag, v] for v in NUMERIC_BAD + ["2.5"]])
    add(base, *[["--seed", v] for v in ("-1", "nan", "x", "1e3", str(2**64))])
    add(base, *[["--sigma", v] for v in ("-1", "nan", "inf", "1e308", "x")])
    add(base, ["--fitness", "best"], ["--selection", "none"], ["--bogus"])
    add(["train", *SMALL], [])  # no --out
    for out in ("", "{file}", "{file}/sub", "{ro}/sub", "{run}", "{dir}/../file.txt"):
        c.append(["train", "--out", out, *SMALL])
    c.append(["train", "--out", "{new}", "--pop", "10000", "--steps", "100000"])

    # mission: numeric flags, the policies folder (missing, wrong kind, corrupted), --render.
    base = ["mission", "--policies", "{run}", "--backend", "kinematic", "--duration", "5"]
    add(base, *[["--duration", v] for v in NUMERIC_BAD])
    add(base, *[["--window", v] for v in ("-1", "0", "nan", "x", "100000000000")])
    add(base, *[["--low", v] for v in ("nan", "inf", "-inf", "x", "1e300")])
    add(base, *[["--high", v] for v in ("nan", "inf", "x")])
    add(base, *[["--latency", v] for v in ("-1", "nan", "x", "100000000000")])
    add(base, *[["--team", v] for v in ("-1", "4", "x", "1e3")])
    add(base, *[["--seed", v] for v in ("-1", "x")])
    add(base, ["--low", "0.5", "--high", "0.1"], ["--backend", "warp"],
        ["--signal", "x"], ["--team-rule", "x"])
    add(base, ["--render", "{dir}"], ["--render", "{ro}/m.mp4"],
        ["--render", "{file}/m.mp4"], ["--render", ""])
    corrupted = ("truncated_npz", "foreign_npz", "string_number", "six_rovers",
                 "no_final_epoch", "final_epoch_text", "value_high_inf", "no_digests",
                 "train_not_dict", "truncated_json", "no_config")
    for where in ("", "{root}/missing", "{file}", *[f"{{{k}}}" for k in corrupted]):
        c.append(["mission", "--policies", where, "--backend", "kinematic", "--duration", "5"])

    # experiment
    base = ["experiment", "--policies", "{run}", "--out", "{new}", "--backend", "kinematic",
            "--duration", "5"]
    add(base, *[["--teams", v] for v in ("-1", "0", "5", "nan", "x", "1e12")])
    add(base, *[["--workers", v] for v in ("-1", "0", "nan", "x", "100000")])
    add(base, *[["--duration", v] for v in ("0", "100000000000", "inf")])
    for out in ("", "{file}", "{file}/sub", "{ro}/sub", "{run}"):
        c.append(["experiment", "--policies", "{run}", "--out", out, "--backend",
                  "kinematic", "--duration", "5"])
    for where in ("{root}/missing", "{foreign_npz}", "{six_rovers}", "{no_config}"):
        c.append(["experiment", "--policies", where, "--out", "{new}", "--backend",
                  "kinematic", "--duration", "5"])

    # thresholds
    base = ["thresholds", "--policies", "{run}"]
    add(base, *[["--window", v] for v in ("-1", "0", "100000", "x", "nan")])
    add(base, *[["--low-quantile", v] for v in ("-1", "nan", "2", "x")])
    add(base, *[["--high-quantile", v] for v in ("nan", "inf", "0")])
    for where in ("", "{root}/missing", "{file}", "{nan_record}", "{negative_record}",
                  "{no_final_epoch}", "{final_epoch_text}", "{truncated_json}"):
        c.append(["thresholds", "--policies", where])

    # pomdp solve
    base = ["pomdp", "solve", "{model}", "-o", "{root}/out.policy"]
    add(base, *[["--precision", v] for v in ("-1", "0", "nan", "inf", "1e-300", "x", "1e300")])
    add(base, *[["--timeout", v] for v in ("-1", "0", "nan", "inf", "x", "1e12")])
    for model in ("{root}/missing.pomdp", "{dir}", "", "{root}/garbage.pomdp",
                  "{root}/huge_reward.pomdp", "{root}/discount_one.pomdp",
                  "{root}/empty.pomdp", "{root}/binary.pomdp"):
        c.append(["pomdp", "solve", model, "-o", "{root}/out.policy"])
    for out in ("{dir}", "{model}", "{ro}/x.policy", "{file}/x.policy", ""):
        c.append(["pomdp", "solve", "{model}", "-o", out])
    c.append(["pomdp", "solve", "{root}/model_named.policy"])  # would write over itself
    c.append(["pomdp", "solve", "{model}", "--precision", "1e-11"])  # below the model's floor

    # pomdp simulate
    base = ["pomdp", "simulate", "{model}", "{policy}"]
    add(base, *[["--runs", v] for v in ("-1", "0", "1", "nan", "100000000000", "x")])
    add(base, *[["--steps", v] for v in ("-1", "0", "nan", "100000000000", "x")])
    add(base, ["--seed", "-1"], ["--runs", "1000000", "--steps", "1000"])
    for m, p in (("{model}", "{dir}"), ("{dir}", "{policy}"), ("{model}", "{root}/none"),
                 ("{model}", "{root}/truncated.policy"), ("{model}", "{model}"),
                 ("{root}/garbage.pomdp", "{policy}")):
        c.append(["pomdp", "simulate", m, p])

    # bench
    for target, flags in {
        "domain": ("--seconds", "--teams", "--seed"),
        "envs": ("--seconds", "--num-envs", "--seed"),
        "train": ("--seconds", "--epochs", "--baseline-epochs", "--hidden", "--seed"),
        "physics": ("--timestep", "--control-rate", "--min-seconds", "--tracking-steps",
                    "--rovers", "--seed"),
        "pomdp": ("--precision", "--repeat", "--timeout"),
        "render": ("--width", "--height", "--frames", "--rounds", "--seed"),
        "homing": ("--trials", "--steps", "--seed"),
    }.items():
        for flag in flags:
            for v in ("nan", "-1", "x"):
                c.append(["bench", target, flag, v])
        c.append(["bench", target, flags[0], "inf"])
    for d in ("nan", "-1", "x", "1,inf"):
        c.append(["bench", "homing", "--policies", "{run}", "--distances", d])
    c.append(["bench", "homing", "--policies", "{foreign_npz}"])
    # train's preset options
    base = ["train", "--out", "{new}", *SMALL]
    add(base, *[["--homing-steps", v] for v in ("-1", "nan", "x")])
    add(base, *[["--homing-worlds", v] for v in ("0", "nan", "x")])
    add(base, *[["--homing-weight", v] for v in ("-1", "nan", "inf", "x")])
    add(base, *[["--world-pois", v] for v in ("0", "x", "5,-1", "")], ["--preset", "x"],
        ["--input-transform", "x"])
    # the operator's update
    base = ["mission", "--policies", "{run}", "--backend", "kinematic", "--duration", "5"]
    add(base, ["--update", "policy"], ["--update-policies", "{run}"],
        ["--update", "policy", "--update-policies", "{root}/missing"],
        ["--update", "policy", "--update-policies", "{foreign_npz}"], ["--update", "x"])
    # the parser itself
    c += [["frobnicate"], [], ["pomdp"], ["bench"], ["bench", "quantum"]]
    return c


CASES = cases()


def snapshot(root: Path) -> dict:
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            out[os.path.join(dirpath, d)] = None
        for f in filenames:
            p = os.path.join(dirpath, f)
            st = os.stat(p)
            out[p] = (st.st_size, st.st_mtime_ns)
    return out


def test_the_table_is_large_and_covers_every_command():
    assert len(CASES) >= 100
    assert {c[0] for c in CASES if c} >= {"train", "mission", "experiment", "thresholds",
                                          "pomdp", "bench"}


@pytest.mark.parametrize("args", CASES, ids=[" ".join(c)[:80] for c in CASES])
def test_bad_input_is_refused_in_one_line(args, paths, capsys, monkeypatch):
    monkeypatch.chdir(paths["root"])  # a relative or empty path must not land elsewhere
    before = snapshot(paths["root"])
    argv = fill(args, paths)
    t0 = time.perf_counter()
    code = cli.main(argv)
    seconds = time.perf_counter() - t0
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert code == 2, f"exit {code}; stderr {err!r}; stdout {out[-300:]!r}"
    assert len(lines) == 1 and lines[0].startswith("rover-mj"), err
    assert "Traceback" not in err and "Traceback" not in out
    assert snapshot(paths["root"]) == before, "the refused command created or changed files"
    assert seconds < HANG_S, f"took {seconds:.1f} s to refuse"


# ---------------------------------------------------------------------------- single fixes
def test_json_output_is_strict_json():
    from rover_mj.io import to_json

    text = to_json({"x": float("nan"), "y": np.float32(1.5), "z": [np.inf, 2], "p": Path("a")})

    def refuse(name):
        raise AssertionError(f"{name} is not JSON")

    assert json.loads(text, parse_constant=refuse) == {"x": None, "y": 1.5, "z": [None, 2],
                                                       "p": "a"}


def test_results_are_readable_by_others(tmp_path):
    from rover_mj.io import write_text

    write_text(tmp_path / "a.txt", "x")
    umask = os.umask(0)
    os.umask(umask)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o666 & ~umask


def test_outputs_record_what_made_them(tmp_path, capsys):
    import mujoco

    import rover_mj
    from rover_mj.commands.experiment import load_summary

    run = tmp_path / "run"
    argv = ["train", "--out", str(run), *SMALL, "--seed", "5"]
    assert cli.main(argv) == 0
    config = json.loads((run / "config.json").read_text())
    want = {"command_line": ["rover-mj", *argv], "rover_mj_version": rover_mj.__version__,
            "mujoco_version": mujoco.__version__}
    assert want.items() <= config["provenance"].items() and config["seed"] == 5
    # The record names the file written in this run by its digest (integrity, not floats).
    digest = file_digest(run / "populations.npz")
    assert config["files"]["populations.npz"] == digest

    argv = ["experiment", "--policies", str(run), "--out", str(tmp_path / "exp"), "--teams",
            "2", "--duration", "10", "--backend", "kinematic", "--workers", "1", "--seed", "9"]
    assert cli.main(argv) == 0
    summary = load_summary(tmp_path / "exp")
    assert summary["seed"] == 9 and summary["policies_digest"] == digest
    assert summary["provenance"]["command_line"] == ["rover-mj", *argv]
    assert summary["provenance"]["mujoco_version"] == mujoco.__version__
    assert summary["mission"]["duration"] == 10
    # Change a table after the fact: the folder no longer loads as complete.
    (tmp_path / "exp" / "teams.csv").write_text("team\n")
    with pytest.raises(ValueError, match="teams.csv"):
        load_summary(tmp_path / "exp")


def test_oversized_pomdp_is_refused_before_parsing(monkeypatch):
    from rover_mj.pomdp import PomdpFormatError, format_pomdp
    from rover_mj.pomdp.cassandra import parser, tokens
    from rover_mj.pomdp.examples import tiger

    text = format_pomdp(tiger())
    toks = tokens.tokenize(text)
    assert tokens.count_numbers(text) == int((toks.kind == tokens.NUM).sum())
    monkeypatch.setattr(parser, "MAX_CELLS", 10)
    with pytest.raises(PomdpFormatError, match="more than the 10 this reader accepts"):
        parser.parse_pomdp(text)


def test_the_solver_stops_at_its_timeout_near_discount_one():
    import re

    from rover_mj.pomdp import EXPERTISE_MODEL, parse_pomdp, solve

    text = re.sub(r"discount:\s*\S+", "discount: 0.9999999", EXPERTISE_MODEL.read_text())
    t0 = time.perf_counter()
    policy = solve(parse_pomdp(text), timeout=1.0)
    assert time.perf_counter() - t0 < 2.5
    assert not policy.info["converged"] and policy.lower_bound <= policy.upper_bound


def test_pomdp_solve_has_a_default_time_limit():
    from rover_mj.commands.pomdp import DEFAULT_TIMEOUT

    args = cli.build_parser().parse_args(["pomdp", "solve", "m.pomdp"])
    assert args.timeout == DEFAULT_TIMEOUT and 0 < DEFAULT_TIMEOUT <= 3600


def test_huge_actions_move_a_unit_step_and_non_real_actions_are_refused():
    import gymnasium as gym

    import rover_mj.envs  # noqa: F401  (registers the env)
    from rover_mj.domain import clip_displacements

    a = np.array([[3e200, 4e200], [-1.7e308, 1.7e308], [0.3, 0.4], [3.0, 4.0]])
    np.testing.assert_allclose(clip_displacements(a), [[0.6, 0.8], [-0.5**0.5, 0.5**0.5],
                                                       [0.3, 0.4], [0.6, 0.8]])
    env = gym.make("rover_mj/RoverExploration-v0", backend="kinematic", n_rovers=2, n_pois=4)
    env.reset(seed=0)
    for bad in (np.ones((2, 2), dtype=complex), np.ones((2, 2), dtype=bool),
                [["a", "b"], ["c", "d"]]):
        with pytest.raises(ValueError, match="real numbers"):
            env.step(bad)
    env.close()


MESSAGES = [  # (argv, what the message says): each names what is wrong
    (["train", "--out", "{new}", *SMALL, "--seed", "-1"], "argument --seed: must be"),
    (["train", "--out", "{new}", *SMALL, "--pop", str(2**70)], "argument --pop: must be"),
    (["thresholds", "--policies", "{run}", "--window", "100000"], "--window must be less"),
    (["train", "--out", "{file}/sub", *SMALL], "file.txt is a file"),
    (["mission", "--policies", "{six_rovers}"], "config.json: n_rovers is 6"),
    (["mission", "--policies", "{no_final_epoch}"], "config.json: 'final_epoch' must"),
    (["train", "--out", "", *SMALL], "--out is empty"),
    (["mission", "--policies", "{value_high_inf}"], "value_high must be a finite number"),
    (["mission", "--policies", "{string_number}"], "size must be a finite number"),
    (["experiment", "--policies", "{run}", "--out", "{new}", "--workers", "-1"],
     "argument --workers: must be"),
    (["pomdp", "solve", "{model}", "-o", "{model}"], "is the model itself"),
    (["mission", "--policies", "{foreign_npz}"], "populations.npz: its digest is not"),
]


@pytest.mark.parametrize(("args", "words"), MESSAGES, ids=[w for _, w in MESSAGES])
def test_messages_name_what_is_wrong(args, words, paths, capsys):
    assert cli.main(fill(args, paths)) == 2
    assert words in capsys.readouterr().err


def test_ctrl_c_during_the_first_imports_is_one_line():
    import subprocess
    import sys

    code = ("import sys; sys.argv[0] = '/usr/bin/rover-mj'; import rover_mj; "
            "raise KeyboardInterrupt")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ, PYTHONPATH=str(Path(__file__)
                                                                          .parents[1])))
    assert proc.stderr.strip() == "rover-mj: interrupted"
