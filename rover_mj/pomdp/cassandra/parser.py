"""The parser of Cassandra's ``.pomdp`` format: statements in file order, into a POMDP.

Runs of the common one-line shapes (``T: a : s : s' p``, ``T: a : s`` + row, ``O: a :
s'`` + row, ``O: a : s' : o p``, ``R: a : s : * : * v``, every reference one name or
index) are read a run at a time; T is kept as writes in file order and resolved at the
end. Every other statement, and any run that holds a fault, is read one statement at a
time, which says what is wrong and on which line.
"""

from __future__ import annotations

import ctypes
import math
import os
import re
from pathlib import Path

import numpy as np

from ..model import POMDP, RESERVED_NAMES, ROW_TOLERANCE, SparseTransitions
from .tokens import (
    COLON,
    KIND_NAMES,
    NUM,
    STAR,
    WORD,
    PomdpFormatError,
    Tok,
    count_numbers,
    tokenize,
)

__all__ = ["DENSE_T_CELLS", "MAX_BYTES", "MAX_CELLS", "MAX_ELEMENTS", "parse_pomdp",
           "read_pomdp"]

# Beyond these the reader refuses rather than exhausting memory: they bound the cells that
# wildcards and matrices expand to.
MAX_ELEMENTS = 1_000_000
MAX_CELLS = 20_000_000
MAX_BYTES = 1 << 30
# Dense T up to this many cells (A * S * S), sparse beyond, unless asked otherwise.
DENSE_T_CELLS = 1_000_000

_PREAMBLE = ("discount", "values", "states", "actions", "observations")
_KEYWORDS = frozenset(_PREAMBLE + ("start", "T", "O", "R"))


# (R a reference by name or index, N a number, * a wildcard, : a colon; a trailing
# "N..." is the row of S or O numbers).
T_ENTRY, T_ROW, O_ROW, O_ENTRY, R_EVERY = 1, 2, 3, 4, 5
_SHAPES = {T_ENTRY: ("T", "R:R:RN"), T_ROW: ("T", "R:RN..."), O_ROW: ("O", "R:RN..."),
           O_ENTRY: ("O", "R:R:RN"), R_EVERY: ("R", "R:R:*:*N")}


