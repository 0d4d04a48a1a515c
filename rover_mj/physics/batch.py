"""BatchedPhysicsRovers: PhysicsRovers with its teams stepped in batches, one native call a
tick for each thread's share, the threads running side by side."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass

import mujoco
import numpy as np

try:
    from mujoco import batch as mjbatch
except ImportError:  # MuJoCo before 3.17, which added mujoco.batch
    mjbatch = None

from .backend import (
    _UNSTABLE,
    BODIES_PER_ROVER,
    CTRL_PER_ROVER,
    QVEL_PER_ROVER,
    PhysicsRovers,
    _yaw,
)

__all__ = ["HAVE_BATCH", "BatchedPhysicsRovers", "default_threads"]

#: Whether this MuJoCo has ``mujoco.batch`` (3.17 on); without it ``make_backend(...,
#: batched=True)`` gives PhysicsRovers, the same dynamics.
HAVE_BATCH = mjbatch is not None

STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # all a simulation needs to go on bit for bit
VELOCITY_STAGE = int(mujoco.mjtStage.mjSTAGE_VEL)
# Teams a call steps. A call steps each of its teams by one tick (5 substeps), so a policy
# step's 20 calls sweep its teams' data 20 times. Per CPU-second on the 2-core AMD EPYC,
# bare batch calls (ctrl held, one thread) of 16 teams ran within 5 % of mj_step on one
# team after the other, of 128 teams 31 % slower; through the backend at load 12, 4 to
# 64 teams a call measured alike within the noise. More teams take more calls.
TEAMS_PER_CALL = 16
BOUND = ("qpos", "qvel", "ctrl", "xpos", "xmat")


def default_threads() -> int:
    """Returns the number of CPU cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)


@dataclass
class _Share:
    """One thread's share of the teams: teams p, p + P, p + 2 P, ... of P shares, in a
    ``mujoco.batch.Batch`` of their own (one thread), with its bound fields."""

    batch: mjbatch.Batch
    rows: dict[str, np.ndarray]


