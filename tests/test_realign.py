"""Realignment: the homing bench, training presets and variants, the operator's updates."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from rover_mj.cli import main
from rover_mj.commands import train as train_command
from rover_mj.domain import DomainConfig, KinematicRovers, World, quadrant_state
from rover_mj.learning import (
    DEFAULT_PRESET,
    PRESETS,
    Populations,
    TeamWeights,
    TrainConfig,
    homing_fitness,
    init_genomes,
    lone_worlds,
    policy_net,
    save_training,
    train,
)
from rover_mj.learning.policy import INPUT_SCALE, transform_state
from rover_mj.mission import IntrospectionConfig, MissionConfig, run_missions
from rover_mj.mission.homing import alone_worlds, run_homing, team_worlds

QUADRANT_DIRECTION = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) / np.sqrt(2)


def seek(state):
    """A hand-made homing policy: full speed towards the quadrant with the most POI value."""
    return QUADRANT_DIRECTION[state[..., 4:].argmax(axis=-1)]


# --- the homing bench --------------------------------------------------------------------

@pytest.mark.parametrize("distance", [5.0, 30.0, 60.0])
def test_homing_worlds_place_the_target_at_the_distance_inside_the_arena(distance):
    rng = np.random.default_rng(1)
    dom = DomainConfig()
    for w in alone_worlds(rng, 50, distance, dom):
        assert np.linalg.norm(w.poi_xy[0] - w.rover_xy[0]) == pytest.approx(distance)
        assert np.all((w.poi_xy >= 0) & (w.poi_xy <= dom.size))
        assert np.all((w.rover_xy >= 0) & (w.rover_xy <= dom.size))
    for w in team_worlds(rng, 50, distance, dom):
        assert np.linalg.norm(w.poi_xy[0] - dom.size / 2) == pytest.approx(distance)
        assert np.all(np.linalg.norm(w.rover_xy - dom.size / 2, axis=1) <= dom.start_radius)
        assert np.all((w.poi_xy >= 0) & (w.poi_xy <= dom.size))


def _constant_populations(genome_fn, hidden=4, n_rovers=5, pop=3):
    """Populations whose every network outputs tanh(out.bias) whatever the state."""
    g = np.zeros((n_rovers, pop, 8 * hidden + hidden + 2 * hidden + 2))
    genome_fn(g)
    return Populations(g, hidden)


def test_homing_of_networks_that_never_move_reaches_only_when_already_there():
    pops = _constant_populations(lambda g: None)  # all zero: output 0, no motion
    s = run_homing(pops, distances=(3.0, 10.0), trials=2, team_trials=1, steps=20).summary()
    near, far = s["rows"]
    assert near["alone_reached"] == 1.0 and near["alone_median_time"] == 0.0
    assert far["alone_reached"] == 0.0 and far["alone_median_time"] is None
    assert far["team_reached"] == 0.0
    assert np.array(near["per_network_reached"]).shape == (5, 3)


def test_homing_time_of_a_straight_line_matches_the_geometry():
    # Every network drives straight ahead; rovers alone face the target by construction
    # here, so the first step within r_POI = 4 is ceil(d - 4) = 27.
    def forward(g):
        g[..., -2] = 20.0  # out.bias x: tanh(20) = 1 forward, 0 sideways
    pops = _constant_populations(forward)
    dom = DomainConfig(n_rovers=5)
    rng = np.random.default_rng(0)
    worlds = alone_worlds(rng, 6, 30.5, dom)
    aimed = [dataclasses.replace(w, rover_heading=np.array([np.arctan2(
        *(w.poi_xy[0] - w.rover_xy[0])[::-1])])) for w in worlds]
    from rover_mj.mission.homing import home

    net = TeamWeights(np.repeat(pops.genomes[:1, :1], 6, axis=0), pops.hidden)
    for engine in ("compiled", "numpy"):
        first, end = home("kinematic", aimed, net, 28, dom, engine=engine)
        assert np.all(first == 27)
        np.testing.assert_allclose(end, 2.5, atol=1e-9)  # 28 m of travel towards it


def test_bench_homing_json_keys_are_stable(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--out", str(out), "--preset", "paper", "--epochs", "2", "--pop",
                 "3", "--steps", "5", "--hidden", "4"]) == 0
    capsys.readouterr()
    assert main(["bench", "homing", "--policies", str(out), "--distances", "5,20",
                 "--trials", "1", "--steps", "10", "--json"]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(s) == {"backend", "steps", "rows", "wall_s"}
    assert [r["distance"] for r in s["rows"]] == [5.0, 20.0]
    assert set(s["rows"][0]) == {"distance", "alone_reached", "alone_median_time",
                                 "team_reached", "team_median_time", "team_at_target_end",
                                 "per_network_reached"}
    assert main(["bench", "homing", "--policies", str(out), "--distances", "5,x"]) == 2
    assert "--distances" in capsys.readouterr().err


# --- presets and the input transform ----------------------------------------------------

PAPER_RECORD = Path(__file__).parent / "data" / "paper_preset_seed0.npz"


def test_paper_preset_keeps_its_random_stream_and_first_epoch():
    """The paper preset (numpy engine, seed 0) against the record it made when it was
    written (tests/data/paper_preset_seed0.npz).

    What is compared exactly does not depend on floating-point rounding: the worlds and the
    teams (members) come from numpy's Generator, whose integer and uniform draws are the
    same on every machine, and under elitist selection the number of draws per epoch does
    not depend on the fitnesses. The first epoch's G and D come out of 100 steps of a closed
    loop through BLAS and SIMD ``tanh``, which round differently on another CPU; 1e-6 is the
    agreement that the two engines keep over such an episode
    (tests/test_kernels.py::test_engines_agree_on_one_epoch_of_the_papers_shapes). Later
    epochs are not compared: elitist selection orders fitnesses that are tied up to rounding
    by that rounding. That the preset is bit-identical run to run is tested below."""
    ref = np.load(PAPER_RECORD)
    paper = dataclasses.replace(PRESETS["paper"], engine="numpy")
    assert PRESETS["paper"] == TrainConfig()
    first = train(dataclasses.replace(paper, epochs=1), 0).final
    np.testing.assert_array_equal(first.members, ref["epoch0_members"])
    np.testing.assert_array_equal(first.world.poi_xy, ref["epoch0_poi_xy"])
    np.testing.assert_allclose(first.episode_g, ref["epoch0_episode_g"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(first.fitness, ref["epoch0_fitness"], rtol=0, atol=1e-6)
    last = train(dataclasses.replace(paper, epochs=40), 0).final
    np.testing.assert_array_equal(last.members, ref["epoch39_members"])
    np.testing.assert_array_equal(last.world.poi_xy, ref["epoch39_poi_xy"])
    np.testing.assert_array_equal(last.world.poi_value, ref["epoch39_poi_value"])


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_paper_preset_is_bit_identical_run_to_run(engine):
    cfg = dataclasses.replace(PRESETS["paper"], epochs=15, engine=engine)
    # Two runs in this process, on this machine: every byte of what they computed agrees.
    a, b = train(cfg, 4), train(cfg, 4)
    for name in ("populations", "best_g", "mean_g"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    for name in ("fitness", "stepwise_g", "episode_g"):
        assert getattr(a.final, name).tobytes() == getattr(b.final, name).tobytes(), name


def test_cli_preset_names_and_overrides(tmp_path):
    assert tuple(sorted(PRESETS)) == tuple(sorted(train_command.PRESET_NAMES))
    assert train_command.DEFAULT == DEFAULT_PRESET
    parser = __import__("rover_mj.cli", fromlist=["build_parser"]).build_parser()
    args = parser.parse_args(["train", "--out", str(tmp_path)])
    assert train_command.train_config(args) == PRESETS[DEFAULT_PRESET]
    args = parser.parse_args(["train", "--out", str(tmp_path), "--preset", "paper",
                              "--homing-steps", "7", "--pois", "3", "--world-pois", "1,25"])
    cfg = train_command.train_config(args)
    assert cfg == dataclasses.replace(PRESETS["paper"], homing_steps=7, world_pois=(1, 25),
                                      domain=DomainConfig(n_pois=3))


def test_log_transform_is_the_same_in_numpy_torch_and_populations():
    import torch

    rng = np.random.default_rng(2)
    state = rng.exponential(0.5, size=(3, 5, 8))
    np.testing.assert_allclose(transform_state(state, "log"), np.log1p(state / INPUT_SCALE))
    genomes = init_genomes(rng, (5, 3), 6)
    pops = Populations(genomes, 6, {"train": TrainConfig(input_transform="log").to_dict()})
    members = np.array([[0, 1, 2, 0, 1]] * 3)
    out = pops.team_actions(members, state)
    for b in range(3):
        for r in range(5):
            net = policy_net(genomes[r, members[b, r]], 6, "log")
            ref = net(torch.from_numpy(state[b, r])).detach().numpy()
            np.testing.assert_allclose(out[b, r], ref, atol=1e-12)
    plain = Populations(genomes, 6).team_actions(members, state)
    assert not np.allclose(out, plain)
    team = pops.team_weights(members)
    np.testing.assert_allclose(team.torch_forward(state), out, atol=1e-12)


def test_training_variants_run_and_record_their_settings(tmp_path):
    cfg = dataclasses.replace(PRESETS[DEFAULT_PRESET], epochs=3, pop_size=3, steps=8,
                              homing_steps=6, homing_worlds=2, world_pois=(1, 4),
                              hidden=4, domain=DomainConfig(n_pois=6))
    a, b = train(cfg, 5), train(cfg, 5)
    np.testing.assert_array_equal(a.populations, b.populations)
    assert a.final.world.n_pois == 6  # the record's world is the domain's field
    save_training(a, tmp_path / "run")
    pops = __import__("rover_mj.learning", fromlist=["x"]).load_populations(tmp_path / "run")
    assert pops.input_transform == cfg.input_transform
    assert pops.train_config() == cfg



@pytest.mark.parametrize("engine", ["compiled", "numpy"])
def test_homing_scores_of_a_rover_driving_through_its_poi(engine):
    # One network that drives straight ahead, facing a POI of value 6 at 10 m, for 20
    # steps: its distance at t is |10 - t|. "closest" is eq. 2 (V / delta_min = 6);
    # "dwell" the mean over t = 0..20 of V / max(d, 1) where d <= r_POI = 4.
    genome = np.zeros((1, 1, 4 * 11 + 2))
    genome[..., -2] = 20.0  # out.bias x: full speed ahead
    world = World(100.0, np.array([[60.0, 50.0]]), np.array([6.0]), 0,
                  np.array([[50.0, 50.0]]), np.array([0.0]))
    cfg = TrainConfig(hidden=4, homing_steps=20, engine=engine)
    closest = homing_fitness(genome, [world], cfg)
    dwell = homing_fitness(genome, [world], dataclasses.replace(cfg, homing_score="dwell"))
    d = np.abs(10.0 - np.arange(21))
    ref = np.where(d <= 4, 6.0 / np.maximum(d, 1.0), 0.0).mean()
    np.testing.assert_allclose(closest, [[6.0]], rtol=1e-12)
    np.testing.assert_allclose(dwell, [[ref]], rtol=1e-9)


def test_lone_worlds_are_one_rover_one_poi_in_the_arena():
    ws = lone_worlds(np.random.default_rng(0), 20, DomainConfig())
    assert all(w.n_rovers == 1 and w.n_pois == 1 for w in ws)
    assert all(np.all((w.poi_xy >= 0) & (w.poi_xy <= 100)) for w in ws)


@pytest.mark.parametrize("field,value", [("homing_steps", -1), ("homing_worlds", 0),
                                         ("homing_weight", float("nan")),
                                         ("input_transform", "sqrt"), ("world_pois", (0,)),
                                         ("homing_score", "far")])
def test_bad_variant_settings_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        TrainConfig(**{field: value})


# --- the operator's updates --------------------------------------------------------------

def _line_world():
    rovers = [[50.0, 50.0 + 8 * i] for i in range(5)]
    pois = [[52.0, 50.0], [10.0, 10.0], [90.0, 10.0], [10.0, 90.0]]
    return World(100.0, np.array(pois), np.array([6.0, 3.0, 3.0, 3.0]), 0,
                 np.array(rovers), np.zeros(5))


def test_policy_update_hands_the_team_to_the_sent_networks():
    def away(state):  # the team's own policy: straight on, past the target and away
        out = np.zeros(state.shape[:-1] + (2,))
        out[..., 0] = 1.0
        return out

    seen = []

    def sent(state):
        seen.append(state.copy())
        return seek(state)

    icfg = IntrospectionConfig(grace=0)
    mask_cfg = MissionConfig(duration=80, introspection_config=icfg)
    policy_cfg = dataclasses.replace(mask_cfg, update="policy")
    (masked,) = run_missions(KinematicRovers(), [_line_world()], away, mask_cfg)
    (sent_rec,) = run_missions(KinematicRovers(), [_line_world()], away, policy_cfg,
                               update_controller=sent)
    t = sent_rec.update_time
    assert t is not None and t == masked.update_time
    # Identical until the update, then the sent networks drive the team to the target.
    np.testing.assert_array_equal(sent_rec.positions[:t + 1], masked.positions[:t + 1])
    assert sent_rec.rovers_at_target_end == 5 and masked.rovers_at_target_end == 0
    # They see the target and the other rovers (what they trained on), no other POI.
    w = _line_world()
    last = seen[-1][0]
    xy, hd = sent_rec.positions[-2], sent_rec.headings[-2]
    ref = quadrant_state(xy, hd, w.poi_xy, w.poi_value * w.target_mask(), delta_min=1.0)
    np.testing.assert_allclose(last, ref)
    assert last[:, :4].sum() > 0


def test_policy_update_needs_its_networks():
    with pytest.raises(ValueError, match="update"):
        run_missions(KinematicRovers(), [_line_world()], seek,
                     MissionConfig(duration=5, update="policy"))
    with pytest.raises(ValueError, match="update"):
        MissionConfig(update="swap")


def test_random_fitness_baseline_has_no_rehearsal():
    # A small arena, so that the rehearsal's networks reach their POI and score.
    cfg = TrainConfig(epochs=4, pop_size=4, steps=8, hidden=4, fitness="random",
                      domain=DomainConfig(size=16, n_pois=6))
    plain = train(cfg, 1)
    rehearsed = train(dataclasses.replace(cfg, homing_steps=40), 1)
    np.testing.assert_array_equal(plain.populations, rehearsed.populations)
    assert not np.array_equal(
        train(dataclasses.replace(cfg, fitness="difference", homing_steps=40), 1).populations,
        train(dataclasses.replace(cfg, fitness="difference"), 1).populations)


@pytest.fixture(scope="module")
def default_training():
    """The default preset's training, seed 0, as ``rover-mj train`` runs it (~40 s)."""
    return train(PRESETS[DEFAULT_PRESET], 0)


