"""Wall time of the paper's training run (1000 epochs) on the compiled engine against the
numpy engine in the same run, where an epoch's time goes, and the speed-up over an
unbatched per-network loop.

The compiled epoch loop is timed twice, before and after the numpy one (``--numpy-epochs``
epochs, per-epoch time extrapolated), and the better of the two is reported: a burst of
load from the other processes on the shared cores then hits both engines alike. The
breakdown times each part of an epoch on its own at the run's shapes and multiplies by
how often an epoch calls it: for the compiled engine the episode kernel and the numpy
parts around it (new world, mutation and teams, fitness, selection); for the numpy engine
its per-step calls (state, policy, kinematic step). The baseline evaluates the same teams
one team and one network at a time: ``quadrant_state`` for one team, one ``PolicyNet``
forward per rover, ``KinematicRovers.step`` for one team, and
``difference_reward``/``global_reward`` per team; it is timed over a few epochs and must
give the same G and D as the batched path. ``--coupling K`` (K > 1) also times, in the
same run, the tightly coupled domain's fitnesses on the compiled engine: an epoch's
episodes with their coupled evaluation and whole training epochs, D++ (K - 1
counterfactual copies of each rover) against D. ``--compile-cost`` also times, in a fresh
process with an empty numba cache, the first call of the kernels (what a first run pays).
``--scenario FILE`` (default: the gallery's walled world) times, in interleaved rounds, a
training epoch in the open world against one in that scenario's training world, with
its obstacle sensor and without (``--world-epochs 0``: skip it).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np


def _baseline_epoch(nets, world, steps, domain):
    """Returns (G (B,), D (B, R)) of the teams ``nets[b][r]``, one team and one network at
    a time through the checked public functions."""
    import torch

    from rover_mj.domain import (
        KinematicRovers,
        difference_reward,
        global_reward,
        quadrant_state,
    )

    gs, ds = [], []
    kw = {"obs_radius": domain.obs_radius, "delta_min": domain.delta_min}
    with torch.no_grad():
        for team in nets:
            rovers = KinematicRovers("numpy")
            rovers.reset(world)
            traj = [rovers.positions]
            for _ in range(steps):
                s = quadrant_state(rovers.positions, rovers.headings, world.poi_xy,
                                   world.poi_value, delta_min=domain.delta_min)
                a = [net(torch.from_numpy(s[0, i])).numpy() for i, net in enumerate(team)]
                rovers.step(np.stack(a)[None])
                traj.append(rovers.positions)
            traj = np.stack(traj, axis=1)
            gs.append(global_reward(traj, world.poi_xy, world.poi_value, **kw)[0])
            ds.append(difference_reward(traj, world.poi_xy, world.poi_value, **kw)[0])
    return np.array(gs), np.array(ds)


def run(**values) -> dict:
    from rover_mj.learning import torch_threads

    # The baseline's forwards are tiny: threads only add overhead (see torch_threads).
    with torch_threads(1):
        return _run(**values)


def _compile_cost(seed: int) -> dict:
    """Returns the seconds of a first training epoch and of a second one in a fresh process
    whose numba cache is an empty folder (so it compiles), and the same for a process that
    finds that cache (so it loads)."""
    import os
    import subprocess
    import sys
    import tempfile

    code = (
        "import time\n"
        "from rover_mj.learning import TrainConfig, train\n"
        "t = time.perf_counter(); train(TrainConfig(epochs=1), 0); a = time.perf_counter() - t\n"
        "t = time.perf_counter(); train(TrainConfig(epochs=1), 0); b = time.perf_counter() - t\n"
        "print(a, b)\n"
    )
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for key in ("compile", "load"):
            res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                 text=True, check=True)
            first, second = map(float, res.stdout.split())
            out[key] = {"first_epoch_s": first, "second_epoch_s": second}
    return out


def _coupled(coupling: int, hidden: int, seconds: float, seed: int) -> dict:
    """Times D++ against D at ``coupling`` on the paper's shapes, compiled engine: one
    epoch's episodes with the evaluation each fitness needs, the evaluation alone (from
    the same trajectories), and short training runs; interleaved, best of 3 each."""
    from rover_mj.bench import time_per_call
    from rover_mj.domain import coupled_trajectory_terms
    from rover_mj.learning import TeamWeights, TrainConfig, init_genomes, train
    from rover_mj.learning.coevolution import make_pool, rollout_epoch

    base = TrainConfig(hidden=hidden)
    dom = dataclasses.replace(base.domain, coupling=coupling)
    rng = np.random.default_rng(seed)
    world = dom.random_world(rng)
    pool, members = make_pool(init_genomes(rng, (dom.n_rovers, base.pop_size), hidden),
                              base.sigma, rng)
    team = TeamWeights.from_pool(pool, members, hidden)
    _, _, traj = rollout_epoch(world, team, base.steps, dom, "compiled", True)
    out = {}
    for fitness, copies in (("difference", 0), ("dpp", coupling - 1)):
        cfg = dataclasses.replace(base, domain=dom, fitness=fitness, epochs=10)
        train(dataclasses.replace(cfg, epochs=1), seed)  # loads (or compiles) the kernels
        out[fitness] = {
            "epoch_episodes_ms": 1e3 * time_per_call(lambda f=fitness: rollout_epoch(
                world, team, base.steps, dom, "compiled", False, f), min_seconds=seconds),
            "evaluation_ms": 1e3 * time_per_call(lambda c=copies: coupled_trajectory_terms(
                traj, world.poi_xy, world.poi_value, dom.obs_radius, dom.delta_min,
                coupling, c, engine="compiled"), min_seconds=seconds),
            "train_epoch_ms": 1e3 * time_per_call(lambda c=cfg: train(c, seed),
                                                  min_seconds=3 * seconds, min_calls=1) / 10,
        }
    d, p = out["difference"], out["dpp"]
    out["dpp_over_d"] = {k: p[k] / d[k] for k in d}
    print(f"\ncoupling {coupling}, {dom.n_rovers} rovers x {base.pop_size} networks, "
          f"{dom.n_pois} POIs, {base.steps} steps, compiled engine (D++: {coupling - 1} "
          f"counterfactual copies):")
    for key, label in (("evaluation_ms", "coupled evaluation of an epoch's teams"),
                       ("epoch_episodes_ms", "an epoch's episodes + evaluation"),
                       ("train_epoch_ms", "a training epoch (10-epoch runs)")):
        print(f"  {label:40s} D {d[key]:7.2f} ms   D++ {p[key]:7.2f} ms   D++ / D "
              f"{out['dpp_over_d'][key]:.2f}")
    return out


def _world(scenario: str | None, epochs: int, hidden: int, seed: int, rounds: int = 3
           ) -> dict:
    """Returns the compiled engine's epoch (ms) of the paper's preset in the open world and
    in ``scenario``'s training world (None: the gallery's walled one), with its obstacle
    sensor and without, timed in interleaved rounds of ``epochs``-epoch runs (best of
    ``rounds``), so that the machine's load hits all three alike."""
    from pathlib import Path

    from rover_mj.learning import TrainConfig, train
    from rover_mj.learning.world import default_sensor_range
    from rover_mj.scenario import load_scenario, paper_path

    path = Path(scenario) if scenario else paper_path().with_name("walled.toml")
    sc, text = load_scenario(path), path.read_text(encoding="utf-8")
    open_world = TrainConfig(epochs=epochs, hidden=hidden)
    walled = dataclasses.replace(open_world, scenario=text, domain=dataclasses.replace(
        sc.domain(), sensor_range=default_sensor_range(text)))
    blind = dataclasses.replace(walled, domain=dataclasses.replace(walled.domain,
                                                                   sensor_range=0.0))
    configs = {"open": open_world, "world": walled, "world_no_sensor": blind}
    best = dict.fromkeys(configs, np.inf)
    for cfg in configs.values():
        train(dataclasses.replace(cfg, epochs=1), seed)  # loads (or compiles) the kernels
    for _ in range(rounds):
        for name, cfg in configs.items():
            best[name] = min(best[name], train(cfg, seed).wall_s / epochs)
    n_obstacles = len(walled.world().obstacles)
    out = {"scenario": str(path), "obstacles": n_obstacles, "epochs": epochs,
           "sensor_range": walled.domain.sensor_range,
           **{f"{k}_epoch_ms": v * 1e3 for k, v in best.items()}}
    out["world_over_open"] = best["world"] / best["open"]
    out["world_no_sensor_over_open"] = best["world_no_sensor"] / best["open"]
    print(f"\ntraining in {sc.name}'s world ({n_obstacles} obstacles, {epochs}-epoch runs, "
          f"best of {rounds} interleaved rounds, compiled engine):")
    print(f"  open world (the paper's preset)       {out['open_epoch_ms']:7.2f} ms an epoch")
    print(f"  {sc.name}, obstacle sensor {walled.domain.sensor_range:g} m"
          f"{'':10s} {out['world_epoch_ms']:7.2f} ms  {out['world_over_open']:.2f}x")
    print(f"  {sc.name}, no sensor{'':19s} {out['world_no_sensor_epoch_ms']:7.2f} ms  "
          f"{out['world_no_sensor_over_open']:.2f}x")
    return out


