"""APPL .policy files, alpha-vector policies, Bayes beliefs (one and batched), and the
``rover-mj pomdp`` commands."""

import json

import numpy as np
import pytest

from rover_mj import cli
from rover_mj.pomdp import (
    AlphaVectorPolicy,
    Belief,
    PolicyFormatError,
    QueryPolicy,
    read_policy,
    solve,
    write_policy,
    write_pomdp,
)
from rover_mj.pomdp.examples import rock_sample, tiger


def test_write_then_read_policy_gives_the_same_vectors(tmp_path):
    policy = solve(tiger(), precision=1e-2)
    path = tmp_path / "tiger.policy"
    write_policy(policy, path, model_name="tiger.pomdp")
    again = read_policy(path, n_states=2, n_actions=3)
    np.testing.assert_array_equal(again.vectors, policy.vectors)
    np.testing.assert_array_equal(again.actions, policy.actions)
    assert again.lower_bound == policy.lower_bound
    assert again.upper_bound == policy.upper_bound
    assert again.info["converged"] is True and again.info["trials"] == policy.info["trials"]
    text = path.read_text()
    assert '<AlphaVector vectorLength="2" numObsValue="1" numVectors=' in text
    assert f'numVectors="{len(policy)}"' in text


def test_written_vectors_read_back_exactly_across_blocks(tmp_path):
    # Values repeat within and across vectors (as a solver's do) and need all 17 digits;
    # 150 vectors span several of the writer's blocks.
    rng = np.random.default_rng(3)
    pool = rng.normal(size=40) * 1e3 + np.array([0.1 + 0.2, -0.0, 1e-300, 2.5] * 10)
    vectors = pool[rng.integers(0, len(pool), size=(150, 9))]
    policy = AlphaVectorPolicy(vectors, rng.integers(0, 4, size=150))
    path = tmp_path / "p.policy"
    write_policy(policy, path)
    again = read_policy(path, n_states=9)
    np.testing.assert_array_equal(again.vectors, vectors)
    np.testing.assert_array_equal(again.actions, policy.actions)
    line = next(t for t in path.read_text().splitlines() if t.startswith("<Vector"))
    assert line.split(">", 1)[1] == " ".join(repr(float(x)) for x in vectors[0]) + " </Vector>"


APPL_STYLE = """<?xml version="1.0" encoding="ISO-8859-1"?>
<Policy version="0.1" type="value" model="t.pomdp"
 xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
 xsi:noNamespaceSchemaLocation="policyx.xsd">
<AlphaVector vectorLength="3" numObsValue="1" numVectors="2">
<!-- a comment APPL might not write, but XML allows -->
<Vector action="1" obsValue="0">1.5 -2 3e1 </Vector>
<SparseVector action="0" obsValue="0"><Entry>2 4.25</Entry><Entry>0 -1</Entry></SparseVector>
</AlphaVector> </Policy>
"""


def test_reads_dense_and_sparse_vectors_as_appl_writes_them(tmp_path):
    path = tmp_path / "p.policy"
    path.write_text(APPL_STYLE)
    policy = read_policy(path)
    np.testing.assert_array_equal(policy.vectors, [[1.5, -2.0, 30.0], [-1.0, 0.0, 4.25]])
    np.testing.assert_array_equal(policy.actions, [1, 0])
    assert np.isnan(policy.lower_bound) and np.isnan(policy.upper_bound)
    b = np.array([0.0, 0.0, 1.0])
    assert policy.action(b) == 1 and policy.value(b) == 30.0
    b = np.array([0.0, 1.0, 0.0])
    assert policy.action(b) == 0 and policy.value(b) == 0.0


