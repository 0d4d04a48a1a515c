"""Cassandra's ``.pomdp`` text format, read and written (the format APPL's pomdpsol reads).

Everything the format has is read: ``discount``, ``values: reward|cost``, ``states``,
``actions`` and ``observations`` as counts or names (and later referred to by name or by
index), ``start:`` as a vector, ``uniform``, one state, ``start include:`` and
``start exclude:``; ``T``, ``O`` and ``R`` as single entries, rows and matrices, with
``uniform`` and ``identity`` (and ``reset``, a T row equal to the start belief); ``*``
anywhere a state, action or observation is named; ``#`` comments. Later lines override
earlier ones. Every probability row must sum to 1 within 1e-5.

A malformed file raises :class:`PomdpFormatError` (a ValueError) carrying ``.line``, the
1-based line where the reader found the fault, and saying what was expected there.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io import write_text
from .model import POMDP, RESERVED_NAMES, ROW_TOLERANCE, SparseTransitions

__all__ = ["PomdpFormatError", "read_pomdp", "parse_pomdp", "write_pomdp", "format_pomdp"]

# Beyond these the reader refuses rather than exhausting memory: they bound the cells that
# wildcards and matrices expand to.
MAX_ELEMENTS = 1_000_000
MAX_CELLS = 20_000_000
MAX_BYTES = 1 << 30
# Dense T up to this many cells (A * S * S), sparse beyond, unless asked otherwise.
DENSE_T_CELLS = 4_000_000

_PREAMBLE = ("discount", "values", "states", "actions", "observations")
_KEYWORDS = frozenset(_PREAMBLE + ("start", "T", "O", "R"))
_TOKEN = re.compile(
    r"(?P<num>[+-]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?)(?![A-Za-z_])"
    r"|(?P<word>[A-Za-z][A-Za-z0-9_\-]*)"
    r"|(?P<colon>:)|(?P<star>\*)"
)


class PomdpFormatError(ValueError):
    """A malformed ``.pomdp`` file; ``.line`` is the 1-based line of the fault."""

    def __init__(self, message: str, line: int, path: str | os.PathLike | None = None):
        self.line = int(line)
        self.path = None if path is None else str(path)
        self.reason = message
        where = f"{self.path}:{self.line}" if self.path else f"line {self.line}"
        super().__init__(f"{where}: {message}")

    def __reduce__(self):  # what __init__ takes, not the formatted message alone
        return type(self), (self.reason, self.line, self.path)


@dataclass(frozen=True)
class _Tok:
    kind: str  # num, word, colon, star
    text: str
    line: int


def _tokenize(text: str) -> tuple[list[_Tok], int]:
    toks: list[_Tok] = []
    lines = text.split("\n")
    for lineno, line in enumerate(lines, start=1):
        line = line.split("#", 1)[0]
        pos = 0
        while True:
            while pos < len(line) and line[pos].isspace():
                pos += 1
            if pos >= len(line):
                break
            m = _TOKEN.match(line, pos)
            if m is None:
                raise PomdpFormatError(
                    f"unexpected character {line[pos]!r}: expected a number, a name, "
                    f"':' or '*'", lineno)
            toks.append(_Tok(m.lastgroup, m.group(), lineno))
            pos = m.end()
    # Faults found at the end of the file are reported on its last line with a token.
    return toks, toks[-1].line if toks else 1


def _count_numbers(text: str) -> int:
    # The numbers in the text, counted without tokenizing it (a few ms per MB): a token
    # that starts with a digit, a sign or a point after a separator. Comments count too.
    b = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
    if len(b) == 0:
        return 0
    starts = np.zeros(256, dtype=bool)
    starts[list(b"0123456789+-.")] = True
    seps = np.zeros(256, dtype=bool)
    seps[list(b" \t\r\n\f\v:")] = True
    first = starts[b]
    first[1:] &= seps[b[:-1]]
    return int(np.count_nonzero(first))


class _Parser:
    def __init__(self, text: str):
        n = _count_numbers(text)
        if n > MAX_CELLS:  # every number fills at least one cell: refuse before parsing
            raise PomdpFormatError(f"the file holds {n} numbers, more than the {MAX_CELLS} "
                                   f"this reader accepts", 1)
        self.toks, self.last_line = _tokenize(text)
        self.pos = 0
        self.discount: float | None = None
        self.cost = False
        self.names: dict[str, tuple[str, ...]] = {}
        self.lookup: dict[str, dict[str, int]] = {}
        self.start: np.ndarray | None = None
        self.start_line = 0
        self.seen: dict[str, int] = {}
        self.cells = 0

    # ------------------------------------------------------------------ token helpers
    def line(self) -> int:
        if self.pos < len(self.toks):
            return self.toks[self.pos].line
        return self.toks[-1].line if self.toks else self.last_line

    def fail(self, message: str, line: int | None = None):
        raise PomdpFormatError(message, self.line() if line is None else line)

    def peek(self, k: int = 0) -> _Tok | None:
        i = self.pos + k
        return self.toks[i] if i < len(self.toks) else None

    def take(self, expected: str) -> _Tok:
        tok = self.peek()
        if tok is None:
            self.fail(f"file ends where {expected} was expected")
        self.pos += 1
        return tok

    def colon(self, after: str) -> None:
        tok = self.take(f"':' after {after}")
        if tok.kind != "colon":
            self.fail(f"expected ':' after {after}, got {tok.text!r}", tok.line)

    def more(self) -> bool:
        """Consumes a ':' that continues the reference list, and says whether there was one."""
        tok = self.peek()
        if tok is not None and tok.kind == "colon":
            self.pos += 1
            return True
        return False

    def at_statement(self) -> bool:
        tok = self.peek()
        if tok is None or tok.kind != "word" or tok.text not in _KEYWORDS:
            return False
        nxt = self.peek(1)
        if nxt is not None and nxt.kind == "colon":
            return True
        return (tok.text == "start" and nxt is not None and nxt.text in ("include", "exclude")
                and (self.peek(2) is not None and self.peek(2).kind == "colon"))

    def number(self, what: str) -> float:
        tok = self.take(what)
        if tok.kind != "num":
            self.fail(f"expected {what}, got {tok.text!r}", tok.line)
        value = float(tok.text)
        if not math.isfinite(value):
            self.fail(f"expected {what} as a finite number, got {tok.text!r}", tok.line)
        return value

    def prob(self, what: str) -> float:
        tok = self.peek()
        p = self.number(what)
        if not 0.0 <= p <= 1.0:
            self.fail(f"expected {what} in [0, 1], got {p!r}", tok.line)
        return p

    def numbers(self, n: int, what: str, probs: bool) -> np.ndarray:
        self.grow(n)
        get = self.prob if probs else self.number
        return np.array([get(what) for _ in range(n)], dtype=np.float64)

    def grow(self, n: int) -> None:
        self.cells += n
        if self.cells > MAX_CELLS:
            self.fail(f"the file expands to more than {MAX_CELLS} entries, "
                      f"more than this reader accepts")

    # ------------------------------------------------------------------ names
    def count(self, kind: str) -> int:
        return len(self.names[kind])

    def ref(self, kind: str, wildcard: bool = True) -> list[int]:
        """Reads one state/action/observation reference; returns the indices it means."""
        if kind not in self.names:
            self.fail(f"{kind} used before 'states:', 'actions:' and 'observations:' "
                      f"are all declared")
        names = self.names[kind]
        tok = self.take(f"a {kind[:-1]}")
        if tok.kind == "star" and wildcard:
            return list(range(len(names)))
        if tok.kind == "num" and tok.text.isdigit():
            i = int(tok.text)
            if i < len(names):
                return [i]
            self.fail(f"{kind[:-1]} index {i} out of range [0, {len(names)})", tok.line)
        if tok.kind == "word":
            i = self.lookup[kind].get(tok.text)
            if i is not None:
                return [i]
        allowed = "'*', " if wildcard else ""
        self.fail(f"expected a {kind[:-1]} ({allowed}a name or an index in "
                  f"[0, {len(names)})), got {tok.text!r}", tok.line)
        raise AssertionError  # unreachable: fail raises

    # ------------------------------------------------------------------ statements
    def parse(self) -> None:
        if not self.toks:
            self.fail("the file is empty: expected 'discount:', 'states:', ... first", 1)
        while self.pos < len(self.toks):
            tok = self.peek()
            if not self.at_statement():
                if tok.kind == "word" and tok.text in _KEYWORDS:
                    self.fail(f"expected ':' after {tok.text!r}", tok.line)
                self.fail(f"expected a statement ('discount:', 'values:', 'states:', "
                          f"'actions:', 'observations:', 'start:', 'T:', 'O:' or 'R:'), "
                          f"got {tok.text!r}", tok.line)
            self.statement(tok)

    def statement(self, tok: _Tok) -> None:
        key = tok.text
        self.pos += 1
        if key in _PREAMBLE or key == "start":
            if key in self.seen:
                self.fail(f"'{key}:' given twice (first on line {self.seen[key]})", tok.line)
            if self.tables_started and key in _PREAMBLE:
                self.fail(f"'{key}:' must come before every T, O and R line", tok.line)
            self.seen[key] = tok.line
        if key == "start":
            self.parse_start(tok)
            return
        self.colon(f"'{key}'")
        if key == "discount":
            t0 = self.peek()
            d = self.number("the discount")
            if not 0.0 <= d <= 1.0:
                self.fail(f"discount must be in [0, 1], got {d!r}", t0.line)
            self.discount = d
        elif key == "values":
            t0 = self.take("'reward' or 'cost'")
            if t0.text not in ("reward", "cost"):
                self.fail(f"expected 'reward' or 'cost' after 'values:', got {t0.text!r}",
                          t0.line)
            self.cost = t0.text == "cost"
        elif key in ("states", "actions", "observations"):
            self.parse_names(key, tok)
        else:
            self.begin_tables(tok)
            {"T": self.parse_T, "O": self.parse_O, "R": self.parse_R}[key]()

    tables_started = False

    def parse_names(self, kind: str, tok: _Tok) -> None:
        first = self.peek()
        if first is not None and first.kind == "num":
            if not re.fullmatch(r"\d+", first.text):
                self.fail(f"expected the number of {kind} as an integer, got {first.text!r}",
                          first.line)
            n = int(first.text)
            if not 1 <= n <= MAX_ELEMENTS:
                self.fail(f"the number of {kind} must be in [1, {MAX_ELEMENTS}], got {n}",
                          first.line)
            self.pos += 1
            self.names[kind] = tuple(str(i) for i in range(n))
            self.lookup[kind] = {}  # counted elements are referred to by index only
            return
        names: list[str] = []
        seen: set[str] = set()
        while self.peek() is not None and not self.at_statement():
            t = self.take("a name")
            if t.kind != "word":
                self.fail(f"expected a name in the {kind} list (a letter, then letters, "
                          f"digits, '_' or '-'), got {t.text!r}", t.line)
            if t.text in RESERVED_NAMES:
                self.fail(f"{t.text!r} is a keyword of the format and cannot name one of "
                          f"the {kind}", t.line)
            if t.text in seen:
                self.fail(f"{kind[:-1]} name {t.text!r} given twice", t.line)
            seen.add(t.text)
            if len(names) >= MAX_ELEMENTS:
                self.fail(f"more than {MAX_ELEMENTS} {kind}", t.line)
            names.append(t.text)
        if not names:
            self.fail(f"expected the number of {kind} or their names after '{kind}:'",
                      tok.line)
        self.names[kind] = tuple(names)
        self.lookup[kind] = {name: i for i, name in enumerate(names)}

    def need_sizes(self, tok: _Tok) -> None:
        missing = [k for k in ("states", "actions", "observations") if k not in self.names]
        if missing:
            self.fail(f"'{tok.text}' before {', '.join(repr(m + ':') for m in missing)} "
                      f"is declared", tok.line)

    def parse_start(self, tok: _Tok) -> None:
        if "states" not in self.names:
            self.fail("'start' before 'states:' is declared", tok.line)
        S = self.count("states")
        self.start_line = tok.line
        mode = self.peek()
        if mode is not None and mode.kind == "word" and mode.text in ("include", "exclude"):
            self.pos += 1
            self.colon(f"'start {mode.text}'")
            listed: set[int] = set()
            while self.peek() is not None and not self.at_statement():
                listed.update(self.ref("states", wildcard=False))
            if not listed:
                self.fail(f"expected at least one state after 'start {mode.text}:'",
                          tok.line)
            keep = np.zeros(S, dtype=bool)
            keep[sorted(listed)] = True
            if mode.text == "exclude":
                keep = ~keep
            if not keep.any():
                self.fail("'start exclude:' leaves no state", tok.line)
            self.start = keep / keep.sum()
            return
        self.colon("'start'")
        first = self.peek()
        if first is None:
            self.fail("file ends where the start belief was expected")
        if first.kind == "word" and first.text == "uniform":
            self.pos += 1
            self.start = np.full(S, 1.0 / S)
            return
        if first.kind == "word" and not self.at_statement():
            (s,) = self.ref("states", wildcard=False)
            self.start = np.eye(S)[s]
            return
        values: list[_Tok] = []
        while self.peek() is not None and self.peek().kind == "num" and len(values) <= S:
            values.append(self.take("a probability"))
        if len(values) == 1 and S > 1 and re.fullmatch(r"\d+", values[0].text):
            i = int(values[0].text)
            if i >= S:
                self.fail(f"start state index {i} out of range [0, {S})", values[0].line)
            self.start = np.eye(S)[i]
            return
        if len(values) != S:
            self.fail(f"expected 'uniform', a state, or {S} start probabilities after "
                      f"'start:', got {len(values)} number(s)", first.line)
        self.pos -= S
        self.start = self.numbers(S, "a start probability", probs=True)

    # ------------------------------------------------------------------ tables
    def begin_tables(self, tok: _Tok) -> None:
        self.need_sizes(tok)
        if not self.tables_started:
            self.tables_started = True
            S, A, O = (self.count(k) for k in ("states", "actions", "observations"))
            if A * S * O > MAX_CELLS or A * S > MAX_CELLS:
                self.fail(f"{A} actions x {S} states x {O} observations is more than "
                          f"this reader accepts", tok.line)
            # T rows: T_rows[a][s] is a dense row (ndarray) or {column: probability}
            self.T_rows: list[dict[int, dict[int, float] | np.ndarray]] = [{} for _ in range(A)]
            self.T_line = {}
            self.Z = np.zeros((A, S, O))
            self.Z_line = np.zeros((A, S), dtype=np.int64)
            self.R_base = np.zeros((A, S))
            self.R_specific: dict[tuple[int, int], list[tuple[int, int, float]]] = {}

    def parse_T(self) -> None:
        line = self.toks[self.pos - 1].line
        S = self.count("states")
        acts = self.ref("actions")
        if self.more():
            starts = self.ref("states")
            if self.more():
                ends = self.ref("states")
                p = self.prob("a transition probability")
                self.grow(len(acts) * len(starts) * len(ends))
                for a in acts:
                    for s in starts:
                        row = self.T_rows[a].get(s)
                        if row is None:
                            row = self.T_rows[a][s] = {}
                        if isinstance(row, dict):
                            row.update(dict.fromkeys(ends, p))
                        else:
                            row[ends] = p
                        self.T_line[a, s] = line
                return
            row = self.row_values(S, "transition probabilities", allow_reset=True)
            self.grow(len(acts) * len(starts) * S)
            for a in acts:
                for s in starts:
                    self.T_rows[a][s] = row.copy()
                    self.T_line[a, s] = line
            return
        tok = self.peek()
        if tok is not None and tok.kind == "word" and tok.text in ("uniform", "identity"):
            self.pos += 1
            self.grow(len(acts) * S * (S if tok.text == "uniform" else 1))
            for a in acts:
                for s in range(S):
                    self.T_rows[a][s] = (np.full(S, 1.0 / S) if tok.text == "uniform"
                                         else {s: 1.0})
                    self.T_line[a, s] = line
            return
        self.grow((len(acts) - 1) * S * S)  # before reading the matrix, not after
        matrix = self.numbers(S * S, "a transition probability", probs=True).reshape(S, S)
        for a in acts:
            for s in range(S):
                self.T_rows[a][s] = matrix[s].copy()
                self.T_line[a, s] = line

    def row_values(self, n: int, what: str, allow_reset: bool = False) -> np.ndarray:
        tok = self.peek()
        if tok is not None and tok.kind == "word" and tok.text == "uniform":
            self.pos += 1
            return np.full(n, 1.0 / n)
        if allow_reset and tok is not None and tok.kind == "word" and tok.text == "reset":
            self.pos += 1
            if self.start is None:
                self.start = np.full(self.count("states"), 1.0 / self.count("states"))
            return self.start.copy()
        return self.numbers(n, what[:-1] if what.endswith("s") else what, probs=True)

    def parse_O(self) -> None:
        line = self.toks[self.pos - 1].line
        S, O = self.count("states"), self.count("observations")
        acts = self.ref("actions")
        if self.more():
            ends = self.ref("states")
            if self.more():
                obs = self.ref("observations")
                p = self.prob("an observation probability")
                self.grow(len(acts) * len(ends) * len(obs))
                ai, ei, oi = np.ix_(acts, ends, obs)
                self.Z[ai, ei, oi] = p
            else:
                row = self.row_values(O, "observation probabilities")
                self.grow(len(acts) * len(ends) * O)
                if len(acts) == 1 and len(ends) == 1:  # the common case, kept cheap
                    self.Z[acts[0], ends[0]] = row
                else:
                    self.Z[np.ix_(acts, ends)] = row
            self.Z_line[np.ix_(acts, ends)] = line
            return
        tok = self.peek()
        if tok is not None and tok.kind == "word" and tok.text == "uniform":
            self.pos += 1
            matrix = np.full((S, O), 1.0 / O)
        else:
            matrix = self.numbers(S * O, "an observation probability", probs=True)
            matrix = matrix.reshape(S, O)
        self.grow(len(acts) * S * O)
        self.Z[acts] = matrix
        self.Z_line[acts] = line

    def parse_R(self) -> None:
        S, O = self.count("states"), self.count("observations")
        acts = self.ref("actions")
        self.colon("the action of an R line (R needs at least 'R: action : state')")
        starts = self.ref("states")
        ends: list[int] | None = None
        obs: list[int] | None = None
        if self.more():
            ends = self.ref("states")
            if self.more():
                obs = self.ref("observations")
                value = self.number("a reward")
                entries = [(ends, obs, value)]
            else:
                row = self.numbers(O, "a reward", probs=False)
                entries = [(ends, [o], row[o]) for o in range(O)]
        else:
            matrix = self.numbers(S * O, "a reward", probs=False).reshape(S, O)
            entries = [([e], [o], matrix[e, o]) for e in range(S) for o in range(O)]
        self.grow(len(acts) * len(starts) * len(entries))
        for end_set, obs_set, value in entries:
            every = len(end_set) == S and len(obs_set) == O
            for a in acts:
                for s in starts:
                    if every:
                        # Covers every (s', o): what came before for (a, s) no longer counts.
                        self.R_base[a, s] = value
                        self.R_specific.pop((a, s), None)
                    else:
                        # A reference is one index or all of them (a wildcard): -1.
                        e = end_set[0] if len(end_set) == 1 else -1
                        o = obs_set[0] if len(obs_set) == 1 else -1
                        self.R_specific.setdefault((a, s), []).append((e, o, float(value)))

    # ------------------------------------------------------------------ the model
    def model(self, sparse: bool | None) -> POMDP:
        for key in ("discount",) + _PREAMBLE[2:]:
            if key not in self.seen:
                self.fail(f"'{key}:' is missing (the preamble needs discount, states, "
                          f"actions and observations)", self.last_line)
        S, A, O = (self.count(k) for k in ("states", "actions", "observations"))
        if not self.tables_started:
            self.fail("no T, O or R lines: the model is incomplete", self.last_line)
        start = self.start if self.start is not None else np.full(S, 1.0 / S)
        if abs(start.sum() - 1.0) > ROW_TOLERANCE:
            self.fail(f"start probabilities sum to {start.sum():.9g}; they must sum to 1 "
                      f"within {ROW_TOLERANCE}", self.start_line)

        # T: check rows, then store dense or as CSR.
        nnz = 0
        csr = []
        for a in range(A):
            indptr = np.zeros(S + 1, dtype=np.int64)
            cols, vals = [], []
            for s in range(S):
                row = self.T_rows[a].get(s)
                if row is None:
                    self.fail(f"T has no probabilities for action {self.names['actions'][a]!r} "
                              f"from state {self.names['states'][s]!r}", self.last_line)
                if isinstance(row, dict):
                    c = np.fromiter(row.keys(), dtype=np.int64, count=len(row))
                    v = np.fromiter(row.values(), dtype=np.float64, count=len(row))
                    order = np.argsort(c)
                    c, v = c[order], v[order]
                else:
                    c = np.arange(S)
                    v = row
                keep = v > 0
                c, v = c[keep], v[keep]
                total = v.sum()
                if abs(total - 1.0) > ROW_TOLERANCE:
                    self.fail(f"T row for action {self.names['actions'][a]!r} from state "
                              f"{self.names['states'][s]!r} sums to {total:.9g}; it must "
                              f"sum to 1 within {ROW_TOLERANCE}", self.T_line[a, s])
                cols.append(c)
                vals.append(v)
                indptr[s + 1] = indptr[s] + len(c)
            nnz += indptr[-1]
            csr.append((indptr, np.concatenate(cols), np.concatenate(vals)))
        if sparse is None:
            sparse = A * S * S > DENSE_T_CELLS and nnz < 0.25 * A * S * S
        if sparse:
            T = SparseTransitions(S, csr)
        else:
            T = np.zeros((A, S, S))
            for a, (indptr, cols, vals) in enumerate(csr):
                T[a, np.repeat(np.arange(S), np.diff(indptr)), cols] = vals

        sums = self.Z.sum(axis=2)
        bad = np.argwhere(np.abs(sums - 1.0) > ROW_TOLERANCE)
        if len(bad):
            a, s = bad[0]
            line = int(self.Z_line[a, s]) or self.last_line
            what = ("has no probabilities" if self.Z_line[a, s] == 0
                    else f"sums to {sums[a, s]:.9g}; it must sum to 1 within {ROW_TOLERANCE}")
            self.fail(f"O row for action {self.names['actions'][a]!r} and end state "
                      f"{self.names['states'][s]!r} {what}", line)

        R = self.R_base.copy()
        for (a, s), spec in self.R_specific.items():
            if isinstance(T, SparseTransitions):
                indptr, cols, vals = T.csr(a)
                ends, probs = cols[indptr[s]:indptr[s + 1]], vals[indptr[s]:indptr[s + 1]]
            else:
                ends = np.flatnonzero(T[a, s])
                probs = T[a, s, ends]
            cell = np.full((len(ends), O), R[a, s])
            where = {e: i for i, e in enumerate(ends.tolist())}
            for e, o, value in spec:
                rows = slice(None) if e < 0 else where.get(e)
                if rows is None:
                    continue  # an end state this (a, s) never reaches
                cell[rows, slice(None) if o < 0 else o] = value
            R[a, s] = float(probs @ (self.Z[a, ends] * cell).sum(axis=1))
        if self.cost:
            R = -R
        try:
            return POMDP(self.names["states"], self.names["actions"],
                         self.names["observations"], T, self.Z, R, self.discount, start)
        except ValueError as exc:  # a check the reader missed: still a format error
            raise PomdpFormatError(str(exc), self.last_line) from None


def parse_pomdp(text: str, *, sparse: bool | None = None) -> POMDP:
    """Returns the POMDP that Cassandra-format ``text`` describes.

    ``sparse``: store T as CSR (True), dense (False), or decide by size (None: sparse
    beyond 4e6 cells when under a quarter full). Raises PomdpFormatError.
    """
    parser = _Parser(text)
    parser.parse()
    return parser.model(sparse)


def read_pomdp(path: str | os.PathLike, *, sparse: bool | None = None) -> POMDP:
    """Returns the POMDP in the ``.pomdp`` file at ``path``; see :func:`parse_pomdp`."""
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise PomdpFormatError(f"the file has {size} bytes, more than the {MAX_BYTES} this "
                               f"reader accepts", 1, path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        line = path.read_bytes()[: exc.start].count(b"\n") + 1
        raise PomdpFormatError("not UTF-8 text", line, path) from None
    try:
        return parse_pomdp(text, sparse=sparse)
    except PomdpFormatError as exc:
        raise PomdpFormatError(exc.reason, exc.line, path) from None


def _fmt(x: float) -> str:
    # repr round-trips exactly; the format wants a digit on each side of the point.
    r = repr(float(x))
    if "." not in r:
        r = r.replace("e", ".0e") if "e" in r else r + ".0"
    return r


def format_pomdp(model: POMDP, *, comment: str | None = None) -> str:
    """Returns the Cassandra-format text of ``model`` (exact: floats are written by repr)."""
    S, A = model.n_states, model.n_actions
    st, ac, ob = model.states, model.actions, model.observations
    out: list[str] = []
    if comment:
        out += [f"# {line}".rstrip() for line in comment.splitlines()]
    out.append(f"discount: {_fmt(model.discount)}")
    out.append("values: reward")
    for key, names in (("states", st), ("actions", ac), ("observations", ob)):
        counted = names == tuple(str(i) for i in range(len(names)))
        out.append(f"{key}: {len(names) if counted else ' '.join(names)}")
    out.append("start: " + " ".join(_fmt(p) for p in model.start))
    out.append("")
    for a in range(A):
        for s in range(S):
            row = model.transition_row(a, s)
            nz = np.flatnonzero(row)
            if 4 * len(nz) <= S:
                out += [f"T: {ac[a]} : {st[s]} : {st[e]} {_fmt(row[e])}" for e in nz]
            else:
                out.append(f"T: {ac[a]} : {st[s]}")
                out.append(" ".join(_fmt(p) for p in row))
    out.append("")
    for a in range(A):
        for s in range(S):
            out.append(f"O: {ac[a]} : {st[s]}")
            out.append(" ".join(_fmt(p) for p in model.Z[a, s]))
    out.append("")
    for a in range(A):
        for s in range(S):
            if model.R[a, s] != 0.0:
                out.append(f"R: {ac[a]} : {st[s]} : * : * {_fmt(model.R[a, s])}")
    return "\n".join(out) + "\n"


def write_pomdp(model: POMDP, path: str | os.PathLike, *, comment: str | None = None) -> None:
    """Writes ``model`` to ``path`` in Cassandra's format, atomically."""
    write_text(path, format_pomdp(model, comment=comment))
