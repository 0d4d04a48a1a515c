"""Cassandra .pomdp reading and writing: every form of the format, errors with line numbers,
round trips, and a fuzz of the reader that must raise nothing but PomdpFormatError."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rover_mj.pomdp import (
    POMDP,
    PomdpFormatError,
    format_pomdp,
    load_expertise,
    parse_pomdp,
    read_pomdp,
    write_pomdp,
)
from rover_mj.pomdp.examples import rock_sample, tiger

DATA = Path(__file__).parent / "data" / "pomdp"


def assert_same_model(a: POMDP, b: POMDP) -> None:
    assert a.states == b.states and a.actions == b.actions
    assert a.observations == b.observations
    np.testing.assert_array_equal(a.dense_T(), b.dense_T())
    np.testing.assert_array_equal(a.Z, b.Z)
    np.testing.assert_array_equal(a.R, b.R)
    np.testing.assert_array_equal(a.start, b.start)
    assert a.discount == b.discount


def test_tiger_file_is_the_tiger_problem():
    assert_same_model(read_pomdp(DATA / "tiger.pomdp"), tiger())


# Every construct of the format once, with the arrays worked out by hand below.
EVERY_FORM = """\
# comment line
discount: 0.9   # trailing comment
values: cost
states: 3
actions: stay go
observations: o1 o2
start include: 0 2

