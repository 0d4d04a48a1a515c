"""PhysicsRovers: the rover domain on MuJoCo, with the same interface as KinematicRovers."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from rover_mj.domain import World, check_displacements, clip_displacements, stack_worlds
from rover_mj.domain.clearance import clear_rovers
from rover_mj.domain.engine import DEFAULT_ENGINE

from .control import ControllerConfig, WaypointController
from .scene import build_scene, rover_limits, show_obstacle

__all__ = ["PhysicsRovers"]

QPOS_PER_ROVER = 9  # free joint (7) + two wheel hinges
QVEL_PER_ROVER = 8  # free joint (6: world-frame linear, body-frame angular) + two hinges
BODIES_PER_ROVER = 3  # chassis and two wheels
CTRL_PER_ROVER = 2  # forward (v), turn (omega)
_UNSTABLE = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                              mujoco.mjtWarning.mjWARN_BADQACC)]


def _yaw(q: np.ndarray) -> np.ndarray:
    """Returns the (R,) headings of free-joint qpos rows ``q`` (R, >= 7): the yaw of the
    chassis x axis projected on the floor (exact for a tilted rover too)."""
    w, x, y, z = q[:, 3], q[:, 4], q[:, 5], q[:, 6]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _world_key(w: World) -> bytes:
    """Returns bytes that are equal exactly when two worlds are equal."""
    parts = (np.float64(w.size), w.poi_xy, w.poi_value, np.int64(w.target), w.rover_xy,
             w.rover_heading)
    return b"|".join(np.ascontiguousarray(p, dtype=np.float64).tobytes() for p in parts)


def _check_layout(model: mujoco.MjModel, r: int) -> None:
    """Raises RuntimeError unless rover i's joints, actuators and chassis sit at i * stride."""
    last = f"rover_{r - 1}/"
    ok = (model.nq == QPOS_PER_ROVER * r and model.nv == QVEL_PER_ROVER * r
          and model.nu == CTRL_PER_ROVER * r
          and model.joint(last + "root").qposadr[0] == QPOS_PER_ROVER * (r - 1)
          and model.body(last + "chassis").id == 1 + BODIES_PER_ROVER * (r - 1)
          and model.actuator(last + "forward").id == CTRL_PER_ROVER * (r - 1))
    if not ok:
        raise RuntimeError("the built scene does not have the expected per-rover layout")


def _views(d: mujoco.MjData, r: int) -> dict[str, np.ndarray]:
    """Returns the hot loop's views into ``d`` (R rovers), and its heading buffer.

    The scene attaches rovers in order, so each one's qpos, qvel, ctrl and chassis body
    are evenly strided: views into MjData, not copies.
    """
    chassis = slice(1, BODIES_PER_ROVER * r, BODIES_PER_ROVER)
    qvel = d.qvel.reshape(r, QVEL_PER_ROVER)
    return {
        "qpos": d.qpos.reshape(r, QPOS_PER_ROVER),
        "velocity": qvel[:, :2],
        "yaw_rate": qvel[:, 5],  # body-frame z: the yaw rate of an upright rover
        "xy": d.xpos[chassis, :2],
        "heading_x": d.xmat[chassis, 0],  # the chassis x axis, world frame
        "heading_y": d.xmat[chassis, 3],
        "ctrl": d.ctrl.reshape(r, CTRL_PER_ROVER),
        "heading": np.empty(r),
    }