@pytest.mark.parametrize("change, words", [
    (("numVectors=\"2\"", "numVectors=\"3\""), "numVectors=3"),
    (("numObsValue=\"1\"", "numObsValue=\"2\""), "MOMDP"),
    (("1.5 -2 3e1", "1.5 -2"), "3 numbers"),
    (("1.5 -2 3e1", "1.5 x 3"), "3 numbers"),
    (("<Entry>2 4.25</Entry>", "<Entry>7 4.25</Entry>"), "out of range"),
    (("</Policy>", ""), "well-formed"),
    (("action=\"1\"", "action=\"9\""), "action=9"),
])
def test_malformed_policies_raise_policy_format_error(tmp_path, change, words):
    path = tmp_path / "p.policy"
    path.write_text(APPL_STYLE.replace(*change))
    with pytest.raises(PolicyFormatError, match=words):
        read_policy(path, n_actions=2)


def test_policy_rejects_bad_arrays():
    with pytest.raises(ValueError, match="actions must have shape"):
        AlphaVectorPolicy(np.zeros((2, 3)), [0])
    with pytest.raises(ValueError, match="finite"):
        AlphaVectorPolicy([[np.nan, 0.0]], [0])
    with pytest.raises(ValueError, match="belief must have 2 entries"):
        AlphaVectorPolicy([[1.0, 0.0]], [0]).action(np.ones(3) / 3)


def test_belief_update_is_bayes_rule_by_hand():
    model = tiger()
    b = Belief(model)
    assert b.update("listen", "tiger-left") is b
    np.testing.assert_allclose(b.probs, [0.85, 0.15])
    b.update(0, 0)  # the same by indices: 0.85^2 / (0.85^2 + 0.15^2)
    np.testing.assert_allclose(b.probs, [0.7225 / 0.745, 0.0225 / 0.745])
    c = b.copy()
    c.update("open-left", "tiger-right")  # opening resets the tiger; no information
    np.testing.assert_allclose(c.probs, [0.5, 0.5])
    assert b["tiger-left"] == pytest.approx(0.7225 / 0.745)
    np.testing.assert_allclose(b.observation_probabilities("listen").sum(), 1.0)


def test_zero_probability_observation_is_an_error_that_says_so():
    model = rock_sample(n=3, rocks=((1, 1),))
    b = Belief(model)
    with pytest.raises(ValueError, match="probability zero"):
        b.update("north", "good")  # a move only ever observes "bad"
    with pytest.raises(ValueError, match="unknown action"):
        b.update("fly", "bad")
    with pytest.raises(ValueError, match="sum to 1"):
        Belief(model, np.ones(model.n_states))


def test_query_policy_batch_matches_single_beliefs():
    model = rock_sample(n=3, rocks=((1, 1), (2, 0)))
    policy = solve(model, precision=0.1)
    rng = np.random.default_rng(0)
    n = 7
    team = QueryPolicy(model, policy, n=n)
    singles = [Belief(model) for _ in range(n)]
    state = np.flatnonzero(model.start)[rng.integers(0, 4, size=n)]
    for _ in range(6):
        acts = team.act()
        assert acts.shape == (n,) and acts.dtype == np.int64
        for i in range(n):
            assert acts[i] == policy.action(singles[i])
        # Observations the true states can produce: a consistent story for each rover.
        state = np.array([np.flatnonzero(model.transition_row(a, s))[0]
                          for a, s in zip(acts, state, strict=True)])
        obs = np.array([rng.choice(model.n_observations, p=model.Z[a, s])
                        for a, s in zip(acts, state, strict=True)])
        team.update(acts, obs)
        for i in range(n):
            singles[i].update(int(acts[i]), int(obs[i]))
        np.testing.assert_allclose(team.beliefs, [s.probs for s in singles], atol=1e-12)
    team.reset()
    np.testing.assert_array_equal(team.beliefs, np.tile(model.start, (n, 1)))
    with pytest.raises(ValueError, match="probability zero under the belief of rover"):
        team.update(np.zeros(n, dtype=int), np.zeros(n, dtype=int))  # a move sees "good"
    with pytest.raises(ValueError, match="actions must have shape"):
        team.update(np.zeros(3, dtype=int), np.zeros(3, dtype=int))


