"""The compiled kernel of :mod:`.floattext`: the digits ``repr`` gives a float64, found
with integer arithmetic (the method is in :mod:`.floattext`'s docstring). Imported at its
first use (:class:`.jit.Compiled`)."""

from __future__ import annotations

import numpy as np
from numba import njit

from .jit import JIT

__all__ = ["join"]

_U = np.uint64
_POW5 = np.array([5 ** k for k in range(28)], dtype=np.uint64)  # 5^27 < 2^63
_POW10 = np.array([10 ** k for k in range(18)], dtype=np.uint64)
_LOW32 = _U(0xFFFFFFFF)
_FRACTION = _U((1 << 52) - 1)
_HIDDEN = _U(1 << 52)
_ZERO = _U(0)
_ONE = _U(1)
_S32 = _U(32)
_S52 = _U(52)
_S63 = _U(63)
_S64 = _U(64)
_EXP_MASK = _U(0x7FF)
_HUNDRED = _U(100)
_PAIRS = np.frombuffer("".join(f"{i:02d}" for i in range(100)).encode(), dtype=np.uint8).copy()


@njit(inline="always", **JIT)
def _mul128(a, b):
    # (hi, lo) of the 128-bit product of two uint64.
    a0 = a & _LOW32
    a1 = a >> _S32
    b0 = b & _LOW32
    b1 = b >> _S32
    p00 = a0 * b0
    p01 = a0 * b1
    p10 = a1 * b0
    mid = (p00 >> _S32) + (p01 & _LOW32) + (p10 & _LOW32)
    lo = (p00 & _LOW32) | (mid << _S32)
    hi = a1 * b1 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32)
    return hi, lo


@njit(inline="always", **JIT)
def _shifted(m, e, k):
    """m 5^k split at bit t = -(e + k) (in [1, 127]): (q, r_hi, r_lo, overflow) with
    q = floor(m 5^k / 2^t) (``overflow`` when it needs more than 64 bits), r the rest."""
    hi, lo = _mul128(m, _POW5[k])
    t = -(e + k)
    if t < 64:
        st = _U(t)
        if (hi >> st) != _ZERO:
            return _ZERO, _ZERO, _ZERO, True
        return (hi << (_S64 - st)) | (lo >> st), _ZERO, lo & ((_ONE << st) - _ONE), False
    st = _U(t - 64)
    return hi >> st, hi & ((_ONE << st) - _ONE), lo, False


@njit(inline="always", **JIT)
def _decimal(m, e, k):
    """(D, reads_back, overflow): D = m 5^k / 2^t rounded half to even, t = -(e + k) in
    [1, 127]; ``reads_back`` when 2 |D 2^t - m 5^k| < 5^k (D 10^-k reads back as m 2^e),
    that is when the error is at most L = (5^k - 1) / 2, 5^k being odd."""
    q, rh, rl, over = _shifted(m, e, k)
    t = -(e + k)
    L = _POW5[k] >> _ONE
    if t < 64:
        half = _ONE << _U(t - 1)
        if rl > half or (rl == half and (q & _ONE) == _ONE):
            # rounded up: the error is 2^t - r
            return q + _ONE, (_ONE << _U(t)) - rl <= L, over
        return q, rl <= L, over
    # t >= 64: the rest is (rh, rl) < 2^t; half is 2^(t-1)
    if t == 64:
        up = rl > (_ONE << _S63) or (rl == (_ONE << _S63) and (q & _ONE) == _ONE)
    else:
        half_hi = _ONE << _U(t - 65)
        up = rh > half_hi or (rh == half_hi and (rl > _ZERO or (q & _ONE) == _ONE))
    if up:
        # error 2^t - r <= L (< 2^63) only when r's high word is 2^(t-64) - 1
        ok = rh == (_ONE << _U(t - 64)) - _ONE and rl != _ZERO and _ZERO - rl <= L
        return q + _ONE, ok, over
    return q, rh == _ZERO and rl <= L, over


