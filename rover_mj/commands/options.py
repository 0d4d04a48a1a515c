"""Argument types with ranges: a value outside them is refused by argparse, naming the flag.

Every numeric flag of the CLI has a range, so that no value reaches the computation that
would overflow, exhaust memory or run without end; the upper limits are far beyond any
sensible run and are stated in the message.
"""

from __future__ import annotations

import argparse
import math

from rover_mj.checks import SEED_MAX

__all__ = ["SEED_MAX", "floats", "ints", "lists", "seed"]


def ints(lo: int, hi: int):
    """Returns an argparse type: an integer in [lo, hi]."""
    def parse(text: str) -> int:
        try:
            value = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be an integer in [{lo}, {hi}], got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be an integer in [{lo}, {hi}], got {text}")
        return value

    parse.__name__ = "int"
    return parse


def floats(lo: float, hi: float, *, lo_open: bool = False):
    """Returns an argparse type: a finite number in [lo, hi] (or (lo, hi] if lo_open)."""
    where = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be a number in {where}, got {text!r}") from None
        if not (math.isfinite(value) and (lo < value if lo_open else lo <= value)
                and value <= hi):
            raise argparse.ArgumentTypeError(f"must be a finite number in {where}, got {text}")
        return value

    parse.__name__ = "float"
    return parse


seed = ints(0, SEED_MAX)


def lists(parse, what: str):
    """Returns an argparse type: comma-separated values, each of the type ``parse``, a bad
    one refused as one error naming ``what`` (e.g. "ints in [1, 10000]")."""
    def parse_list(text: str) -> tuple:
        try:
            return tuple(parse(x) for x in text.split(","))
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got "
                                             f"{text!r}") from None

    parse_list.__name__ = "list"
    return parse_list
