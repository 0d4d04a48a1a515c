"""The tokenizer of Cassandra's ``.pomdp`` format: the file's tokens as arrays.

The usual file (every whitespace-separated piece one token) is split a megabyte of lines
at a time with numpy over its bytes (token starts, kinds, line numbers, the checks that
each piece is one token); each name and number is copied into a row of fixed-width bytes,
the numbers cast to one float array by numpy, the names told apart by a 64-bit key per
row and made ids into one list: no object per token, one string per distinct name. Any
other text (tokens that touch, characters the format has no use for) goes through the
token pattern line by line, which also says what is wrong.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["COLON", "KIND_NAMES", "NUM", "STAR", "WORD", "PomdpFormatError", "Tok", "Tokens",
           "count_numbers", "tokenize"]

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


class Tok(NamedTuple):
    kind: str  # num, word, colon, star
    text: str
    line: int


NUM, WORD, COLON, STAR = 0, 1, 2, 3
KIND_NAMES = ("num", "word", "colon", "star")


@dataclass(frozen=True)
class Tokens:
    """The file's tokens as parallel arrays: ``kind[i]`` (NUM, WORD, COLON or STAR),
    ``line[i]`` (1-based); for numbers ``value[i]`` and ``digits[i]`` (a plain
    non-negative integer, usable as an index); for names and keywords ``word[i]``, an id
    into ``words`` (-1 for other tokens). :meth:`text` gives a token's text back."""

    kind: np.ndarray
    line: np.ndarray
    value: np.ndarray
    digits: np.ndarray
    word: np.ndarray
    words: list[str]
    source: bytes  # the text the bounds refer to
    begin: np.ndarray  # token i is source[begin[i]:end[i]]
    end: np.ndarray

    def __len__(self) -> int:
        return len(self.kind)

    def text(self, i: int) -> str:
        if self.word[i] >= 0:
            return self.words[self.word[i]]
        return self.source[self.begin[i]:self.end[i]].decode("utf-8")

    def word_id(self, text: str) -> int:
        """The id of the name or keyword ``text``, -1 if the file never has it."""
        return self.words.index(text) if text in self.words else -1


def byte_table(chars: bytes) -> np.ndarray:
    table = np.zeros(256, dtype=bool)
    table[list(chars)] = True
    return table


_SPACE = byte_table(b" \t\n\r\x0b\x0c\x1c\x1d\x1e\x1f")
_SINGLE = byte_table(b":*")
_DIGIT = byte_table(b"0123456789")
_LETTER = byte_table(bytes(range(65, 91)) + bytes(range(97, 123)))
NUM_START = _DIGIT | byte_table(b"+-.")
_ALLOWED = _SPACE | _SINGLE | _DIGIT | _LETTER | byte_table(b"+-._")
# Per byte, bit 0: only in a number ('+', '.'); bit 1: only in a name (a letter other
# than e or E, '_'); bit 2: not a digit (and not blank).
_CLASS = (byte_table(b"+.").astype(np.uint8)
          | ((_LETTER & ~byte_table(b"eE")) | byte_table(b"_")).astype(np.uint8) << 1
          | (~_DIGIT & ~_SPACE).astype(np.uint8) << 2)
CHUNK_BYTES = 1 << 20  # the tokenizer's working set: one chunk of lines at a time
MAX_TOKEN_BYTES = 64  # longer names and numbers go through the token pattern