class PhysicsRovers:
    """The physics backend, batched over B teams of R rovers: one MjModel and MjData per team.

    ``reset(worlds)`` builds each world's scene with ``build_scene`` (a few milliseconds)
    and puts the rovers at their start poses; ``step(displacements)`` advances every team by
    one policy step of 1 s of physics, the ``WaypointController`` driving each rover towards
    its start pose plus R(theta) a at ``control_rate``; ``positions`` (B, R, 2) and
    ``headings`` (B, R) are read from ``qpos``. ``models`` and ``datas`` (and, for B = 1,
    ``model`` and ``data``) are the live MuJoCo objects, open to the user: reading them,
    rendering them or changing model parameters between steps is fine.

    Args:
        timestep: the physics timestep (s); 1 / timestep must be a whole number.
        control_rate: how often the controller updates ctrl (Hz); it must divide
            1 / timestep. Between updates ctrl is held (zero-order hold), so MuJoCo runs
            1 / (timestep * control_rate) substeps per call.
        **controller: the fields of ControllerConfig, with its defaults: max_speed (2 m/s),
            max_turn_rate (9 rad/s), k_distance, k_heading, accel, angular_accel,
            near_radius, lookahead (by default 0.05 s + 1 / control_rate), cos_power,
            margin. Speed limits may not exceed the rover's actuator ctrlrange; an unknown
            keyword is a ValueError.
        speed_noise: relative standard deviation of multiplicative Gaussian noise on each
            ctrl update (wheel slip, calibration); 0 (the default) is noiseless.
        rng: the numpy Generator that draws that noise; required when speed_noise > 0.
        scene_options: keyword arguments for ``build_scene`` (POI sizes, colours, ...).
        speed: (R,) each rover's top speed in metres per 1 s step: its clipped displacement
            is scaled by it before it becomes a waypoint (None: 1, the paper's).
        obstacles, terrain: the arena's obstacles and terrain patches, geoms of every
            team's scene (``build_scene``); :meth:`show_obstacle` makes one that appears
            with a change solid, :meth:`fault` weakens a rover's motors.
        engine: the waypoint controller's, ``"compiled"`` (the default) or ``"numpy"``
            (:class:`WaypointController`; the same ctrl to the last bit on this project's
            machines).

    Runs are deterministic: the same worlds, commands and rng seed give bit-identical
    states on the same machine. That is used: teams in equal worlds that are sent equal
    commands (the paper's two arms until the operator's update, or the whole mission when
    nobody asks) are simulated once, and a team is copied off (``mj_copyData``) at the
    first step where its commands differ, so every team's states are the ones it would have
    had alone. Reading ``models`` or ``datas`` ends the sharing until the next reset (the
    caller may change them); ``speed_noise`` > 0 turns it off (each team draws its noise).
    """

    def __init__(
        self,
        *,
        timestep: float = 0.01,
        control_rate: float = 20.0,
        speed_noise: float = 0.0,
        rng: np.random.Generator | None = None,
        scene_options: dict | None = None,
        speed=None,
        obstacles=(),
        terrain=(),
        engine: str = DEFAULT_ENGINE,
        **controller: float,
    ) -> None:
        if not (np.isfinite(timestep) and 0 < timestep <= 0.05):
            raise ValueError(f"timestep must be in (0, 0.05] seconds, got {timestep!r}")
        steps = round(1.0 / timestep)
        if abs(steps * timestep - 1.0) > 1e-9:
            raise ValueError(f"timestep must divide 1 s into whole steps, got {timestep!r}")
        if not (np.isfinite(control_rate) and control_rate > 0):
            raise ValueError(f"control_rate must be > 0 Hz, got {control_rate!r}")
        substeps = round(steps / control_rate)
        if substeps < 1 or abs(substeps * control_rate - steps) > 1e-9:
            raise ValueError(
                f"control_rate must divide the {steps} physics steps per second, "
                f"got {control_rate!r}")
        unknown = sorted(set(controller) - set(ControllerConfig.__dataclass_fields__))
        if unknown:
            raise ValueError(
                f"unknown keyword argument(s) {unknown}; the controller's are "
                f"{sorted(ControllerConfig.__dataclass_fields__)}")
        # The pose extrapolation covers the speed loops' lag (about 0.05 s) and the hold
        # between ticks: 0.1 s at the default 20 Hz.
        controller.setdefault("lookahead", 0.05 + 1.0 / control_rate)
        config = ControllerConfig(**controller)
        limits = rover_limits()
        if config.max_speed > limits["forward"]:
            raise ValueError(f"max_speed must be in (0, {limits['forward']}] m/s (the rover's "
                             f"forward ctrlrange), got {config.max_speed!r}")
        if config.max_turn_rate > limits["turn"]:
            raise ValueError(f"max_turn_rate must be in (0, {limits['turn']}] rad/s (the "
                             f"rover's turn ctrlrange), got {config.max_turn_rate!r}")
        if not (np.isfinite(speed_noise) and speed_noise >= 0):
            raise ValueError(f"speed_noise must be >= 0, got {speed_noise!r}")
        if speed_noise > 0 and not isinstance(rng, np.random.Generator):
            raise ValueError("rng must be a numpy.random.Generator when speed_noise > 0")
        options = dict(scene_options or {})
        if "timestep" in options:
            raise ValueError("scene_options may not set timestep; pass timestep= instead")
        self.controller = WaypointController(config, engine=engine)
        self.timestep = float(timestep)
        self.control_rate = float(control_rate)
        self.substeps = substeps
        self.ticks = steps // substeps
        self.speed_noise = float(speed_noise)
        self._rng = rng
        if obstacles or terrain:
            options.update(obstacles=tuple(obstacles), terrain=tuple(terrain))
        self._scene_options = options
        self.speed = None if speed is None else np.asarray(speed, dtype=np.float64)
        self._obstacles = tuple(obstacles)
        self._models: list[mujoco.MjModel] = []
        self._datas: list[mujoco.MjData] = []
        self._views: list[dict[str, np.ndarray]] = []
        self._size: np.ndarray | None = None
        # _leader[b]: the team whose simulation team b shares (b itself when it has its own).
        self._leader = np.zeros(0, dtype=np.int64)
        self._shown = np.zeros((0, len(self._obstacles)), dtype=bool)

    def reset(self, worlds: World | Sequence[World]) -> None:
        """Builds one scene per world and puts every rover at its start pose."""
        worlds = [worlds] if isinstance(worlds, World) else list(worlds)
        stacked = stack_worlds(worlds)  # validates: worlds with equal R and P
        models = [build_scene(w, timestep=self.timestep, **self._scene_options) for w in worlds]
        datas = [mujoco.MjData(m) for m in models]
        r = worlds[0].n_rovers
        _check_layout(models[0], r)
        for m, d in zip(models, datas, strict=True):
            mujoco.mj_forward(m, d)
        self._models, self._datas = models, datas
        self._views = [_views(d, r) for d in datas]
        self._size = stacked["size"]
        self._leader = np.arange(len(worlds))
        self._shown = np.array([[ob.appears is None for ob in self._obstacles]
                                for _ in worlds], dtype=bool).reshape(len(worlds), -1)
        if self.speed is not None and self.speed.shape != (r,):
            raise ValueError(f"speed must have one value per rover ({r}), got "
                             f"{self.speed.shape}")
        if not self.speed_noise:
            first: dict[bytes, int] = {}
            for b, w in enumerate(worlds):
                self._leader[b] = first.setdefault(_world_key(w), b)

    def _own(self, b: int) -> None:
        """Gives team ``b`` and every team sharing its simulation their own, before team
        b's model is changed."""
        self._unshare([b] + [f for f in range(len(self._leader))
                             if self._leader[f] == b and f != b])

    def fault(self, team: int, rover: int, torque: float) -> None:
        """Rover ``rover`` of team ``team``'s wheel motors keep the fraction ``torque`` of
        their top speed from now on (0: they stop): both drive actuators' ctrlrange is
        scaled, as the twin caps the rover's step. Their force is kept, so the drive
        brakes the rover to its new top speed and holds it there, as a geared drive that
        cannot be back-driven does; with the force scaled too, a rover faulted in motion
        would roll on without end on its frictionless wheels."""
        self._require()
        self._own(team)
        m = self._models[team]
        for name in ("forward", "turn"):
            i = m.actuator(f"rover_{rover}/{name}").id
            m.actuator_ctrlrange[i] *= torque

    def show_obstacle(self, team: int, change: int) -> np.ndarray:
        """The obstacles that appear with change ``change`` become solid in team
        ``team``'s scene; the rovers they cover are first moved out to the nearest free
        points (:func:`rover_mj.domain.clearance.clear_rovers`, as on the twin), set down
        there at rest with their headings kept. Returns how far each rover of the team was
        moved (R,) (m; 0 for most)."""
        self._require()
        self._own(team)
        m, d, v = self._models[team], self._datas[team], self._views[team]
        before = v["qpos"][:, :2].copy()
        self._shown[team], after = clear_rovers(before, self._obstacles, self._shown[team],
                                                change, float(self._size[team]))
        moved = np.hypot(*(after - before).T)
        if moved.any():
            rows = moved > 0
            v["qpos"][rows, :2] = after[rows]
            d.qvel.reshape(-1, QVEL_PER_ROVER)[rows] = 0.0
            mujoco.mj_forward(m, d)
        for k, ob in enumerate(self._obstacles):
            if ob.appears == change:
                show_obstacle(m, k)
        return moved

    @property
    def leaders(self) -> np.ndarray:
        """(B,) for each team, the team whose simulation it shares (itself when it has its
        own): teams in equal worlds given equal commands so far share one."""
        self._require()
        return self._leader.copy()

    def _share(self, b: int) -> dict[str, np.ndarray]:
        """Returns the views that team b's state is read from (its leader's while shared)."""
        return self._views[self._leader[b]]

    def _unshare(self, teams) -> None:
        """Gives each of ``teams`` (that shares a leader's simulation) its own copy of it."""
        for b in teams:
            i = self._leader[b]
            if i != b:
                mujoco.mj_copyData(self._datas[b], self._models[b], self._datas[i])
                self._leader[b] = b

    def __getstate__(self) -> dict:
        # Views into MjData would be copied as arrays of their own, cut off from the copied
        # MjData (ctrl written into them would move nothing): rebuilt by __setstate__.
        state = self.__dict__.copy()
        state["_views"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._views = [_views(d, m.nu // CTRL_PER_ROVER)
                       for m, d in zip(self._models, self._datas, strict=True)]

    @property
    def rng(self) -> np.random.Generator | None:
        """The Generator that draws the speed noise; the envs set it at every reset."""
        return self._rng

    @rng.setter
    def rng(self, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self._rng = rng

    def _require(self) -> None:
        if not self._models:
            raise RuntimeError("call reset(worlds) before step() or reading the state")

    @property
    def n_teams(self) -> int:
        self._require()
        return len(self._models)

    @property
    def n_rovers(self) -> int:
        self._require()
        return self._views[0]["qpos"].shape[0]

    @property
    def models(self) -> list[mujoco.MjModel]:
        """The B live MjModels, one per team."""
        self._require()
        self._unshare(range(len(self._models)))
        return list(self._models)

    @property
    def datas(self) -> list[mujoco.MjData]:
        """The B live MjDatas, one per team."""
        self._require()
        self._unshare(range(len(self._models)))
        return list(self._datas)

    @property
    def model(self) -> mujoco.MjModel:
        """The MjModel when there is one team (B = 1)."""
        return self._single(self._models, "model")

    @property
    def data(self) -> mujoco.MjData:
        """The MjData when there is one team (B = 1)."""
        return self._single(self._datas, "data")

    def _single(self, items: list, name: str):
        self._require()
        self._unshare(range(len(items)))
        if len(items) != 1:
            raise RuntimeError(f"{name} is defined for one team; there are {len(items)}: "
                               f"use {name}s[b]")
        return items[0]

    @property
    def time(self) -> float:
        """Seconds of physics since the last reset."""
        self._require()
        return float(self._datas[0].time)

    @property
    def positions(self) -> np.ndarray:
        """(B, R, 2) rover positions (m) read from qpos."""
        self._require()
        return np.stack([self._share(b)["qpos"][:, :2] for b in range(len(self._views))])

    @property
    def headings(self) -> np.ndarray:
        """(B, R) rover headings (rad, counter-clockwise from +x) read from qpos."""
        self._require()
        return np.stack([_yaw(self._share(b)["qpos"]) for b in range(len(self._views))])

    @property
    def warnings(self) -> np.ndarray:
        """(B,) MuJoCo warnings counted in each team's data since the last reset."""
        self._require()
        return np.array([int(self._datas[i].warning.number.sum()) for i in self._leader])

    def step(self, displacements) -> None:
        """Advances every team by one 1 s policy step towards its body-frame
        ``displacements`` (B, R, 2), each scaled down to norm <= 1."""
        self._require()
        shape = (len(self._models), self.n_rovers, 2)
        a = clip_displacements(check_displacements(displacements, shape))
        if self.speed is not None:
            a = a * self.speed[:, None]
        lead = self._leader
        self._unshare([b for b in range(shape[0])
                       if lead[b] != b and not np.array_equal(a[b], a[lead[b]])])
        ids = np.flatnonzero(lead == np.arange(shape[0]))
        self._step_teams(ids, a[ids])

    def _step_teams(self, ids: np.ndarray, a: np.ndarray) -> None:
        """Steps the teams ``ids`` (sorted, each its own leader) towards ``a`` (n, R, 2)."""
        for b, ab in zip(ids, a, strict=True):
            self._step_team(b, ab)

    def _step_team(self, b: int, a: np.ndarray) -> None:
        m, d, v = self._models[b], self._datas[b], self._views[b]
        # Local names for the hot loop: each attribute or key lookup costs a little.
        step1, step2, step, arctan2 = mujoco.mj_step1, mujoco.mj_step2, mujoco.mj_step, np.arctan2
        command, rest, noise = self.controller.command, self.substeps - 1, self.speed_noise
        xy, hx, hy, heading = v["xy"], v["heading_x"], v["heading_y"], v["heading"]
        velocity, yaw_rate, ctrl = v["velocity"], v["yaw_rate"], v["ctrl"]
        goal = None
        for _ in range(self.ticks):
            # mj_step1 computes the kinematics of the current state (xpos, xmat), the
            # controller sets ctrl from them, mj_step2 integrates: MuJoCo's control pattern,
            # bit for bit the same as mj_step.
            step1(m, d)
            # Heading: the chassis x axis projected on the floor.
            arctan2(hy, hx, out=heading)
            if goal is None:
                goal = self.controller.waypoints(xy, heading, a, self._size[b])
            command(xy, heading, velocity, yaw_rate, goal, out=ctrl)
            if noise:
                ctrl *= 1.0 + noise * self._rng.standard_normal(ctrl.shape)
            step2(m, d)
            if rest:
                step(m, d, rest)
        if np.any(d.warning.number[_UNSTABLE]):
            raise RuntimeError(
                f"team {b}: the simulation became unstable at t = {d.time:.2f} s "
                f"(MuJoCo warnings {d.warning.number.tolist()})")