def test_cli_solve_and_simulate(tmp_path, capsys):
    model_path = tmp_path / "tiger.pomdp"
    write_pomdp(tiger(), model_path)
    out = tmp_path / "out.policy"
    assert cli.main(["pomdp", "solve", str(model_path), "-o", str(out), "--precision",
                     "1e-3", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert {"lower_bound", "upper_bound", "seconds", "vectors"} <= set(result)
    assert result["upper_bound"] - result["lower_bound"] < 1e-3
    assert len(read_policy(out)) == result["vectors"]
    # the resident memory after each part: the peak only grows, the rest is within it
    assert 0 < result["rss_at_start_mb"] <= result["peak_after_read_mb"] \
        <= result["peak_after_solve_mb"] <= result["peak_rss_mb"]
    assert result["rss_with_model_mb"] <= result["peak_after_read_mb"]
    assert 0 < result["file_mapped_mb"] < result["peak_after_solve_mb"]

    assert cli.main(["pomdp", "simulate", str(model_path), str(out), "--runs", "3000",
                     "--steps", "200", "--seed", "5", "--json"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert "mean discounted return" in lines[0] and "95 % interval" in lines[0]
    sim = json.loads(lines[-1])
    assert sim["low"] <= result["upper_bound"] and result["lower_bound"] <= sim["high"]

    assert cli.main(["pomdp", "simulate", str(model_path), str(out), "--runs", "1"]) == 2
    assert "--runs: must be an integer in [2," in capsys.readouterr().err
    bad = tmp_path / "bad.pomdp"
    bad.write_text("discount: 0.9\nstates: 2\n@\n")
    assert cli.main(["pomdp", "solve", str(bad)]) == 2
    assert "bad.pomdp:3:" in capsys.readouterr().err


def test_model_validation_names_the_field():
    from rover_mj.pomdp import POMDP

    m = tiger()
    args = dict(states=m.states, actions=m.actions, observations=m.observations, T=m.T,
                Z=m.Z, R=m.R, discount=m.discount, start=m.start)
    for field, value, words in [
        ("T", m.T[:, :, :1], "T must have shape"),
        ("Z", m.Z * 0.5, "sums to 0.5"),
        ("R", m.R.T, "R must have shape"),
        ("discount", 1.5, "discount must be in"),
        ("start", np.array([0.7, 0.7]), "start must be"),
        ("states", ("a", "a"), "distinct"),
        ("actions", ("listen", "uniform", "x"), "keyword"),
    ]:
        with pytest.raises(ValueError, match=words):
            POMDP(**{**args, field: value})


def test_two_state_solve_never_loads_numba(tmp_path):
    # numba and its LLVM cost half a second and 90 MiB, more than a two-state model's
    # whole solve: `pomdp solve` of Tiger must run without importing it, nor the other
    # commands' packages (training, missions), nor threadpoolctl, nor the toolkit's
    # modules a solve does not use.
    import subprocess
    import sys

    model = tmp_path / "tiger.pomdp"
    heavy = ("numba", "llvmlite", "threadpoolctl", "torch", "mujoco", "rover_mj.learning",
             "rover_mj.mission", "rover_mj.domain", "rover_mj.pomdp.belief",
             "rover_mj.pomdp.expertise", "rover_mj.pomdp.simulate", "rover_mj.pomdp.kernels")
    code = ("import sys; from rover_mj.cli import main; "
            f"main(['pomdp', 'generate', 'tiger', '-o', {str(model)!r}]); "
            "gone = [m for m in sys.modules if m.startswith('rover_mj.pomdp')]; "
            "[sys.modules.pop(m) for m in gone]; "  # generate's examples: not a solve's
            f"main(['pomdp', 'solve', {str(model)!r}]); "
            f"print(sorted(m for m in sys.modules if m.startswith({heavy!r})))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "tiger.policy").exists()