class _Parser:
    """Reads statements in file order. Runs of statements of the common shapes (one
    entry or one row with every reference a single name or index, and ``R: a : s : * :
    *``) are read as one batch of numpy operations; every other statement, and a batch
    that holds any fault, is read one statement at a time by the methods below, which
    say what is wrong and where."""

    def __init__(self, text: str):
        # Every number fills at least one cell: refuse before parsing. A number and its
        # separator take two characters, so a shorter text cannot hold too many.
        n = count_numbers(text) if len(text) > 2 * MAX_CELLS else 0
        if n > MAX_CELLS:
            raise PomdpFormatError(f"the file holds {n} numbers, more than the {MAX_CELLS} "
                                   f"this reader accepts", 1)
        self.toks = tokenize(text)
        # Faults found at the end of the file are reported on its last line with a token.
        self.last_line = int(self.toks.line[-1]) if len(self.toks) else 1
        self.pos = 0
        self.discount: float | None = None
        self.cost = False
        self.names: dict[str, tuple[str, ...]] = {}
        self.lookup: dict[str, dict[str, int]] = {}
        self.start: np.ndarray | None = None
        self.start_line = 0
        self.seen: dict[str, int] = {}
        self.cells = 0
        self.word_tables: dict[str, np.ndarray] = {}
        self.tables_started = False
        self.statement_index = 0  # of the statement being read (the order of T writes)
        self.statement_end = 0  # the token where the next statement starts
        self.statement_lines = np.zeros(0, dtype=np.int64)
        # T as writes in file order: a row write clears the row (a, s) (key a*S + s);
        # entries set one probability. Resolved in model(): the entries written at or
        # after the row's last clear count, the last one per (key, s') wins.
        self.T_clears: list[tuple[np.ndarray, np.ndarray]] = []  # (keys, statement)
        self.T_entries: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.Z = np.zeros((0, 0, 0))
        self.Z_line = np.zeros((0, 0), dtype=np.int64)
        self.R_base = np.zeros((0, 0))
        self.R_specific: dict[tuple[int, int], list[tuple[int, int, float]]] = {}

    # ------------------------------------------------------------------ token helpers
    def line(self) -> int:
        if self.pos < len(self.toks):
            return int(self.toks.line[self.pos])
        return self.last_line

    def fail(self, message: str, line: int | None = None):
        raise PomdpFormatError(message, self.line() if line is None else line)

    def peek(self, k: int = 0) -> Tok | None:
        i = self.pos + k
        t = self.toks
        return Tok(KIND_NAMES[t.kind[i]], t.text(i), int(t.line[i])) if i < len(t) else None

    def take(self, expected: str) -> Tok:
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
        value = float(self.toks.value[self.pos - 1])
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
        t, i = self.toks, self.pos
        values = t.value[i:i + n]
        if len(values) == n and np.all(t.kind[i:i + n] == NUM) and _valid(values, probs):
            self.pos += n
            return values.copy()
        get = self.prob if probs else self.number  # finds the fault and names it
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

    def refs(self, kind: str, at: np.ndarray) -> np.ndarray | None:
        """The indices that the single references at tokens ``at`` name, or None if any
        is not a name or an index of ``kind``."""
        t, n = self.toks, self.count(kind)
        out = np.full(len(at), -1, dtype=np.int64)
        index = t.digits[at] & (t.value[at] < n)
        out[index] = t.value[at[index]].astype(np.int64)
        named = t.kind[at] == WORD
        out[named] = self.word_index(kind)[t.word[at[named]]]
        return None if np.any(out < 0) else out

    def word_index(self, kind: str) -> np.ndarray:
        """For each word id of the file, the index of the element of ``kind`` it names
        (-1 where it names none)."""
        table = self.word_tables.get(kind)
        if table is None:
            ids = {w: i for i, w in enumerate(self.toks.words)}
            table = np.full(len(ids), -1, dtype=np.int64)
            for name, i in self.lookup[kind].items():
                if name in ids:
                    table[ids[name]] = i
            self.word_tables[kind] = table
        return table

    # ------------------------------------------------------------------ statements
    def parse(self) -> None:
        if not len(self.toks):
            self.fail("the file is empty: expected 'discount:', 'states:', ... first", 1)
        starts = self.statement_starts()
        if len(starts) == 0 or starts[0] != 0:
            self.expect_statement()
        ends = np.append(starts[1:], len(self.toks))
        self.statement_lines = self.toks.line[starts]
        shapes = None
        k = 0
        while k < len(starts):
            if shapes is None and self.tables_ready(starts[k]):
                shapes = np.zeros(len(starts), dtype=np.int8)
                shapes[k:] = self.shapes(starts[k:], ends[k:])
            j = k + 1
            if shapes is not None and shapes[k]:
                while j < len(starts) and shapes[j] == shapes[k]:
                    j += 1
                if self.batch(int(shapes[k]), starts[k:j], k):
                    k = j
                    continue
            for i in range(k, j):
                self.statement_index = i
                self.statement_end = ends[i]
                self.pos = int(starts[i])
                self.statement(self.peek())
                if self.pos != ends[i]:
                    self.expect_statement()
            k = j

    def expect_statement(self) -> None:
        """Fails on the token at ``pos``, which does not start a statement."""
        tok = self.peek()
        if tok.kind == "word" and tok.text in _KEYWORDS:
            self.fail(f"expected ':' after {tok.text!r}", tok.line)
        self.fail(f"expected a statement ('discount:', 'values:', 'states:', "
                  f"'actions:', 'observations:', 'start:', 'T:', 'O:' or 'R:'), "
                  f"got {tok.text!r}", tok.line)

    def statement_starts(self) -> np.ndarray:
        """The tokens that begin a statement: a keyword then ':' (or 'start include:')."""
        t = self.toks
        kind, word = t.kind, t.word
        keyword = self.is_word(_KEYWORDS)
        starts = np.flatnonzero((kind[:-1] == WORD) & (kind[1:] == COLON)
                                & keyword[word[:-1]])
        mode = np.flatnonzero((kind[:-2] == WORD) & (word[:-2] == t.word_id("start"))
                              & (kind[1:-1] == WORD)
                              & self.is_word(("include", "exclude"))[word[1:-1]]
                              & (kind[2:] == COLON))
        return np.sort(np.concatenate([starts, mode])).astype(np.int64)  # disjoint

    def is_word(self, names) -> np.ndarray:
        """By word id (-1, a token that is not a word, the last entry): whether it is
        one of ``names``."""
        table = np.zeros(len(self.toks.words) + 1, dtype=bool)
        table[[self.toks.word_id(w) for w in names if self.toks.word_id(w) >= 0]] = True
        return table

    def tables_ready(self, start: int) -> bool:
        return (self.toks.text(start) in ("T", "O", "R")
                and all(k in self.names for k in ("states", "actions", "observations")))

    def shapes(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Each statement's shape (T_ENTRY, ...) or 0 for one read on its own."""
        t = self.toks
        is_num = t.kind == NUM
        is_ref = (t.kind == WORD) | t.digits
        code = {"R": is_ref, "N": is_num, ":": t.kind == COLON, "*": t.kind == STAR}
        nums_before = np.concatenate([[0], np.cumsum(is_num)])
        S, O = self.count("states"), self.count("observations")
        length = ends - starts
        key = t.word[starts]
        out = np.zeros(len(starts), dtype=np.int8)
        for shape, (word, pattern) in _SHAPES.items():
            row = pattern.endswith("N...")
            body = pattern[:-3] if row else pattern
            size = 2 + len(body) - 1 + (S if word == "T" else O) if row else 2 + len(body)
            ok = (key == t.word_id(word)) & (length == size) & (out == 0)
            sel = np.flatnonzero(ok)
            for offset, c in enumerate(body[:-1] if row else body, start=2):
                sel = sel[code[c][starts[sel] + offset]]
            if row:
                first = starts[sel] + 1 + len(body)
                sel = sel[nums_before[ends[sel]] - nums_before[first] == ends[sel] - first]
            out[sel] = shape
        return out

    def batch(self, shape: int, starts: np.ndarray, first_index: int) -> bool:
        """Reads the statements at ``starts`` (all of ``shape``), or nothing and returns
        False when any of them has a fault (then each is read on its own)."""
        t = self.toks
        self.pos = int(starts[0])
        self.begin_tables(self.peek())
        S, O = self.count("states"), self.count("observations")
        a = self.refs("actions", starts + 2)
        s = self.refs("states", starts + 4)
        if a is None or s is None:
            return False
        n = len(starts)
        index = np.arange(first_index, first_index + n)
        lines = self.statement_lines[index]
        if shape in (T_ENTRY, O_ENTRY):
            third = self.refs("states" if shape == T_ENTRY else "observations", starts + 6)
            p = t.value[starts + 7]
            if third is None or not _valid(p, probs=True) or not self.fits(n):
                return False
            if shape == T_ENTRY:
                self.T_entries.append((a * S + s, third, p, index))
            else:
                last = _last(a * S * O + s * O + third)
                self.Z[a[last], s[last], third[last]] = p[last]
                last = _last(a * S + s)
                self.Z_line[a[last], s[last]] = lines[last]
            return True
        if shape == R_EVERY:
            v = t.value[starts + 9]
            if not _valid(v, probs=False) or not self.fits(n):
                return False
            last = _last(a * S + s)
            self.R_base[a[last], s[last]] = v[last]
            for key in set(zip(a.tolist(), s.tolist(), strict=True)) & self.R_specific.keys():
                del self.R_specific[key]
            return True
        width = S if shape == T_ROW else O
        rows = t.value[(starts + 5)[:, None] + np.arange(width)]
        if not _valid(rows, probs=True) or not self.fits(n * width):
            return False
        if shape == T_ROW:
            self.T_clears.append((a * S + s, index))
            i, e = np.nonzero(rows)
            self.T_entries.append(((a * S + s)[i], e, rows[i, e], index[i]))
        else:
            last = _last(a * S + s)
            self.Z[a[last], s[last]] = rows[last]
            self.Z_line[a[last], s[last]] = lines[last]
        return True

    def fits(self, n: int) -> bool:
        """Counts n more cells, if that stays within MAX_CELLS (else the statements are
        read one by one and the one past the limit is named)."""
        if self.cells + n > MAX_CELLS:
            return False
        self.cells += n
        return True

    def statement(self, tok: Tok) -> None:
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

    def parse_names(self, kind: str, tok: Tok) -> None:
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
        # The list runs to the next statement: read at once when it holds nothing wrong.
        t, stop = self.toks, int(self.statement_end)
        ids = t.word[self.pos:stop]
        if (stop - self.pos <= MAX_ELEMENTS and np.all(t.kind[self.pos:stop] == WORD)
                and len(set(ids.tolist())) == len(ids)):
            listed = [t.words[i] for i in ids.tolist()]
            if len(listed) and not RESERVED_NAMES.intersection(listed):
                self.pos = stop
                self.names[kind] = tuple(listed)
                self.lookup[kind] = {name: i for i, name in enumerate(listed)}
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

    def need_sizes(self, tok: Tok) -> None:
        missing = [k for k in ("states", "actions", "observations") if k not in self.names]
        if missing:
            self.fail(f"'{tok.text}' before {', '.join(repr(m + ':') for m in missing)} "
                      f"is declared", tok.line)

    def parse_start(self, tok: Tok) -> None:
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
        # The numbers that follow (up to S + 1 of them).
        t, i = self.toks, self.pos
        kinds = t.kind[i:i + S + 1]
        given = int(np.argmin(kinds == NUM)) if np.any(kinds != NUM) else len(kinds)
        if given == 1 and S > 1 and t.digits[i]:
            k = int(first.text)
            if k >= S:
                self.fail(f"start state index {k} out of range [0, {S})", first.line)
            self.pos += 1
            self.start = np.eye(S)[k]
            return
        if given != S:
            self.fail(f"expected 'uniform', a state, or {S} start probabilities after "
                      f"'start:', got {given} number(s)", first.line)
        self.start = self.numbers(S, "a start probability", probs=True)

    # ------------------------------------------------------------------ tables
    def begin_tables(self, tok: Tok) -> None:
        self.need_sizes(tok)
        if not self.tables_started:
            self.tables_started = True
            S, A, O = (self.count(k) for k in ("states", "actions", "observations"))
            if A * S * O > MAX_CELLS or A * S > MAX_CELLS:
                self.fail(f"{A} actions x {S} states x {O} observations is more than "
                          f"this reader accepts", tok.line)
            self.Z = np.zeros((A, S, O))
            self.Z_line = np.zeros((A, S), dtype=np.int64)
            self.R_base = np.zeros((A, S))

    def write_T(self, keys, ends, p, clear=None) -> None:
        """Records the entries T[key // S, key % S, ends] = p (arrays, or p one number) in
        file order; ``clear``: the keys of the rows (a, s) this statement rewrites (what
        was there before no longer counts)."""
        index = self.statement_index
        if clear is not None:
            self.T_clears.append((clear, np.full(len(clear), index)))
        p = np.broadcast_to(np.asarray(p, dtype=np.float64), np.shape(keys))
        self.T_entries.append((keys, ends, p, np.full(len(keys), index)))

    def write_T_rows(self, acts, starts, row: np.ndarray) -> None:
        """T[a, s] = row for every a of acts and s of starts."""
        keys = self.row_keys(acts, starts)
        nz = np.flatnonzero(row)
        self.write_T(np.repeat(keys, len(nz)), np.tile(nz, len(keys)),
                     np.tile(row[nz], len(keys)), clear=keys)

    def row_keys(self, acts, starts) -> np.ndarray:
        S = self.count("states")
        return (np.asarray(acts, dtype=np.int64)[:, None] * S
                + np.asarray(starts, dtype=np.int64)[None]).ravel()

    def parse_T(self) -> None:
        S = self.count("states")
        acts = self.ref("actions")
        if self.more():
            starts = self.ref("states")
            if self.more():
                ends = self.ref("states")
                p = self.prob("a transition probability")
                self.grow(len(acts) * len(starts) * len(ends))
                keys = self.row_keys(acts, starts)
                self.write_T(np.repeat(keys, len(ends)), np.tile(ends, len(keys)), p)
                return
            row = self.row_values(S, "transition probabilities", allow_reset=True)
            self.grow(len(acts) * len(starts) * S)
            self.write_T_rows(acts, starts, row)
            return
        tok = self.peek()
        every = np.arange(S)
        if tok is not None and tok.kind == "word" and tok.text in ("uniform", "identity"):
            self.pos += 1
            self.grow(len(acts) * S * (S if tok.text == "uniform" else 1))
            if tok.text == "uniform":
                self.write_T_rows(acts, every, np.full(S, 1.0 / S))
            else:
                keys = self.row_keys(acts, every)
                self.write_T(keys, np.tile(every, len(acts)), 1.0, clear=keys)
            return
        self.grow((len(acts) - 1) * S * S)  # before reading the matrix, not after
        matrix = self.numbers(S * S, "a transition probability", probs=True).reshape(S, S)
        r, e = np.nonzero(matrix)
        self.write_T(self.row_keys(acts, r), np.tile(e, len(acts)),
                     np.tile(matrix[r, e], len(acts)), clear=self.row_keys(acts, every))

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
        line = int(self.toks.line[self.pos - 1])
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
    def resolve_T(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """T's rows from the writes in file order, checked; one CSR (indptr, columns,
        probabilities) per action, zeros dropped."""
        S, A = self.count("states"), self.count("actions")
        nrows = A * S
        empty = np.zeros(0, dtype=np.int64)
        keys, ends, probs, index = (np.concatenate([w[i] for w in self.T_entries]
                                                   or [empty]) for i in range(4))
        probs = probs.astype(np.float64)
        ckeys, cindex = (np.concatenate([w[i] for w in self.T_clears] or [empty])
                         for i in range(2))
        cleared = np.full(nrows, -1, dtype=np.int64)  # the statement that last cleared a row
        np.maximum.at(cleared, ckeys, cindex)
        written = cleared.copy()  # the statement that last wrote a row
        np.maximum.at(written, keys, index)
        live = index >= cleared[keys]
        keys, ends, probs, index = keys[live], ends[live], probs[live], index[live]
        order = np.lexsort((index, ends, keys))
        keys, ends, probs = keys[order], ends[order], probs[order]
        last = np.ones(len(keys), dtype=bool)  # the last write of each (row, end) wins
        last[:-1] = (keys[1:] != keys[:-1]) | (ends[1:] != ends[:-1])
        keep = last & (probs > 0)
        keys, ends, probs = keys[keep], ends[keep], probs[keep]
        sums = np.bincount(keys, weights=probs, minlength=nrows)
        bad = (written < 0) | (np.abs(sums - 1.0) > ROW_TOLERANCE)
        if bad.any():
            row = int(np.argmax(bad))
            a, s = divmod(row, S)
            act, state = self.names["actions"][a], self.names["states"][s]
            if written[row] < 0:
                self.fail(f"T has no probabilities for action {act!r} from state {state!r}",
                          self.last_line)
            self.fail(f"T row for action {act!r} from state {state!r} sums to "
                      f"{sums[row]:.9g}; it must sum to 1 within {ROW_TOLERANCE}",
                      int(self.statement_lines[written[row]]))
        counts = np.bincount(keys, minlength=nrows).reshape(A, S)
        bounds = np.concatenate([[0], np.cumsum(counts.sum(axis=1))])
        return [(np.concatenate([[0], np.cumsum(counts[a])]), ends[bounds[a]:bounds[a + 1]],
                 probs[bounds[a]:bounds[a + 1]]) for a in range(A)]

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

        csr = self.resolve_T()
        self.T_entries, self.T_clears = [], []
        nnz = sum(len(c[2]) for c in csr)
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


def _valid(values: np.ndarray, probs: bool) -> bool:
    """Every value finite (and, for probabilities, in [0, 1])."""
    if probs:
        return bool(np.all((values >= 0.0) & (values <= 1.0)))
    return bool(np.all(np.isfinite(values)))


def _last(keys: np.ndarray) -> np.ndarray:
    """The positions of the last occurrence of each distinct key."""
    _, first_from_end = np.unique(keys[::-1], return_index=True)
    return len(keys) - 1 - first_from_end


def parse_pomdp(text: str, *, sparse: bool | None = None) -> POMDP:
    """Returns the POMDP that Cassandra-format ``text`` describes.

    ``sparse``: store T as CSR (True), dense (False), or decide by size (None: sparse
    beyond 4e6 cells when under a quarter full). Raises PomdpFormatError.
    """
    parser = _Parser(text)
    parser.parse()
    model = parser.model(sparse)
    del parser
    _return_freed_memory()
    return model


def _return_freed_memory() -> None:
    # glibc keeps the heap that the tokenizer's many arrays and strings freed (about 80 MB
    # after RockSample(7,8)) for reuse; hand it back, so that what the solver allocates
    # next is not counted on top. Nothing to do without glibc.
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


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
