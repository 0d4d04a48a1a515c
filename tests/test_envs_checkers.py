"""Every checker of Gymnasium and PettingZoo, on both backends, with and without the
introspection wrappers; the "human" window; the rgb_array frames; the global state."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import types
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)
from pettingzoo.test.state_test import test_state as check_state
from pettingzoo.test.state_test import test_state_space as check_state_space

import rover_mj.envs  # noqa: F401  (registers the envs)
from rover_mj.domain import World, closest_approach
from rover_mj.envs import _render, introspection, rover_exploration_v0
from rover_mj.envs.gym_env import ENV_ID
from rover_mj.envs.registration import INTROSPECTION_ENV_ID
from rover_mj.mission import BACKENDS
from rover_mj.physics import rover_rgb

SMALL = {"width": 96, "height": 96}


def module(introspective: bool, backend: str) -> types.SimpleNamespace:
    """The env functions (parallel_env, raw_env, env) as PettingZoo's tests take them."""
    mod = introspection if introspective else rover_exploration_v0
    return types.SimpleNamespace(**{
        name: (lambda f: lambda **kw: f(**{"backend": backend, **SMALL, **kw}))(getattr(mod, name))
        for name in ("parallel_env", "raw_env", "env")})


@pytest.fixture
def fake_window(monkeypatch):
    """Replaces the human window's drawing with a recorder (no display needed)."""
    shown = []
    monkeypatch.setattr(_render.HumanWindow, "show", lambda self, frame: shown.append(frame))
    return shown


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("introspective", [False, True])
def test_gymnasium_check_env_unwrapped_and_wrapped(backend, introspective):
    env = gym.make(INTROSPECTION_ENV_ID if introspective else ENV_ID, backend=backend,
                   render_mode="rgb_array", **SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
        warnings.filterwarnings("ignore", message=".*different from the unwrapped")
        check_env(env)
        wrapped = introspection.IntrospectionWrapper(gym.make(ENV_ID, backend=backend, **SMALL))
        check_env(wrapped)  # remade from its spec: the wrapper recorded its arguments
    assert wrapped.spec.additional_wrappers[-1].name == "IntrospectionWrapper"


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("introspective", [False, True])
def test_pettingzoo_checkers(backend, introspective, fake_window):
    mod = module(introspective, backend)
    cycles = 12 if backend == "physics" else 100
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(mod.parallel_env(), num_cycles=cycles)
        api_test(mod.env(), num_cycles=cycles)
        seed_test(mod.env, num_cycles=cycles)
        parallel_seed_test(mod.parallel_env, num_cycles=cycles)
        max_cycles_test(mod)
        render_test(mod.env)
        aec = mod.env()
        check_state_space(aec)
        check_state(aec, cycles)
    assert len(fake_window) >= 5 and fake_window[0].shape == (96, 96, 3)


def test_human_mode_without_a_display_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = rover_exploration_v0.parallel_env(render_mode="human", **SMALL)
    with pytest.raises(RuntimeError, match="needs a display and there is none"):
        env.reset(seed=0)


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs xvfb-run (apt xvfb)")
def test_human_mode_opens_a_window_on_a_display():
    code = ("import matplotlib.pyplot as plt\n"
            "from rover_mj.envs import rover_exploration_v0 as m\n"
            "env = m.parallel_env(render_mode='human', width=96, height=96, max_cycles=3)\n"
            "env.reset(seed=0)\n"
            "while env.agents:\n"
            "    env.step({a: env.action_space(a).sample() for a in env.agents})\n"
            "fig = plt.gcf()\n"
            "print(plt.get_backend(), len(plt.get_fignums()), fig.get_label(),\n"
            "      fig.axes[0].images[0].get_array().shape)\n"
            "env.close()\n"
            "print(len(plt.get_fignums()))\n")
    env = {k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "DISPLAY")}
    out = subprocess.run(["xvfb-run", "-a", sys.executable, "-c", code], capture_output=True,
                         text=True, env={**env, "PYTHONPATH": os.getcwd()}, timeout=120)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.split("\n")[:2]
    backend, n_figs, label, shape = first.split(" ", 3)
    assert backend.lower() != "agg" and n_figs == "1" and label == "rover_exploration_v0"
    assert shape == "(96, 96, 3)" and second == "0"


