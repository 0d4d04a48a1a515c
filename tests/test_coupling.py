"""The tightly coupled domain (coupling k): G, D and D++ against hand computations, coupling 1
against the paper's functions, the compiled kernels against the numpy reference."""

from __future__ import annotations

import numpy as np
import pytest

from rover_mj.domain import (
    DomainConfig,
    coupled_difference,
    coupled_observed_value,
    coupled_terms,
    coupled_trajectory_terms,
    difference_reward,
    dpp_from_terms,
    dpp_reward,
    global_reward,
    step_distances_unchecked,
    stepwise_reward,
)

R_POI, DMIN = 4.0, 1.0
KW = {"obs_radius": R_POI, "delta_min": DMIN}


def on_axis(*xs_per_step) -> np.ndarray:
    """A trajectory (T+1, R, 2) of rovers on the x axis: one tuple of x per step."""
    xs = np.array(xs_per_step, dtype=float)
    return np.stack([xs, np.zeros_like(xs)], axis=-1)


ORIGIN = np.zeros((1, 2))
V6 = np.array([6.0])


def evaluations(traj, poi, value, k):
    return (global_reward(traj, poi, value, coupling=k, **KW),
            difference_reward(traj, poi, value, coupling=k, **KW),
            dpp_reward(traj, poi, value, coupling=k, **KW))


# --- hand computations ----------------------------------------------------------------


def test_two_rovers_in_range_at_once():
    # Distances 2, 4, 10 to a POI of value 6 (r_POI 4): k = 2 -> 6 / ((2 + 4) / 2) = 2.
    g, d, dpp = evaluations(on_axis((2.0, 4.0, 10.0)), ORIGIN, V6, 2)
    assert g == pytest.approx(2.0)
    np.testing.assert_allclose(d, [2.0, 2.0, 0.0])  # removing either observer loses it
    # D++ (k - 1 = 1 copy): rover 1 and its copy at 2 -> 6 / 2 = 3, (3 - 2) / 1 = 1 <= D;
    # rover 3's copy at 10 is out of range: 0 <= D. So D++ is D for every rover.
    np.testing.assert_allclose(dpp, d)
    # coupling 1: the closest rover only, 6 / 2.
    assert global_reward(on_axis((2.0, 4.0, 10.0)), ORIGIN, V6, **KW) == pytest.approx(3.0)


def test_fewer_than_k_in_range_is_worth_nothing_but_dpp_sees_the_stepping_stone():
    traj = on_axis((2.0, 9.0, 10.0))
    g, d, dpp = evaluations(traj, ORIGIN, V6, 2)
    assert g == 0.0
    np.testing.assert_array_equal(d, [0.0, 0.0, 0.0])
    # Rover 1 waits at 2: with one copy of it, 6 / 2 = 3; the others are out of range.
    np.testing.assert_allclose(dpp, [3.0, 0.0, 0.0])


def test_observers_at_different_steps_do_not_couple():
    # Rover 1 at the POI at t = 0, rover 2 at t = 1: never two at once.
    traj = on_axis((1.0, 9.0), (9.0, 1.0))
    g, d, _ = evaluations(traj, ORIGIN, V6, 2)
    assert g == 0.0 and not d.any()
    assert global_reward(traj, ORIGIN, V6, **KW) == pytest.approx(6.0)  # k = 1 counts
    np.testing.assert_allclose(stepwise_reward(traj, ORIGIN, V6, coupling=2, **KW), [0, 0])
    # The best step: both at t = 1 (2 and 3) beats both at t = 0 (3 and 4).
    traj = on_axis((3.0, 4.0), (2.0, 3.0))
    np.testing.assert_allclose(stepwise_reward(traj, ORIGIN, V6, coupling=2, **KW),
                               [6 / 3.5, 6 / 2.5])
    assert global_reward(traj, ORIGIN, V6, coupling=2, **KW) == pytest.approx(6 / 2.5)


