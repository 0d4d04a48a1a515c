"""The text ``repr`` gives a float64 (the shortest decimal that reads back to it exactly),
for whole arrays at once, compiled (numba, cached: :mod:`.floatkernels`).

A ``.policy`` of a large model is millions of values, and Python's ``repr`` takes about a
microsecond each. The kernel here finds the same digits with integer arithmetic:

- ``x = m 2^e`` exactly (``m`` the 53-bit significand). For ``p`` digits, the correctly
  rounded decimal is ``D 10^-k`` with ``D = round(x 10^k) = round(m 5^k / 2^t)``,
  ``t = -(e + k)``: one 64 x 64 -> 128-bit product and a shift, exact.
- ``D 10^-k`` reads back to ``x`` when it lies within half an ulp (``2^(e-1)``) of ``x``,
  which in the same units is ``2 |D 2^t - m 5^k| < 5^k``: exact too. (For a significand
  that is a power of two the interval is lopsided; those values take ``repr``.)
- The closest ``p``-digit decimal is the correctly rounded one, and if it reads back so
  does the ``p + 1``-digit one, so the shortest ``p`` is found by a search over p (16 and
  15 first, then bisection), and among the shortest decimals it is the closest: what
  ``repr`` (David Gay's dtoa, mode 0) prints.

The digits are laid out as ``repr`` lays them out (positional from 1e-4 up to 1e16, a
``.0`` for whole numbers). Values the kernel leaves to ``repr``: powers of two (a zero
fraction), magnitudes below 1e-5 or from 1e15 up, subnormals, non-finite values.
``tests/test_pomdp_floattext.py`` compares the two texts over every kind of value.
"""

from __future__ import annotations

import numpy as np

from .jit import floatkernels

__all__ = ["SLOT", "SMALL", "join_texts"]

# bytes a value's text may take, its blank included: "-1.2345678901234567e-300 "
SLOT = 25

SMALL = 20_000  # fewer values than this are written by repr: loading the kernel costs more


def join_texts(values: np.ndarray, *, small: int = SMALL) -> tuple[bytes, np.ndarray]:
    """The texts of ``values`` (K, S), each followed by a blank, as one ``bytes`` and the
    offsets (K + 1,) at which each row starts (and the last ends): row i is
    ``text[rows[i]:rows[i + 1]]``, the same bytes as joining ``repr(v) + " "``. Fewer
    than ``small`` values go through ``repr`` itself (a small model's policy then never
    loads the compiled kernel, which takes about half a second)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    K, S = values.shape
    rows = np.zeros(K + 1, dtype=np.int64)
    if values.size < small:
        lines = [("".join(repr(v) + " " for v in row)).encode("ascii")
                 for row in values.tolist()]
        np.cumsum([len(line) for line in lines], out=rows[1:])
        return b"".join(lines), rows
    flat = values.reshape(-1)
    out = np.empty(flat.size * SLOT, dtype=np.uint8)
    left = np.empty(flat.size, dtype=np.int64)
    left_at = np.empty(flat.size, dtype=np.int64)
    used, n_left = floatkernels.join(flat, flat.view(np.uint64), S, out, rows, left, left_at)
    if not n_left:
        return out[:used].tobytes(), rows
    # Splice repr's texts in where the kernel left them, and move the row offsets on.
    left = left[:n_left]
    texts = [(repr(v) + " ").encode("ascii") for v in flat[left].tolist()]
    shift = np.cumsum([len(t) for t in texts])
    written = out[:used].tobytes()
    pieces, start = [], 0
    for at, text in zip(left_at[:n_left].tolist(), texts, strict=True):
        pieces += [written[start:at], text]
        start = at
    pieces.append(written[start:])
    # a row ending after the j-th value left (value index < end) moves by shift[j]
    ends = np.arange(1, K + 1) * S
    moved = np.searchsorted(left, ends, side="left")  # values left before each row's end
    rows[1:] += np.where(moved > 0, shift[np.maximum(moved - 1, 0)], 0)
    return b"".join(pieces), rows