def _run(*, epochs: int, numpy_epochs: int, compile_cost: bool, baseline_epochs: int,
         hidden: int, seconds: float, seed: int, coupling: int = 1,
         scenario: str | None = None, world_epochs: int = 50) -> dict:
    import torch

    from rover_mj.bench import time_per_call
    from rover_mj.domain import KinematicRovers, clip_displacements, closest_unchecked
    from rover_mj.domain.rewards import difference_from_closest
    from rover_mj.domain.state import quadrant_state_unchecked
    from rover_mj.learning import TeamWeights, TrainConfig, policy_net, train
    from rover_mj.learning.coevolution import (
        make_pool,
        make_teams,
        rollout_epoch,
        select_survivors,
    )
    from rover_mj.memory import resident

    if epochs < 1:
        raise ValueError(f"--epochs must be >= 1, got {epochs}")
    if numpy_epochs < 1:
        raise ValueError(f"--numpy-epochs must be >= 1, got {numpy_epochs}")
    if baseline_epochs < 1:
        raise ValueError(f"--baseline-epochs must be >= 1, got {baseline_epochs}")
    if not seconds > 0:
        raise ValueError(f"--seconds must be > 0, got {seconds}")
    cfg = TrainConfig(epochs=epochs, hidden=hidden)
    ncfg = dataclasses.replace(cfg, epochs=numpy_epochs, engine="numpy")
    dom, steps = cfg.domain, cfg.steps

    print(f"training {cfg.epochs} epochs: {dom.n_rovers} rovers x {cfg.pop_size} networks "
          f"(8-{cfg.hidden}-2), {dom.n_pois} POIs, {steps} steps, {cfg.fitness} fitness",
          flush=True)
    train(dataclasses.replace(cfg, epochs=1), seed)  # loads (or compiles) the kernels
    runs = [train(cfg, seed)]
    numpy_run = train(ncfg, seed)
    runs.append(train(cfg, seed))
    result = min(runs, key=lambda r: r.wall_s)
    wall = result.wall_s
    per_epoch = wall / cfg.epochs
    numpy_epoch = numpy_run.wall_s / ncfg.epochs
    engine_ratio = numpy_epoch / per_epoch
    peak_rss_mb = resident()["peak_mb"]

    # The parts, at the shapes of the run, on its final populations mid-episode.
    rng = np.random.default_rng(seed + 1)
    world = dom.random_world(rng)
    pool, members, genomes = make_teams(result.populations, cfg.sigma, rng)
    team = TeamWeights(genomes, cfg.hidden)
    from_pool = TeamWeights.from_pool(pool, members, cfg.hidden)
    n_teams = team.shape[0]
    rovers = KinematicRovers("numpy")
    rovers.reset([world] * n_teams)
    for _ in range(steps // 2):
        s = quadrant_state_unchecked(rovers.xy, rovers.heading, world.poi_xy,
                                     world.poi_value, dom.delta_min, None, True)
        rovers.step_unchecked(team(s))
    state = quadrant_state_unchecked(rovers.xy, rovers.heading, world.poi_xy, world.poi_value,
                                     dom.delta_min, None, True)
    action = clip_displacements(team(state))
    per_rover, g, traj = rollout_epoch(world, team, steps, dom, "numpy", True)
    fit = difference_from_closest(per_rover, world.poi_value, dom.obs_radius)
    walker = KinematicRovers("numpy")
    walker.reset([world] * n_teams)

    def t(fn):
        return time_per_call(fn, min_seconds=seconds)

    common = {
        "new world": t(lambda: dom.random_world(rng)),
        "mutate + teams": t(lambda: make_pool(result.populations, cfg.sigma, rng)),
        "selection": t(lambda: select_survivors(pool, members, fit, cfg.selection,
                                                cfg.pop_size, rng)),
    }
    compiled_rows = {
        "episodes (one kernel call)": t(lambda: rollout_epoch(world, from_pool, steps, dom,
                                                              "compiled", False)),
        "difference evaluations": t(lambda: difference_from_closest(
            per_rover, world.poi_value, dom.obs_radius, engine="compiled")),
    } | common
    per_step = {
        "state (quadrant_state_unchecked)": t(lambda: quadrant_state_unchecked(
            rovers.xy, rovers.heading, world.poi_xy, world.poi_value, dom.delta_min, None,
            True)),
        "policy (stacked numpy)": t(lambda: team(state)),
        "clip + kinematic step": t(lambda: walker.step_unchecked(action)),
    }
    t_torch = t(lambda: team.torch_forward(state))
    torch.set_num_threads(2)  # restored to 1 here, and to the caller's count by run()
    t_torch2 = t(lambda: team.torch_forward(state))
    torch.set_num_threads(1)
    numpy_rows = {k: v * steps for k, v in per_step.items()} | {
        "closest approach": t(lambda: closest_unchecked(traj, world.poi_xy, dom.delta_min,
                                                        -3)),
        "difference evaluations": t(lambda: difference_from_closest(
            per_rover, world.poi_value, dom.obs_radius)),
        "networks (TeamWeights)": t(lambda: TeamWeights(genomes, cfg.hidden)(state)),
    } | common
    # Short runs timed like the parts (best of 3): what they add to the parts is the loop.
    short = 10
    alone = {e: time_per_call(lambda e=e: train(dataclasses.replace(cfg, epochs=short,
                                                                    engine=e), seed),
                              min_seconds=3 * seconds, min_calls=1) / short
             for e in ("compiled", "numpy")}

    # The same teams, one network at a time.
    nets = [[policy_net(genomes[b, r], cfg.hidden) for r in range(dom.n_rovers)]
            for b in range(n_teams)]
    t0 = time.perf_counter()
    for _ in range(baseline_epochs):
        g_loop, d_loop = _baseline_epoch(nets, world, steps, dom)
    base_epoch = (time.perf_counter() - t0) / baseline_epochs
    err_g = float(np.abs(g_loop - g).max())
    err_d = float(np.abs(d_loop - fit).max())
    ratio = base_epoch / per_epoch

    print(f"\ncompiled engine: {cfg.epochs} epochs in {wall:.2f} s ({per_epoch * 1e3:.2f} ms an "
          f"epoch; the better of {len(runs)} runs: "
          f"{', '.join(f'{r.wall_s:.2f}' for r in runs)} s)")
    print(f"numpy engine:    {ncfg.epochs} epochs in {numpy_run.wall_s:.2f} s "
          f"({numpy_epoch * 1e3:.2f} ms an epoch, ~{numpy_epoch * cfg.epochs:.1f} s for "
          f"{cfg.epochs})")
    print(f"  compiled is {engine_ratio:.1f}x the numpy engine's speed, same run")
    print(f"  final best team G {result.best_g[-1]:.2f}, mean {result.mean_g[-1]:.2f}; peak RSS "
          f"of this process {peak_rss_mb:.0f} MB")
    for name, rows in (("compiled", compiled_rows), ("numpy", numpy_rows)):
        print(f"\nwhere a {name} epoch's time goes (each part timed alone, best of 3, times its "
              f"calls):")
        for part, sec in rows.items():
            print(f"  {part:34s} {sec * 1e3:7.2f} ms  {100 * sec / alone[name]:5.1f} %")
        total = sum(rows.values())
        print(f"  {'sum of the parts':34s} {total * 1e3:7.2f} ms  "
              f"{100 * total / alone[name]:5.1f} %")
        print(f"  {'an epoch timed alone':34s} {alone[name] * 1e3:7.2f} ms  100.0 %  (the rest "
              f"is the Python loop)")
    print(f"\nper step: policy stacked numpy {per_step['policy (stacked numpy)'] * 1e6:.1f} us,"
          f" the same weights by torch.baddbmm {t_torch * 1e6:.1f} us "
          f"({t_torch / per_step['policy (stacked numpy)']:.2f}x slower; with 2 torch threads "
          f"{t_torch2 * 1e6:.1f} us)")
    print(f"\nbaseline, one network at a time: {base_epoch * 1e3:.0f} ms an epoch "
          f"(~{base_epoch * cfg.epochs:.0f} s for {cfg.epochs} epochs)")
    print(f"  the compiled engine is {ratio:.0f}x faster; the batched numpy path gives the same "
          f"G and D (max |dG| {err_g:.1e}, max |dD| {err_d:.1e})")
    out = {
        "epochs": cfg.epochs,
        "wall_s": wall,
        "wall_s_runs": [r.wall_s for r in runs],
        "epoch_ms": per_epoch * 1e3,
        "numpy_epochs": ncfg.epochs,
        "numpy_wall_s": numpy_run.wall_s,
        "numpy_epoch_ms": numpy_epoch * 1e3,
        "compiled_vs_numpy": engine_ratio,
        "peak_rss_mb": peak_rss_mb,
        "breakdown_ms": {k: v * 1e3 for k, v in numpy_rows.items()},
        "compiled_breakdown_ms": {k: v * 1e3 for k, v in compiled_rows.items()},
        "epoch_alone_ms": alone["numpy"] * 1e3,
        "compiled_epoch_alone_ms": alone["compiled"] * 1e3,
        "policy_numpy_us": per_step["policy (stacked numpy)"] * 1e6,
        "policy_torch_us": t_torch * 1e6,
        "policy_torch_2threads_us": t_torch2 * 1e6,
        "baseline_epoch_ms": base_epoch * 1e3,
        "baseline_extrapolated_s": base_epoch * cfg.epochs,
        "speedup_vs_loop": ratio,
        "baseline_max_abs_dg": err_g,
        "baseline_max_abs_dd": err_d,
        "final_best_g": float(result.best_g[-1]),
        "final_mean_g": float(result.mean_g[-1]),
    }
    if coupling > 1:
        out["coupled"] = _coupled(coupling, hidden, seconds, seed)
    if world_epochs:
        out["world"] = _world(scenario, world_epochs, hidden, seed)
    if compile_cost:
        cost = _compile_cost(seed)
        fresh, warm = cost["compile"], cost["load"]
        print(f"\nfirst run, empty numba cache: first epoch {fresh['first_epoch_s']:.1f} s "
              f"(compiling), next {fresh['second_epoch_s'] * 1e3:.1f} ms; a second process "
              f"with the cache: first epoch {warm['first_epoch_s']:.2f} s (loading)")
        out["compile_cost"] = cost
    return out