def test_ties_and_delta_min():
    # Distances 2, 2, 3: the two closest tie. k = 2: 6 / 2 = 3; without either tied rover
    # 6 / 2.5 = 2.4; without the third, still 3.
    g, d, _ = evaluations(on_axis((2.0, -2.0, 3.0)), ORIGIN, V6, 2)
    assert g == pytest.approx(3.0)
    np.testing.assert_allclose(d, [0.6, 0.6, 0.0])
    # Two rovers on the POI are both at delta_min: 6 / 1.
    g, d, _ = evaluations(on_axis((0.0, 0.5, 3.0)), ORIGIN, V6, 2)
    assert g == pytest.approx(6.0)
    np.testing.assert_allclose(d, [6 - 6 / 2.0, 6 - 6 / 2.0, 0.0])


def test_a_rover_in_range_of_two_pois():
    # POIs at x = 0 and 6 (values 4 and 8); A at 3 sees both (3 from each), B at 1, C at 5.
    pois = np.array([[0.0, 0.0], [6.0, 0.0]])
    value = np.array([4.0, 8.0])
    g, d, dpp = evaluations(on_axis((3.0, 1.0, 5.0)), pois, value, 2)
    # POI 0: A (3), B (1) in range, C (5) is not -> 4 / 2; POI 1: A (3), C (1) -> 8 / 2.
    assert g == pytest.approx(6.0)
    np.testing.assert_allclose(d, [6.0, 2.0, 4.0])
    # D++ (1 copy): A doubled, POI 0 {3, 3, 1} -> 4 / 2; POI 1 {3, 3, 1} -> 8 / 2: no gain.
    # B doubled: POI 0 {1, 1} -> 4; 8 / 2 stays: (4 + 4 - 6) = 2 <= D_B. C likewise.
    np.testing.assert_allclose(dpp, d)


def test_k_larger_than_the_team():
    traj = on_axis((1.0, 2.0))  # two rovers, coupling 3
    g, d, dpp = evaluations(traj, ORIGIN, V6, 3)
    assert g == 0.0 and not d.any()
    # D++(2) of rover 1: {1, 1, 1, 2} -> 6 / 1, (6 - 0) / 2 = 3 > D = 0; then n = 1:
    # {1, 1, 2} -> 6 / (4/3) = 4.5 > D++(0) = D = 0: D++ = 4.5. Rover 2: {2, 2, 1} -> 3.6.
    np.testing.assert_allclose(dpp, [4.5, 3.6])
    # A lone rover and coupling 4: n = 3 copies reach it.
    _, _, dpp = evaluations(on_axis((2.0,)), ORIGIN, V6, 4)
    np.testing.assert_allclose(dpp, [(6 / 2.0) / 3])


def test_dpp_rule_keeps_d_when_copies_do_not_beat_it():
    # k = 3, distances 1, 2, 3: G = 6 / 2 = 3 and every D = 3 (each observer is needed).
    # Rover 1 with 2 copies: {1, 1, 1} -> 6, (6 - 3) / 2 = 1.5 <= D = 3: D++ = D.
    g, d, dpp = evaluations(on_axis((1.0, 2.0, 3.0)), ORIGIN, V6, 3)
    assert g == pytest.approx(3.0)
    np.testing.assert_allclose(d, [3.0, 3.0, 3.0])
    np.testing.assert_allclose(dpp, d)


def test_dpp_rule_steps_to_the_first_improving_n():
    # k = 3, rover 1 alone in range (at 1): one copy is still short of 3 observers, so
    # D++(1) = 0 = D++(0); two copies: 6 / 1, D++(2) = 3 > D++(1): D++ = 3.
    _, d, dpp = evaluations(on_axis((1.0, 9.0, 9.5)), ORIGIN, V6, 3)
    assert not d.any()
    np.testing.assert_allclose(dpp, [3.0, 0.0, 0.0])
    # The rule on its own: D++(2) above D, D++(1) not above D++(0) = D: n = 2 wins;
    # D++(2) not above D: D, whatever D++(1) is.
    d = np.array([1.0, 1.0, 1.0])
    each = np.array([[0.5, 2.0, 0.5], [1.5, 3.0, 0.9]])  # (C = 2, R)
    np.testing.assert_allclose(dpp_from_terms(d, each), [1.5, 2.0, 1.0])
    np.testing.assert_allclose(dpp_from_terms(d, each[:0]), d)


