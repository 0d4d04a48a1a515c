"""Tests of rover_mj.learning: networks, the coevolution, and training runs on disk."""

from __future__ import annotations

import dataclasses
import json
import zipfile

import numpy as np
import pytest
import torch

from rover_mj.domain import DomainConfig, difference_reward, global_reward
from rover_mj.learning import (
    PolicyNet,
    Populations,
    TeamWeights,
    TrainConfig,
    init_genomes,
    load_final_performance,
    load_populations,
    load_training_record,
    n_params,
    policy_net,
    populations_of,
    rollout,
    save_training,
    torch_threads,
    train,
    unpack,
)
from rover_mj.learning.coevolution import (
    _fitness,
    _select,
    make_teams,
    rollout_epoch,
    select_survivors,
)

SMALL = DomainConfig(size=40.0, n_rovers=3, n_pois=10)


def small_config(**kw) -> TrainConfig:
    base = dict(domain=SMALL, pop_size=6, epochs=4, steps=20, hidden=8)
    return TrainConfig(**(base | kw))


# --- networks -----------------------------------------------------------------------------

def test_genome_layout_is_policynet_state_dict():
    net = PolicyNet(7)
    g = net.genome()
    assert g.shape == (n_params(7),) == (8 * 7 + 7 + 2 * 7 + 2,)
    parts = unpack(g, 7)
    sd = net.state_dict()
    assert list(parts) == list(sd)
    for k, v in sd.items():
        np.testing.assert_array_equal(parts[k], v.double().numpy())
    again = PolicyNet(7).double().load_genome(g)
    np.testing.assert_array_equal(again.genome(), g)


