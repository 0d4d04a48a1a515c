"""What the Gymnasium, vector and PettingZoo envs share: options, backends, batched episodes.

:class:`EpisodeBatch` runs B episodes of the rover mission in lockstep on one backend and
keeps, step by step, everything the envs report: the observation, the episode G and G-hat,
the stepwise G and G-hat, the difference evaluations D and D-hat, the mission phase and the
rewards. Closest approaches are kept incrementally, (B, R, P) per step, so that no step
looks at the trajectory again.
"""

from __future__ import annotations

import difflib
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from rover_mj.checks import real_array
from rover_mj.domain import DEFAULT_ENGINE, CoupledTerms, DomainConfig, World, check_engine
from rover_mj.domain.state import SENSOR_RANGE
from rover_mj.mission import (
    BACKENDS,
    Teams,
    apply_changes,
    check_backend,
    step_signals,
    team_state,
)
from rover_mj.mission import make_backend as make_named_backend

__all__ = ["BACKENDS", "EnvConfig", "EpisodeBatch", "FreshGenerators", "check_action",
           "make_backend"]

RENDER_MODES = (None, "rgb_array", "human")
PHASES = ("before", "after")

_DOMAIN_FIELDS = tuple(f.name for f in fields(DomainConfig))


@dataclass(frozen=True, eq=False)
class EnvConfig:
    """Every option of the envs, validated; build it with :meth:`from_kwargs`.

    ``domain`` holds the world's parameters (size, n_rovers, n_pois, obs_radius, delta_min,
    start_radius, value_low, value_high, coupling), given to the envs as flat keyword
    arguments; ``coupling=k`` makes a POI count only when k rovers observe it at once
    (docs/coupling.md), in the rewards and G, G-hat, D and D-hat alike. ``scenario`` (a
    scenario file's path or a :class:`rover_mj.scenario.Scenario`) draws the worlds and
    sets the domain, the rovers' speeds and radii, the mission's changes and the arena
    instead (no domain argument may be given with it).
    """

    domain: DomainConfig
    backend: str = "kinematic"
    reward: str = "global"
    mission_change: bool = False
    render_mode: str | None = None
    width: int = 480
    height: int = 480
    physics_options: Mapping | None = None
    engine: str = DEFAULT_ENGINE
    scenario: object = None

    @classmethod
    def from_kwargs(cls, kwargs: dict, *, rewards: tuple[str, ...], default_reward: str,
                    where: str, also: tuple[str, ...] = (),
                    render_modes: Sequence[str] = ("rgb_array",)) -> EnvConfig:
        """Returns the configuration for an env's keyword arguments.

        Raises TypeError for a name that is no option (naming the closest one; ``also`` are
        the env's own arguments, for the message) and ValueError for a bad value (naming
        the option and its allowed values); ``render_modes`` are the env's.
        """
        own = tuple(f.name for f in fields(cls) if f.name != "domain")
        known = _DOMAIN_FIELDS + own + tuple(also)
        unknown = sorted(set(kwargs) - set(known))
        if unknown:
            hints = []
            for name in unknown:
                close = difflib.get_close_matches(name, known, n=1)
                hints.append(f"{name!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
            raise TypeError(f"{where} got unknown keyword argument(s) {', '.join(hints)}; "
                            f"the options are {', '.join(known)}")
        opts = {k: kwargs[k] for k in own if k in kwargs}
        if opts.get("scenario") is not None:
            from rover_mj.scenario import Scenario, load_scenario

            given = [k for k in _DOMAIN_FIELDS if k in kwargs and k != "sensor_range"]
            if given:
                raise ValueError(f"scenario sets the domain: {given[0]!r} may not be given "
                                 "with it")
            if not isinstance(opts["scenario"], Scenario):
                value = opts["scenario"]
                if not isinstance(value, str | os.PathLike) or not str(value).strip():
                    raise ValueError("scenario must be the path of a TOML file or a "
                                     f"rover_mj.scenario.Scenario, got {value!r}")
                opts["scenario"] = load_scenario(value)
            domain = opts["scenario"].domain()
            # The obstacle sensor: on where the arena has obstacles, as training's default.
            walls = any(ob.appears is None for ob in opts["scenario"].setting().obstacles)
            domain = replace(domain, sensor_range=kwargs.get(
                "sensor_range", SENSOR_RANGE if walls else 0.0))
        else:
            domain = DomainConfig(**{k: kwargs[k] for k in _DOMAIN_FIELDS if k in kwargs})
        opts.setdefault("reward", default_reward)
        config = cls(domain=domain, **opts)
        if config.reward not in rewards:
            raise ValueError(f"reward must be one of {rewards}, got {config.reward!r}")
        if config.render_mode not in (None, *render_modes):
            raise ValueError(f"render_mode must be one of {(None, *render_modes)}, "
                             f"got {config.render_mode!r}")
        return config

    def __post_init__(self) -> None:
        check_backend(self.backend)
        if not isinstance(self.mission_change, bool | np.bool_):
            raise ValueError(f"mission_change must be True or False, got {self.mission_change!r}")
        check_engine(self.engine)
        if self.render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}, got {self.render_mode!r}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or not 16 <= v <= 4096:
                raise ValueError(f"{name} must be an int in [16, 4096], got {v!r}")
        if self.physics_options is not None:
            if not isinstance(self.physics_options, Mapping):
                raise ValueError("physics_options must be a dict of PhysicsRovers keyword "
                                 f"arguments, got {type(self.physics_options).__name__}")
            if self.backend != "physics":
                raise ValueError("physics_options needs backend='physics', "
                                 f"got backend={self.backend!r}")
        setting = self.setting
        if self.domain.coupling > 1 and setting is not None and len(setting.changes) > 1:
            # The episode's coupled G-hat keeps each POI's best step under one objective.
            raise ValueError(f"coupling {self.domain.coupling} takes a scenario of one "
                             f"mission change in the envs, got {len(setting.changes)}")

    @property
    def setting(self):
        """The scenario's mission setting (None: the paper's)."""
        return None if self.scenario is None else self.scenario.setting()

    def world(self, rng: np.random.Generator) -> World:
        """Returns a new world drawn with ``rng``: the domain's, or the scenario's."""
        if self.scenario is None:
            return self.domain.random_world(rng)
        return self.scenario.world(rng)