def tokenize(text: str) -> Tokens:
    """Splits ``text`` into tokens, vectorised over its bytes a chunk of lines at a time.
    A text whose every whitespace-separated piece is one token (the usual case) is split
    so; any other (tokens that touch, characters the format has no use for) goes through
    :func:`tokenize_by_regex`, which also says what is wrong."""
    data = text.encode("utf-8")
    chunks = []
    pos, line = 0, 1
    while pos < len(data):
        stop = data.find(b"\n", min(pos + CHUNK_BYTES, len(data)))
        stop = len(data) if stop < 0 else stop + 1
        chunk = tokenize_chunk(data, pos, stop, line)
        if chunk is None:
            return tokenize_by_regex(text)
        chunks.append(chunk)
        line += data.count(b"\n", pos, stop)
        pos = stop
    parts = [np.concatenate([c[k] for c in chunks]) if chunks else np.zeros(0, dtype=dt)
             for k, dt in enumerate((np.int8, np.int32, np.float64, bool, np.int32,
                                     np.int32, np.int32))]
    kind, lines, value, digits, word, begin, end = parts
    # The chunks' names, each once in the file's list; word ids into it.
    width = max([c[7].shape[1] for c in chunks] + [8])
    rows = np.zeros((sum(len(c[7]) for c in chunks), width), dtype=np.uint8)
    offsets = np.cumsum([0] + [len(c[7]) for c in chunks])
    for c, at in zip(chunks, offsets[:-1].tolist(), strict=True):
        rows[at:at + len(c[7]), :c[7].shape[1]] = c[7]
    first, ids = distinct_rows(rows)
    named = np.flatnonzero(word >= 0)
    word[named] = ids[word[named] + np.repeat(offsets[:-1], [len(c[0]) for c in chunks])[named]]
    names = [n.decode("ascii") for n in rows[first].view(f"S{width}").ravel().tolist()]
    return Tokens(kind, lines, value, digits, word, names, data, begin, end)


def tokenize_chunk(data: bytes, pos: int, stop: int, line: int):
    """The tokens of ``data[pos:stop]`` (whole lines, the first one ``line``) as arrays,
    their names' ids into the chunk's own distinct names, the last array (fixed-width
    bytes, sorted); None if the chunk needs the regex tokenizer."""
    b = np.frombuffer(data, dtype=np.uint8, count=stop - pos, offset=pos)
    newlines = np.flatnonzero(b == 10)
    hashes = np.flatnonzero(b == 35)
    if len(hashes):  # blank out comments, from each line's first '#' to its end
        first = hashes[np.unique(np.searchsorted(newlines, hashes), return_index=True)[1]]
        until = np.append(newlines, len(b))[np.searchsorted(newlines, first)]
        edge = np.zeros(len(b) + 1, dtype=np.int8)
        edge[first] = 1
        edge[until] -= 1
        b = np.where(np.cumsum(edge[:-1], dtype=np.int8) > 0, np.uint8(32), b)
    if not _ALLOWED[b].all():
        return None
    space, single = _SPACE[b], _SINGLE[b]
    begins = ~space
    begins[1:] &= space[:-1] | single[:-1] | single[1:]
    starts = np.flatnonzero(begins)
    if len(starts) == 0:
        return (np.zeros(0, dtype=np.int8), np.zeros(0, dtype=np.int32), np.zeros(0),
                np.zeros(0, dtype=bool), np.zeros(0, dtype=np.int32),
                np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.int32),
                np.zeros((0, 8), dtype=np.uint8))
    head = b[starts]
    kind = np.full(len(starts), WORD, dtype=np.int8)
    kind[NUM_START[head]] = NUM
    kind[head == 58] = COLON
    kind[head == 42] = STAR
    # What each token's bytes (and the blanks after it) hold.
    has = np.bitwise_or.reduceat(_CLASS[b], starts)
    is_word, is_num = kind == WORD, kind == NUM
    if np.any(is_word & (has & 1 > 0)) or np.any(is_num & (has & 2 > 0)):
        return None
    ends = starts + 1
    ends[:-1] = starts[1:]
    ends[-1] = len(b)
    ends -= np.add.reduceat(space, starts)  # drop the trailing blanks
    at_num, at_word = np.flatnonzero(is_num), np.flatnonzero(is_word)
    nums = token_bytes(b, starts[at_num], ends[at_num])
    names = token_bytes(b, starts[at_word], ends[at_word])
    if nums is None or names is None:
        return None
    value = np.full(len(starts), np.nan)
    try:  # numpy reads "S" text as float() does, to the bit
        value[at_num] = nums.view(f"S{nums.shape[1]}").ravel().astype(np.float64)
    except ValueError:  # a piece that starts like a number but is not one
        return None
    first, inverse = distinct_rows(names)
    word = np.full(len(starts), -1, dtype=np.int32)
    word[at_word] = inverse
    lines = (line + np.searchsorted(newlines, starts, side="right")).astype(np.int32)
    return (kind, lines, value, is_num & (has & 4 == 0), word,
            (starts + pos).astype(np.int32), (ends + pos).astype(np.int32), names[first])