def test_stacked_weights_equal_each_policynet_and_torch_path():
    rng = np.random.default_rng(1)
    genomes = init_genomes(rng, (4, 3), 6) * 3.0  # larger weights: tanh away from linear
    state = rng.uniform(0, 5, size=(4, 3, 8))
    team = TeamWeights(genomes, 6)
    out = team(state)
    assert out.shape == (4, 3, 2)
    assert np.all(np.abs(out) <= 1)
    for b in range(4):
        for r in range(3):
            with torch.no_grad():
                ref = policy_net(genomes[b, r], 6)(torch.from_numpy(state[b, r])).numpy()
            np.testing.assert_allclose(out[b, r], ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(team.torch_forward(state), out, rtol=0, atol=1e-12)


def test_torch_threads_restores_the_count():
    before = torch.get_num_threads()
    with torch_threads(1):
        assert torch.get_num_threads() == 1
        with pytest.raises(RuntimeError), torch_threads(1):
            raise RuntimeError
        assert torch.get_num_threads() == 1
    assert torch.get_num_threads() == before


def test_init_genomes_bounds_and_seed():
    g = init_genomes(np.random.default_rng(5), (2, 50), 16)
    parts = unpack(g, 16)
    assert np.abs(parts["hidden.weight"]).max() <= 1 / np.sqrt(8)
    assert np.abs(parts["out.weight"]).max() <= 1 / np.sqrt(16)
    assert np.abs(parts["out.weight"]).max() > 0.8 / np.sqrt(16)  # the whole range is used
    np.testing.assert_array_equal(g, init_genomes(np.random.default_rng(5), (2, 50), 16))


# --- configuration ------------------------------------------------------------------------

@pytest.mark.parametrize("field,value", [
    ("pop_size", 0), ("pop_size", 2.5), ("epochs", 0), ("steps", -1), ("fitness", "local"),
    ("hidden", 0), ("sigma", -0.1), ("sigma", float("nan")), ("new_world_per_epoch", 1),
    ("selection", "roulette"), ("domain", {"n_rovers": 5}),
])
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        TrainConfig(**{field: value})


def test_config_defaults_are_the_papers_and_round_trip():
    c = TrainConfig()
    assert (c.domain.n_rovers, c.pop_size, c.epochs, c.domain.n_pois, c.steps, c.fitness) \
        == (5, 15, 1000, 25, 100, "difference")
    assert c.new_world_per_epoch and c.selection == "elitist"
    assert TrainConfig.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    with pytest.raises(ValueError, match="unknown"):
        TrainConfig.from_dict(c.to_dict() | {"epoch": 3})


# --- the algorithm's parts ----------------------------------------------------------------

def test_teams_are_independent_permutations_of_parents_and_offspring():
    rng = np.random.default_rng(2)
    parents = init_genomes(rng, (3, 5), 4)
    pool, members, genomes = make_teams(parents, 0.5, rng)
    assert pool.shape == (3, 10, n_params(4)) and members.shape == (10, 3)
    np.testing.assert_array_equal(pool[:, :5], parents)
    noise = pool[:, 5:] - parents
    assert 0.4 < noise.std() < 0.6 and abs(noise.mean()) < 0.1
    for r in range(3):  # every pool member is in exactly one team
        assert sorted(members[:, r]) == list(range(10))
    assert not all(np.array_equal(members[:, 0], members[:, r]) for r in (1, 2))
    for b in range(10):
        for r in range(3):
            np.testing.assert_array_equal(genomes[b, r], pool[r, members[b, r]])


def test_elitist_survivors_are_the_fittest_pool_members():
    rng = np.random.default_rng(3)
    parents = init_genomes(rng, (3, 4), 4)
    pool, members, _ = make_teams(parents, 0.1, rng)
    # Fitness = the pool index itself: the offspring (4..7) are the fittest.
    fit = members.astype(float)
    nxt, chosen = select_survivors(pool, members, fit, "elitist", 4, rng)
    np.testing.assert_array_equal(chosen, np.tile([7, 6, 5, 4], (3, 1)))
    np.testing.assert_array_equal(nxt, pool[:, [7, 6, 5, 4]])


def test_selection_by_hand():
    fit = np.array([[0.1, 0.9, 0.5, 0.9, 0.0, 0.3]])
    np.testing.assert_array_equal(_select("elitist", fit, 3, None), [[1, 3, 2]])
    rng = np.random.default_rng(0)
    won = _select("tournament", np.tile(fit, (200, 1)), 3, rng)
    # A binary tournament never picks the worst member, and picks the best most often.
    assert not np.any(won == 4)
    counts = np.bincount(won.ravel(), minlength=6)
    assert counts[[1, 3]].min() > counts[[0, 2, 5]].max()


def test_hot_loop_equals_checked_rollout_and_rewards():
    rng = np.random.default_rng(4)
    world = SMALL.random_world(rng)
    genomes = init_genomes(rng, (7, 3), 8) * 2
    team = TeamWeights(genomes, 8)
    per_rover, g, traj = rollout_epoch(world, team, 25, SMALL, "numpy", True)
    ref = rollout(team, [world] * 7, 25, SMALL, engine="numpy")
    np.testing.assert_array_equal(traj, ref)
    kw = {"obs_radius": SMALL.obs_radius, "delta_min": SMALL.delta_min}
    np.testing.assert_allclose(g, global_reward(ref, world.poi_xy, world.poi_value, **kw),
                               rtol=0, atol=1e-12)
    d = _fitness("difference", per_rover, g, world.poi_value, SMALL.obs_radius, rng)
    np.testing.assert_allclose(d, difference_reward(ref, world.poi_xy, world.poi_value, **kw),
                               rtol=0, atol=1e-12)
    np.testing.assert_array_equal(_fitness("global", per_rover, g, world.poi_value, 4.0, rng),
                                  np.repeat(g[:, None], 3, axis=1))
    assert g.max() > 0  # the world is small enough that some team sees something


# --- training -----------------------------------------------------------------------------

def _diagonal_g(genomes, hidden, world, steps, domain):
    """Team k = member k of every population, on ``world`` through the checked path."""
    pops = Populations(genomes, hidden)
    members = np.tile(np.arange(pops.pop_size)[:, None], (1, pops.n_rovers))
    traj = rollout(lambda s: pops.team_actions(members, s), [world] * pops.pop_size, steps,
                   domain)
    return global_reward(traj, world.poi_xy, world.poi_value, obs_radius=domain.obs_radius,
                         delta_min=domain.delta_min)


def test_short_run_improves_the_best_team_on_a_fixed_world():
    cfg = small_config(epochs=40, new_world_per_epoch=False, sigma=0.3)
    result = train(cfg, 11)
    # train draws the initial populations first from the seeded generator.
    initial = init_genomes(np.random.default_rng(11), (3, 6), 8)
    world = result.final.world
    g0 = _diagonal_g(initial, 8, world, cfg.steps, SMALL)
    g1 = _diagonal_g(result.populations, 8, world, cfg.steps, SMALL)
    assert g1.max() > 1.2 * g0.max()
    assert g1.mean() > 1.5 * g0.mean()
    assert result.best_g[-5:].mean() > result.best_g[:5].mean()
    # The recorded final epoch matches a re-evaluation of the same teams.
    assert result.final.stepwise_g.shape == (12, cfg.steps + 1)
    assert np.all(result.final.stepwise_g.max(axis=1) <= result.final.episode_g + 1e-12)


def test_random_fitness_does_not_learn_but_difference_does():
    cfg = small_config(epochs=30, new_world_per_epoch=False, sigma=0.3)
    g = {f: train(dataclasses.replace(cfg, fitness=f), 5) for f in ("difference", "random")}
    assert g["difference"].mean_g[-5:].mean() > 1.5 * g["random"].mean_g[-5:].mean()


def test_same_seed_same_populations_bit_for_bit():
    cfg = small_config(selection="tournament")
    a, b = train(cfg, 7), train(cfg, np.random.default_rng(7))
    np.testing.assert_array_equal(a.populations, b.populations)
    np.testing.assert_array_equal(a.best_g, b.best_g)
    np.testing.assert_array_equal(a.final.stepwise_g, b.final.stepwise_g)
    assert a.seed == 7 and b.seed is None and a.rng_state == b.rng_state
    assert not np.array_equal(a.populations, train(cfg, 8).populations)


def test_progress_and_survivor_record():
    calls = []
    cfg = small_config(epochs=3)
    result = train(cfg, 0, progress=lambda e, best, mean: calls.append((e, best, mean)))
    assert [c[0] for c in calls] == [0, 1, 2]
    assert all(best >= mean for _, best, mean in calls)
    np.testing.assert_array_equal([c[1] for c in calls], result.best_g)
    # Each surviving network of the final epoch sits where `survivor` says.
    assert result.final.members.shape == result.survivor.shape == (12, 3)
    for r in range(3):  # elitist: N distinct survivors per rover, each in one slot
        kept = result.survivor[:, r][result.survivor[:, r] >= 0]
        assert sorted(kept) == list(range(6))
    with pytest.raises(ValueError, match="rng_or_seed"):
        train(cfg, -1)


# --- populations, saving and loading ------------------------------------------------------

@pytest.fixture(scope="module")
def trained():
    return train(small_config(epochs=3), 3)


def test_test_teams_sample_without_replacement(trained):
    pops = populations_of(trained)
    teams = pops.test_teams(np.random.default_rng(0), 6)
    assert teams.shape == (6, 3) and teams.dtype.kind == "i"
    for r in range(3):
        assert sorted(teams[:, r]) == list(range(6))
    np.testing.assert_array_equal(teams, pops.test_teams(np.random.default_rng(0), 6))
    assert pops.test_teams(np.random.default_rng(1), 2).shape == (2, 3)
    for bad in (0, 7, 2.5):
        with pytest.raises(ValueError, match="n_teams"):
            pops.test_teams(np.random.default_rng(0), bad)


def test_team_actions_match_policynet_and_check_input(trained):
    pops = populations_of(trained)
    rng = np.random.default_rng(1)
    members = pops.test_teams(rng, 4)
    state = rng.uniform(0, 3, size=(4, 3, 8))
    a = pops.team_actions(members, state)
    assert a.shape == (4, 3, 2)
    with torch.no_grad():
        ref = pops.policy_net(2, int(members[1, 2]))(torch.from_numpy(state[1, 2])).numpy()
    np.testing.assert_allclose(a[1, 2], ref, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="members"):
        pops.team_actions(members + 6, state)
    with pytest.raises(ValueError, match="members"):
        pops.team_actions(members[:, :2], state)
    with pytest.raises(ValueError, match="state"):
        pops.team_actions(members, state[..., :7])
    with pytest.raises(ValueError, match="state"):
        pops.team_actions(members, np.full_like(state, np.nan))


def test_save_load_round_trip(trained, tmp_path):
    out = tmp_path / "run"
    paths = save_training(trained, out)
    assert sorted(p.name for p in out.iterdir()) == sorted(paths)
    pops = load_populations(out)
    np.testing.assert_array_equal(pops.genomes, trained.populations)
    assert (pops.n_rovers, pops.pop_size, pops.hidden) == (3, 6, 8)
    assert pops.train_config() == trained.config and pops.domain_config() == SMALL
    assert pops.config["seed"] == 3
    with np.load(out / "populations.npz", allow_pickle=False) as z:
        assert z["hidden.weight"].shape == (3, 6, 8, 8) and z["out.bias"].shape == (3, 6, 2)
    perf = load_final_performance(out)
    np.testing.assert_array_equal(perf["stepwise_g"], trained.final.stepwise_g)
    np.testing.assert_array_equal(perf["episode_g"], trained.final.episode_g)
    np.testing.assert_array_equal(load_training_record(out), trained.final.stepwise_g)
    np.testing.assert_array_equal(perf["world_poi_xy"], trained.final.world.poi_xy)
    rows = (out / "learning_curve.csv").read_text().splitlines()
    assert rows[0] == "epoch,best_g,mean_g" and len(rows) == 4
    np.testing.assert_array_equal([float(r.split(",")[1]) for r in rows[1:]], trained.best_g)
    assert (out / "learning_curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(FileExistsError, match="not empty"):
        save_training(trained, out)
    save_training(trained, out, overwrite=True)
    assert not list(out.glob(".*.tmp"))


def test_bad_files_raise_errors_naming_the_file(trained, tmp_path):
    out = tmp_path / "run"
    save_training(trained, out)
    good = (out / "populations.npz").read_bytes()
    cfg_text = (out / "config.json").read_text()

    (out / "populations.npz").write_bytes(good[: len(good) // 2])
    with pytest.raises(ValueError, match="populations.npz"):
        load_populations(out)
    (out / "populations.npz").unlink()
    with pytest.raises(FileNotFoundError, match="populations.npz"):
        load_populations(out)
    (out / "populations.npz").write_bytes(good)

    rec = json.loads(cfg_text)
    rec["hidden"] = 16
    (out / "config.json").write_text(json.dumps(rec))
    with pytest.raises(ValueError, match="config.json: hidden is 16"):
        load_populations(out)
    (out / "config.json").write_text(cfg_text[:40])
    with pytest.raises(ValueError, match="config.json"):
        load_populations(out)
    (out / "config.json").unlink()
    with pytest.raises(FileNotFoundError, match="config.json"):
        load_populations(out)
    (out / "config.json").write_text(cfg_text)

    with zipfile.ZipFile(out / "populations.npz", "a") as z:  # an extra array
        z.writestr("extra.npy", b"")
    with pytest.raises(ValueError, match="populations.npz"):
        load_populations(out)
    np.savez(out / "populations.npz", **{"hidden.weight": np.array([object()])})
    with pytest.raises(ValueError, match="populations.npz"):
        load_populations(out)
    with pytest.raises(FileNotFoundError, match="no such"):
        load_populations(tmp_path / "nothing")


def test_interrupted_save_leaves_no_half_written_file(trained, tmp_path, monkeypatch):
    import rover_mj.learning.storage as storage

    out = tmp_path / "run"
    save_training(trained, out)

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(storage, "_curve_png", interrupt)
    with pytest.raises(KeyboardInterrupt):
        save_training(trained, out, overwrite=True)
    assert not list(out.glob(".*")), "a temporary file was left behind"
    # The old run was not touched: the new one was staged and never committed.
    assert np.array_equal(load_populations(out).genomes, populations_of(trained).genomes)
