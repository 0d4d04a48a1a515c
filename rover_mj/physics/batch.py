"""BatchedPhysicsRovers: PhysicsRovers with every team stepped in one native call a tick."""

from __future__ import annotations

import os

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from .backend import (
    _UNSTABLE,
    BODIES_PER_ROVER,
    CTRL_PER_ROVER,
    QVEL_PER_ROVER,
    PhysicsRovers,
    _yaw,
)

__all__ = ["BatchedPhysicsRovers", "default_threads"]

STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # all a simulation needs to go on bit for bit
VELOCITY_STAGE = int(mujoco.mjtStage.mjSTAGE_VEL)
# Teams a call steps, per thread. A call steps each of its teams by one tick (5 substeps),
# so a policy step's 20 calls sweep its teams' data 20 times: over 16 teams a thread that
# fits the caches (per CPU-second, 16 teams run within 5 % of a team stepped through
# alone; 128 teams 30 % slower, 2-core AMD EPYC); more teams take more calls.
TEAMS_PER_THREAD = 16


def default_threads() -> int:
    """Returns the number of CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)


class BatchedPhysicsRovers(PhysicsRovers):
    """The physics backend with its B teams in one ``mujoco.batch.Batch``.

    The same dynamics as :class:`PhysicsRovers`, bit for bit on one machine (the tests step
    both side by side): each team keeps its own MjModel, and its state is one row of the
    batch (``mjSTATE_INTEGRATION``: time, qpos, qvel, ctrl, the solver's warm start, ...).
    A control tick is one native call that steps every team's substeps on ``threads``
    threads (default: every core this process may use), after the waypoint controller
    has computed the ctrl of all B x R rovers at once. A team's result does not depend on
    the other teams, on B or on the thread count. Teams are stepped in groups of at most
    ``TEAMS_PER_THREAD`` x threads, one call a tick each (a cache-sized sweep).

    The interface is PhysicsRovers', with one difference in kind: ``datas`` (``data``) are
    copies of the batch's simulations, brought up to date when read; whatever the caller
    writes into them or into ``models`` before the next step is loaded back then.
    Teams in equal worlds given equal commands share one simulation as in PhysicsRovers.
    With ``speed_noise`` > 0 a policy step draws its ticks' noise for all B teams at once
    (for B = 1 the draws of PhysicsRovers).

    Args:
        threads: the batch's threads (>= 1); None: :func:`default_threads`.
        **kwargs: PhysicsRovers' arguments.
    """

    def __init__(self, *, threads: int | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        if threads is None:
            threads = default_threads()
        if not isinstance(threads, int | np.integer) or isinstance(threads, bool) \
                or threads < 1:
            raise ValueError(f"threads must be an int >= 1, got {threads!r}")
        self.threads = int(threads)
        self._batch: mjbatch.Batch | None = None
        self._rows: dict[str, np.ndarray] = {}
        # True while the caller holds datas / models that may have been changed: the batch
        # loads them before it is read or stepped again.
        self._lent = False

    # -- the batch and the MjData copies ---------------------------------------------------

    def reset(self, worlds) -> None:
        super().reset(worlds)
        self._batch = None
        self._load()

    def _load(self) -> None:
        """(Re)loads the batch from the teams' models and datas."""
        models, datas = self._models, self._datas
        if self._batch is None:
            # No more threads than teams: each call waits for all of its threads.
            self._batch = mjbatch.Batch(models[0], len(models), min(self.threads, len(models)),
                                        persistent=True)
            self._rows = {name: self._batch.bind(name)
                          for name in ("qpos", "qvel", "ctrl", "xpos", "xmat")}
        self._batch.set_models(models)
        state = self._batch.state
        for b, (m, d) in enumerate(zip(models, datas, strict=True)):
            mujoco.mj_getState(m, d, state[b], STATE)
        # The warning counters are no part of the state: each team's so far is kept aside.
        self._warned = np.stack([d.warning.number for d in datas]) - self._batch.warning[..., 1]
        # Positions and velocities' derived fields (xpos, xmat) at the state, as mj_step1.
        self._batch.forward(stage=VELOCITY_STAGE)
        self._lent = False

    def _take_back(self) -> None:
        """Loads what the caller may have changed in datas or models into the batch."""
        if self._lent:
            self._load()

    def _lend(self) -> None:
        """Brings datas up to date with the batch; the caller may change them and models."""
        if self._lent:  # already lent: they are the state, nothing has stepped since
            return
        for b, d in enumerate(self._datas):
            self._batch.get_data(b, d)
        self._lent = True

    @property
    def models(self) -> list[mujoco.MjModel]:
        """The B live MjModels, one per team (changes are loaded at the next step)."""
        return self._lent_list(self._models)

    @property
    def datas(self) -> list[mujoco.MjData]:
        """The B teams' MjData, up to date (changes are loaded at the next step)."""
        return self._lent_list(self._datas)

    def _lent_list(self, items: list) -> list:
        self._require()
        self._unshare(range(len(items)))
        self._lend()
        return list(items)

    def _single(self, items: list, name: str):
        self._lent_list(items)
        return super()._single(items, name)

    def _unshare(self, teams) -> None:
        own = np.array([b for b in teams if self._leader[b] != b], dtype=np.int32)
        if not own.size:
            return
        self._take_back()
        batch, lead = self._batch, self._leader[own]
        batch.state[own] = batch.state[lead]
        # Each team's warnings: its leader's so far (its own batch counters stay as they are).
        warning = batch.warning[..., 1]
        self._warned[own] = self._warned[lead] + warning[lead] - warning[own]
        self._leader[own] = own
        batch.forward(own, stage=VELOCITY_STAGE)

    def fault(self, team: int, rover: int, torque: float) -> None:
        self._require()
        self._own(team)
        self._lend()
        super().fault(team, rover, torque)

    def show_obstacle(self, team: int, change: int) -> np.ndarray:
        self._require()
        self._own(team)
        self._lend()
        return super().show_obstacle(team, change)

    def __getstate__(self) -> dict:
        # The batch (threads, native memory) is not copied: the datas are, up to date, and
        # the copy makes its own batch from them.
        if self._models:
            self._lend()
        state = super().__getstate__()
        state.update(_batch=None, _rows={})
        return state

    def __setstate__(self, state: dict) -> None:
        super().__setstate__(state)
        if self._models:
            self._load()

    # -- the state --------------------------------------------------------------------------

    def _qpos(self) -> np.ndarray:
        """(B, R, 9) every team's rover qpos, its leader's while shared (a new array)."""
        self._require()
        self._take_back()
        r = self.n_rovers
        return self._rows["qpos"][self._leader].reshape(len(self._leader), r, -1)

    @property
    def positions(self) -> np.ndarray:
        return self._qpos()[..., :2].copy()

    @property
    def headings(self) -> np.ndarray:
        q = self._qpos()
        return _yaw(q.reshape(-1, q.shape[-1])).reshape(q.shape[:2])

    @property
    def time(self) -> float:
        self._require()
        self._take_back()
        return float(self._batch.bind("time")[0])

    @property
    def warnings(self) -> np.ndarray:
        self._require()
        self._take_back()
        return (self._warned + self._batch.warning[..., 1])[self._leader].sum(axis=1)

    # -- stepping ---------------------------------------------------------------------------

    def _step_teams(self, ids: np.ndarray, a: np.ndarray) -> None:
        """Steps teams ``ids`` (sorted) by one policy step towards ``a`` (n, R, 2)."""
        self._take_back()
        noise = None
        if self.speed_noise:  # every tick's, drawn at once: the same whatever the groups
            noise = 1.0 + self.speed_noise * self._rng.standard_normal(
                (self.ticks, *a.shape[:2], CTRL_PER_ROVER))
        per_call = TEAMS_PER_THREAD * self._batch.nthread
        for start in range(0, len(ids), per_call):
            part = slice(start, start + per_call)
            self._step_group(ids[part], a[part], None if noise is None else noise[:, part])
        batch = self._batch
        warnings = self._warned[ids] + batch.warning[ids][..., 1]
        bad = np.flatnonzero(warnings[:, _UNSTABLE].any(axis=1))
        if bad.size:
            raise RuntimeError(
                f"team {ids[bad[0]]}: the simulation became unstable at t = "
                f"{batch.bind('time')[ids[bad[0]]]:.2f} s (MuJoCo warnings "
                f"{warnings[bad[0]].tolist()})")

    def _step_group(self, ids: np.ndarray, a: np.ndarray, noise: np.ndarray | None) -> None:
        """Steps teams ``ids`` (sorted) through a policy step's ticks, one call a tick."""
        n, r = a.shape[:2]
        rows, batch, controller = self._rows, self._batch, self.controller
        # Views where the teams are consecutive, copies otherwise.
        sel = slice(ids[0], ids[-1] + 1) if ids[-1] - ids[0] == n - 1 else ids
        call_ids = None if n == len(self._models) else ids.astype(np.int32)
        size = self._size[ids][:, None, None]
        # Contiguous copies of the pose, so that every ufunc sees one memory layout
        # whatever B and the teams stepped (vectorised loops may round differently).
        xy, hx, hy = np.empty((n, r, 2)), np.empty((n, r)), np.empty((n, r))
        heading, velocity, yaw_rate = np.empty((n, r)), np.empty((n, r, 2)), np.empty((n, r))
        u = np.empty((n, r, CTRL_PER_ROVER))
        chassis = slice(1, BODIES_PER_ROVER * r, BODIES_PER_ROVER)
        goal = None
        for k in range(self.ticks):
            xpos, xmat = rows["xpos"][sel], rows["xmat"][sel]
            qvel = rows["qvel"][sel].reshape(n, r, QVEL_PER_ROVER)
            np.copyto(xy, xpos[:, chassis, :2])
            np.copyto(hx, xmat[:, chassis, 0])  # the chassis x axis, world frame
            np.copyto(hy, xmat[:, chassis, 3])
            np.copyto(velocity, qvel[..., :2])
            np.copyto(yaw_rate, qvel[..., 5])
            np.arctan2(hy, hx, out=heading)
            if goal is None:
                goal = controller.waypoints(xy, heading, a, size)
            controller.command(xy, heading, velocity, yaw_rate, goal, out=u)
            if noise is not None:
                u *= noise[k]
            rows["ctrl"][sel] = u.reshape(n, -1)
            # mj_step from the position and velocity stages already computed (mj_step2,
            # then mj_step), then those stages at the new state for the next tick.
            batch.step(call_ids, self.substeps, VELOCITY_STAGE)
