"""Compiled stages of the waypoint controller (numba, cached on disk).

:meth:`rover_mj.physics.control.WaypointController.command` runs at every control tick of
every team, on five rovers or so, where numpy's cost per call, not the arithmetic, takes
the time: the numpy reference makes 22 ufunc calls a tick. With ``engine="compiled"`` the
same law is four loops over the rovers and three numpy calls between them: the two
``arctan2`` and the ``power``. Those stay numpy's because numpy's own vectorised
``arctan2`` and ``power`` round differently from the C library's that a compiled loop
calls, in the last bit for a few per cent of arguments; ``cos``, ``sin``, ``hypot`` and
``sqrt`` are the C library's (or exact) in both. Each stage does the reference's operations
in its order, so on a machine where those elementwise functions agree the two engines give
the same ctrl to the last bit (tests/test_physics_control.py checks both).

The stages share one scratch array ``s`` (:data:`ROWS` rows, a column a rover) and the
law's constants ``c`` (:data:`CONSTANTS`), so that each call passes few arguments: on five
rovers, numba's dispatch of each array argument costs about as much as the loop. The
rovers' own arrays are (N, 2) and (N,), views or contiguous.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["CONSTANTS", "ROWS", "bearing_stage", "error_stage", "output_stage",
           "profile_stage"]

JIT = {"cache": True, "nogil": True}

#: The scratch rows: the error e = (e_x, e_y) and rho = |e|; the bearing alpha; its cosine;
#: its sine, then the gate max(cos alpha, far - 1) and its power; the speed profiles of v
#: and omega; far (1 outside near_radius, else 0).
ROWS = ("e_x", "e_y", "rho", "alpha", "cos", "gate", "lin_v", "lin_omega", "far")
E_X, E_Y, RHO, ALPHA, COS, GATE, LIN_V, LIN_OMEGA, FAR = range(len(ROWS))

#: The law's constants, in the order of ``c``.
CONSTANTS = ("lookahead", "k_distance", "k_heading", "2 accel", "2 angular_accel",
             "max_speed", "max_turn_rate", "near_radius")


@njit(**JIT)
def error_stage(velocity, goal, xy, c, s):
    """e = goal - (xy + lookahead velocity), in the reference's order, and rho = |e|."""
    t = c[0]
    for i in range(s.shape[1]):
        e_x = velocity[i, 0] * -t + goal[i, 0] - xy[i, 0]
        e_y = velocity[i, 1] * -t + goal[i, 1] - xy[i, 1]
        s[E_X, i] = e_x
        s[E_Y, i] = e_y
        s[RHO, i] = math.hypot(e_x, e_y)


@njit(**JIT)
def bearing_stage(heading, yaw_rate, c, s):
    """The bearing (atan2 of e, in ``s[ALPHA]``) minus the extrapolated heading, as its
    cosine and sine (``s[COS]``, ``s[GATE]``; the caller wraps it with atan2(sin, cos))."""
    t = c[0]
    for i in range(s.shape[1]):
        a = s[ALPHA, i] - heading[i]
        a -= yaw_rate[i] * t
        s[COS, i] = math.cos(a)
        s[GATE, i] = math.sin(a)


@njit(**JIT)
def profile_stage(c, s):
    """The speed profiles min(gain x, sqrt(2 decel x), limit) of x = (rho, |alpha|), far,
    and the gate max(cos alpha, far - 1) that the caller raises to the cosine power."""
    for i in range(s.shape[1]):
        x_v = s[RHO, i]
        x_omega = abs(s[ALPHA, i])
        s[LIN_V, i] = min(min(x_v * c[1], math.sqrt(x_v * c[3])), c[5])
        s[LIN_OMEGA, i] = min(min(x_omega * c[2], math.sqrt(x_omega * c[4])), c[6])
        far = 1.0 if x_v >= c[7] else 0.0
        s[FAR, i] = far
        s[GATE, i] = max(s[COS, i], far - 1.0)


@njit(**JIT)
def output_stage(s, out):
    """out = (lin_v gate, copysign(lin_omega, alpha) far): the commands (v, omega)."""
    for i in range(s.shape[1]):
        out[i, 0] = s[LIN_V, i] * s[GATE, i]
        out[i, 1] = math.copysign(s[LIN_OMEGA, i], s[ALPHA, i]) * s[FAR, i]
