"""Wall time of the paper's training run (1000 epochs), where it goes, and the speed-up over
an unbatched per-network loop measured in the same run.

The breakdown times each part of an epoch on its own at the run's shapes (state, policy,
kinematic step, rewards, evolution) and multiplies by how often an epoch calls it; what
the parts do not account for is the Python loop around them. The baseline evaluates the
same teams one team and one network at a time: ``quadrant_state`` for one team, one
``PolicyNet`` forward per rover, ``KinematicRovers.step`` for one team, and
``difference_reward``/``global_reward`` per team; it is timed over a few epochs and must
give the same G and D as the batched path.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from rover_mj.commands.options import floats, ints, seed


def add_arguments(parser) -> None:
    parser.add_argument("--epochs", type=ints(1, 1_000_000), default=1000,
                        help="epochs of the timed run")
    parser.add_argument("--baseline-epochs", type=ints(1, 100_000), default=2,
                        help="epochs of the unbatched per-network baseline")
    parser.add_argument("--hidden", type=ints(1, 4096), default=32, help="hidden units per network")
    parser.add_argument("--seconds", type=floats(0, 600, lo_open=True), default=0.3,
                        help="time per component measurement")
    parser.add_argument("--seed", type=seed, default=0)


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


def run(args) -> dict:
    from rover_mj.learning import torch_threads

    # The baseline's forwards are tiny: threads only add overhead (see torch_threads).
    with torch_threads(1):
        return _run(args)


def _run(args) -> dict:
    import torch

    from rover_mj.bench import time_per_call
    from rover_mj.domain import KinematicRovers, clip_displacements
    from rover_mj.domain.rewards import closest_unchecked, difference_from_closest
    from rover_mj.domain.state import quadrant_state_unchecked
    from rover_mj.learning import TeamWeights, TrainConfig, policy_net, train
    from rover_mj.learning.coevolution import make_teams, rollout_epoch, select_survivors

    if args.epochs < 1:
        raise ValueError(f"--epochs must be >= 1, got {args.epochs}")
    if args.baseline_epochs < 1:
        raise ValueError(f"--baseline-epochs must be >= 1, got {args.baseline_epochs}")
    if not args.seconds > 0:
        raise ValueError(f"--seconds must be > 0, got {args.seconds}")
    cfg = TrainConfig(epochs=args.epochs, hidden=args.hidden)
    dom, steps = cfg.domain, cfg.steps

    print(f"training {cfg.epochs} epochs: {dom.n_rovers} rovers x {cfg.pop_size} networks "
          f"(8-{cfg.hidden}-2), {dom.n_pois} POIs, {steps} steps, {cfg.fitness} fitness",
          flush=True)
    result = train(cfg, args.seed)
    wall = result.wall_s
    per_epoch = wall / cfg.epochs

    # The parts, at the shapes of the run, on its final populations mid-episode.
    rng = np.random.default_rng(args.seed + 1)
    world = dom.random_world(rng)
    pool, members, genomes = make_teams(result.populations, cfg.sigma, rng)
    team = TeamWeights(genomes, cfg.hidden)
    n_teams = team.shape[0]
    rovers = KinematicRovers("numpy")
    rovers.reset([world] * n_teams)
    for _ in range(steps // 2):
        s = quadrant_state_unchecked(rovers.xy, rovers.heading, world.poi_xy, world.poi_value,
                            dom.delta_min, None, True)
        rovers.step_unchecked(team(s))
    state = quadrant_state_unchecked(rovers.xy, rovers.heading, world.poi_xy, world.poi_value,
                            dom.delta_min, None, True)
    action = clip_displacements(team(state))
    per_rover, g, traj = rollout_epoch(world, team, steps, dom, "numpy", True)
    fit = difference_from_closest(per_rover, world.poi_value, dom.obs_radius)
    walker = KinematicRovers("numpy")
    walker.reset([world] * n_teams)
    store = np.empty_like(traj)

    def t(fn):
        return time_per_call(fn, min_seconds=args.seconds)

    per_step = {
        "state (quadrant_state_unchecked)": t(lambda: quadrant_state_unchecked(
            rovers.xy, rovers.heading, world.poi_xy, world.poi_value, dom.delta_min, None,
            True)),
        "policy (stacked numpy)": t(lambda: team(state)),
        "clip + kinematic step": t(lambda: walker.step_unchecked(action)),
        "trajectory store": t(lambda: store.__setitem__((slice(None), 1), rovers.xy)),
    }
    t_torch = t(lambda: team.torch_forward(state))
    torch.set_num_threads(2)  # restored to 1 here, and to the caller's count by run()
    t_torch2 = t(lambda: team.torch_forward(state))
    torch.set_num_threads(1)
    per_epoch_parts = {
        "closest approach + G": t(lambda: closest_unchecked(traj, world.poi_xy, dom.delta_min,
                                                             -3)),
        "difference evaluations": t(lambda: difference_from_closest(
            per_rover, world.poi_value, dom.obs_radius)),
        "reset": t(lambda: KinematicRovers("numpy").reset([world] * n_teams)),
        "mutate + teams + weights": t(lambda: TeamWeights(
            make_teams(result.populations, cfg.sigma, rng)[2], cfg.hidden)),
        "selection": t(lambda: select_survivors(pool, members, fit, cfg.selection, cfg.pop_size,
                                          rng)),
        "new world": t(lambda: dom.random_world(rng)),
    }
    rows = {k: v * steps for k, v in per_step.items()} | per_epoch_parts
    parts_sum = sum(rows.values())
    # A short run timed like the parts (best of 3): what it adds to the parts is the Python
    # loop; what the long run adds to it is the other processes on the shared cores.
    short = 10
    alone = time_per_call(lambda: train(dataclasses.replace(cfg, epochs=short), args.seed),
                          min_seconds=3 * args.seconds, min_calls=1) / short

    # The same teams, one network at a time.
    nets = [[policy_net(genomes[b, r], cfg.hidden) for r in range(dom.n_rovers)]
            for b in range(n_teams)]
    t0 = time.perf_counter()
    for _ in range(args.baseline_epochs):
        g_loop, d_loop = _baseline_epoch(nets, world, steps, dom)
    base_epoch = (time.perf_counter() - t0) / args.baseline_epochs
    err_g = float(np.abs(g_loop - g).max())
    err_d = float(np.abs(d_loop - fit).max())
    ratio = base_epoch / per_epoch

    print(f"\n{cfg.epochs} epochs in {wall:.2f} s  ({per_epoch * 1e3:.2f} ms an epoch, "
          f"{n_teams} teams x {steps} steps batched)")
    print(f"  final best team G {result.best_g[-1]:.2f}, mean {result.mean_g[-1]:.2f}")
    print("\nwhere an epoch's time goes (each part timed alone, best of 3, times its calls):")
    for name, sec in rows.items():
        print(f"  {name:28s} {sec * 1e3:7.2f} ms  {100 * sec / alone:5.1f} %")
    print(f"  {'sum of the parts':28s} {parts_sum * 1e3:7.2f} ms  {100 * parts_sum / alone:5.1f} %")
    print(f"  {'an epoch timed alone':28s} {alone * 1e3:7.2f} ms  100.0 %  (the rest is the "
          f"Python loop)")
    print(f"  {'an epoch of the timed run':28s} {per_epoch * 1e3:7.2f} ms  "
          f"{100 * per_epoch / alone:5.1f} %  (above 100 %: other processes on the cores)")
    print(f"\nper step: policy stacked numpy {per_step['policy (stacked numpy)'] * 1e6:.1f} us,"
          f" the same weights by torch.baddbmm {t_torch * 1e6:.1f} us "
          f"({t_torch / per_step['policy (stacked numpy)']:.2f}x slower; with 2 torch threads "
          f"{t_torch2 * 1e6:.1f} us)")
    print(f"\nbaseline, one network at a time: {base_epoch * 1e3:.0f} ms an epoch "
          f"(~{base_epoch * cfg.epochs:.0f} s for {cfg.epochs} epochs)")
    print(f"  batched is {ratio:.0f}x faster; same G and D as the batched path "
          f"(max |dG| {err_g:.1e}, max |dD| {err_d:.1e})")
    return {
        "epochs": cfg.epochs,
        "wall_s": wall,
        "epoch_ms": per_epoch * 1e3,
        "breakdown_ms": {k: v * 1e3 for k, v in rows.items()},
        "parts_sum_ms": parts_sum * 1e3,
        "epoch_alone_ms": alone * 1e3,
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
