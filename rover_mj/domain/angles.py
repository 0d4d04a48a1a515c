"""Angles: the one wrap into [-pi, pi) of the domain, the physics and the renders."""

from __future__ import annotations

import numpy as np

__all__ = ["wrap_angle"]


def wrap_angle(angle):
    """Returns ``angle`` (rad, any shape) wrapped into [-pi, pi): a heading difference
    the short way round."""
    return np.mod(np.asarray(angle, dtype=np.float64) + np.pi, 2 * np.pi) - np.pi