def test_inf_distances_are_rovers_out_of_their_own_range():
    # The other helper's per-rover radius sets distances beyond a rover's range to inf:
    # that rover is then as good as absent, and the rest is unchanged.
    rng = np.random.default_rng(3)
    dist = rng.uniform(1.0, 5.0, size=(4, 5, 6))  # (B, R, P) at one step
    value = rng.uniform(1, 10, size=(4, 6))
    blind = dist.copy()
    blind[:, 2] = np.inf
    rest = np.delete(dist, 2, axis=1)
    for k in (2, 3):
        np.testing.assert_array_equal(coupled_observed_value(blind, value, R_POI, k),
                                      coupled_observed_value(rest, value, R_POI, k))
        d = coupled_difference(blind, value, R_POI, k)
        np.testing.assert_array_equal(d[:, 2], 0.0)
        np.testing.assert_allclose(np.delete(d, 2, axis=1),
                                   coupled_difference(rest, value, R_POI, k), rtol=1e-12)
        dpp = coupled_difference(blind, value, R_POI, k, dpp=True)
        np.testing.assert_array_equal(dpp[:, 2], 0.0)
    # coupling 1 too (the paper's functions).
    np.testing.assert_array_equal(coupled_observed_value(blind, value, R_POI, 1),
                                  coupled_observed_value(rest, value, R_POI, 1))


def test_bad_coupling_is_an_error():
    traj = on_axis((1.0,))
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="coupling must be an int >= 1"):
            global_reward(traj, ORIGIN, V6, coupling=bad, **KW)
    with pytest.raises(ValueError, match=r"coupling must be an int in \[1, n_rovers = 5\], got 0"):
        DomainConfig(coupling=0)


# --- coupling 1 is the paper's domain; the general path agrees with it -----------------


def random_episodes(seed, b=5, t=12, r=5, p=9, size=20.0):
    rng = np.random.default_rng(seed)
    return (rng.uniform(0, size, size=(b, t + 1, r, 2)), rng.uniform(0, size, size=(b, p, 2)),
            rng.uniform(1, 10, size=(b, p)))


@pytest.mark.parametrize("seed", range(3))
def test_coupling_one_equals_todays_g_and_d_byte_for_byte(seed):
    traj, pois, value = random_episodes(seed)
    for engine in ("numpy", "compiled"):
        g0 = global_reward(traj, pois, value, engine=engine, **KW)
        d0 = difference_reward(traj, pois, value, engine=engine, **KW)
        assert g0.tobytes() == global_reward(traj, pois, value, engine=engine, coupling=1,
                                             **KW).tobytes()
        assert d0.tobytes() == difference_reward(traj, pois, value, engine=engine,
                                                 coupling=1, **KW).tobytes()
        assert d0.tobytes() == dpp_reward(traj, pois, value, engine=engine, coupling=1,
                                          **KW).tobytes()
    # The coupled reference run with k = 1 (best step per POI, rovers removed one by one)
    # gives today's G and D, byte for byte: V over the smallest distance is the best step.
    terms = coupled_terms(step_distances_unchecked(traj, pois, DMIN), value, R_POI, 1)
    g0 = global_reward(traj, pois, value, **KW)
    assert terms.global_reward().tobytes() == g0.tobytes()
    assert terms.difference().tobytes() == difference_reward(traj, pois, value, **KW).tobytes()
    assert stepwise_reward(traj, pois, value, coupling=1, **KW).tobytes() == \
        stepwise_reward(traj, pois, value, **KW).tobytes()


# --- compiled kernels against the numpy reference -------------------------------------