T: stay identity
T: go uniform
T: go : 1
0.0 0.25 0.75
T: go : 2 : * 0.0
T: go : 2 : 0 1.0
O: * uniform
O: go : * : o1 0.9
O: go : * : 1 0.1
O: stay : 2
0.3 0.7
R: * : * : * : * 1
R: go : 1 : 2 : * 4.0
R: go : 1 : * : o2 -2
R: stay : 0
1 2
3 4
5 6
R: stay : 2 : 1
7 8
"""


def test_every_form_reads_as_worked_out_by_hand():
    m = parse_pomdp(EVERY_FORM)
    assert m.states == ("0", "1", "2") and m.actions == ("stay", "go")
    assert m.observations == ("o1", "o2") and m.discount == 0.9
    np.testing.assert_allclose(m.start, [0.5, 0.0, 0.5])
    T = m.dense_T()
    np.testing.assert_array_equal(T[0], np.eye(3))
    np.testing.assert_allclose(T[1], [[1 / 3] * 3, [0, 0.25, 0.75], [1, 0, 0]])
    Z_go = np.tile([0.9, 0.1], (3, 1))
    Z_stay = np.array([[0.5, 0.5], [0.5, 0.5], [0.3, 0.7]])
    np.testing.assert_allclose(m.Z, [Z_stay, Z_go])
    # Costs: R is minus the expected cost. go from 1: s'=1 -> cost 1 (o1) or -2 (o2);
    # s'=2 -> 4 (o1), then the later "* : o2 -2" overrides o2 to -2.
    go_1 = 0.25 * (0.9 * 1 + 0.1 * -2) + 0.75 * (0.9 * 4 + 0.1 * -2)
    # stay from 0 (s' = 0): matrix row s'=0 is [1, 2] with O(stay, 0) = [0.5, 0.5].
    stay_0 = 0.5 * 1 + 0.5 * 2
    # stay from 2 (s' = 2): "R: stay : 2 : 1" concerns s'=1, never reached: cost stays 1.
    expected = -np.array([[stay_0, 1.0, 1.0], [1.0, go_1, 1.0]])
    np.testing.assert_allclose(m.R, expected)


@pytest.mark.parametrize("start, probs", [
    ("start: 0.2 0.3 0.5", [0.2, 0.3, 0.5]),
    ("start: uniform", [1 / 3] * 3),
    ("start: b", [0, 1, 0]),
    ("start: 2", [0, 0, 1]),
    ("start include: a c", [0.5, 0, 0.5]),
    ("start exclude: a", [0, 0.5, 0.5]),
])
def test_start_forms(start, probs):
    text = f"discount: 0.5\nstates: a b c\nactions: 1\nobservations: 1\n{start}\n" \
           "T: * identity\nO: * uniform\n"
    np.testing.assert_allclose(parse_pomdp(text).start, probs)


def test_reset_row_is_the_start_belief():
    text = "discount: 0.5\nstates: 2\nactions: 1\nobservations: 1\nstart: 0.25 0.75\n" \
           "T: 0 identity\nT: 0 : 1 reset\nO: * uniform\n"
    np.testing.assert_allclose(parse_pomdp(text).dense_T()[0], [[1, 0], [0.25, 0.75]])


GOOD = "discount: 0.95\nstates: 2\nactions: 2\nobservations: 2\n"


@pytest.mark.parametrize("text, line, words", [
    ("", 1, "empty"),
    ("discount: 0.95\nstates: 2\nactions 2\n", 3, "':'"),
    ("discount: 1.5\n", 1, "[0, 1]"),
    ("discount: 0.9\nvalues: money\n", 2, "'reward' or 'cost'"),
    ("discount: 0.9\nstates: 0\n", 2, "[1,"),
    ("discount: 0.9\nstates: a b a\n", 2, "twice"),
    ("discount: 0.9\nstates: a uniform\n", 2, "keyword"),
    (GOOD + "T: 0 identity\nT: 1 : 0 : 3 1.0\n", 6, "index 3 out of range"),
    (GOOD + "T: 0 identity\nT: 1 : 0\n0.5 1.5\n", 7, "[0, 1]"),
    (GOOD + "T: * identity\nT: 1 : 0\n0.5 0.4\nO: * uniform\n", 6, "sums to 0.9"),
    (GOOD + "T: 0 identity\nO: * uniform\n", 6, "no probabilities for action '1'"),
    (GOOD + "T: * identity\nO: 0 uniform\n", 6, "O row for action '1'"),
    (GOOD + "T: * identity\nO: * uniform\nR: 0 : 0 : 0 : 0 x\n", 7, "a reward"),
    (GOOD + "T: * identity\nO: * uniform\nR: 0 1.0\n", 7, "':'"),
    (GOOD + "T: * identity\nO: * uniform\ndiscount: 0.5\n", 7, "given twice"),
    (GOOD + "T: * identity\nO: * uniform\nstart: 0.5 0.6\n", 7, "sum to 1"),
    (GOOD + "T: * identity\nO: * uniform\n@\n", 7, "unexpected character '@'"),
    (GOOD + "T: * identity\nO: * uniform\nR: 0 : 0 : 0 : 0 1e999\n", 7, "finite"),
    ("states: 2\nactions: 2\nobservations: 2\nT: * identity\nO: * uniform\n", 5,
     "'discount:' is missing"),
    ("discount: 0.9\nT: * identity\n", 2, "before"),
    ("discount: 0.9\nstates: 2\nactions: 2\nobservations: 2\nT: * uniform\nO: * :\n", 6,
     "file ends"),
])
def test_malformed_files_name_the_line(text, line, words):
    with pytest.raises(PomdpFormatError) as info:
        parse_pomdp(text)
    assert info.value.line == line, str(info.value)
    assert words in str(info.value)


def test_read_pomdp_error_names_the_file(tmp_path):
    path = tmp_path / "bad.pomdp"
    path.write_text(GOOD + "T: * identity\nO: * uniform\nR: a\n")
    with pytest.raises(PomdpFormatError, match=r"bad\.pomdp:7:"):
        read_pomdp(path)


@pytest.mark.parametrize("make", [
    tiger,
    lambda: load_expertise()[0],
    lambda: rock_sample(n=3, rocks=((0, 0), (2, 1))),
    lambda: rock_sample(n=3, rocks=((0, 0), (2, 1)), sparse=True),
])
def test_round_trip_read_write_read(tmp_path, make):
    model = make()
    path = tmp_path / "m.pomdp"
    write_pomdp(model, path)
    again = read_pomdp(path, sparse=model.is_sparse)
    assert again.is_sparse == model.is_sparse
    assert_same_model(model, again)
    write_pomdp(again, path)
    assert_same_model(model, read_pomdp(path))


def test_counted_names_round_trip_as_counts():
    text = format_pomdp(parse_pomdp(EVERY_FORM))
    assert "states: 3\n" in text
    assert_same_model(parse_pomdp(text), parse_pomdp(EVERY_FORM))


# ---------------------------------------------------------------------------- fuzz
TIGER_TEXT = (DATA / "tiger.pomdp").read_text()
PIECES = ["T:", "O:", "R:", ":", "*", "0", "1", "2", "0.5", "-1.0", "1e3", "uniform",
          "identity", "reset", "tiger-left", "listen", "start:", "start include:",
          "states:", "actions:", "observations:", "discount:", "values:", "cost", "\n",
          " ", "#", "@", "9999999", "0.15", "0.85"]


def _check(text: str) -> None:
    try:
        parse_pomdp(text)
    except PomdpFormatError as exc:
        assert isinstance(exc.line, int)
        assert 1 <= exc.line <= max(text.count("\n") + 1, 1)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, len(TIGER_TEXT)), st.integers(0, 12),
                          st.sampled_from(PIECES)), min_size=1, max_size=6))
def test_fuzz_mutated_tiger_raises_only_format_errors(edits):
    text = TIGER_TEXT
    for pos, cut, piece in edits:
        text = text[:pos] + piece + text[pos + cut:]
    _check(text)


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.sampled_from(PIECES), max_size=60))
def test_fuzz_token_soup_raises_only_format_errors(pieces):
    _check(GOOD + " ".join(pieces))


@settings(max_examples=100, deadline=None)
@given(st.text(max_size=200))
def test_fuzz_any_text_raises_only_format_errors(text):
    _check(text)


# Runs of one-line statements (read a batch at a time) with overrides inside a run, a
# wildcard statement between runs (read on its own), and the order between the two.
BATCHED = GOOD.replace("states: 2", "states: s0 s1") + """\
T: 0 : s0 : s0 0.5
T: 0 : s0 : s1 0.5
T: 0 : s0 : s1 0.25
T: 0 : s0 : s0 0.75
T: 0 : s1 : s1 1.0
T: 1 : * : s0 1.0
T: 1 : s1 : s0 0.0
T: 1 : s1 : s1 1.0
T: 1 : s1
0.5 0.5
O: 0 : s0
0.1 0.9
O: 0 : s0
0.2 0.8
O: 0 : s1
0.3 0.7
O: 1 : * uniform
O: 1 : s1
0.6 0.4
R: 0 : s0 : * : * 1.0
R: 0 : s0 : * : * 2.0
R: 1 : s1 : s0 : * 7.0
R: 1 : s1 : * : * 3.0
R: 0 : s1 : s1 : 0 5.0
"""


def test_batched_statements_keep_the_file_order():
    m = parse_pomdp(BATCHED)
    np.testing.assert_array_equal(m.dense_T(), [[[0.75, 0.25], [0, 1]], [[1, 0], [0.5, 0.5]]])
    np.testing.assert_array_equal(m.Z, [[[0.2, 0.8], [0.3, 0.7]], [[0.5, 0.5], [0.6, 0.4]]])
    # R(1, s1) = 3: the later "* : *" line overrides the s' = s0 one; R(0, s1) = 5 where
    # s' = s1 and o = 0 (probability 0.3), else 0.
    np.testing.assert_allclose(m.R, [[2.0, 0.3 * 5.0], [0.0, 3.0]])
    # The same file with every number touching the one before it (which only the
    # character-by-character tokenizer splits) reads the same.
    touching = BATCHED.replace("0.5 0.5", "0.5+0.5").replace("0.1 0.9", "0.1+0.9")
    assert touching != BATCHED
    m2 = parse_pomdp(touching)
    np.testing.assert_array_equal(m2.dense_T(), m.dense_T())
    np.testing.assert_array_equal(m2.Z, m.Z)
    np.testing.assert_array_equal(m2.R, m.R)


@pytest.mark.parametrize("bad, line, words", [
    ("T: 0 : s0 : s1 0.25", "T: 0 : s0 : s1 1.25", "[0, 1]"),
    ("T: 0 : s0 : s1 0.25", "T: 0 : s0 : s9 0.25", "expected a state"),
    ("0.2 0.8", "0.2 0.8 0.1", "expected a statement"),
    ("R: 0 : s0 : * : * 2.0", "R: 0 : s0 : * : * 1e999", "finite"),
])
def test_a_fault_inside_a_batch_names_its_line(bad, line, words):
    text = BATCHED.replace(bad, line, 1)
    with pytest.raises(PomdpFormatError) as info:
        parse_pomdp(text)
    want = next(i for i, t in enumerate(text.splitlines(), start=1) if t == line)
    assert info.value.line == want and words in str(info.value), str(info.value)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.from_regex(r"[A-Za-z][A-Za-z0-9_\-]{0,20}", fullmatch=True),
    st.integers(0, 10**20).map(str), st.sampled_from([":", "*", "\n", "  ", "\t"])),
    max_size=80))
def test_the_vectorised_tokenizer_reads_as_the_token_pattern(pieces):
    """Names as ids into one list, numbers as float() reads them to the bit, the same
    kinds, lines and digit flags as the line-by-line pattern gives."""
    from rover_mj.pomdp.cassandra import tokens

    text = " ".join(pieces)
    fast, slow = tokens.tokenize(text), tokens.tokenize_by_regex(text)
    assert fast.source == text.encode()  # the vectorised path read it (not the pattern)
    assert np.array_equal(fast.kind, slow.kind) and np.array_equal(fast.line, slow.line)
    assert np.array_equal(fast.digits, slow.digits)
    num = fast.kind == tokens.NUM
    assert np.array_equal(fast.value[num].view(np.int64), slow.value[num].view(np.int64))
    assert [fast.words[i] for i in fast.word[fast.kind == tokens.WORD]] == \
        [slow.words[i] for i in slow.word[slow.kind == tokens.WORD]]
    assert len(set(fast.words)) == len(fast.words)


def test_distinct_rows_when_two_rows_share_a_key():
    """The tokenizer tells names apart by a 64-bit key per row: rows (0, P) and (1, 0)
    share one (0 * P + P = 1 * P + 0), and are still told apart."""
    from rover_mj.pomdp.cassandra.tokens import distinct_rows

    rng = np.random.default_rng(3)
    P = 0x9E3779B97F4A7C15
    words = np.array([[0, P], [1, 0], [0, P], [1, 0], [7, 7]], dtype=np.uint64)
    for rows in (words.view(np.uint8).reshape(5, 16),
                 rng.integers(0, 3, size=(200, 24), dtype=np.uint8),
                 rng.integers(0, 2, size=(200, 8), dtype=np.uint8)):
        first, inverse = distinct_rows(rows)
        assert np.array_equal(rows[first][inverse], rows)
        assert len(first) == len(np.unique(rows, axis=0))
    assert distinct_rows(words.view(np.uint8).reshape(5, 16))[0].tolist() == [0, 1, 4]
