"""The compiled float formatter writes what repr writes: the shortest decimal that reads
back exactly, laid out as Python lays it out."""

import numpy as np
import pytest

from rover_mj.pomdp.floattext import SLOT, SMALL, join_texts


def _reprs(values):
    return [(repr(v) + " ").encode("ascii") for v in values.tolist()]


def _texts(values):
    # each value a row of its own, through the kernel whatever the count
    text, rows = join_texts(values.reshape(-1, 1), small=0)
    lengths = np.diff(rows)
    assert lengths.max() <= SLOT
    return [text[a:b] for a, b in zip(rows[:-1].tolist(), rows[1:].tolist(), strict=True)]


rng = np.random.default_rng(11)
_bits = rng.integers(0, 2**64, size=20_000, dtype=np.uint64, endpoint=False)
_powers = np.array([10.0 ** k for k in range(-8, 18)] + [2.0 ** k for k in range(-30, 60)])
CASES = {
    # a solver's values: discounted rewards, tens to hundreds
    "normal": rng.normal(size=40_000) * 30,
    "uniform": rng.uniform(-100, 100, size=40_000),
    # every magnitude the kernel writes, and beyond it (those go to repr)
    "log-uniform": 10.0 ** rng.uniform(-7, 17, size=40_000) * rng.choice([-1, 1], 40_000),
    # any bit pattern: subnormals, huge and tiny values, all fall back
    "bits": _bits.view(np.float64)[np.isfinite(_bits.view(np.float64))],
    # few digits: the shortest text is short, and whole numbers end in ".0"
    "rounded": np.array([round(v, int(k)) for v, k in zip(
        rng.uniform(-1e6, 1e6, 20_000), rng.integers(0, 9, 20_000), strict=True)]),
    "integers": rng.integers(-10**15, 10**15, size=20_000).astype(np.float64),
    # powers of ten and two and their neighbours (the first digit's exponent, the
    # lopsided interval of a power of two, rounding up to the next power of ten)
    "powers": np.concatenate([_powers, np.nextafter(_powers, 0), np.nextafter(_powers, np.inf),
                              -_powers]),
    "special": np.array([0.0, -0.0, 0.1 + 0.2, 1 / 3, 2 / 3, 19.0, -100.0, 1e-300, 5e-324,
                         2.0 ** -1022, 123456789012345.6, 999999999999999.9, 1e15,
                         0.0001, 0.00001, 9.999999999999999e-05, 9.5, 0.95, 0.9999999999999999]),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_texts_are_repr(name):
    values = CASES[name]
    assert _texts(values) == _reprs(values)


def test_texts_read_back_exactly():
    values = np.concatenate(list(CASES.values()))
    text, rows = join_texts(values.reshape(1, -1), small=0)
    assert np.array_equal(np.array(text.split(), dtype=np.float64).view(np.uint64),
                          values.view(np.uint64))


@pytest.mark.parametrize("small", [SMALL, 0])  # repr's way, the kernel's
def test_rows_of_a_block(small):
    block = rng.normal(size=(7, 13)) * 10
    # values left to repr inside rows, at a row's start and end: the offsets stay right
    block[2, 3] = 1e-300
    block[4, 0] = 2.0 ** 70
    block[4, 12] = -0.5
    block[6, 12] = 5e-324
    text, rows = join_texts(block, small=small)
    assert rows[0] == 0 and rows[-1] == len(text)
    for i, row in enumerate(block):
        assert text[rows[i]:rows[i + 1]] == b"".join(_reprs(row))