@pytest.mark.parametrize("k", [1, 2, 3, 4, 6])
def test_compiled_coupled_terms_equal_numpy(k):
    traj, pois, value = random_episodes(10 + k, r=5)
    copies = max(k - 1, 2)
    a = coupled_trajectory_terms(traj, pois, value, R_POI, DMIN, k, copies)
    b = coupled_trajectory_terms(traj, pois, value, R_POI, DMIN, k, copies, engine="compiled")
    assert a.best.any() or k > 5  # the worlds are dense enough to be a test
    for x, y in ((a.best, b.best), (a.without, b.without), (a.with_copies, b.with_copies)):
        np.testing.assert_allclose(y, x, rtol=1e-12, atol=0)
    np.testing.assert_allclose(b.dpp(), a.dpp(), rtol=1e-12, atol=1e-12)
    for f in (global_reward, difference_reward, dpp_reward):
        np.testing.assert_allclose(f(traj, pois, value, coupling=k, engine="compiled", **KW),
                                   f(traj, pois, value, coupling=k, **KW), rtol=1e-12,
                                   atol=1e-12)


def test_one_step_difference_is_the_episode_of_one_step():
    traj, pois, value = random_episodes(7, t=0)
    dist = step_distances_unchecked(traj, pois, DMIN)[:, 0]  # (B, R, P)
    for k in (2, 3):
        np.testing.assert_allclose(coupled_difference(dist, value, R_POI, k),
                                   difference_reward(traj, pois, value, coupling=k, **KW))
        np.testing.assert_allclose(coupled_difference(dist, value, R_POI, k, dpp=True),
                                   dpp_reward(traj, pois, value, coupling=k, **KW))
        np.testing.assert_allclose(coupled_observed_value(dist, value, R_POI, k),
                                   global_reward(traj, pois, value, coupling=k, **KW))


# --- training ---------------------------------------------------------------------------


def small_train(**kw):
    from rover_mj.learning import TrainConfig

    domain = DomainConfig(size=20.0, n_rovers=4, n_pois=5, coupling=kw.pop("coupling", 1))
    return TrainConfig(domain=domain, pop_size=4, epochs=4, steps=15, hidden=6, **kw)


def test_training_at_coupling_one_is_todays_and_dpp_is_d_there():
    import dataclasses

    from rover_mj.learning import train

    ref = train(dataclasses.replace(small_train(), domain=DomainConfig(
        size=20.0, n_rovers=4, n_pois=5)), 3)  # no coupling given: today's domain
    for fitness in ("difference", "dpp"):
        run = train(small_train(fitness=fitness), 3)
        assert run.populations.tobytes() == ref.populations.tobytes()
        assert run.mean_g.tobytes() == ref.mean_g.tobytes()


def dpp_tie_reward(traj, poi, value, **kw):
    from rover_mj.domain import DPP_TIE_WEIGHT

    return difference_reward(traj, poi, value, **kw) + DPP_TIE_WEIGHT * dpp_reward(
        traj, poi, value, **kw)


def test_coupled_fitness_is_the_reference_on_the_epochs_trajectories():
    from rover_mj.learning import TeamWeights, init_genomes
    from rover_mj.learning.coevolution import _fitness, make_pool, rollout_epoch

    cfg = small_train(coupling=2)
    dom = cfg.domain
    rng = np.random.default_rng(0)
    world = dom.random_world(rng)
    pool, members = make_pool(init_genomes(rng, (dom.n_rovers, 4), 6), 0.1, rng)
    team = TeamWeights.from_pool(pool, members, 6)
    for engine in ("numpy", "compiled"):
        for fitness, ref in (("difference", difference_reward), ("dpp", dpp_reward),
                             ("dpp_tie", dpp_tie_reward)):
            terms, g, traj = rollout_epoch(world, team, 15, dom, engine, True, fitness)
            kw = {"obs_radius": dom.obs_radius, "delta_min": dom.delta_min, "coupling": 2}
            np.testing.assert_allclose(g, global_reward(traj, world.poi_xy, world.poi_value,
                                                        **kw), rtol=1e-12)
            fit = _fitness(fitness, terms, g, world.poi_value, dom.obs_radius, rng, engine)
            np.testing.assert_allclose(fit, ref(traj, world.poi_xy, world.poi_value, **kw),
                                       rtol=1e-12, atol=1e-12)


