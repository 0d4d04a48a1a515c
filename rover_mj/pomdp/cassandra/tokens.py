"""The tokenizer of Cassandra's ``.pomdp`` format: the file's tokens as arrays.

The usual file (every whitespace-separated piece one token) is split a megabyte of lines
at a time with numpy over its bytes (token starts, kinds, line numbers, the checks that
each piece is one token); names are ids into one list, numbers one float array: no
object per token. Any other text (tokens that touch, characters the format has no use
for) goes through the token pattern line by line, which also says what is wrong.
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


def tokenize(text: str) -> Tokens:
    """Splits ``text`` into tokens, vectorised over its bytes a chunk of lines at a time.
    A text whose every whitespace-separated piece is one token (the usual case) is split
    so; any other (tokens that touch, characters the format has no use for) goes through
    :func:`tokenize_by_regex`, which also says what is wrong."""
    data = text.encode("utf-8")
    words: dict[str, int] = {}
    chunks = []
    pos, line = 0, 1
    while pos < len(data):
        stop = data.find(b"\n", min(pos + CHUNK_BYTES, len(data)))
        stop = len(data) if stop < 0 else stop + 1
        chunk = tokenize_chunk(data, pos, stop, line, words)
        if chunk is None:
            return tokenize_by_regex(text)
        chunks.append(chunk)
        line += data.count(b"\n", pos, stop)
        pos = stop
    parts = [np.concatenate([c[k] for c in chunks]) if chunks else np.zeros(0, dtype=dt)
             for k, dt in enumerate((np.int8, np.int32, np.float64, bool, np.int32,
                                     np.int32, np.int32))]
    kind, lines, value, digits, word, begin, end = parts
    return Tokens(kind, lines, value, digits, word, list(words), data, begin, end)


def tokenize_chunk(data: bytes, pos: int, stop: int, line: int, words: dict[str, int]):
    """The tokens of ``data[pos:stop]`` (whole lines, the first one ``line``) as arrays,
    adding new names to ``words``; None if the chunk needs the regex tokenizer."""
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
                np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.int32))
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
    pieces = b.tobytes().decode("ascii").replace(":", " : ").replace("*", " * ").split()
    if len(pieces) != len(starts):
        return None
    at_num, at_word = np.flatnonzero(is_num), np.flatnonzero(is_word)
    value = np.full(len(starts), np.nan)
    try:
        value[at_num] = np.fromiter(map(float, map(pieces.__getitem__, at_num.tolist())),
                                    dtype=np.float64, count=len(at_num))
    except ValueError:  # a piece that starts like a number but is not one
        return None
    names = list(map(pieces.__getitem__, at_word.tolist()))
    del pieces
    for name in set(names).difference(words):
        words[name] = len(words)
    word = np.full(len(starts), -1, dtype=np.int32)
    word[at_word] = np.fromiter(map(words.__getitem__, names), dtype=np.int32,
                                count=len(names))
    lines = (line + np.searchsorted(newlines, starts, side="right")).astype(np.int32)
    return (kind, lines, value, is_num & (has & 4 == 0), word,
            (starts + pos).astype(np.int32), (ends + pos).astype(np.int32))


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
