"""The low-level controller: from a 1 s body-frame displacement to (v, omega) commands.

Control law, for each rover, evaluated at the control rate (tens of Hz) on the pose
(x, y, theta) read from the physics:

1. At the start of a policy step, the waypoint is g = p0 + R(theta0) a: the commanded
   body-frame displacement a (norm <= 1) rotated by the heading at the start of the step,
   then clamped into [margin, size - margin]^2 so that the rover never aims into a wall.
2. At each control tick, the pose is first extrapolated by ``lookahead`` seconds at the
   current velocity and yaw rate (p' = p + lookahead v, theta' = theta + lookahead omega),
   which makes up for the zero-order hold between ticks and the speed loops' lag. With
   e = g - p', rho = |e| and alpha = wrap(atan2(e_y, e_x) - theta') in [-pi, pi], the
   bearing of the waypoint in the body frame:

   - far from the waypoint (rho >= near_radius), turn towards it and drive forwards::

         omega = sign(alpha) min(max_turn_rate, k_heading |alpha|, sqrt(2 angular_accel |alpha|))
         v     = min(max_speed, k_distance rho, sqrt(2 accel rho)) max(cos alpha, 0)^cos_power

     The square roots are braking profiles (the speed from which a constant deceleration
     stops exactly at the goal), the linear terms a proportional tail near it, and the
     cosine factor (cubed by default) makes the rover turn in place when the waypoint is
     behind and turn first, then drive, when it is to a side. So the rover ends the step
     facing about the way it went, as the kinematic twin does; it never reverses to reach
     a waypoint behind it, which would end the step facing backwards.
   - near it (rho < near_radius), stop turning and close the gap along the current
     heading, forwards or backwards: omega = 0 and v is the same profile times
     cos(alpha)^cos_power. So a small overshoot or a sideways residue does not make the
     rover spin round at the end of a step.

The rover (see assets/rover/rover.xml) takes ctrl = (v, omega) through its tendons, and
its speed loops saturate at the traction budget of 6 m/s^2 and about 50 rad/s^2.

Tracking error, measured for a unit command at bearing phi from rest (defaults,
timestep 0.01 s, 20 Hz): 0.02 m for phi = 0 and 30 degrees, 0.04 m at 60, 0.10 m at 90,
0.22 m at 120, 0.32 m at 150 and 0.43 m for a reversal. A sharp turn costs time: the
rover must first turn by |phi| (about 0.45 s for a reversal, limited by traction) before
it can drive, so what is left of the second is too short for a full metre. Over uniform
random commands the mean end-of-step error is 0.12 to 0.14 m; ``rover-mj bench physics``
and tests/test_physics_backend.py measure it.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from ..domain.engine import DEFAULT_ENGINE, check_engine
from .scene import ROVER_RADIUS

__all__ = ["ControllerConfig", "WaypointController"]


@dataclass(frozen=True)
class ControllerConfig:
    """Speed limits and gains of the waypoint controller (SI units).

    Attributes:
        max_speed: forward speed limit (m/s), at most the rover's ``forward`` ctrlrange.
        max_turn_rate: yaw rate limit (rad/s), at most the rover's ``turn`` ctrlrange.
        k_distance: proportional gain on distance (1/s).
        k_heading: proportional gain on bearing (1/s).
        accel: deceleration assumed by the linear braking profile (m/s^2).
        angular_accel: deceleration assumed by the angular braking profile (rad/s^2).
        near_radius: inside this distance the rover stops turning (m).
        lookahead: the pose is extrapolated this far ahead at the current velocity (s),
            to make up for the zero-order hold between ticks and the actuators' lag; about
            0.05 s + 1 / control rate (PhysicsRovers sets it so unless told otherwise).
        cos_power: v is scaled by cos(alpha) to this odd power; above 1 the rover turns
            further towards the waypoint before it speeds up, so it ends nearer it and
            with a heading nearer the direction of the step.
        margin: waypoints are clamped to [margin, size - margin]^2 (m); by default the
            rover's bumper radius plus 5 cm.
    """

    max_speed: float = 2.0
    max_turn_rate: float = 9.0
    k_distance: float = 8.0
    k_heading: float = 10.0
    accel: float = 5.0
    angular_accel: float = 30.0
    near_radius: float = 0.1
    lookahead: float = 0.1
    cos_power: int = 3
    margin: float = ROVER_RADIUS + 0.05

    def __post_init__(self) -> None:
        for field in ("max_speed", "max_turn_rate", "k_distance", "k_heading", "accel",
                      "angular_accel", "near_radius", "lookahead", "margin"):
            value = getattr(self, field)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ValueError(f"{field} must be a finite number > 0, got {value!r}")
        p = self.cos_power
        if not (isinstance(p, int) and p >= 1 and p % 2 == 1):
            raise ValueError(f"cos_power must be an odd int >= 1, got {p!r}")


class WaypointController:
    """The control law of the module docstring, vectorised over rovers.

    ``waypoints`` is called once a policy step, ``command`` once a control tick (from any
    thread: each has its own scratch buffers); both take
    and return arrays over rovers, with no Python loop over them: one team's (R,) rovers,
    or B teams' (B, R) at once (any leading shape N, the pose arrays ending in 2 where
    they hold x and y).

    ``engine``: ``"compiled"`` (the default) runs ``command`` as the loops of
    :mod:`rover_mj.physics.kernels` with numpy's ``arctan2`` and ``power`` between them,
    about 4x faster on a team's five rovers; ``"numpy"`` is the reference, ufuncs in place.
    The two give the same ctrl to the last bit where numpy's ``cos``, ``sin`` and
    ``hypot`` are the C library's (as on the machines of docs/speed.md).
    """

    def __init__(self, config: ControllerConfig | None = None,
                 engine: str = DEFAULT_ENGINE) -> None:
        self.config = config if config is not None else ControllerConfig()
        self.engine = check_engine(engine)
        # Scratch buffers by thread and the shape of the rover arrays (a batch steps groups
        # of teams, on several threads).
        self._buffers: dict[tuple, dict[str, np.ndarray]] = {}

    def __getstate__(self) -> dict:
        # The scratch buffers are views into each other (e0 into e, ...), which copying
        # would cut apart: a copy makes its own on first use.
        return {**self.__dict__, "_buffers": {}}

    def waypoints(self, xy: np.ndarray, heading: np.ndarray, a: np.ndarray,
                  size) -> np.ndarray:
        """Returns the (N, 2) world-frame waypoints p0 + R(theta0) a, clamped into the arena.

        ``xy`` (N, 2) and ``heading`` (N,) are the poses at the start of the step, ``a``
        (N, 2) the body-frame displacements, ``size`` the arena's side (a float, or for
        B teams' (B, R) rovers each team's, (B, 1, 1)).
        """
        c, s = np.cos(heading), np.sin(heading)
        g = np.empty(xy.shape)
        g[..., 0] = xy[..., 0] + c * a[..., 0] - s * a[..., 1]
        g[..., 1] = xy[..., 1] + s * a[..., 0] + c * a[..., 1]
        m = self.config.margin
        return np.clip(g, m, size - m, out=g)

    def command(self, xy: np.ndarray, heading: np.ndarray, velocity: np.ndarray,
                yaw_rate: np.ndarray, goal: np.ndarray,
                out: np.ndarray | None = None) -> np.ndarray:
        """Returns (N, 2) commands (v in m/s, omega in rad/s) towards ``goal`` (N, 2).

        ``xy`` (N, 2), ``heading`` (N,), ``velocity`` (N, 2, world frame) and ``yaw_rate``
        (N,) are the current state; ``out`` may be the actuators' ctrl array viewed as
        (N, 2), written in place. The pose is extrapolated by ``lookahead`` seconds at the
        current velocity, which makes up for the zero-order hold and the actuators' lag.
        """
        if out is None:
            out = np.empty(goal.shape)
        if self.engine == "compiled":
            return self._command_compiled(xy, heading, velocity, yaw_rate, goal, out)
        b = self._scratch(heading.shape)
        t = self.config.lookahead
        # In place, on preallocated buffers and column views: this runs tens of times per
        # simulated second, where numpy's per-call cost, not arithmetic, takes the time.
        e, x, alpha, tmp = b["e"], b["x"], b["alpha"], b["tmp"]
        np.multiply(velocity, -t, out=e)
        e += goal
        e -= xy
        np.hypot(b["e0"], b["e1"], out=b["rho"])
        np.arctan2(b["e1"], b["e0"], out=alpha)
        alpha -= heading
        np.multiply(yaw_rate, t, out=tmp)
        alpha -= tmp
        # Wrapped into [-pi, pi] by atan2(sin, cos); cos alpha is needed below anyway.
        cos_alpha = np.cos(alpha, out=b["cos"])
        np.sin(alpha, out=tmp)
        np.arctan2(tmp, cos_alpha, out=alpha)
        np.abs(alpha, out=b["abs_alpha"])
        # x = (rho, |alpha|) through min(gain x, sqrt(2 decel x), limit), both columns at
        # once, against constants of x's own shape (broadcasting costs a call as much again).
        lin, root = b["lin"], b["root"]
        np.multiply(x, b["gain"], out=lin)
        np.multiply(x, b["brake"], out=root)
        np.sqrt(root, out=root)
        np.minimum(lin, root, out=lin)
        np.minimum(lin, b["limit"], out=lin)
        # far is 1 outside near_radius, else 0: there v is gated by max(cos alpha, 0) and
        # omega is signed; inside, v takes cos alpha's sign (backing up) and omega is 0.
        far = np.greater_equal(b["rho"], self.config.near_radius, out=b["far"])
        np.maximum(cos_alpha, far - 1.0, out=tmp)
        np.power(tmp, self.config.cos_power, out=tmp)
        np.multiply(b["lin0"], tmp, out=out[..., 0])
        np.copysign(b["lin1"], alpha, out=tmp)
        np.multiply(tmp, far, out=out[..., 1])
        return out

    def _command_compiled(self, xy, heading, velocity, yaw_rate, goal, out) -> np.ndarray:
        """``command`` on the compiled stages: the reference's operations in its order."""
        b = self._scratch(heading.shape)
        if heading.ndim != 1:  # B teams' (B, R): the stages take rovers on one axis
            xy, velocity, goal = (v.reshape(-1, 2) for v in (xy, velocity, goal))
            heading, yaw_rate = heading.reshape(-1), yaw_rate.reshape(-1)
        s, c, row = b["stages"], b["constants"], b["rows"]
        # The commands straight into ``out`` where it can be seen as (N, 2) without a copy.
        flat_out = out if out.ndim == 2 else (
            out.reshape(-1, 2) if out.flags.c_contiguous else b["out"])
        k = b["kernels"]
        k.error_stage(velocity, goal, xy, c, s)
        np.arctan2(row["e_y"], row["e_x"], out=row["alpha"])
        k.bearing_stage(heading, yaw_rate, c, s)
        np.arctan2(row["gate"], row["cos"], out=row["alpha"])  # wrapped into [-pi, pi]
        k.profile_stage(c, s)
        np.power(row["gate"], self.config.cos_power, out=row["gate"])
        k.output_stage(s, flat_out)
        if flat_out is b["out"]:
            out[...] = flat_out.reshape(out.shape)
        return out

    def _scratch(self, n: tuple[int, ...]) -> dict[str, np.ndarray]:
        key = (threading.get_ident(), n)
        b = self._buffers.get(key)
        if b is None:
            b = self._buffers[key] = (self._compiled_scratch(n) if self.engine == "compiled"
                                      else self._numpy_scratch(n))
        return b

    def _numpy_scratch(self, n: tuple[int, ...]) -> dict[str, np.ndarray]:
        b = {name: np.empty((*n, 2)) for name in ("e", "x", "lin", "root")}
        b.update(alpha=np.empty(n), tmp=np.empty(n), far=np.empty(n), cos=np.empty(n))
        b.update(e0=b["e"][..., 0], e1=b["e"][..., 1], rho=b["x"][..., 0],
                 abs_alpha=b["x"][..., 1], lin0=b["lin"][..., 0], lin1=b["lin"][..., 1])
        # Per column (v, omega): proportional gain, 2 x braking deceleration, limit.
        c = self.config
        for name, pair in (("gain", (c.k_distance, c.k_heading)),
                           ("brake", (2 * c.accel, 2 * c.angular_accel)),
                           ("limit", (c.max_speed, c.max_turn_rate))):
            b[name] = np.tile(pair, (*n, 1))
        return b

    def _compiled_scratch(self, n: tuple[int, ...]) -> dict:
        """The compiled stages' scratch rows (and views of them by name), constants and
        an (N, 2) output for an ``out`` that cannot be seen as (N, 2)."""
        from . import kernels

        c, size = self.config, int(np.prod(n))
        stages = np.empty((len(kernels.ROWS), size))
        values = {"lookahead": c.lookahead, "k_distance": c.k_distance,
                  "k_heading": c.k_heading, "2 accel": 2 * c.accel,
                  "2 angular_accel": 2 * c.angular_accel, "max_speed": c.max_speed,
                  "max_turn_rate": c.max_turn_rate, "near_radius": c.near_radius}
        return {"kernels": kernels, "stages": stages,
                "rows": dict(zip(kernels.ROWS, stages, strict=True)),
                "constants": np.array([values[k] for k in kernels.CONSTANTS]),
                "out": np.empty((size, 2))}