def test_default_networks_home_to_a_poi_30_m_away_in_every_quadrant(default_training):
    # Each network alone, facing along +x, with one POI (value 5) 30 m away in the middle
    # of each body-frame quadrant (front-left, back-left, back-right, front-right): the
    # operator's update leaves it exactly this state.
    pops = Populations(default_training.populations, default_training.config.hidden,
                       {"train": default_training.config.to_dict()})
    r, n = pops.n_rovers, pops.pop_size
    angles = np.deg2rad([45.0, 135.0, 225.0, 315.0])
    start = np.array([50.0, 50.0])
    worlds = [World(100.0, (start + 30.0 * np.array([np.cos(a), np.sin(a)]))[None],
                    np.array([5.0]), 0, start[None], np.array([0.0])) for a in angles]
    from rover_mj.mission.homing import home

    genomes = np.repeat(pops.genomes.reshape(r * n, 1, -1), 4, axis=0)
    team = TeamWeights(genomes, pops.hidden, pops.input_transform)
    first, end = home("kinematic", worlds * (r * n), team, 120, DomainConfig())
    reached = (first >= 0).reshape(r, n, 4)
    assert reached.all(axis=-1).mean() >= 0.9  # nine in ten networks, in every quadrant
    assert reached.all(axis=-1).any(axis=1).all()  # every rover has one that always reaches
    assert np.median(first[first >= 0]) <= 60


def test_compiled_training_does_not_depend_on_the_thread_count():
    import numba

    cfg = TrainConfig(epochs=5, pop_size=4, steps=20, hidden=6, homing_steps=15,
                      domain=DomainConfig(n_pois=8))
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = train(cfg, 3)
    finally:
        numba.set_num_threads(before)
    many = train(cfg, 3)
    np.testing.assert_array_equal(one.populations, many.populations)
    np.testing.assert_array_equal(one.final.stepwise_g, many.final.stepwise_g)
