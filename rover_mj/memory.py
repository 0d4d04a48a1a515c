"""This process's resident memory, by kind (Linux's /proc).

:func:`resident` reads ``/proc/self/status``: the resident set (``VmRSS``), its peak so
far (``VmHWM``, what ``ru_maxrss`` and /usr/bin/time report), and how much of it is
anonymous memory (the heap: arrays, objects) and how much is mapped from files (shared
libraries: LLVM, which numba loads, is the largest, about 70 MiB; those pages are shared
and clean, so the system can drop them and read them again). Read after each part of a
command, the peak says which part set it. Elsewhere (no /proc) only the peak is known,
from ``ru_maxrss``, and the other figures are NaN.
"""

from __future__ import annotations

import math
import resource
import sys

__all__ = ["resident"]

_FIELDS = {"VmRSS": "rss_mb", "VmHWM": "peak_mb", "RssAnon": "anon_mb", "RssFile": "file_mb"}


def resident() -> dict[str, float]:
    """This process's memory in MiB: ``rss_mb``, ``peak_mb`` (since it started),
    ``anon_mb`` and ``file_mb``."""
    out = dict.fromkeys(_FIELDS.values(), math.nan)
    try:
        with open("/proc/self/status") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key in _FIELDS:
                    out[_FIELDS[key]] = int(value.split()[0]) / 1024  # kB
    except OSError:
        pass
    if math.isnan(out["peak_mb"]):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        out["peak_mb"] = peak / 2**20 if sys.platform == "darwin" else peak / 1024
    return out
