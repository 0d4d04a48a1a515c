r"""The multi-rover exploration mission as a Gymnasium env, ``rover_mj/RoverExploration-v0``.

## Description

A team of rovers (five by default) starts near the centre of a square arena and explores
it for points of interest (POIs), as in Chung, Milliken, Hollinger and Tumer, "When to Ask
for Help: Introspection in Multi-Robot Teams". A rover *observes* a POI when it comes within
``obs_radius`` of it; the team is credited, for each POI, with its value divided by the
closest approach any rover made to it during the episode (eq. 2 of the paper). One POI is
the mission's *target*: when a rover first observes it, the mission changes, and from then
on only the target counts (eq. 5).

All rovers act as one agent: the observation and the action have a leading rover axis.
The environment runs on one of two backends: ``"kinematic"`` (rovers move exactly by the
commanded displacement; fast, the twin used for training) or ``"physics"`` (MuJoCo
differential-drive rovers; each command is tracked by a low-level controller for 1 s).
The PettingZoo version, one agent per rover, is :mod:`rover_mj.envs.pettingzoo_env`
(imported by PettingZoo's naming as ``rover_mj.envs.rover_exploration_v0``). This module
is also ``rover_mj.envs.rover_exploration``.

```python
import gymnasium as gym
import rover_mj.envs  # registers the envs (rover_mj.envs.registration)

env = gym.make("rover_mj/RoverExploration-v0", backend="kinematic", max_episode_steps=100)
obs, info = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

envs = gym.make_vec("rover_mj/RoverExploration-v0", num_envs=256,
                    vectorization_mode="vector_entry_point")  # batched, kinematic
```

## Action Space

``Box(-1, 1, (n_rovers, 2), float32)``: for every rover a displacement in its own body
frame (x forward, y left), in metres, for one 1 s step. A displacement longer than 1 is
scaled down to length 1, so a rover moves at most one metre a step. In the kinematic
backend the rover moves by it and turns to face the direction of motion (a zero
displacement keeps the heading); in the physics backend it is the waypoint that the
rover's controller tracks.

| Num | Action | Min | Max | Unit |
| --- | --- | --- | --- | --- |
| [i, 0] | rover i's displacement forward (body x) | -1 | 1 | m |
| [i, 1] | rover i's displacement to its left (body y) | -1 | 1 | m |

An action of another shape, or with NaN or infinite entries, raises ``ValueError``.

## Observation Space

``Box(0, high, (n_rovers, 8), float64)``: every rover's condensed state (eqs. 3 and 4),
in four quadrants of its body frame: q0 front-left, q1 back-left, q2 back-right, q3
front-right (a point on a boundary belongs to the quadrant that starts there). Distances
are bounded below, delta = max(distance, delta_min); nothing limits the sensing range.

| Num | Observation | Min | Max |
| --- | --- | --- | --- |
| [i, q], q = 0..3 | other rovers in rover i's quadrant q: sum of 1 / delta | 0 | (R - 1) / dmin |
| [i, 4 + q], q = 0..3 | POIs in rover i's quadrant q: sum of value / delta | 0 | P * vhigh / dmin |

(R = n_rovers, P = n_pois, vhigh = value_high, dmin = delta_min.)

## Rewards

``reward="global"`` (default): the increase of the episode's G over the step, so that the
rewards of an episode sum to its G (eq. 2; the credit of the start positions, t = 0, is
paid in the first step). ``reward="stepwise"``: the team's instantaneous G at the step
(eq. 2 with t fixed), the signal the paper broadcasts to the rovers.

With ``mission_change=True`` the reward follows the mission: once the target POI has been
observed (at step t_c), ``global`` pays the increase of G(z_0..t_c-1) + G-hat(z_0..t),
so the step that finds the target earns its G-hat and earlier credit is kept (the episode
sums to G(z_0..t_c-1) + G-hat); ``stepwise`` pays the stepwise G-hat. With
``mission_change=False`` (default) the reward is G throughout and the phase is only
reported.

``info`` (after ``reset`` and every ``step``) carries the terms:

| key | value |
| --- | --- |
| ``G`` | episode G of z_0..t (float) |
| ``G_hat`` | episode G-hat (the target alone) of z_0..t (float) |
| ``stepwise_G`` | instantaneous G at step t (float) |
| ``stepwise_G_hat`` | instantaneous G-hat at step t (float) |
| ``D`` | difference evaluation of G per rover, D_i = G(z) - G(z_-i), (n_rovers,) |
| ``D_hat`` | the same for G-hat, (n_rovers,) |
| ``phase`` | ``"before"`` or ``"after"`` the target is first observed |

They are kept incrementally (closest approaches per rover and POI), so a step costs the
same at t = 1 and t = 1000.

## Starting State

POIs uniform in the square, values uniform in [value_low, value_high], the target one of
them at random; rovers uniform in a disc of ``start_radius`` around the centre, with
uniform headings. Everything is drawn from ``self.np_random``, seeded by
``reset(seed=...)``. ``reset(options={"world": world})`` starts from a given
:class:`rover_mj.domain.World` instead (same rover and POI counts).

## Episode End

The episode never terminates. It is truncated by Gymnasium's ``TimeLimit`` wrapper:
``max_episode_steps=100`` (the paper's training episodes) when made by ``gym.make``;
pass ``max_episode_steps=1000`` for the paper's test missions.

## Arguments

| argument | default | meaning |
| --- | --- | --- |
| ``backend`` | ``"kinematic"`` | ``"kinematic"`` or ``"physics"`` (needs mujoco) |
| ``size`` | 100.0 | side of the square world (m) |
| ``n_rovers`` | 5 | rovers in the team |
| ``n_pois`` | 25 | POIs in the world |
| ``obs_radius`` | 4.0 | r_POI: a POI counts when delta <= obs_radius |
| ``delta_min`` | 1.0 | lower bound of distances |
| ``start_radius`` | 5.0 | radius of the rovers' start disc around the centre |
| ``value_low``, ``value_high`` | 1.0, 10.0 | range of POI values |
| ``coupling`` | 1 | rovers a POI needs within obs_radius at once (docs/coupling.md) |
| ``reward`` | ``"global"`` | ``"global"`` or ``"stepwise"`` |
| ``mission_change`` | False | whether the reward switches to G-hat when the target is seen |
| ``render_mode`` | None | None or ``"rgb_array"`` |
| ``width``, ``height`` | 480, 480 | frame size in pixels |
| ``physics_options`` | None | ``rover_mj.physics.PhysicsRovers`` arguments (vector: + threads) |
| ``engine`` | ``"compiled"`` | or ``"numpy"``: state, D, kinematic step, waypoint controller |
| ``scenario`` | None | a scenario file (docs/scenarios.md): worlds, team, changes, arena |
| ``max_episode_steps`` | 100 | (``gym.make``) episode length |
| ``num_envs`` | 1 | (``gym.make_vec``) number of batched teams |
| ``agent_rewards`` | False | (``gym.make_vec``) each rover's reward in ``info["agent_reward"]`` |

An unknown keyword argument raises ``TypeError`` (a typo is not silently ignored); a bad
value raises ``ValueError`` naming the argument and its allowed values.

## Rendering

``render_mode="rgb_array"``, ``metadata["render_fps"] = 1`` (one policy step is 1 s).
Kinematic: a top-down drawing (POIs sized by value, the target circled with its
observation radius, rovers with their headings and trails that grow in intensity with
time). Physics: MuJoCo's ``top`` camera through ``mujoco.Renderer`` (``MUJOCO_GL``
defaults to ``egl``, which works without a GPU), with each rover drawn as a disc in its
colour with a heading mark, over its trail. Either way a rover is about 14 pixels across
at the default 480 x 480. ``gym.make(..., render_mode="human")`` shows those frames in a
window through Gymnasium's ``HumanRendering`` wrapper (it needs pygame); the PettingZoo
env has its own ``"human"`` mode.

## Vector Environment

``gym.make_vec(..., vectorization_mode="vector_entry_point")`` (also Gymnasium's default
for this id) gives :class:`RoverExplorationVectorEnv`: ``num_envs`` teams stepped as one
batch on one backend, not a loop of environments: with ``"kinematic"`` every array carries
the team axis B = num_envs; with ``"physics"`` each team is its own MuJoCo scene, and all
of them are stepped together (:class:`rover_mj.physics.BatchedPhysicsRovers`: one native
call a control tick for each core's share of the teams, the cores side by side,
``physics_options={"threads": n}`` to use fewer; the same dynamics as the single env, bit
for bit). Observations (num_envs, n_rovers, 8), actions
(num_envs, n_rovers, 2), rewards (num_envs,), the team's; ``info`` holds the keys above as
arrays with a leading num_envs axis (and the usual ``"_key"`` masks).

Per-agent rewards: with ``agent_rewards=True``, ``info["agent_reward"]`` (num_envs,
n_rovers) is each rover's own reward, the difference evaluation of the team's: with
``reward="global"`` the increase of D_i (an episode's sum is the rover's D_i, as the
PettingZoo env's ``reward="difference"``; free, D is kept anyway), with
``reward="stepwise"`` the stepwise D_i (the stepwise D-hat_i after the mission change),
computed only then. ``rover-mj bench envs`` times both.

Episode ends: rovers never terminate, singly or as a team; every rover of every team is
truncated at ``max_episode_steps`` (``terminated`` is always False), so all teams end
together. Autoreset is Gymnasium 1.x's ``AutoresetMode.NEXT_STEP``
(``metadata["autoreset_mode"]``): the step after a truncation returns the first observation
of a new episode, with reward 0 and no truncation, and ignores its action.

Seeding: ``reset(seed=s)`` seeds one generator from which the teams' worlds are drawn in
order, so team 0 of ``num_envs=1`` sees exactly what the single environment with seed s
sees. ``reset(seed=[s_0, ..., s_{B-1}])`` (Gymnasium's vector convention) gives team i
its own generator, seeded s_i (None: fresh entropy): team i then sees what the single env
with ``reset(seed=s_i)`` sees, at this reset and at every autoreset after it. The physics
backend's ``speed_noise`` (``physics_options``) is drawn from a generator spawned from the
env's at every reset, so ``reset(seed=...)`` fixes it too.

Copies: ``copy.deepcopy`` and ``pickle`` of any of the envs, stepped or not, on either
backend, give an env that steps exactly as the original does (views into MuJoCo's data
are rebuilt); the copy's world generator is freshly seeded (as PettingZoo's ``EzPickle``
envs are remade), so copies reset without a seed draw different worlds and copies reset
with the same seed agree. ``rover_mj.envs.sb3.RoverVecEnv`` is this vector env as a
Stable-Baselines3 ``VecEnv`` (``pip install rover_mj[sb3]``).

## Introspection

:mod:`rover_mj.envs.introspection` wraps this env (and the PettingZoo one) with the
paper's introspection: each rover's running average, POMDP belief and query policy, the
team's requests and, after the operator's latency, the operator's update applied to the
observations (only the target POI is seen); all of it in ``info``.

## Version History

* v0: first version: kinematic and physics backends, global and stepwise rewards, the
  mission change, the native vector environment, the introspection wrapper; per-agent
  rewards and per-team seeds in the vector env, copies that step as the original.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rover_mj.domain import World

from ._render import Frames
from .core import EnvConfig, EpisodeBatch, FreshGenerators, check_action, make_backend
from .registration import ENV_ID, register_envs

__all__ = ["ENV_ID", "RoverExplorationEnv", "RoverExplorationVectorEnv"]

REWARDS = ("global", "stepwise")
DT = 1.0  # seconds per policy step


def observation_space(config: EnvConfig) -> spaces.Box:
    """Returns the (R, 8) observation space: both quadrant sums, bounded by delta_min; (R,
    12) where the domain has the obstacle sensor (its 4 entries at most 1 / delta_min)."""
    d = config.domain
    high = np.empty((d.n_rovers, 12 if d.sensor_range > 0 else 8))
    high[:, :4] = (d.n_rovers - 1) / d.delta_min
    high[:, 4:8] = d.n_pois * d.value_high / d.delta_min
    high[:, 8:] = 1.0 / d.delta_min
    return spaces.Box(0.0, high, dtype=np.float64)


def action_space(config: EnvConfig) -> spaces.Box:
    """Returns the (R, 2) action space of body-frame displacements."""
    return spaces.Box(-1.0, 1.0, (config.domain.n_rovers, 2), dtype=np.float32)


def _world_option(options: dict | None) -> World | None:
    world = (options or {}).get("world")
    if world is not None and not isinstance(world, World):
        raise ValueError(f"options['world'] must be a rover_mj.domain.World, "
                         f"got {type(world).__name__}")
    return world


class RoverExplorationEnv(FreshGenerators, gym.Env):
    """The rover mission, all rovers as one agent; the module docstring is the manual."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1.0 / DT}

    def __init__(self, **kwargs: Any) -> None:
        self.config = EnvConfig.from_kwargs(kwargs, rewards=REWARDS, default_reward="global",
                                            where=type(self).__name__,
                                            render_modes=self.metadata["render_modes"])
        self.render_mode = self.config.render_mode
        self.observation_space = observation_space(self.config)
        self.action_space = action_space(self.config)
        self._shape = (1,) + self.action_space.shape
        self.backend = make_backend(self.config)
        self.episodes = EpisodeBatch(self.config, self.backend)
        self._frames = Frames(self.config, self.backend) if self.render_mode else None
        self._started = False

    @property
    def world(self) -> World:
        """The current episode's world."""
        self._require_reset()
        return self.episodes.worlds[0]

    @property
    def positions(self) -> np.ndarray:
        """Rover positions now, (R, 2)."""
        self._require_reset()
        return self.episodes.positions[0].copy()

    @property
    def headings(self) -> np.ndarray:
        """Rover headings now, (R,)."""
        self._require_reset()
        return self.episodes.headings[0].copy()

    def _require_reset(self) -> None:
        if not self._started:
            raise RuntimeError("call reset() before step(), render() or reading the state")

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        world = _world_option(options) or self.config.world(self.np_random)
        self.episodes.reset([world], self.np_random)
        self._started = True
        if self._frames is not None:
            self._frames.reset(self.episodes, 0)
        return self.episodes.observation()[0], self.episodes.team_info(0)

    def step(self, action):
        self._require_reset()
        a = check_action(action, self.action_space.shape)
        self.episodes.step(a[None])
        ep = self.episodes
        reward = ep.stepwise_reward[0] if self.config.reward == "stepwise" else ep.global_reward[0]
        if self._frames is not None:
            self._frames.record(ep, 0)
        return ep.observation()[0], float(reward), False, False, ep.team_info(0)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() needs render_mode='rgb_array' at construction")
            return None
        self._require_reset()
        return self._frames.frame(self.episodes, 0)

    def fresh_generators(self) -> None:
        self._np_random, self._np_random_seed = seeding.np_random()

    def close(self) -> None:
        if self._frames is not None:
            self._frames.close()
        self.episodes.close()