@njit(inline="always", **JIT)
def _shortest(m, e, d):
    """(D, p): the fewest digits p in [max(1, d + 1), 17] whose correctly rounded decimal
    D 10^(d + 1 - p) reads back as m 2^e (p = 0: none did, or out of range). Reading back
    is monotone in p, and most computed values need 16 or 17: those are tried first."""
    lo_p = max(1, d + 1)
    D, p = _ZERO, 0
    hi_p = 17
    for first in (16, 15):  # narrow [lo_p, hi_p] from the top
        if first < lo_p:
            break
        q, ok, over = _decimal(m, e, first - 1 - d)
        if over:
            return _ZERO, 0
        if not ok:
            lo_p = first + 1
            break
        D, p = q, first
        hi_p = first - 1
    while lo_p <= hi_p:
        mid = (lo_p + hi_p) // 2
        q, ok, over = _decimal(m, e, mid - 1 - d)
        if over:
            return _ZERO, 0
        if ok:
            D, p = q, mid
            hi_p = mid - 1
        else:
            lo_p = mid + 1
    return D, p


@njit(inline="always", **JIT)
def _write(value, bits, out, at, digits):
    """Writes repr's text of one float64 (``value``, and ``bits``, its bits as uint64) at
    ``out[at:]`` (``digits``: a (17,) uint8 scratch); returns its length, or 0 for a value
    left to repr."""
    negative = (bits >> _S63) != _ZERO
    E = np.int64((bits >> _S52) & _EXP_MASK)
    F = bits & _FRACTION
    n = 0
    if negative:
        out[at + 0] = 45  # '-'
        n = 1
    if E == 0 and F == _ZERO:  # +-0.0
        out[at + n] = 48
        out[at + n + 1] = 46
        out[at + n + 2] = 48
        return n + 3
    x = abs(value)
    if E == 0 or E == 0x7FF or F == _ZERO or x < 1e-5 or x >= 1e15:
        return 0  # subnormal, non-finite, a power of two (lopsided interval), or far out
    m = F | _HIDDEN
    e = E - 1075
    # d: the exponent of the first digit, made exact: floor(x 10^(16-d)) in [10^16, 10^17)
    d = np.int64(np.floor((E - 1023) * 0.30102999566398120))  # within one of the truth
    exact = False
    for _ in range(4):
        q, _rh, _rl, over = _shifted(m, e, 16 - d)
        if over or q >= _POW10[17]:
            d += 1
        elif q < _POW10[16]:
            d -= 1
        else:
            exact = True
            break
    if not exact:
        return 0
    # k = p - 1 - d stays in [0, 27] and t = -(e + k) in [1, 127] for 1e-5 <= x < 1e15
    D, p = _shortest(m, e, d)
    if p == 0:
        return 0
    point = d
    if D == _POW10[p]:  # rounded up to the next power of ten
        D = _POW10[p - 1]
        point += 1
    if point < -4:
        return 0
    i = p
    while i >= 2:  # two digits a division
        pair = np.int64(D % _HUNDRED)
        D = D // _HUNDRED
        digits[i - 1] = _PAIRS[2 * pair + 1]
        digits[i - 2] = _PAIRS[2 * pair]
        i -= 2
    if i == 1:
        digits[0] = np.uint8(48 + np.int64(D))
    count = p
    while count > 1 and digits[count - 1] == 48:  # trailing zeros dropped
        count -= 1
    if point >= 0:  # "ddd.ddd", at least one digit after the point
        for i in range(point + 1):
            out[at + n] = digits[i] if i < count else 48
            n += 1
        out[at + n] = 46
        n += 1
        if count > point + 1:
            for i in range(point + 1, count):
                out[at + n] = digits[i]
                n += 1
        else:
            out[at + n] = 48
            n += 1
    else:  # "0.000ddd"
        out[at + n] = 48
        out[at + n + 1] = 46
        n += 2
        for _ in range(-point - 1):
            out[at + n] = 48
            n += 1
        for i in range(count):
            out[at + n] = digits[i]
            n += 1
    return n


@njit(**JIT)
def join(values, bits, S, out, row_ends, left, left_at):
    """Writes each value's text and a blank one after the other into ``out``; the offset
    after each row of S values into ``row_ends[1:]``; the indices of the values left to
    repr into ``left``, and where their texts go into ``left_at``. Returns (bytes
    written, values left)."""
    digits = np.empty(17, dtype=np.uint8)
    at = 0
    n_left = 0
    for r in range(values.shape[0] // S):
        for i in range(r * S, (r + 1) * S):
            n = _write(values[i], bits[i], out, at, digits)
            if n:
                out[at + n] = 32  # ' '
                at += n + 1
            else:
                left[n_left] = i
                left_at[n_left] = at
                n_left += 1
        row_ends[r + 1] = at
    return at, n_left
