"""What is drawn over MuJoCo's view of a mission: the line of text, the timeline, labels.

Colours are RGB tuples (frames are RGB). The same colour means the same event everywhere:
yellow the change (the target first observed), red a request for help, green the
operator's update.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["CHANGE_RGB", "REQUEST_RGB", "UPDATE_RGB", "Timeline", "draw_label", "text_band"]

FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX
TEXT_RGB = (235, 235, 235)
DIM_RGB = (140, 140, 140)
CHANGE_RGB = (245, 200, 40)
REQUEST_RGB = (235, 45, 45)
UPDATE_RGB = (70, 210, 100)
ADJUST_RGB = (80, 170, 255)  # the team's own adjustment (team rule "adjust")
BAND_RGB = (22, 22, 24)
BACKDROP = 0.4  # the brightness left under the corner labels


def _scale(height: int) -> float:
    """Returns the font scale that fits a strip ``height`` pixels tall."""
    return height / 59.0


def _put(img, text: str, org: tuple[int, int], scale: float, color, thickness: int = 1) -> int:
    """Draws ``text`` with its baseline at ``org``; returns the x just after it."""
    import cv2

    cv2.putText(img, text, org, FONT, scale, color, thickness, cv2.LINE_AA)
    (w, _), _ = cv2.getTextSize(text, FONT, scale, thickness)
    return org[0] + w


def text_band(out: np.ndarray, pieces: list[tuple[str, tuple[int, int, int]]]) -> None:
    """Fills ``out`` (band height, width, 3) with one line of coloured text pieces."""
    out[:] = BAND_RGB
    h = out.shape[0]
    scale = _scale(h)
    x, y = max(4, h // 4), int(h * 0.7)
    gap = max(6, int(h * 0.6))
    for text, color in pieces:
        x = _put(out, text, (x, y), scale, color) + gap


def draw_label(img: np.ndarray, lines: list[tuple[str, tuple[int, int, int]]], *,
               corner: str = "left", line_height: int = 16, boxed: bool = False) -> None:
    """Draws lines of text at the top-left (or top-right) corner of ``img``; ``boxed`` puts
    them in a filled box of each line's colour with white text (for alerts), otherwise the
    scene behind them is darkened to ``BACKDROP`` of its brightness, so that they read
    over trails and bodies."""
    import cv2

    scale = line_height / 40.0
    thickness = 2 if boxed else 1
    y = line_height + 2
    if not boxed and lines:
        w = max(cv2.getTextSize(text, FONT, scale, thickness)[0][0] for text, _ in lines)
        x0 = 2 if corner == "left" else max(img.shape[1] - w - 14, 0)
        y1 = min(line_height * len(lines) + line_height // 2 + 2, img.shape[0])
        x1 = min(x0 + w + 10, img.shape[1])
        patch = img[0:y1, x0:x1]
        patch[:] = (patch * BACKDROP).astype(np.uint8)
    for text, color in lines:
        (w, th), base = cv2.getTextSize(text, FONT, scale, thickness)
        x = 6 if corner == "left" else img.shape[1] - w - 10
        if boxed:
            cv2.rectangle(img, (x - 5, y - th - 5), (x + w + 5, y + base + 2), color, -1)
            _put(img, text, (x, y), scale, (255, 255, 255), thickness)
            y += th + base + 12
        else:
            _put(img, text, (x, y), scale, color, thickness)
            y += line_height


class Timeline:
    """The mission's timeline: the running average (symlog), the change, requests, update.

    Both the revealed and the unrevealed strip are drawn once; a frame at time t copies
    the revealed columns up to t, so a frame costs a slice copy.
    """

    def __init__(self, width: int, height: int, running_average: np.ndarray,
                 change_time: int | None, requests: list[int], update_time: int | None,
                 *, linthresh: float = 0.01) -> None:
        import cv2

        self.width, self.height = int(width), int(height)
        self.duration = len(running_average) - 1
        self.x0, self.x1 = 8, self.width - 9
        label_h = max(6, self.height // 4)
        top, bottom = 3, self.height - label_h - 3
        empty = np.empty((self.height, self.width, 3), np.uint8)
        empty[:] = BAND_RGB
        cv2.rectangle(empty, (self.x0, top), (self.x1, bottom), (38, 38, 42), -1)
        scale = label_h / 30.0
        ticks = _ticks(self.duration)
        for t in ticks:
            x = self.x(t)
            cv2.line(empty, (x, bottom), (x, bottom + 2), DIM_RGB, 1)
            text = f"{t:g} s" if t == ticks[-1] else f"{t:g}"
            (w, _), _ = cv2.getTextSize(text, FONT, scale, 1)
            _put(empty, text, (min(max(x - w // 2, 0), self.width - w - 1), self.height - 2),
                 scale, DIM_RGB)
        full = empty.copy()
        if change_time is not None:  # the mission after the change, tinted
            cv2.rectangle(full, (self.x(change_time), top), (self.x1, bottom), (60, 52, 30), -1)
        # Symlog, as in Fig. 1: linear below linthresh, logarithmic above.
        y = np.log10(1 + np.asarray(running_average, float) / linthresh)
        y = y / max(float(y.max()), 1e-9)
        t = np.arange(self.duration + 1)
        px = self.x0 + (self.x1 - self.x0) * t / max(self.duration, 1)
        py = bottom - 2 - (bottom - top - 4) * y
        pts = np.round(np.stack([px, py], axis=1) * 16).astype(np.int32)
        cv2.polylines(full, [pts], False, (215, 215, 215), 1, cv2.LINE_AA, shift=4)
        if change_time is not None:
            cv2.line(full, (self.x(change_time), top), (self.x(change_time), bottom),
                     CHANGE_RGB, 1)
        if update_time is not None and update_time <= self.duration:
            cv2.line(full, (self.x(update_time), top), (self.x(update_time), bottom),
                     UPDATE_RGB, 1)
        for r in requests:
            cv2.line(full, (self.x(r), top), (self.x(r), bottom), REQUEST_RGB, 2)
        self._empty, self._full = empty, full
        self._top, self._bottom = top, bottom

    def x(self, t: float) -> int:
        """Returns the column of mission time ``t``."""
        return int(round(self.x0 + (self.x1 - self.x0) * t / max(self.duration, 1)))

    def draw(self, out: np.ndarray, t: float) -> None:
        """Writes the timeline at mission time ``t`` into ``out`` (height, width, 3)."""
        c = self.x(t) + 1
        out[:, :c] = self._full[:, :c]
        out[:, c:] = self._empty[:, c:]
        x = c - 1
        out[self._top:self._bottom + 1, max(x - 1, 0):x + 1] = 255  # the cursor


def _ticks(duration: int) -> list[float]:
    """Returns round tick times from 0 to ``duration`` (about five)."""
    if duration <= 0:
        return [0.0]
    raw = duration / 5
    step = 10 ** math.floor(math.log10(raw))
    step = next(s * step for s in (1, 2, 5, 10) if s * step >= raw)
    ticks = list(np.arange(0, duration + 1e-9, step))
    if duration - ticks[-1] > 0.4 * step:
        ticks.append(float(duration))
    else:
        ticks[-1] = float(duration)
    return [float(t) for t in ticks]