def make_backend(config: EnvConfig, batched: bool = False):
    """Returns a fresh backend for the env's configuration (:func:`rover_mj.mission.make_backend`
    makes it); ``batched``: physics on :class:`rover_mj.physics.BatchedPhysicsRovers` (the
    vector envs'), which also takes ``threads`` in ``physics_options``."""
    if config.backend != "physics":
        return make_named_backend(config.backend, engine=config.engine,
                                  setting=config.setting)
    options = dict(config.physics_options or {})
    options.setdefault("engine", config.engine)  # the waypoint controller's
    if "rng" in options:
        raise ValueError("physics_options may not set rng: the envs draw the speed noise from "
                         "their own generator, seeded by reset(seed=...)")
    if options.get("speed_noise"):
        # A stand-in: every reset replaces it with one spawned from the env's generator.
        options["rng"] = np.random.default_rng()
    return make_named_backend(config.backend, setting=config.setting, batched=batched,
                              **options)


class FreshGenerators:
    """Mixin for the envs: a copy (deepcopy, pickle) keeps the episode but not the generator.

    As PettingZoo's ``EzPickle`` envs do, each copy draws its future worlds from fresh
    entropy, so copies reset without a seed differ; ``reset(seed=s)`` makes them agree again.
    The episode in progress, the speed noise's generator included, is copied as it is, so a
    copy steps exactly as the original does until its next reset.
    """

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.fresh_generators()

    def fresh_generators(self) -> None:
        """Replaces the env's world generator(s) with freshly seeded ones."""
        raise NotImplementedError


def check_action(action, shape: tuple[int, ...], name: str = "action") -> np.ndarray:
    """Returns ``action`` as float64 of ``shape``, or raises ValueError naming it and the shape."""
    a = real_array(action, name)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (a body-frame displacement per rover)"
                         f", got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite, got NaN or infinite values: {a.tolist()}")
    return a