def test_train_cli_stores_the_coupling(tmp_path, capsys):
    from rover_mj.cli import main
    from rover_mj.learning import load_populations

    out = tmp_path / "run"
    assert main(["train", "--preset", "paper", "--out", str(out), "--epochs", "2", "--pop",
                 "3", "--rovers", "3", "--pois", "4", "--steps", "8", "--hidden", "4",
                 "--coupling", "2", "--fitness", "dpp", "--size", "20", "--obs-radius",
                 "5", "--start-radius", "10"]) == 0
    cfg = load_populations(out).train_config()
    assert (cfg.domain.coupling, cfg.fitness, cfg.domain.size, cfg.domain.obs_radius,
            cfg.domain.start_radius) == (2, "dpp", 20.0, 5.0, 10.0)
    capsys.readouterr()
    assert main(["train", "--out", str(tmp_path / "b"), "--coupling", "0"]) == 2
    assert "--coupling: must be an integer in [1, 100], got 0" in capsys.readouterr().err


# --- envs and missions ------------------------------------------------------------------


def chasing_episode(env, world, steps, rng):
    """(trajectory (T+1, R, 2), rewards (T,), infos) of a team that heads for the target
    with noise (it gathers there, so coupled terms are not all 0)."""
    base = env.unwrapped
    env.reset(options={"world": world})
    traj, rewards, infos = [base.positions], [], [None]
    for _ in range(steps):
        d = world.target_xy - base.positions
        c, s = np.cos(base.headings), np.sin(base.headings)
        a = np.stack([c * d[:, 0] + s * d[:, 1], c * d[:, 1] - s * d[:, 0]], axis=-1)
        a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-9)
        a = np.clip(a + 0.8 * rng.normal(size=a.shape), -1, 1).astype(np.float32)
        _, r, _, _, info = env.step(a)
        traj.append(base.positions)
        rewards.append(r)
        infos.append(info)
    return np.stack(traj), np.array(rewards), infos