class RoverExplorationVectorEnv(FreshGenerators, VectorEnv):
    """``num_envs`` rover missions batched on one backend; see the module docstring."""

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 1.0 / DT,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(self, num_envs: int = 1, max_episode_steps: int = 100,
                 agent_rewards: bool = False, **kwargs: Any) -> None:
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if max_episode_steps is None or int(max_episode_steps) != max_episode_steps \
                or max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be an int >= 1, got {max_episode_steps!r}")
        self.config = EnvConfig.from_kwargs(kwargs, rewards=REWARDS, default_reward="global",
                                            where=type(self).__name__,
                                            also=("num_envs", "max_episode_steps",
                                                  "agent_rewards"),
                                            render_modes=self.metadata["render_modes"])
        if not isinstance(agent_rewards, bool | np.bool_):
            raise ValueError(f"agent_rewards must be True or False, got {agent_rewards!r}")
        self.agent_rewards = bool(agent_rewards)
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.render_mode = self.config.render_mode
        self.single_observation_space = observation_space(self.config)
        self.single_action_space = action_space(self.config)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._shape = (self.num_envs,) + self.single_action_space.shape
        self.backend = make_backend(self.config, batched=True)
        self.episodes = EpisodeBatch(self.config, self.backend)
        self._frames = ([Frames(self.config, self.backend) for _ in range(self.num_envs)]
                        if self.render_mode else None)
        self._done = False
        self._started = False
        self._team_rngs: list[np.random.Generator] | None = None  # from reset(seed=[...])
        self._mask = np.ones(self.num_envs, dtype=bool)
        self._mask.setflags(write=False)

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict | None = None):
        if seed is None or isinstance(seed, int | np.integer):
            super().reset(seed=seed)
            self._team_rngs = None
        else:
            self._seed_teams(seed)
        if options and "world" in options:
            raise ValueError("options['world'] is for the single env; the vector env draws "
                             "its worlds from its generator")
        self._new_episodes()
        self._started = True
        return self.episodes.observation(), self._info()

    def _seed_teams(self, seeds) -> None:
        """One generator per team, as Gymnasium's vector envs seed each sub-env."""
        seeds = list(seeds) if isinstance(seeds, list | tuple | np.ndarray) else None
        ok = seeds is not None and len(seeds) == self.num_envs and all(
            s is None or (isinstance(s, int | np.integer) and s >= 0) for s in seeds)
        if not ok:
            raise ValueError(f"seed must be None, an int >= 0 or a list of {self.num_envs} "
                             f"(num_envs) ints >= 0 or None, one per team, got {seeds!r}")
        self._team_rngs = [seeding.np_random(None if s is None else int(s))[0] for s in seeds]
        # The env's own generator (the speed noise's) from all the teams' seeds.
        entropy = [int(s) for s in seeds if s is not None] if None not in seeds else None
        self._np_random = np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy)))
        self._np_random_seed = -1

    def fresh_generators(self) -> None:
        self._np_random, self._np_random_seed = seeding.np_random()
        self._team_rngs = None

    def _new_episodes(self) -> None:
        rngs = self._team_rngs or [self.np_random] * self.num_envs
        self.episodes.reset([self.config.world(rng) for rng in rngs], self.np_random)
        self._done = False
        if self._frames is not None:
            for i, frames in enumerate(self._frames):
                frames.reset(self.episodes, i)

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = check_action(actions, self._shape, name="actions")
        zeros = np.zeros(self.num_envs, dtype=bool)
        if self._done:  # next-step autoreset: this step starts new episodes
            self._new_episodes()
            return (self.episodes.observation(), np.zeros(self.num_envs), zeros, zeros.copy(),
                    self._info())
        ep = self.episodes
        ep.step(a)
        reward = ep.stepwise_reward if self.config.reward == "stepwise" else ep.global_reward
        self._done = ep.t >= self.max_episode_steps
        if self._frames is not None:
            for i, frames in enumerate(self._frames):
                frames.record(ep, i)
        truncated = np.full(self.num_envs, self._done)
        return ep.observation(), reward, zeros, truncated, self._info()

    def _info(self) -> dict:
        ep = self.episodes
        # EpisodeBatch makes new arrays every step (it never writes into these), so no copies.
        info = {
            "G": ep.G,
            "G_hat": ep.G_hat,
            "stepwise_G": ep.stepwise_G,
            "stepwise_G_hat": ep.stepwise_G_hat,
            "D": ep.D,
            "D_hat": ep.D_hat,
            "phase": ep.phase(),
        }
        if self.agent_rewards:
            info["agent_reward"] = (np.zeros((self.num_envs, ep.config.domain.n_rovers))
                                    if ep.t == 0 else ep.agent_reward(self.config.reward))
        info.update({f"_{k}": self._mask for k in list(info)})
        return info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() needs render_mode='rgb_array' at construction")
            return None
        if not self._started:
            raise RuntimeError("call reset() before render()")
        return tuple(f.frame(self.episodes, i) for i, f in enumerate(self._frames))

    def close_extras(self, **kwargs: Any) -> None:
        for frames in self._frames or ():
            frames.close()
        self.episodes.close()


register_envs()  # also when rover_mj/__init__ was bypassed (see registration.py)