class EpisodeBatch:
    """B episodes of the mission, run in lockstep on one backend.

    After :meth:`reset` and after every :meth:`step` these attributes describe step t:

    * ``now``: step t's :class:`rover_mj.mission.StepSignals` (the one computation of a
      step's distances, first sight, stepwise G, G-hat, D and D-hat, shared with missions).
    * ``G``, ``G_hat`` (B,): episode G (eq. 2) and G-hat (eq. 5) over z_0..t.
    * ``stepwise_G``, ``stepwise_G_hat`` (B,): the same at step t alone.
    * ``D``, ``D_hat`` (B, R): difference evaluations of G and G-hat over z_0..t.
    * ``after`` (B,) bool: whether the target POI has been observed at some step <= t.
    * ``global_reward`` (B,), ``stepwise_reward`` (B,), ``difference_reward`` (B, R): the
      rewards of step t (zero after a reset).

    Rewards. Let M_t be G (for the difference reward, D_i) of z_0..t. With the mission
    change on, once the target has been observed (at step t_c) M_t becomes
    G(z_0..t_c-1) + G-hat(z_0..t), so that the step that finds the target is paid its
    G-hat and nothing is taken back. The global (difference) reward of step t is
    M_t - M_t-1, with M_0 paid in step 1: an episode's rewards sum to M_T, which is the
    episode's G when the mission change is off. The stepwise reward is the stepwise G,
    or G-hat after the change.
    """

    def __init__(self, config: EnvConfig, backend) -> None:
        self.config = config
        self.backend = backend
        self.t = 0
        self.worlds: list[World] = []

    @property
    def n_teams(self) -> int:
        return len(self.worlds)

    def reset(self, worlds: Sequence[World], rng: np.random.Generator | None = None) -> None:
        """Starts B episodes, one per world; the backend is reset with all of them.

        ``rng`` is the env's generator: a backend with speed noise draws it from a
        generator spawned from ``rng``, so that ``reset(seed=...)`` seeds the noise too.
        """
        worlds = list(worlds)
        d = self.config.domain
        for w in worlds:
            if (w.n_rovers, w.n_pois) != (d.n_rovers, d.n_pois):
                raise ValueError(f"world must have n_rovers={d.n_rovers} and n_pois={d.n_pois} "
                                 f"as the env, got {w.n_rovers} and {w.n_pois}")
        self.worlds = worlds
        if rng is not None and getattr(self.backend, "speed_noise", 0):
            self.backend.rng = rng.spawn(1)[0]
        self.backend.reset(worlds)
        self.teams = Teams.from_worlds(worlds, d.obs_radius, d.delta_min, self.config.engine,
                                       self.config.setting, coupling=d.coupling,
                                       sensor_range=d.sensor_range)
        self.t = 0
        self._read_backend()
        self.now = step_signals(self.teams, self.positions)
        if apply_changes(self.backend, self.teams.changes, None, self.now.stage) is not None:
            self._read_backend()  # rovers moved out of an obstacle that appeared on them
        self._closest = self.now.distances.copy()  # (B, R, P), closest approach over z_0..t
        # Coupling k > 1: each POI's best step so far (for G and G-hat), without each rover.
        self._terms = self.teams.step_terms(self.now.distances) if d.coupling > 1 else None
        zeros = np.zeros(len(worlds))
        self._frozen_G, self._frozen_D = zeros, np.zeros((len(worlds), d.n_rovers))
        self._paid_G, self._paid_D = zeros, self._frozen_D
        self._evaluate()
        # Nothing is paid for t = 0 itself: the first step pays M_1 in full.
        self._paid_G, self._paid_D = zeros, self._frozen_D
        self.global_reward = zeros
        self.stepwise_reward = zeros
        self.difference_reward = self._frozen_D

    def step(self, displacements: np.ndarray) -> None:
        """Moves all teams by (B, R, 2) checked displacements and evaluates the new step."""
        self.backend.step(displacements)
        self.t += 1
        self._read_backend()
        stage = self.now.stage
        self.now = step_signals(self.teams, self.positions, self.now)
        if apply_changes(self.backend, self.teams.changes, stage, self.now.stage) is not None:
            self._read_backend()  # rovers moved out of an obstacle that appeared on them
        np.minimum(self._closest, self.now.distances, out=self._closest)
        if self._terms is not None:
            self._terms = tuple(
                CoupledTerms(np.maximum(a.best, b.best), np.maximum(a.without, b.without),
                             a.with_copies)
                for a, b in zip(self._terms, self.teams.step_terms(self.now.distances),
                                strict=True))
        self._evaluate()

    def _read_backend(self) -> None:
        self.positions = self.backend.positions  # (B, R, 2), a fresh copy
        self.headings = self.backend.headings  # (B, R)

    def _evaluate(self) -> None:
        cfg, now = self.config, self.now
        self.after, self.stepwise_G, self.stepwise_G_hat = (now.seen, now.stepwise_g,
                                                            now.stepwise_g_hat)
        G_before, D_before = getattr(self, "G", None), getattr(self, "D", None)
        if self._terms is None:  # coupling 1: from the closest approaches
            self.G, self.G_hat = self.teams.evaluate(self._closest, now.stage)
            self.D, self.D_hat = self.teams.difference(self._closest, now.stage)
        else:
            terms, target = self._terms
            self.G, self.G_hat = terms.global_reward(), target.global_reward()
            self.D, self.D_hat = terms.difference(), target.difference()
        if self.t > 0:
            # M freezes the values before the step that first sees the target (t_c - 1).
            self._frozen_G = np.where(now.first_sight, G_before, self._frozen_G)
            self._frozen_D = np.where(now.first_sight[:, None], D_before, self._frozen_D)
        if cfg.mission_change:
            after = now.seen
            mission_G = np.where(after, self._frozen_G + self.G_hat, self.G)
            mission_D = np.where(after[:, None], self._frozen_D + self.D_hat, self.D)
            self.stepwise_reward = np.where(after, now.stepwise_g_hat, now.stepwise_g)
        else:
            mission_G, mission_D = self.G, self.D
            self.stepwise_reward = now.stepwise_g
        self.global_reward = mission_G - self._paid_G
        self.difference_reward = mission_D - self._paid_D
        self._paid_G, self._paid_D = mission_G, mission_D

    def stepwise_difference(self) -> tuple[np.ndarray, np.ndarray]:
        """Returns each rover's stepwise D and D-hat at step t, (B, R) each, on demand.

        The difference evaluations of the stepwise G and G-hat: a rover's own signal.
        """
        return self.now.stepwise_difference()

    def agent_reward(self, reward: str) -> np.ndarray:
        """Returns each rover's reward of step t, (B, R): the team reward's difference
        evaluation. ``"global"``: ``difference_reward``; ``"stepwise"``: the stepwise D (the
        stepwise D-hat once the mission has changed, with the mission change on)."""
        if reward == "global":
            return self.difference_reward
        d, d_hat = self.stepwise_difference()
        if not self.config.mission_change:
            return d
        return np.where(self.after[:, None], d_hat, d)

    def observation(self, updated: np.ndarray | None = None) -> np.ndarray:
        """Returns every rover's state (eqs. 3, 4) now, a new (B, R, 8) float64 array; with
        the operator's (paper's) update applied to the teams where ``updated`` (B,) holds."""
        return team_state(self.teams, self.positions, self.headings, updated,
                          stage=self.now.stage)

    def state(self, team: int) -> np.ndarray:
        """Returns team ``team``'s global state (4 R + 5 P,) in [-1, 1]: per rover x / size,
        y / size, cos and sin of the heading; per POI x / size, y / size, value / value_high,
        whether it is the target, the team's closest approach so far / (size sqrt 2)."""
        w, d = self.worlds[team], self.config.domain
        h = self.headings[team]
        rovers = np.column_stack([self.positions[team] / w.size, np.cos(h), np.sin(h)])
        closest = self._closest[team].min(axis=0) / (w.size * np.sqrt(2.0))
        pois = np.column_stack([w.poi_xy / w.size, np.minimum(w.poi_value / d.value_high, 1.0),
                                np.arange(w.n_pois) == w.target, np.minimum(closest, 1.0)])
        return np.concatenate([rovers.ravel(), pois.ravel()])

    def phase(self) -> np.ndarray:
        """Returns the mission phase per team, "before" or "after" the target's first sight."""
        return np.where(self.after, PHASES[1], PHASES[0])

    def team_info(self, i: int) -> dict:
        """Returns the ``info`` of team ``i``: plain floats, (R,) arrays and the phase."""
        return {
            "G": float(self.G[i]),
            "G_hat": float(self.G_hat[i]),
            "stepwise_G": float(self.stepwise_G[i]),
            "stepwise_G_hat": float(self.stepwise_G_hat[i]),
            "D": self.D[i].copy(),
            "D_hat": self.D_hat[i].copy(),
            "phase": PHASES[int(self.after[i])],
        }

    def close(self) -> None:
        """Closes the backend where it holds resources."""
        close = getattr(self.backend, "close", None)
        if callable(close):
            close()
