"""Straightforward loop versions of the domain's equations, written from the paper (eqs. 1-5)
and docs/design.md and sharing no code with rover_mj.domain: the brute force of the tests and the
baseline of ``rover-mj bench domain``."""

from __future__ import annotations

import math

import numpy as np


def delta(a, b, delta_min):
    """Eq. 1 as docs/design.md fixes it: max(||a - b||, delta_min)."""
    return max(math.hypot(a[0] - b[0], a[1] - b[1]), delta_min)


def stepwise_g(traj, pois, values, r, dmin):
    """traj (T+1, R, 2) -> list of T+1 instantaneous G."""
    out = []
    for t in range(len(traj)):
        g = 0.0
        for j in range(len(pois)):
            best = min(delta(pois[j], traj[t][i], dmin) for i in range(len(traj[t])))
            if best <= r:
                g += values[j] / best
        out.append(g)
    return out


def episode_g(traj, pois, values, r, dmin, skip=None):
    """Eq. 2 over t = 0..T; ``skip`` removes one rover's whole trajectory."""
    g = 0.0
    for j in range(len(pois)):
        best = math.inf
        for t in range(len(traj)):
            for i in range(len(traj[t])):
                if i == skip:
                    continue
                best = min(best, delta(pois[j], traj[t][i], dmin))
        if best <= r:
            g += values[j] / best
    return g


def difference(traj, pois, values, r, dmin):
    g = episode_g(traj, pois, values, r, dmin)
    return [g - episode_g(traj, pois, values, r, dmin, skip=i) for i in range(len(traj[0]))]


def quadrant(px, py, x, y, heading):
    """Quadrant of point p seen from a rover at (x, y) with ``heading``, by atan2 as docs/design.md
    writes it: floor((atan2(y_b, x_b) mod 2 pi) / (pi / 2))."""
    dx, dy = px - x, py - y
    # Body frame: rotate the offset by -heading.
    xb = math.cos(-heading) * dx - math.sin(-heading) * dy
    yb = math.sin(-heading) * dx + math.cos(-heading) * dy
    ang = math.atan2(yb, xb) % (2 * math.pi)
    return int(ang // (math.pi / 2)) % 4


def state(rovers, headings, pois, values, dmin, poi_mask=None, see_rovers=True):
    """Eqs. 3 and 4: (R, 8)."""
    out = np.zeros((len(rovers), 8))
    for i, (x, y) in enumerate(rovers):
        if see_rovers:
            for k, (ox, oy) in enumerate(rovers):
                if k != i:
                    q = quadrant(ox, oy, x, y, headings[i])
                    out[i, q] += 1.0 / delta((ox, oy), (x, y), dmin)
        for j, (px, py) in enumerate(pois):
            if poi_mask is not None and not poi_mask[j]:
                continue
            q = quadrant(px, py, x, y, headings[i])
            out[i, 4 + q] += values[j] / delta((px, py), (x, y), dmin)
    return out


def kinematic_step(xy, heading, action, size):
    """One kinematic step of one rover: returns (new_xy, new_heading)."""
    ax, ay = action
    n = math.hypot(ax, ay)
    if n > 1:
        ax, ay = ax / n, ay / n
    wx = math.cos(heading) * ax - math.sin(heading) * ay
    wy = math.sin(heading) * ax + math.cos(heading) * ay
    nx = min(max(xy[0] + wx, 0.0), size)
    ny = min(max(xy[1] + wy, 0.0), size)
    new_heading = math.atan2(wy, wx) if (wx != 0 or wy != 0) else heading
    return (nx, ny), new_heading
