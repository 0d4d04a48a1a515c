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

The reader is :mod:`.tokens` (the file's tokens as arrays) then :mod:`.parser` (the
statements, into a :class:`~rover_mj.pomdp.model.POMDP`); :mod:`.writer` writes a model
back.
"""

from .parser import parse_pomdp, read_pomdp
from .tokens import PomdpFormatError
from .writer import format_pomdp, write_pomdp

__all__ = ["PomdpFormatError", "format_pomdp", "parse_pomdp", "read_pomdp", "write_pomdp"]
