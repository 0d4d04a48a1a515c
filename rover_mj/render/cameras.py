"""Cameras that follow a recorded mission, and the wheel angles that its poses imply.

- ``oblique``: a perspective camera 45 degrees above the floor, looking north at the
  team. It frames the largest group of rovers that are together (within ``GROUP_REACH``
  of one of them: the whole team when it is together, the biggest cluster when the
  rovers spread out to different POIs; it moves to another group only when that one is
  larger), aiming at the group's centroid and backing off until the group fits, both
  smoothed over ``SMOOTH_S`` seconds of the record (the whole record is known, so the
  smoothing is centred: the camera neither lags nor jitters) within each stretch of one
  group; a change of group is a cut, not a pan over empty floor. The framed radius is
  clamped to ``OBLIQUE_RADIUS``, so the rovers stay large enough to show their bodies
  and wheels.
- ``chase``: a camera ``CHASE_DISTANCE`` behind one rover (or the team's centroid),
  ``CHASE_SIDE`` to its left and ``CHASE_ELEVATION`` above it, looking along its
  heading smoothed over ``CHASE_SMOOTH_S`` seconds. It aims at the rover's interpolated
  position itself, so the rover stays at the centre of the image.

Records hold each rover's pose once a second, not its wheels: :func:`wheel_angles` rolls
the wheels along the recorded path without slipping (a differential drive's wheels turn
by (ds -/+ W/2 dtheta) / r), which is what the physics does up to its small slip.
"""

from __future__ import annotations

import math

import numpy as np

from rover_mj.domain.angles import wrap_angle

__all__ = ["CHASE_DISTANCE", "CHASE_ELEVATION", "OBLIQUE_ELEVATION", "OBLIQUE_RADIUS",
           "CameraRig", "group_centres", "lerp_steps", "smooth",
           "wheel_angles"]

OBLIQUE_ELEVATION = 45.0  # degrees above the floor
OBLIQUE_RADIUS = (3.0, 7.0)  # m: the framed radius around the centroid, clamped
OBLIQUE_MARGIN = 1.5  # m added to the group's radius
GROUP_REACH = 10.0  # m: rovers this close to a group's first rover are in the group
SMOOTH_S = 5  # s either side: the oblique camera's smoothing
CHASE_DISTANCE = 2.5  # m from the followed rover (a rover is 0.5 m across)
CHASE_TEAM_DISTANCE = 7.0  # m from the team's centroid
CHASE_ELEVATION = 20.0  # degrees above the floor
CHASE_SIDE = 35.0  # degrees to the rover's left of straight behind: its left wheel shows
CHASE_SMOOTH_S = 2  # s either side: the chase camera's heading smoothing
AIM_HEIGHT = 0.1  # m: the cameras aim this high above the floor (a rover's deck)


def smooth(series: np.ndarray, half: int) -> np.ndarray:
    """Returns the centred moving average of ``series`` (T, ...) over 2 ``half`` + 1 steps
    along axis 0, its ends padded with the first and last values."""
    x = np.asarray(series, dtype=np.float64)
    if half <= 0 or x.shape[0] < 2:
        return x.copy()
    pad = np.concatenate([np.repeat(x[:1], half, axis=0), x, np.repeat(x[-1:], half, axis=0)])
    c = np.cumsum(np.concatenate([np.zeros((1,) + x.shape[1:]), pad]), axis=0)
    k = 2 * half + 1
    return (c[k:] - c[:-k]) / k


def _running_max(x: np.ndarray, half: int) -> np.ndarray:
    """Returns the maximum of ``x`` (T,) over each centred window of 2 ``half`` + 1 steps."""
    pad = np.concatenate([np.full(half, x[0]), x, np.full(half, x[-1])])
    windows = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1)
    return windows.max(axis=1)