def spread_world() -> World:
    """Three rovers 20 m apart, heading east; the target west of them."""
    rng = np.random.default_rng(3)
    pois = np.vstack([[20.0, 80.0], rng.uniform(60, 95, size=(4, 2))])
    rovers = np.array([[30.0, 30.0], [50.0, 30.0], [30.0, 55.0]])
    return World(100.0, pois, np.full(5, 5.0), 0, rovers, np.zeros(3))


def to_pixel(xy: np.ndarray, backend: str, size: int = 480) -> np.ndarray:
    """(col, row) of world points in a default-size frame of either backend."""
    span = 100.0 if backend == "kinematic" else 105.0  # the top camera sees 5 % more
    p = (np.asarray(xy) - (50.0 if backend == "physics" else 0.0)) * size / span
    if backend == "physics":
        return np.stack([size / 2 + p[..., 0], size / 2 - p[..., 1]], axis=-1)
    return np.stack([p[..., 0], size - 1 - p[..., 1]], axis=-1)


@pytest.mark.parametrize("backend", BACKENDS)
def test_rgb_array_shows_rovers_12_pixels_across_their_trails_and_the_target(backend):
    world = spread_world()
    env = gym.make(ENV_ID, backend=backend, render_mode="rgb_array", n_rovers=3, n_pois=5)
    env.reset(options={"world": world})
    first = env.render().astype(int)
    for _ in range(8):
        env.step(np.tile([1.0, 0.0], (3, 1)).astype(np.float32))
    frame = env.render().astype(int)
    assert frame.shape == (480, 480, 3)
    colors = rover_rgb(3) * 255
    for i, (c, r) in enumerate(to_pixel(env.unwrapped.positions, backend).round().astype(int)):
        win = frame[r - 20:r + 21, c - 20:c + 21]
        mine = np.abs(win - colors[i]).sum(axis=-1) < 90
        assert mine.any(axis=0).sum() >= 12 and mine.any(axis=1).sum() >= 12, i
        # The trail: 4 m behind the rover the frame has changed since the reset.
        tc, tr = to_pixel(env.unwrapped.positions[i] - [4.0, 0.0], backend).round().astype(int)
        assert np.abs(frame[tr - 1:tr + 2, tc - 1:tc + 2] - first[tr - 1:tr + 2, tc - 1:tc + 2]
                      ).sum(axis=-1).max() > 40, i
    # The target's ring at the observation radius: black (drawn) or red (physics).
    ring = world.target_xy + 4.0 * np.array([[1, 0], [-1, 0], [0, 1], [0, -1]])
    want = np.array([0, 0, 0]) if backend == "kinematic" else np.array([214, 38, 41])
    for c, r in to_pixel(ring, backend).round().astype(int):
        near = frame[r - 2:r + 3, c - 2:c + 3]
        assert (np.abs(near - want).sum(axis=-1) < 90).any()


def test_state_is_the_documented_global_state():
    env = rover_exploration_v0.parallel_env(max_cycles=20)
    env.reset(seed=2)
    traj = [env.unwrapped.episodes.positions[0]]
    for _ in range(7):
        env.step({a: env.action_space(a).sample() for a in env.agents})
        traj.append(env.unwrapped.episodes.positions[0])
    s, w = env.state(), env.world
    assert env.state_space.contains(s) and s.shape == (4 * 5 + 5 * 25 + 1,)
    ep = env.unwrapped.episodes
    rovers = s[:20].reshape(5, 4)
    np.testing.assert_allclose(rovers[:, :2] * 100.0, ep.positions[0], rtol=1e-12)
    np.testing.assert_allclose(np.arctan2(rovers[:, 3], rovers[:, 2]),
                               np.angle(np.exp(1j * ep.headings[0])), atol=1e-12)
    pois = s[20:-1].reshape(25, 5)
    np.testing.assert_allclose(pois[:, :2] * 100.0, w.poi_xy, rtol=1e-12)
    np.testing.assert_allclose(pois[:, 2] * 10.0, w.poi_value, rtol=1e-12)
    np.testing.assert_array_equal(np.flatnonzero(pois[:, 3]), [w.target])
    closest = closest_approach(np.stack(traj), w.poi_xy, delta_min=1.0).min(axis=0)
    np.testing.assert_allclose(pois[:, 4] * 100.0 * np.sqrt(2), closest, rtol=1e-12)
    assert s[-1] == 7 / 20
