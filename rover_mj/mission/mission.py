"""One online mission (the paper's Sec. III-B): teams that notice the change and ask for help.

Every second the stepwise signal is broadcast: the team's G before any rover has observed
the target POI, G-hat (the target alone) from the step at which one first does. Each rover
keeps its running average, its observation, its own belief and runs its query policy; the
team has asked when the team rule holds; the operator answers after a latency with the
paper's update (every rover's state then sees only the target POI). Without introspection
the same mission runs with no belief and no requests.

Missions run batched: B teams, each in its own world, step together on one backend.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from rover_mj.domain import (
    DEFAULT_ENGINE,
    Backend,
    DomainConfig,
    World,
    check_coupling,
    check_engine,
    poi_terms,
)

from .backends import make_backend
from .detectors import DetectorConfig
from .introspection import Introspection, IntrospectionConfig, RunningAverage, observe
from .step import UPDATES, Teams, apply_changes, step_signals, team_state

__all__ = ["UPDATES", "MissionConfig", "MissionRecord", "make_backend", "run_missions"]


@dataclass(frozen=True)
class MissionConfig:
    """Parameters of a mission.

    duration: policy steps of 1 s (the paper's 1000 s).
    introspection: run beliefs, query policies and the operator (False: the paper's
        "without introspection" arm).
    obs_radius, delta_min: the domain's r_POI and delta_min.
    introspection_config: window, thresholds, signal, team rule, operator latency.
    update: what the operator sends, one of :data:`UPDATES`.
    engine: the state's and the difference evaluations' implementation, ``"compiled"`` or
        ``"numpy"`` (equal to rounding; the backend has its own).
    detector: which detector each rover runs ("ask now?"), the paper's query policy by
        default (:mod:`rover_mj.mission.detectors`).
    coupling: k, the rovers a POI needs within obs_radius at once for the stepwise G,
        G-hat and D (docs/coupling.md); None: the domain's, which an experiment reads from
        the training folder (:func:`rover_mj.mission.run_experiment`), 1 where there is
        none. The target's first sight (the change) is one rover's, at any coupling.
    sensor_range: the obstacle sensor's range the team's networks read (0: none, the
        paper's 8-number state); set from the training folder's domain by
        :meth:`for_domain`.
    replan_epochs: with ``update == "replan"``, the epochs of each replan
        (:mod:`rover_mj.mission.replan`).
    oracle_epochs: the oracle arm's budget (:mod:`rover_mj.mission.replan`): an
        experiment runs it beside the two others where it is above 0.
    adjust_epochs, adjust_window: with the team rule ``"adjust"``, each of the team's own
        adjustments' budget (epochs) and the steps W it has to bring the signal back
        (:mod:`rover_mj.mission.adjust`).
    """

    duration: int = 1000
    introspection: bool = True
    obs_radius: float = 4.0
    delta_min: float = 1.0
    introspection_config: IntrospectionConfig = field(default_factory=IntrospectionConfig)
    update: str = "mask"
    engine: str = DEFAULT_ENGINE
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    coupling: int | None = None
    sensor_range: float = 0.0
    replan_epochs: int = 100
    oracle_epochs: int = 0
    adjust_epochs: int = 50
    adjust_window: int = 60

    def __post_init__(self) -> None:
        if int(self.duration) != self.duration or self.duration < 1:
            raise ValueError(f"duration must be an int >= 1, got {self.duration!r}")
        DomainConfig(obs_radius=self.obs_radius, delta_min=self.delta_min)  # validates both
        if not isinstance(self.introspection_config, IntrospectionConfig):
            raise ValueError("introspection_config must be an IntrospectionConfig")
        if self.update not in UPDATES:
            raise ValueError(f"update must be one of {UPDATES}, got {self.update!r}")
        check_engine(self.engine)
        if not isinstance(self.detector, DetectorConfig):
            raise ValueError("detector must be a DetectorConfig")
        if self.coupling is not None:
            check_coupling(self.coupling)
        for name, lo in (("replan_epochs", 1), ("oracle_epochs", 0), ("adjust_epochs", 1),
                         ("adjust_window", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < lo:
                raise ValueError(f"{name} must be an int >= {lo}, got {v!r}")

    def to_dict(self) -> dict:
        return asdict(self)

    def for_domain(self, domain: DomainConfig) -> MissionConfig:
        """Returns this configuration with its coupling resolved: the domain's where it is
        None (the training folder's domain), else as it is; and the obstacle sensor the
        domain's networks read."""
        coupling = domain.coupling if self.coupling is None else self.coupling
        return replace(self, coupling=coupling, sensor_range=domain.sensor_range)


@dataclass
class MissionRecord:
    """What one team's mission did. Times are step indices t = 0..T (t = 0: the start).

    Arrays: ``positions`` (T+1, R, 2), ``headings`` (T+1, R), ``signal`` (T+1, R) (the
    signal each rover received; identical columns for the team signal), ``running_average``
    (T+1, R), ``observation`` (T+1, R) (0 low, 1 average, 2 high), ``p_novice`` (T+1, R)
    (NaN without introspection), ``request`` (T+1, R) (each rover's query action),
    ``team_asked`` (T+1,), ``stepwise_g`` and ``stepwise_g_hat`` (T+1,) (the team's stepwise G
    and G-hat, both recorded whichever was broadcast), ``target_distance`` (T+1, R),
    ``on_objective`` (T+1, R) (each rover observes a POI that counts under G-hat's
    objective: :meth:`rover_mj.mission.step.StepSignals.on_objective`; None in records
    written before it), ``moved_out`` (T+1, R) (how far, in m, each rover was moved out of a
    ``blocked`` obstacle that appeared on it at step t, before its step t action: at most
    its top speed plus that between positions t and t + 1; None in records written before
    it). ``coupling`` is the mission's k (the rovers a POI needs at once: :attr:`g_hat`
    is coupled). ``change_time`` is the step of the mission's first change (the
    paper's: the target's first sight). ``replan_seconds``: the wall time of each of the
    operator's replans (``update = "replan"``), one per request. ``adjust_times`` and
    ``adjust_seconds``: the steps and wall times of the team's own adjustments (the team
    rule ``"adjust"``).
    """

    world: World
    introspection: bool
    positions: np.ndarray
    headings: np.ndarray
    signal: np.ndarray
    running_average: np.ndarray
    observation: np.ndarray
    p_novice: np.ndarray
    request: np.ndarray
    team_asked: np.ndarray
    stepwise_g: np.ndarray
    stepwise_g_hat: np.ndarray
    target_distance: np.ndarray
    change_time: int | None
    update_time: int | None
    obs_radius: float
    on_objective: np.ndarray | None = None
    moved_out: np.ndarray | None = None
    coupling: int = 1
    replan_seconds: tuple[float, ...] = ()
    adjust_times: tuple[int, ...] = ()
    adjust_seconds: tuple[float, ...] = ()

    @property
    def requests(self) -> list[int]:
        """The steps at which the team asked for help."""
        return np.flatnonzero(self.team_asked).tolist()

    @property
    def reached_time(self) -> np.ndarray:
        """(R,) first step at or after the change at which each rover observed the target
        (within r_POI), or -1 if it never did."""
        out = np.full(self.positions.shape[1], -1)
        if self.change_time is None:
            return out
        near = self.target_distance[self.change_time:] <= self.obs_radius
        hit = near.any(axis=0)
        out[hit] = self.change_time + near.argmax(axis=0)[hit]
        return out

    @property
    def converged_time(self) -> int | None:
        """The first step at or after the change at which a majority of the rovers were
        together at the target (within ``2 r_POI``), or None: the paper's "converge at the
        target POI". Passing by it, as obsolete policies do now and then, is not enough."""
        if self.change_time is None:
            return None
        together = (self.target_distance[self.change_time:] <= 2 * self.obs_radius).sum(axis=1)
        hit = np.flatnonzero(together * 2 > self.positions.shape[1])
        return int(self.change_time + hit[0]) if hit.size else None

    @property
    def rovers_at_target_end(self) -> int:
        """How many rovers were at the target at the mission's end: within r_POI of it,
        observing it."""
        return int((self.target_distance[-1] <= self.obs_radius).sum())

    def target_observed_by(self, k: int, since: int) -> bool:
        """Whether at least ``k`` rovers observed the target (within r_POI) at once at some
        step t >= ``since``: the coupled target counted."""
        near = self.target_distance[since:] <= self.obs_radius
        return bool((near.sum(axis=1) >= k).any())

    @property
    def g_hat(self) -> float:
        """Eq. 5 over the whole mission: V_target over the closest approach, if observed;
        at coupling k > 1, over the mean distance of the k nearest rovers at the target's
        best step, if k observed it at once (0 otherwise: docs/coupling.md)."""
        value = float(self.world.poi_value[self.world.target])
        if self.coupling > 1:
            return float(poi_terms(self.target_distance[..., None], np.array([value]),
                                   self.obs_radius, self.coupling).max())
        closest = float(self.target_distance.min())
        return value / closest if closest <= self.obs_radius else 0.0

    def summary(self) -> dict:
        """Returns the figures of this mission as plain Python values."""
        reached = self.reached_time
        requests = self.requests
        change = self.change_time
        after = self.stepwise_g_hat[change:] if change is not None else np.zeros(0)
        return {
            "introspection": self.introspection,
            "target_seen": change is not None,
            "change_time": change,
            "n_requests": len(requests),
            "request_times": requests,
            "requests_before_change": sum(t < change for t in requests) if change is not None
            else len(requests),
            "first_request_delay": (requests[0] - change) if change is not None and requests
            and requests[0] >= change else None,
            "update_time": self.update_time,
            "rovers_reached": int((reached >= 0).sum()),
            "rovers_at_target_end": self.rovers_at_target_end,
            "converged": self.converged_time is not None,
            "converged_time": self.converged_time,
            "g_hat": self.g_hat,
            "mean_g_hat_after_change": float(after.mean()) if after.size else 0.0,
            "final_running_average": float(self.running_average[-1].mean()),
            "rovers_on_objective_end": None if self.on_objective is None
            else int(self.on_objective[-1].sum()),
            "replan_seconds": list(self.replan_seconds),
            "adjust_times": list(self.adjust_times),
        }


def run_missions(
    backend: Backend,
    worlds: list[World],
    controller,
    config: MissionConfig,
    *,
    introspection: list[bool] | bool | None = None,
    query_policy_factory=None,
    update_controller=None,
    replanner=None,
    oracle=None,
    self_adjust=None,
    progress=None,
    setting=None,
) -> list[MissionRecord]:
    """Runs one mission per world, all teams stepping together; returns their records.

    Args:
        backend: a fresh or used backend; it is reset to ``worlds``.
        worlds: B worlds with the same rover and POI counts.
        controller: callable mapping states (B, R, 8) to displacements (B, R, 2) (for
            trained teams, ``lambda s: populations.team_actions(members, s)``).
        config: the mission's parameters.
        introspection: per team (or for all), overriding ``config.introspection``; the
            paper's two arms run as one batch this way.
        query_policy_factory: optional callable ``n_rovers -> QueryPolicy`` (or a
            detector); by default the detector of ``config.detector``.
        update_controller: with ``config.update == "policy"``, the networks the operator
            sends, a callable like ``controller`` that drives the teams once updated.
        replanner: with ``config.update == "replan"``, the operator who trains networks
            at each request (:class:`rover_mj.mission.replan.Replanner`); each team acts
            with its latest replan's networks from the step its answer arrives.
        oracle: (B,) bool, the oracle's teams (which run without introspection): each
            acts from its first change on with networks the ``replanner`` trains then for
            ``config.oracle_epochs`` epochs, without a request or a latency.
        self_adjust: (B,) bool, with the team rule ``"adjust"``: the teams that adjust
            themselves before they ask (:mod:`rover_mj.mission.adjust`); the others ask
            at once (the rule "any"). None: every team with introspection.
        progress: optional callable, called after every policy step with no argument.
        setting: the rovers' speeds and radii, the changes and the arena
            (:class:`rover_mj.mission.changes.Setting`; None: the paper's). The backend
            must have been made for the same setting (``make_backend(name, setting=)``):
            its faults and blocking obstacles are switched on here when they trigger.
    """
    if (config.update == "policy") != (update_controller is not None):
        raise ValueError("update_controller is needed exactly when config.update is 'policy'")
    oracle = np.zeros(len(worlds), dtype=bool) if oracle is None else np.asarray(oracle)
    adjusting = config.introspection_config.team_rule == "adjust"
    if (config.update == "replan" or oracle.any() or adjusting) != (replanner is not None):
        raise ValueError("replanner is needed exactly when config.update is 'replan', an "
                         "oracle runs or the team adjusts itself (team rule 'adjust')")
    worlds = list(worlds)
    n_teams = len(worlds)
    if introspection is None:
        introspection = config.introspection
    arms = np.broadcast_to(np.asarray(introspection, dtype=bool), (n_teams,))
    teams = Teams.from_worlds(worlds, config.obs_radius, config.delta_min, config.engine,
                              setting, coupling=config.coupling or 1,
                              sensor_range=config.sensor_range)
    n_rovers = worlds[0].n_rovers
    icfg = config.introspection_config

    layers = [
        Introspection(n_rovers, icfg, config.detector.build(n_rovers)
                      if query_policy_factory is None else query_policy_factory(n_rovers))
        if arms[b] else None
        for b in range(n_teams)
    ]
    plain = np.flatnonzero(~arms)  # the teams without introspection: a running average only
    plain_average = RunningAverage(plain.size * n_rovers, icfg.window)
    steps = config.duration + 1
    rec = {
        "positions": np.zeros((steps, n_teams, n_rovers, 2)),
        "headings": np.zeros((steps, n_teams, n_rovers)),
        "signal": np.zeros((steps, n_teams, n_rovers)),
        "running_average": np.zeros((steps, n_teams, n_rovers)),
        "observation": np.zeros((steps, n_teams, n_rovers), dtype=np.int64),
        "p_novice": np.full((steps, n_teams, n_rovers), np.nan),
        "request": np.zeros((steps, n_teams, n_rovers), dtype=bool),
        "team_asked": np.zeros((steps, n_teams), dtype=bool),
        "stepwise_g": np.zeros((steps, n_teams)),
        "stepwise_g_hat": np.zeros((steps, n_teams)),
        "target_distance": np.zeros((steps, n_teams, n_rovers)),
        "on_objective": np.zeros((steps, n_teams, n_rovers), dtype=bool),
        "moved_out": np.zeros((steps, n_teams, n_rovers)),
    }
    now = None
    change_time: list[int | None] = [None] * n_teams
    updated = np.zeros(n_teams, dtype=bool)
    low, high = icfg.low_threshold, icfg.high_threshold
    # The replans: each team's networks in force, those on their way (arrival step,
    # networks), and the seconds each took.
    plans: list = [None] * n_teams
    coming: list[list] = [[] for _ in range(n_teams)]
    replan_seconds: list[list[float]] = [[] for _ in range(n_teams)]

    surprise = None
    if any(layer is not None and layer.needs_surprise for layer in layers):
        from .changes import Setting
        from .surprise import Surprise

        if icfg.signal != "team":
            raise ValueError("the surprise detector reads the team signal (signal 'team')")
        surprise = Surprise(teams, setting or Setting(), worlds[0].size)
    if adjusting and arms.any() and surprise is None:
        raise ValueError("the team rule 'adjust' reads the surprise detector's predictions: "
                         f"set detector 'surprise', got {config.detector.kind!r}")
    adjust = None
    if surprise is not None and adjusting:
        from .adjust import SelfAdjust

        adjust = SelfAdjust(surprise, replanner, config.adjust_epochs, config.adjust_window,
                            arms if self_adjust is None else arms & np.asarray(self_adjust))
    asked_stage = np.zeros(n_teams, dtype=np.int64)  # the stage at each team's last request

    backend.reset(worlds)
    for t in range(steps):
        xy, heading = backend.positions, backend.headings
        stage = None if now is None else now.stage
        now = step_signals(teams, xy, now)
        for b in np.flatnonzero(now.first_sight):
            change_time[b] = t
            if oracle[b]:  # acts at once with the full budget's networks
                plans[b], took = replanner.plan(int(b), t, xy[b], heading[b],
                                                int(now.stage[b]), config.oracle_epochs)
                replan_seconds[b].append(took)
                updated[b] = True
        moved = apply_changes(backend, teams.changes, stage, now.stage)
        signal = now.signal(icfg.signal)
        if plain.size:
            averages = plain_average.push(signal[plain].reshape(-1)).reshape(-1, n_rovers)
            rec["running_average"][t, plain] = averages
            rec["observation"][t, plain] = observe(averages, low, high)
        surprised = None
        if surprise is not None:  # the answers arriving now tell what the team now knows
            for b in np.flatnonzero(arms):
                if layers[b].operator.answers(t):
                    surprise.told(b, asked_stage[b])
                    if adjust is not None:
                        adjust.answered(b)
            surprised = surprise.step(now, signal, xy)
            if adjust is not None:  # the team's own explanation and fix come first
                surprised = adjust.filter(t, surprised, signal, xy, heading, plans)
        for b in np.flatnonzero(arms):
            layer = layers[b]
            rec["team_asked"][t, b] = layer.step(
                signal[b], None if surprised is None else surprised[b])
            if rec["team_asked"][t, b]:
                asked_stage[b] = now.stage[b]
                if adjust is not None:
                    adjust.requested(b)
            rec["running_average"][t, b] = layer.running_average
            rec["observation"][t, b] = layer.observations
            rec["p_novice"][t, b] = layer.p_novice
            rec["request"][t, b] = layer.asking
            updated[b] = layer.update_active
        rec["positions"][t], rec["headings"][t], rec["signal"][t] = xy, heading, signal
        rec["stepwise_g"][t], rec["stepwise_g_hat"][t] = now.stepwise_g, now.stepwise_g_hat
        rec["target_distance"][t] = now.target_distance
        rec["on_objective"][t] = now.on_objective()
        if moved is not None:  # the rovers an obstacle appeared on act from where they are
            rec["moved_out"][t] = moved
            xy, heading = backend.positions, backend.headings
        if t == steps - 1:
            break
        if config.update == "replan":
            replan_step(replanner, t, xy, heading, now.stage, rec["team_asked"][t],
                        icfg.latency, plans, coming, replan_seconds)
        state = team_state(teams, xy, heading, updated, config.update, now.stage,
                           None if adjust is None else surprise.values)
        if oracle.any() and config.update != "replan":
            state[oracle] = team_state(teams, xy, heading, updated, "replan",
                                       now.stage)[oracle]
        action = controller(state)
        if update_controller is not None and updated.any():
            action = np.where(updated[:, None, None], update_controller(state), action)
        for b, team in enumerate(plans):
            if team is not None:
                action[b] = team(state[b:b + 1, :, :team.n_in])[0]
        if surprise is not None:
            surprise.commanded(xy, heading, action)
        backend.step(action)
        if progress is not None:
            progress()

    return [
        MissionRecord(
            world=worlds[b],
            introspection=bool(arms[b]),
            **{k: v[:, b] for k, v in rec.items()},
            change_time=change_time[b],
            update_time=None if layers[b] is None else layers[b].operator.update_time,
            obs_radius=config.obs_radius,
            coupling=config.coupling or 1,
            replan_seconds=tuple(replan_seconds[b]),
            adjust_times=() if adjust is None else tuple(adjust.times[b]),
            adjust_seconds=() if adjust is None else tuple(adjust.seconds[b]),
        )
        for b in range(n_teams)
    ]


def replan_step(replanner, t: int, xy: np.ndarray, heading: np.ndarray, stage: np.ndarray,
                asked: np.ndarray, latency: int, plans: list, coming: list[list],
                seconds: list[list[float]]) -> None:
    """Replans for the teams that asked at step ``t`` (B,), from their poses now, for the
    objective of their ``stage``; puts in force (``plans``) the networks whose answer
    arrives by ``t``: ``latency`` steps after their request, as the operator's update."""
    for b in np.flatnonzero(asked):
        team, s = replanner.plan(int(b), t, xy[b], heading[b], int(stage[b]))
        coming[b].append((t + latency, team))
        seconds[b].append(s)
    for b, queue in enumerate(coming):
        while queue and queue[0][0] <= t:
            plans[b] = queue.pop(0)[1]