def group_centres(positions: np.ndarray,
                  reach: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (centre (T+1, 2), radius (T+1,), anchor (T+1,)) of the group that the
    oblique camera frames at each step: the rovers within ``reach`` of an anchor rover, the
    anchor being the one with the most rovers within reach (the lowest index among equals),
    kept from step to step until another has strictly more. The radius is the largest
    distance of a member from the centre."""
    xy = np.asarray(positions, dtype=np.float64)
    near = np.linalg.norm(xy[:, :, None] - xy[:, None, :], axis=-1) <= reach  # (T+1, R, R)
    counts = near.sum(axis=-1)
    centre = np.empty((xy.shape[0], 2))
    radius = np.empty(xy.shape[0])
    anchors = np.empty(xy.shape[0], dtype=np.int64)
    anchor = int(np.argmax(counts[0]))
    for t in range(xy.shape[0]):
        if counts[t, anchor] < counts[t].max():
            anchor = int(np.argmax(counts[t]))
        members = xy[t, near[t, anchor]]
        centre[t] = members.mean(axis=0)
        radius[t] = np.linalg.norm(members - centre[t], axis=-1).max()
        anchors[t] = anchor
    return centre, radius, anchors


def _smooth_runs(series: np.ndarray, runs: np.ndarray, half: int) -> np.ndarray:
    """Returns ``series`` smoothed (``smooth``) within each run of equal ``runs`` values."""
    out = np.empty_like(np.asarray(series, dtype=np.float64))
    edges = np.flatnonzero(np.diff(runs)) + 1
    for a, b in zip(np.r_[0, edges], np.r_[edges, len(runs)], strict=True):
        out[a:b] = smooth(series[a:b], half)
    return out


def wheel_angles(positions: np.ndarray, headings: np.ndarray, track: float,
                 radius: float) -> np.ndarray:
    """Returns (T+1, R, 2) each rover's (left, right) wheel angle (rad, from 0 at t = 0)
    rolling without slip along the recorded poses: per step, ds is the displacement along
    the mean heading and dtheta the heading change (the short way round), and the wheels
    turn by (ds - track/2 dtheta) / radius and (ds + track/2 dtheta) / radius."""
    xy = np.asarray(positions, dtype=np.float64)
    th = np.asarray(headings, dtype=np.float64)
    dtheta = wrap_angle(np.diff(th, axis=0))  # (T, R)
    mid = th[:-1] + 0.5 * dtheta
    d = np.diff(xy, axis=0)
    ds = d[..., 0] * np.cos(mid) + d[..., 1] * np.sin(mid)
    turn = 0.5 * track * dtheta
    steps = np.stack([ds - turn, ds + turn], axis=-1) / radius  # (T, R, 2)
    return np.concatenate([np.zeros((1,) + steps.shape[1:]), np.cumsum(steps, axis=0)])


def lerp_steps(series: np.ndarray, t: float) -> np.ndarray:
    """Returns ``series`` (T+1, ...) at time ``t``, linear between integer steps."""
    s, frac = _step(series, t)
    if frac <= 0:
        return series[s]
    return series[s] + frac * (series[s + 1] - series[s])


def _step(series: np.ndarray, t: float) -> tuple[int, float]:
    """Returns (s, frac): ``t`` clipped to the series' steps, as the step before it and
    the fraction of the way to the next (0 at the last step)."""
    last = series.shape[0] - 1
    t = min(max(float(t), 0.0), float(last))
    s = min(int(math.floor(t)), last)
    return s, (0.0 if s == last else t - s)


def lerp_pose(positions: np.ndarray, headings: np.ndarray, t: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Returns (xy (R, 2), heading (R,)) at mission time ``t`` of recorded poses
    (positions (T+1, R, 2), headings (T+1, R)), linear between steps, headings the short
    way round."""
    s, frac = _step(headings, t)
    if frac <= 0:
        return positions[s], headings[s]
    return (lerp_steps(positions, t),
            headings[s] + frac * wrap_angle(headings[s + 1] - headings[s]))


class CameraRig:
    """Where the ``oblique`` or ``chase`` camera is at each moment of a recorded mission.

    ``rover`` picks the rover that ``chase`` follows (None: the team's centroid);
    ``fovy`` (degrees) and ``aspect`` (width / height) are the image's, for the oblique
    camera's framing. ``pose(t, xy)`` returns (eye, target) in world coordinates (m), ``xy``
    being the rovers' positions (R, 2) at ``t``.
    """

    def __init__(self, positions: np.ndarray, headings: np.ndarray, camera: str, *,
                 rover: int | None = None, fovy: float = 45.0, aspect: float = 4 / 3) -> None:
        if camera not in ("oblique", "chase"):
            raise ValueError(f"camera must be oblique or chase for a CameraRig, got {camera!r}")
        xy = np.asarray(positions, dtype=np.float64)
        n = xy.shape[1]
        if rover is not None and not (int(rover) == rover and 0 <= rover < n):
            raise ValueError(f"rover must be None or in [0, {n - 1}], got {rover!r}")
        self.camera, self.rover = camera, None if rover is None else int(rover)
        if camera == "oblique":
            centre, spread, anchor = group_centres(xy, GROUP_REACH)
            self._centre = _smooth_runs(centre, anchor, SMOOTH_S)
            radius = _smooth_runs(_running_max(spread, SMOOTH_S), anchor,
                                  SMOOTH_S) + OBLIQUE_MARGIN
            radius = np.clip(radius, *OBLIQUE_RADIUS)
            # The framed disc, seen at the elevation, must fit the image's height and width.
            half_v = math.tan(math.radians(fovy) / 2)
            el = math.radians(OBLIQUE_ELEVATION)
            self._distance = radius * max(math.sin(el) / half_v, 1.0 / (aspect * half_v))
            self._elevation = el
        else:
            th = np.asarray(headings, dtype=np.float64)
            if self.rover is None:
                yaw = np.arctan2(np.sin(th).mean(axis=1), np.cos(th).mean(axis=1))
                self._distance_m = CHASE_TEAM_DISTANCE
            else:
                yaw = th[:, self.rover]
                self._distance_m = CHASE_DISTANCE
            self._yaw = smooth(np.unwrap(yaw), CHASE_SMOOTH_S)
            self._elevation = math.radians(CHASE_ELEVATION)

    def pose(self, t: float, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Returns (eye (3,), target (3,)) at mission time ``t``."""
        el = self._elevation
        if self.camera == "oblique":
            cx, cy = lerp_steps(self._centre, t)
            d = float(lerp_steps(self._distance, t))
            target = np.array([cx, cy, AIM_HEIGHT])
            eye = target + d * np.array([0.0, -math.cos(el), math.sin(el)])
            return eye, target
        xy = np.asarray(xy, dtype=np.float64)
        cx, cy = xy.mean(axis=0) if self.rover is None else xy[self.rover]
        yaw = float(lerp_steps(self._yaw, t)) - math.radians(CHASE_SIDE)
        d = self._distance_m
        target = np.array([cx, cy, AIM_HEIGHT])
        back = np.array([-math.cos(yaw) * math.cos(el), -math.sin(yaw) * math.cos(el),
                         math.sin(el)])
        return target + d * back, target