def test_gym_env_coupling_rewards_are_the_domains():
    import gymnasium as gym

    import rover_mj.envs  # noqa: F401  (registers the env)
    from rover_mj.domain import World
    from rover_mj.envs.gym_env import ENV_ID

    rng = np.random.default_rng(5)
    pois = np.vstack([[2.0, 2.0], rng.uniform(0, 12, size=(5, 2))])
    world = World(12.0, pois, rng.uniform(1, 10, size=6), 0,
                  np.array([[6.0, 6.0], [6.5, 5.5], [5.5, 6.5], [7.0, 6.0]]),
                  np.array([0.3, 2.0, -1.0, 0.5]))
    env = gym.make(ENV_ID, size=12.0, n_rovers=4, n_pois=6, coupling=2, max_episode_steps=30)
    traj, rewards, infos = chasing_episode(env, world, 30, rng)
    kw = dict(KW, coupling=2)
    g = global_reward(traj, world.poi_xy, world.poi_value, **kw)
    assert g > 1.0  # the team gathered at POIs: the check means something
    assert g < global_reward(traj, world.poi_xy, world.poi_value, **KW)  # k = 1 pays more
    np.testing.assert_allclose(rewards.sum(), g, rtol=1e-12)
    target = [world.target]
    sw = stepwise_reward(traj, world.poi_xy, world.poi_value, **kw)
    for t in (1, 7, 30):
        part, info = traj[: t + 1], infos[t]
        np.testing.assert_allclose(info["G"], global_reward(part, world.poi_xy,
                                                            world.poi_value, **kw), rtol=1e-12)
        np.testing.assert_allclose(info["D"], difference_reward(
            part, world.poi_xy, world.poi_value, **kw), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(info["G_hat"], global_reward(
            part, world.poi_xy[target], world.poi_value[target], **kw), rtol=1e-12)
        np.testing.assert_allclose(info["stepwise_G"], sw[t], rtol=1e-12)


def test_pettingzoo_env_coupling_difference_is_the_domains():
    from rover_mj.envs.pettingzoo_env import parallel_env

    env = parallel_env(coupling=2, size=12.0, n_rovers=4, n_pois=6, max_cycles=25)
    env.reset(seed=2)
    world, rng = env.world, np.random.default_rng(2)
    traj, rewards = [env.episodes.positions[0]], []
    for _ in range(25):
        goal = world.poi_xy[int(np.argmax(world.poi_value))]
        pos, head = env.episodes.positions[0], env.episodes.headings[0]
        d = goal - pos
        c, s = np.cos(head), np.sin(head)
        a = np.stack([c * d[:, 0] + s * d[:, 1], c * d[:, 1] - s * d[:, 0]], axis=-1)
        a = np.clip(a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-9)
                    + 0.5 * rng.normal(size=a.shape), -1, 1).astype(np.float32)
        _, r, _, _, infos = env.step({f"rover_{i}": a[i] for i in range(4)})
        traj.append(env.episodes.positions[0])
        rewards.append([r[f"rover_{i}"] for i in range(4)])
    traj = np.stack(traj)
    d = difference_reward(traj, world.poi_xy, world.poi_value, coupling=2, **KW)
    assert d.max() > 0.5  # they met at the best POI
    np.testing.assert_allclose([infos[f"rover_{i}"]["D"] for i in range(4)], d, rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(np.sum(rewards, axis=0), d, rtol=1e-12, atol=1e-12)


def test_coupled_mission_signals_and_the_target_and_team_update():
    from rover_mj.domain import KinematicRovers, World, quadrant_state
    from rover_mj.mission import MissionConfig, Teams, run_missions, team_state

    rng = np.random.default_rng(4)
    pois = np.vstack([[10.0, 10.0], rng.uniform(0, 20, size=(4, 2))])
    world = World(20.0, pois, rng.uniform(1, 10, size=5), 0,
                  np.array([[4.0, 4.0], [4.5, 3.5], [3.0, 4.0]]), np.full(3, np.pi / 4))

    def towards_target(state):  # straight ahead along the heading: through the target
        return np.tile([[0.5, 0.0]], (state.shape[0], state.shape[1], 1))

    for k in (2, 3):
        config = MissionConfig(duration=30, introspection=False, coupling=k)
        (rec,) = run_missions(KinematicRovers(), [world], towards_target, config)
        sw = stepwise_reward(rec.positions, world.poi_xy, world.poi_value, coupling=k, **KW)
        np.testing.assert_allclose(rec.stepwise_g, sw, rtol=1e-12)
        target = [world.target]
        sw_hat = stepwise_reward(rec.positions, world.poi_xy[target], world.poi_value[target],
                                 coupling=k, **KW)
        np.testing.assert_allclose(rec.stepwise_g_hat, sw_hat, rtol=1e-12)
        near = (np.linalg.norm(rec.positions - world.target_xy, axis=-1) <= R_POI).sum(axis=1)
        assert rec.target_observed_by(k, 0) == bool((near >= k).any())
        assert (sw_hat > 0).any() == rec.target_observed_by(k, 0)
    assert rec.target_observed_by(1, 0) and not rec.target_observed_by(4, 0)
    # The update that keeps the teammates in view: the target alone, and the rovers.
    teams = Teams.from_worlds([world], R_POI, DMIN, "numpy", coupling=2)
    xy, heading = world.rover_xy[None], world.rover_heading[None]
    got = team_state(teams, xy, heading, np.array([True]), "target_and_team")
    mask = np.arange(5) == world.target
    want = quadrant_state(xy, heading, world.poi_xy, world.poi_value, delta_min=DMIN,
                          poi_mask=mask, see_rovers=True)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    paper = team_state(teams, xy, heading, np.array([True]), "mask")
    assert not np.allclose(paper[..., :4], got[..., :4])  # the paper's sees no rovers
    np.testing.assert_allclose(paper[..., 4:], got[..., 4:], rtol=1e-12)


def test_experiment_reads_the_coupling_from_the_training():
    from rover_mj.learning import populations_of, train
    from rover_mj.mission import MissionConfig
    from rover_mj.mission.experiment import run_experiment

    cfg = small_train(coupling=2)
    pops = populations_of(train(cfg, 0))
    result = run_experiment(pops, n_teams=2, backend="kinematic", seed=1,
                            config=MissionConfig(duration=20, obs_radius=cfg.domain.obs_radius),
                            domain=cfg.domain, workers=1)
    w = result.worlds[0]
    for rec in (result.with_intro[0], result.without_intro[0]):
        sw = stepwise_reward(rec.positions, w.poi_xy, w.poi_value, coupling=2, **KW)
        np.testing.assert_allclose(rec.stepwise_g, sw, rtol=1e-12)
        one = stepwise_reward(rec.positions, w.poi_xy, w.poi_value, **KW)
        assert not np.allclose(rec.stepwise_g, one)  # coupling 1 would have paid more


# --- D++ read as the best over n, and rover_mj's "D, D++ breaking D's ties" -------------


def brute_force_dpp(traj, poi, value, k):
    """D, D++(n) for n = 1..k-1 and the published D++, one rover at a time, from
    global_reward of teams built explicitly (the rover removed, n copies of it appended),
    with the published rule written as a loop."""
    kw = {"coupling": k, **KW}
    g = global_reward(traj, poi, value, **kw)
    n_rovers = traj.shape[-2]
    d = np.empty(n_rovers)
    each = np.empty((k - 1, n_rovers))
    published = np.empty(n_rovers)
    for i in range(n_rovers):
        d[i] = g - global_reward(np.delete(traj, i, axis=-2), poi, value, **kw)
        for n in range(1, k):
            team = np.concatenate([traj] + [traj[:, i:i + 1]] * n, axis=-2)
            each[n - 1, i] = (global_reward(team, poi, value, **kw) - g) / n
        published[i] = d[i]
        if each[-1, i] > d[i]:
            previous = d[i]
            for n in range(k - 1):
                if each[n, i] > previous:
                    published[i] = each[n, i]
                    break
                previous = each[n, i]
    return d, each, published


@pytest.mark.parametrize("k", [2, 3, 4])
def test_dpp_best_and_dpp_tie_against_brute_force(k):
    from rover_mj.domain import DPP_TIE_WEIGHT

    rng = np.random.default_rng(k)
    for _ in range(20):
        n_rovers, n_pois, steps = rng.integers(k, k + 3), rng.integers(1, 4), rng.integers(1, 5)
        traj = rng.uniform(-6, 6, (steps + 1, n_rovers, 2))
        poi = rng.uniform(-3, 3, (n_pois, 2))
        value = rng.uniform(1, 10, n_pois)
        d, each, published = brute_force_dpp(traj, poi, value, k)
        for engine in ("numpy", "compiled"):
            terms = coupled_trajectory_terms(traj, poi, value, R_POI, DMIN, k, k - 1,
                                             engine=engine)
            np.testing.assert_allclose(terms.dpp(), published, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(terms.dpp_best(), np.maximum(d, each.max(axis=0)),
                                       rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(terms.dpp_tie(), d + DPP_TIE_WEIGHT * published,
                                       rtol=1e-12, atol=1e-12)


def test_dpp_readings_by_hand():
    # k = 3, rover 1 alone at a POI of value 6 (distance 1), rovers 2 and 3 at 3 from
    # another of value 6 (both short of a third observer). D = 0 for all.
    # Rover 1: 2 copies -> {1, 1, 1}: 6, D++(2) = 3 (D++(1) = 0): published and best 3.
    traj = on_axis((1.0, 13.0, 13.0))
    poi = np.array([[0.0, 0.0], [10.0, 0.0]])
    terms = coupled_trajectory_terms(traj, poi, np.array([6.0, 6.0]), R_POI, DMIN, 3, 2)
    np.testing.assert_allclose(terms.difference(), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(terms.dpp(), [3.0, 2.0, 2.0])  # rover 2: {3, 3, 3}: 2 / 1
    np.testing.assert_allclose(terms.dpp_best(), [3.0, 2.0, 2.0])
    # Where D > 0 and D++(1) beats it but D++(2) does not, the published rule keeps D and
    # the best over n takes D++(1): d = 1, D++(1) = 2, D++(2) = 0.5.
    d, each = np.array([1.0]), np.array([[2.0], [0.5]])
    np.testing.assert_allclose(dpp_from_terms(d, each), [1.0])
    # "D, D++ breaking D's ties": D orders unless D ties, then D++ does.
    from rover_mj.domain import dpp_tie_from_terms

    fit = dpp_tie_from_terms(np.array([0.0, 0.0, 0.5]), np.array([3.0, 1.0, 0.5]))
    assert list(np.argsort(-fit)) == [2, 0, 1]


def load_script(name: str):
    import importlib.util
    import sys
    from pathlib import Path

    scripts = Path(__file__).resolve().parents[1] / "scripts"
    sys.path.insert(0, str(scripts))  # the scripts import each other
    try:
        spec = importlib.util.spec_from_file_location(name, scripts / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(scripts))
    return module


def step_term(dist, value, k):
    """One POI's term at one step, from its rovers' bounded distances, by the formula."""
    near = sorted(dist)[:k]
    return value / (sum(near) / k) if len(near) == k and near[-1] <= R_POI else 0.0


def test_copies_only_where_the_coupling_is_not_met_against_explicit_teams():
    # scripts/dpp_causes.py's measured reading: at a step where the team meets a POI's
    # coupling its own term stands; elsewhere the n copies of rover i join the team.
    causes = load_script("dpp_causes")
    rng = np.random.default_rng(7)
    for k in (2, 3):
        for _ in range(10):
            n_rovers, n_pois, steps = rng.integers(k, k + 3), rng.integers(1, 4), 3
            traj = rng.uniform(-5, 5, (2, steps + 1, n_rovers, 2))
            poi = rng.uniform(-3, 3, (n_pois, 2))
            value = rng.uniform(1, 10, n_pois)
            got = causes.unmet_copies_terms(traj, poi, value, R_POI, DMIN, k, k - 1)
            dist = step_distances_unchecked(traj, poi, DMIN)
            for b in range(2):
                for i in range(n_rovers):
                    for n in range(1, k):
                        for j in range(n_pois):
                            best = 0.0
                            for t in range(steps + 1):
                                own = step_term(dist[b, t, :, j], value[j], k)
                                extra = list(dist[b, t, :, j]) + [dist[b, t, i, j]] * n
                                best = max(best, own if own > 0
                                           else step_term(extra, value[j], k))
                            assert got.with_copies[b, n - 1, i, j] == pytest.approx(
                                best, rel=1e-12)
            ref = coupled_trajectory_terms(traj, poi, value, R_POI, DMIN, k, k - 1)
            np.testing.assert_allclose(got.difference(), ref.difference(), rtol=1e-12)


def test_the_grid_goal():
    grid = load_script("coupling_curves")
    # Welch: a = 1, 2, 3; b = 2, 4, 6: variances of the means 1/3 and 4/3, df = 50/17
    # -> t(2) = 4.303; half-width 4.303 sqrt(5/3).
    diff, half = grid.welch(np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 6.0]))
    assert diff == pytest.approx(-2.0)
    assert half == pytest.approx(4.303 * np.sqrt(5 / 3), rel=1e-3)
    assert grid.d_learns(np.array([5.0, 6.0, 7.0]), np.array([1.0, 1.5, 1.0]))
    assert not grid.d_learns(np.array([0.0, 6.0, 0.0]), np.array([0.0, 0.0, 0.0]))
    d = np.array([10.0, 11.0, 12.0])
    assert grid.verdict(np.array([9.0, 10.5, 11.5]), d, True) == "yes"  # within
    assert grid.verdict(np.array([5.0, 5.5, 6.0]), d, True).startswith("NO")
    assert grid.verdict(np.array([1.4, 1.5, 1.6]), np.array([1.0, 1.0, 1.0]), False) == "yes"
    assert grid.verdict(np.array([1.3, 1.4, 1.4]), np.array([1.0, 1.0, 1.0]),
                        False).startswith("NO")
    assert grid.verdict(np.zeros(3), np.zeros(3), False) == "all 0"
