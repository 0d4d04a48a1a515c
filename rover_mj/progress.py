"""Progress of long stages: a bar on a terminal, a line every few seconds in a log.

Training epochs, the experiment's mission seconds, the frames of a video and the cells of a
sweep all report through :class:`Progress`, so a user watching a terminal sees a bar and a
user reading a log (CI, ``nohup``, a pipe) sees lines such as::

    train: 400/1000 epochs, 9 s, about 13 s left

The estimate of the rest comes from the rate after the first update: the first unit's time
also holds what is done once (compiling the numba kernels, starting Ray, forking the
workers), so that no estimate is shown until a second update has come. Nothing is printed
for stages that end within ``quiet`` seconds.
"""

from __future__ import annotations

import os
import sys
import time
from typing import TextIO

from rover_mj.processes import check_stop

__all__ = ["Progress", "format_seconds"]


def format_seconds(seconds: float) -> str:
    """Returns ``seconds`` as ``"42 s"``, ``"3 min 20 s"`` or ``"9 h 23 min"``."""
    s = max(0, round(seconds))
    if s < 120:
        return f"{s} s"
    if s < 7200:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s // 60 % 60:02d} min"


class Progress:
    """Counts units of work done out of ``total`` and shows it.

    On a terminal (``stream.isatty()``) it draws a tqdm bar that is removed at the end; in
    any other stream it writes one line at most every ``every`` seconds, and a last line at
    :meth:`close` when any line was written and the count has moved since the last one.
    ``ROVER_MJ_PROGRESS=0`` turns it off, ``ROVER_MJ_PROGRESS=lines`` forces lines on a
    terminal. Use as a context manager or call :meth:`close`.
    """

    def __init__(self, total: int, desc: str, unit: str = "steps", *,
                 stream: TextIO | None = None, every: float = 5.0, quiet: float = 3.0,
                 enabled: bool = True) -> None:
        self.total, self.desc, self.unit = int(total), desc, unit
        self.stream = stream if stream is not None else sys.stderr
        self.every, self.quiet = float(every), float(quiet)
        self.done = 0
        self.postfix = ""
        self.t0 = time.perf_counter()
        self._last = self.t0
        self._first: tuple[float, int] | None = None  # (time, done) at the first update
        self._lines = 0
        self._shown = 0  # the units done at the last line written
        self._bar = None
        mode = os.environ.get("ROVER_MJ_PROGRESS", "auto")
        self.enabled = enabled and mode != "0" and self.total > 0
        if self.enabled and mode != "lines" and _isatty(self.stream):
            from tqdm import tqdm

            # tqdm's own rate and estimate would count the first unit: ours are shown
            # after the postfix instead.
            self._bar = tqdm(total=self.total, desc=desc, unit=unit.rstrip("s") or unit,
                             file=self.stream, leave=False, mininterval=0.5,
                             bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} "
                                        "[{elapsed}{postfix}]")

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def update(self, n: int = 1, postfix: str | None = None) -> None:
        """Adds ``n`` units done; ``postfix`` (e.g. ``"best G 9.1"``) is shown after them.
        Raises KeyboardInterrupt where the command took a stop signal whose own
        KeyboardInterrupt was swallowed on the way (:func:`rover_mj.processes.check_stop`)."""
        check_stop()
        now = time.perf_counter()
        self.done += n
        if self._first is None:
            self._first = (now, self.done)
        if postfix is not None:
            self.postfix = postfix
        if not self.enabled:
            return
        if self._bar is not None:
            left = self._left()
            self._bar.set_postfix_str(", ".join(x for x in (left, self.postfix) if x),
                                      refresh=False)
            self._bar.update(n)
            return
        if now - self._last >= self.every and now - self.t0 >= self.quiet:
            self._last = now
            self._write()

    def remaining(self) -> float | None:
        """The seconds the rest should take at the rate since the first update; None until
        that rate is known (a second update) and once all is done."""
        if self._first is None or not self._first[1] < self.done < self.total:
            return None
        t1, d1 = self._first
        return (time.perf_counter() - t1) * (self.total - self.done) / (self.done - d1)

    def _left(self) -> str:
        left = self.remaining()
        return "" if left is None else f"about {format_seconds(left)} left"

    def line(self) -> str:
        """Returns the progress as one line: done/total, elapsed, the estimate of the rest
        where it is known."""
        left = self._left()
        text = (f"{self.desc}: {self.done}/{self.total} {self.unit}, "
                f"{format_seconds(self.elapsed)}{', ' + left if left else ''}")
        return text + (f" ({self.postfix})" if self.postfix else "")

    def _write(self) -> None:
        self._lines += 1
        self._shown = self.done
        print(self.line(), file=self.stream, flush=True)

    def close(self) -> None:
        """Removes the bar, or writes the last line where lines were written and the last
        of them is not the last count."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self.enabled and self._lines and self._shown != self.done:
            self._write()
        self.enabled = False


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