class BatchedPhysicsRovers(PhysicsRovers):
    """The physics backend with its B teams stepped in batches (``mujoco.batch.Batch``).

    The same dynamics as :class:`PhysicsRovers`, bit for bit on one machine (the tests step
    both side by side): each team keeps its own MjModel, and its state is one row of a
    batch (``mjSTATE_INTEGRATION``: time, qpos, qvel, ctrl, the solver's warm start, ...).
    The teams are dealt out to ``threads`` shares (default: one per core this process may
    use; team b to share b mod P); each share is stepped through the policy step by a
    thread of its own, side by side: at each control tick the waypoint controller computes
    the ctrl of all its teams' rovers at once and one native call steps them (groups of at
    most ``TEAMS_PER_CALL`` teams, a call each), with the GIL released. The threads meet
    once a policy step, not once a tick, so a thread that another program holds up
    delays no other. A team's result does not depend on the other teams, on B, on the
    shares or on the thread count.

    The interface is PhysicsRovers', with one difference in kind: ``datas`` (``data``) are
    copies of the batch's simulations, brought up to date when read; whatever the caller
    writes into them or into ``models`` before the next step is loaded back then.
    Teams in equal worlds given equal commands share one simulation as in PhysicsRovers.
    With ``speed_noise`` > 0 a policy step draws its ticks' noise for all B teams at once
    (for B = 1 the draws of PhysicsRovers).

    Args:
        threads: the threads (>= 1); None: :func:`default_threads`.
        **kwargs: PhysicsRovers' arguments.
    """

    def __init__(self, *, threads: int | None = None, **kwargs) -> None:
        if not HAVE_BATCH:
            raise ImportError(f"BatchedPhysicsRovers needs mujoco >= 3.17 (mujoco.batch), "
                              f"this is {mujoco.__version__}; PhysicsRovers has its dynamics")
        super().__init__(**kwargs)
        if threads is None:
            threads = default_threads()
        if not isinstance(threads, int | np.integer) or isinstance(threads, bool) \
                or threads < 1:
            raise ValueError(f"threads must be an int >= 1, got {threads!r}")
        self.threads = int(threads)
        self._shares: list[_Share] = []
        self._pool: ThreadPoolExecutor | None = None
        self._pool_size = 0
        # True while the caller holds datas / models that may have been changed: the
        # batches load them before they are read or stepped again.
        self._lent = False

    # -- the batches and the MjData copies --------------------------------------------------

    def reset(self, worlds) -> None:
        super().reset(worlds)
        self._shares = []
        self._load()

    def _where(self, b) -> tuple:
        """Returns (share, row) of team(s) ``b``."""
        n = len(self._shares)
        return b % n, b // n

    def _load(self) -> None:
        """(Re)loads the batches from the teams' models and datas."""
        models, datas = self._models, self._datas
        n = min(self.threads, len(models))  # no more threads than teams
        if not self._shares:
            for p in range(n):
                batch = mjbatch.Batch(models[p], len(models[p::n]), 1, persistent=True)
                self._shares.append(_Share(batch, {k: batch.bind(k) for k in BOUND}))
        for p, share in enumerate(self._shares):
            share.batch.set_models(models[p::n])
            for row, b in enumerate(range(p, len(models), n)):
                mujoco.mj_getState(models[b], datas[b], share.batch.state[row], STATE)
        # The warning counters are no part of the state: each team's so far is kept aside.
        self._warned = np.stack([d.warning.number for d in datas]) - self._batch_warnings()
        for share in self._shares:
            # Positions and velocities' derived fields (xpos, xmat) at the state, as mj_step1.
            share.batch.forward(stage=VELOCITY_STAGE)
        self._lent = False

    def _gather(self, name: str) -> np.ndarray:
        """Returns (B, ...) every team's bound field ``name`` (a new array)."""
        first = self._shares[0].rows[name]
        out = np.empty((len(self._models), *first.shape[1:]), first.dtype)
        for p, share in enumerate(self._shares):
            out[p::len(self._shares)] = share.rows[name]
        return out

    def _batch_warnings(self) -> np.ndarray:
        """Returns (B, mjNWARNING) the warnings counted by the batches."""
        first = self._shares[0].batch.warning
        out = np.empty((len(self._models), first.shape[1]), np.int64)
        for p, share in enumerate(self._shares):
            out[p::len(self._shares)] = share.batch.warning[..., 1]
        return out

    def _take_back(self) -> None:
        """Loads what the caller may have changed in datas or models into the batches."""
        if self._lent:
            self._load()

    def _lend(self) -> None:
        """Brings datas up to date with the batches; the caller may change them and models."""
        if self._lent:  # already lent: they are the state, nothing has stepped since
            return
        for b, d in enumerate(self._datas):
            p, row = self._where(b)
            self._shares[p].batch.get_data(row, d)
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
        own = [b for b in teams if self._leader[b] != b]
        if not own:
            return
        self._take_back()
        # Each team's warnings: its leader's so far (its own counters stay as they are).
        warning = self._batch_warnings()
        for b in own:
            lead = self._leader[b]
            (p, row), (q, lead_row) = self._where(b), self._where(lead)
            self._shares[p].batch.state[row] = self._shares[q].batch.state[lead_row]
            self._warned[b] = self._warned[lead] + warning[lead] - warning[b]
            self._leader[b] = b
            self._shares[p].batch.forward(np.array([row], np.int32), stage=VELOCITY_STAGE)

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
        # The batches and threads are not copied: the datas are, up to date, and the copy
        # makes its own batches from them.
        if self._models:
            self._lend()
        state = super().__getstate__()
        state.update(_shares=[], _pool=None, _pool_size=0)
        return state

    def __setstate__(self, state: dict) -> None:
        super().__setstate__(state)
        if self._models:
            self._load()

    def close(self) -> None:
        """Ends the backend's threads (the envs call it at close); stepping again starts
        new ones."""
        if self._pool is not None:
            self._pool.shutdown()
        self._pool, self._pool_size = None, 0

    # -- the state --------------------------------------------------------------------------

    def _qpos(self) -> np.ndarray:
        """(B, R, 9) every team's rover qpos, its leader's while shared (a new array)."""
        self._require()
        self._take_back()
        r = self.n_rovers
        return self._gather("qpos")[self._leader].reshape(len(self._leader), r, -1)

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
        return float(self._shares[0].batch.bind("time")[0])

    @property
    def warnings(self) -> np.ndarray:
        self._require()
        self._take_back()
        return (self._warned + self._batch_warnings())[self._leader].sum(axis=1)

    # -- stepping ---------------------------------------------------------------------------

    def _step_teams(self, ids: np.ndarray, a: np.ndarray) -> None:
        """Steps teams ``ids`` (sorted) by one policy step towards ``a`` (n, R, 2)."""
        self._take_back()
        noise = None
        if self.speed_noise:  # every tick's, drawn at once: the same whatever the shares
            noise = 1.0 + self.speed_noise * self._rng.standard_normal(
                (self.ticks, *a.shape[:2], CTRL_PER_ROVER))
        share_of, rows = self._where(ids)
        jobs = []
        for p, share in enumerate(self._shares):
            mine = share_of == p
            if mine.any():
                jobs.append((share, ids[mine], rows[mine], a[mine],
                             None if noise is None else noise[:, mine]))
        # The caller's thread steps the first share, a pool's threads the others.
        if len(jobs) - 1 > self._pool_size:
            self._pool_size = len(jobs) - 1
            self._pool = ThreadPoolExecutor(self._pool_size,
                                            thread_name_prefix="rover_mj-physics")
        futures = [self._pool.submit(self._step_share, *job) for job in jobs[1:]]
        try:
            self._step_share(*jobs[0])
        finally:
            wait(futures)
        for f in futures:
            f.result()  # raises what the thread raised
        warnings = (self._warned + self._batch_warnings())[ids]
        bad = np.flatnonzero(warnings[:, _UNSTABLE].any(axis=1))
        if bad.size:
            p, row = self._where(ids[bad[0]])
            raise RuntimeError(
                f"team {ids[bad[0]]}: the simulation became unstable at t = "
                f"{self._shares[p].batch.bind('time')[row]:.2f} s (MuJoCo warnings "
                f"{warnings[bad[0]].tolist()})")

    def _step_share(self, share: _Share, teams: np.ndarray, rows: np.ndarray, a: np.ndarray,
                    noise: np.ndarray | None) -> None:
        """Steps ``teams``, at ``rows`` of a share, through a policy step, in groups."""
        for start in range(0, len(rows), TEAMS_PER_CALL):
            part = slice(start, start + TEAMS_PER_CALL)
            self._step_group(share, teams[part], rows[part], a[part],
                             None if noise is None else noise[:, part])

    def _step_group(self, share: _Share, teams: np.ndarray, ids: np.ndarray, a: np.ndarray,
                    noise: np.ndarray | None) -> None:
        """Steps ``teams``, at rows ``ids`` (sorted) of a share, through a policy step's
        ticks, one call a tick."""
        n, r = a.shape[:2]
        rows, batch, controller = share.rows, share.batch, self.controller
        # Views where the teams are consecutive, copies otherwise.
        sel = slice(ids[0], ids[-1] + 1) if ids[-1] - ids[0] == n - 1 else ids
        call_ids = None if n == batch.nsim else ids.astype(np.int32)
        size = self._size[teams][:, None, None]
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
