"""The compiled kernels (numba) against their numpy references, edge cases included."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from rover_mj.domain import (
    DomainConfig,
    KinematicRovers,
    closest_approach,
    difference_from_closest,
    difference_reward,
    global_reward,
    quadrant_state,
    stack_worlds,
)
from rover_mj.learning import PRESETS, TeamWeights, TrainConfig, init_genomes
from rover_mj.learning.coevolution import _fitness, make_pool, rollout_epoch
from rover_mj.learning.episodes import run_episodes
from rover_mj.learning.kernels import tanh_inplace
from rover_mj.learning.policy import INPUT_TRANSFORMS

DMIN, R_POI = 1.0, 4.0
# The state rotates by cos/sin of the heading: the kernel calls the C library, numpy may use
# its own SIMD routines (within 4 ulp of each other on any CPU), and each entry is a sum of
# up to ~25 terms V / delta: 1e-13 relative leaves room for both.
STATE_RTOL = 1e-13
SMALL = DomainConfig(size=40.0, n_rovers=3, n_pois=10)


def scene(rng, b=6, r=4, p=9, size=20.0):
    xy = rng.uniform(0, size, size=(b, r, 2))
    heading = rng.uniform(-np.pi, np.pi, size=(b, r))
    pois = rng.uniform(0, size, size=(b, p, 2))
    values = rng.uniform(1, 10, size=(b, p))
    return xy, heading, pois, values


# --- tanh -----------------------------------------------------------------------------


@pytest.mark.parametrize("scale", [1e-300, 1e-9, 1e-3, 0.3, 1.0, 4.0, 30.0])
def test_tanh_within_3_ulp_of_numpy(scale):
    x = np.random.default_rng(0).normal(size=20_000) * scale
    out = x.copy()
    tanh_inplace(out, np.zeros_like(x))
    ref = np.tanh(x)
    ulp = np.abs(out - ref) / np.spacing(np.maximum(np.abs(ref), np.finfo(float).tiny))
    assert ulp.max() <= 3


def test_tanh_special_values():
    x = np.array([0.0, -0.0, 19.0, 20.0, 1e300, -1e300, np.inf, -np.inf, 5e-324])
    out = x.copy()
    tanh_inplace(out, np.zeros_like(x))
    np.testing.assert_array_equal(out, np.tanh(x))


# --- state ------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
def test_state_compiled_equals_numpy_to_rounding(seed):
    rng = np.random.default_rng(seed)
    xy, heading, pois, values = scene(rng)
    see = rng.random(xy.shape[0]) < 0.5
    mask = rng.random(values.shape) < 0.7
    kw = {"delta_min": DMIN, "poi_mask": mask, "see_rovers": see}
    ref = quadrant_state(xy, heading, pois, values, **kw)
    got = quadrant_state(xy, heading, pois, values, engine="compiled", **kw)
    np.testing.assert_allclose(got, ref, rtol=STATE_RTOL, atol=0)
    assert np.all(got[~see, :, :4] == 0) and np.any(got[see, :, :4] > 0)


def test_state_edge_cases_equal_numpy():
    # Heading 0 (cos 1, sin 0 exactly): POIs straight ahead, left, behind, right, on the
    # rover itself and inside delta_min; a second rover on top of the first.
    xy = np.array([[[5.0, 5.0], [5.0, 5.0], [5.0, 9.0]]])
    heading = np.zeros((1, 3))
    pois = np.array([[[8.0, 5.0], [5.0, 8.0], [1.0, 5.0], [5.0, 2.0], [5.0, 5.0],
                      [5.3, 5.4], [0.0, 0.0], [20.0, 20.0]]])
    values = np.arange(1.0, 9.0)[None]
    ref = quadrant_state(xy, heading, pois, values, delta_min=DMIN)
    got = quadrant_state(xy, heading, pois, values, delta_min=DMIN, engine="compiled")
    np.testing.assert_allclose(got, ref, rtol=STATE_RTOL, atol=0)
    # Rover 0 sees rover 1 on top of it (delta_min, quadrant 0) and rover 2 straight left.
    np.testing.assert_array_equal(got[0, 0, :4], [1 / DMIN, 1 / 4.0, 0, 0])
    # POIs: ahead (q0) 1/3, left (q1) 2/3, behind (q2) 3/4, right (q3) 4/3; on top (q0)
    # 5/delta_min, at 0.5 inside delta_min (q0) 6/1, (-5, -5) in q2, (15, 15) in q0.
    np.testing.assert_allclose(got[0, 0, 4:], [1 / 3 + 5 + 6 + 8 / np.hypot(15, 15), 2 / 3,
                                               3 / 4 + 7 / np.hypot(5, 5), 4 / 3], rtol=1e-15)


def test_state_broadcasts_one_world_over_teams():
    rng = np.random.default_rng(3)
    xy, heading, pois, values = scene(rng)
    ref = quadrant_state(xy, heading, pois[0], values[0], delta_min=DMIN)
    got = quadrant_state(xy, heading, pois[0], values[0], delta_min=DMIN, engine="compiled")
    np.testing.assert_allclose(got, ref, rtol=STATE_RTOL, atol=0)


# --- kinematic step ---------------------------------------------------------------------


def test_kinematic_step_compiled_equals_numpy_walls_and_zero_moves():
    rng = np.random.default_rng(5)
    worlds = [SMALL.random_world(rng) for _ in range(8)]
    rovers = {e: KinematicRovers(e) for e in ("numpy", "compiled")}
    for k in rovers.values():
        k.reset(worlds)
    for t in range(60):
        a = rng.uniform(-3, 3, size=(8, 3, 2))
        a[:, 0] = [1.0, 0.0]  # rover 0 drives straight into a wall and stays clamped
        a[t % 8, 1] = 0.0  # a zero move keeps the heading
        for k in rovers.values():
            k.step(a)
        np.testing.assert_allclose(rovers["compiled"].positions, rovers["numpy"].positions,
                                   rtol=0, atol=1e-12)
        # Headings by atan2 (C library against numpy's SIMD): equal to about an ulp.
        np.testing.assert_allclose(rovers["compiled"].headings, rovers["numpy"].headings,
                                   rtol=0, atol=1e-12)
        # Re-synchronise so that rounding does not accumulate over the 60 steps.
        rovers["compiled"].xy[...] = rovers["numpy"].xy
        rovers["compiled"].heading[...] = rovers["numpy"].heading
    xy = rovers["compiled"].positions
    assert np.all((xy >= 0) & (xy <= SMALL.size))
    assert np.any(xy[:, 0] == SMALL.size) or np.any(xy[:, 0] == 0)


# --- closest approach, G, D -------------------------------------------------------------


@pytest.mark.parametrize("n_rovers", [1, 2, 5])
def test_closest_g_d_compiled_equal_numpy(n_rovers):
    rng = np.random.default_rng(n_rovers)
    traj = rng.uniform(0, 20, size=(4, 7, n_rovers, 2))
    traj[:, 3, -1] = traj[:, 2, 0]  # two rovers at the same place: a tie
    pois = rng.uniform(0, 20, size=(4, 9, 2))
    values = rng.uniform(1, 10, size=(4, 9))
    kw = {"delta_min": DMIN}
    # Square roots are correctly rounded everywhere, but a compiler may fuse dx*dx + dy*dy
    # into one multiply-add: equal to a few ulp.
    np.testing.assert_allclose(closest_approach(traj, pois, engine="compiled", **kw),
                               closest_approach(traj, pois, **kw), rtol=1e-14, atol=0)
    kw["obs_radius"] = R_POI
    np.testing.assert_allclose(global_reward(traj, pois, values, engine="compiled", **kw),
                               global_reward(traj, pois, values, **kw), rtol=1e-13, atol=0)
    ref = difference_reward(traj, pois, values, **kw)
    np.testing.assert_allclose(difference_reward(traj, pois, values, engine="compiled", **kw),
                               ref, rtol=0, atol=1e-12)
    assert np.any(ref != 0)


def test_difference_ties_and_delta_min():
    # Two rovers equally close to a POI: removing either leaves the other, D = 0 for both;
    # a rover inside delta_min counts V / delta_min.
    per_rover = np.array([[[2.0, 1.0, 9.0], [2.0, 3.0, 9.0], [5.0, 9.0, 9.0]]])
    values = np.array([[4.0, 6.0, 1.0]])
    for engine in ("numpy", "compiled"):
        d = difference_from_closest(per_rover, values, R_POI, engine=engine)
        np.testing.assert_allclose(d, [[6 / 1 - 6 / 3, 0.0, 0.0]], rtol=0, atol=1e-15)


# --- whole episodes ---------------------------------------------------------------------


def episode_inputs(rng, n_teams=8, hidden=8, size=SMALL.size):
    worlds = [SMALL.random_world(rng) for _ in range(n_teams)]
    w = stack_worlds(worlds)
    team = TeamWeights(init_genomes(rng, (n_teams, SMALL.n_rovers), hidden) * 2, hidden)
    return team, {"rover_xy": w["rover_xy"], "heading": w["rover_heading"],
                  "poi_xy": w["poi_xy"], "poi_value": w["poi_value"], "size": size,
                  "delta_min": DMIN}


def both(team, **kw):
    return (run_episodes(team, engine="numpy", **kw),
            run_episodes(team, engine="compiled", **kw))


@pytest.mark.parametrize("seed", range(3))
def test_episode_compiled_equals_numpy_over_a_horizon(seed):
    rng = np.random.default_rng(seed)
    team, kw = episode_inputs(rng)
    a, b = both(team, steps=15, **kw)
    np.testing.assert_allclose(b.trajectory, a.trajectory, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.closest, a.closest, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.xy, a.xy, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.cos(b.heading - a.heading), 1.0, rtol=0, atol=1e-12)
    # Over a whole episode the closed loop amplifies rounding: stated tolerance 1e-6.
    a, b = both(team, steps=100, **kw)
    np.testing.assert_allclose(b.trajectory, a.trajectory, rtol=0, atol=1e-6)
    ga = difference_from_closest(a.closest, kw["poi_value"], R_POI)
    gb = difference_from_closest(b.closest, kw["poi_value"], R_POI, engine="compiled")
    np.testing.assert_allclose(gb, ga, rtol=0, atol=1e-6)


def test_episode_options_equal_numpy():
    """Per-team see_rovers and arena sizes, a POI mask, zero-value padding POIs, the input
    transforms, no recording: all as the numpy reference does them."""
    rng = np.random.default_rng(11)
    team, kw = episode_inputs(rng, size=np.linspace(12.0, 40.0, 8))  # walls are reached
    kw["see_rovers"] = np.arange(8) % 2 == 0
    kw["poi_visible"] = rng.random((8, SMALL.n_pois)) < 0.6
    kw["poi_value"] = kw["poi_value"] * (np.arange(SMALL.n_pois) < 8)  # 2 padding POIs
    for transform in INPUT_TRANSFORMS:
        team = TeamWeights(team.genomes, team.hidden, transform)
        a, b = both(team, steps=10, **kw)
        np.testing.assert_allclose(b.trajectory, a.trajectory, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.closest, a.closest, rtol=0, atol=1e-12)
    assert np.any(a.trajectory == kw["size"][:, None, None, None])  # clamped at a wall
    quiet = run_episodes(team, steps=10, record=False, **kw)
    assert quiet.trajectory is None
    np.testing.assert_array_equal(quiet.closest, b.closest)


def test_padding_pois_change_nothing():
    rng = np.random.default_rng(12)
    team, kw = episode_inputs(rng)
    ref = run_episodes(team, steps=30, **kw)
    pad = dict(kw, poi_xy=np.concatenate([kw["poi_xy"], rng.uniform(0, 40, (8, 3, 2))], 1),
               poi_value=np.concatenate([kw["poi_value"], np.zeros((8, 3))], 1))
    padded = run_episodes(team, steps=30, **pad)
    np.testing.assert_array_equal(padded.trajectory, ref.trajectory)
    np.testing.assert_array_equal(padded.closest[..., :SMALL.n_pois], ref.closest)


# --- training ---------------------------------------------------------------------------
# (Bit-identity run to run, both engines: tests/test_realign.py.)

def test_engines_agree_on_one_epoch_of_the_papers_shapes():
    """The paper's epoch (30 teams, 100 steps) in both engines: G and D agree to 1e-6; the
    trajectories to 1e-6 (rounding amplified by the closed loop)."""
    cfg = PRESETS["paper"]
    rng = np.random.default_rng(0)
    parents = init_genomes(rng, (5, 15), cfg.hidden)
    world = cfg.domain.random_world(rng)
    pool, members = make_pool(parents, cfg.sigma, rng)
    team = TeamWeights.from_pool(pool, members, cfg.hidden)
    out = {e: rollout_epoch(world, team, 100, cfg.domain, e, True) for e in ("numpy",
                                                                            "compiled")}
    (pa, ga, ta), (pb, gb, tb) = out["numpy"], out["compiled"]
    np.testing.assert_allclose(tb, ta, rtol=0, atol=1e-6)
    np.testing.assert_allclose(gb, ga, rtol=0, atol=1e-6)
    fa = _fitness("difference", pa, ga, world.poi_value, R_POI, rng, "numpy")
    fb = _fitness("difference", pb, gb, world.poi_value, R_POI, rng, "compiled")
    np.testing.assert_allclose(fb, fa, rtol=0, atol=1e-6)


def test_bad_engine_and_transform_are_errors():
    with pytest.raises(ValueError, match="engine"):
        TrainConfig(engine="cuda")
    with pytest.raises(ValueError, match="engine"):
        KinematicRovers("fast")
    with pytest.raises(ValueError, match="input_transform"):
        TeamWeights(np.zeros((1, 1, 35)), 3, "sqrt")


def test_second_process_loads_the_kernels_from_the_cache():
    xy, heading, pois, values = scene(np.random.default_rng(1))
    quadrant_state(xy, heading, pois, values, delta_min=DMIN, engine="compiled")  # cached
    code = (
        "import numpy as np\n"
        "from rover_mj.domain import quadrant_state\n"
        "from rover_mj.domain.kernels import quadrant_state_batch\n"
        "quadrant_state(np.ones((2, 3, 2)), np.zeros((2, 3)), np.ones((2, 4, 2)),"
        " np.ones((2, 4)), delta_min=1.0, engine='compiled')\n"
        "s = quadrant_state_batch.stats\n"
        "print(sum(s.cache_hits.values()), sum(s.cache_misses.values()))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    hits, misses = map(int, out.stdout.split())
    assert (hits, misses) == (1, 0)