def token_bytes(b: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray | None:
    """(n, W) bytes: row i the token ``b[starts[i]:ends[i]]``, zero after its end, W the
    longest rounded up to a multiple of 8; None if one is longer than MAX_TOKEN_BYTES
    (the chunk is then read by the token pattern)."""
    lengths = ends - starts
    longest = int(lengths.max()) if len(lengths) else 0
    if longest > MAX_TOKEN_BYTES:
        return None
    out = np.zeros((len(starts), max(8, -(-longest // 8) * 8)), dtype=np.uint8)
    last = len(b) - 1
    for j in range(longest):  # column j: each token's byte j
        col = b[np.minimum(starts + j, last)]
        col[lengths <= j] = 0
        out[:, j] = col
    return out


def distinct_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Of the rows of ``rows`` ((n, W) bytes, W a multiple of 8): the index of the first
    of each distinct row, and each row's position among those. By a 64-bit key per row
    (the row itself where W is 8; else a hash, checked, and the rows sorted as text if two
    distinct rows share one)."""
    words = rows.view(np.uint64)
    key = words[:, 0].copy()
    for k in range(1, words.shape[1]):
        key = key * np.uint64(0x9E3779B97F4A7C15) + words[:, k]  # wraps around
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    if words.shape[1] > 1 and not np.array_equal(words, words[first[inverse]]):
        _, first, inverse = np.unique(rows.view(f"S{rows.shape[1]}").ravel(),
                                      return_index=True, return_inverse=True)
    return first, inverse.astype(np.int32)


def tokenize_by_regex(text: str) -> Tokens:
    """Splits ``text`` into tokens line by line with the token pattern: tokens may touch
    ("0.5+0.5" is two numbers); a character that starts no token is reported."""
    texts: list[str] = []
    kinds: list[int] = []
    lines: list[int] = []
    for lineno, line in enumerate(text.split("\n"), start=1):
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
            texts.append(m.group())
            kinds.append(KIND_NAMES.index(m.lastgroup))
            lines.append(lineno)
            pos = m.end()
    kind = np.array(kinds, dtype=np.int8)
    value = np.array([float(t) if k == NUM else np.nan
                      for t, k in zip(texts, kinds, strict=True)])
    digits = np.array([k == NUM and t.isdigit() for t, k in zip(texts, kinds, strict=True)],
                      dtype=bool)
    # Every token's text goes in the word list (-1 ids are never needed here).
    words = list(dict.fromkeys(texts))
    ids = {w: i for i, w in enumerate(words)}
    word = np.array([ids[t] for t in texts], dtype=np.int32)
    empty = np.zeros(len(texts), dtype=np.int32)
    return Tokens(kind, np.array(lines, dtype=np.int32), value, digits, word, words, b"",
                   empty, empty)


def count_numbers(text: str) -> int:
    # The numbers in the text, counted without tokenizing it (a few ms per MB): a token
    # that starts with a digit, a sign or a point after a separator. Comments count too.
    b = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
    if len(b) == 0:
        return 0
    first = NUM_START[b]
    first[1:] &= byte_table(b" \t\r\n\f\v:")[b[:-1]]
    return int(np.count_nonzero(first))


# The statement shapes read a batch at a time (see _Parser.batch): each a token pattern
