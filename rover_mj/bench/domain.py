"""Team-steps per second of the batched domain against a per-rover, per-POI Python loop.

One team-step is what a policy step costs the domain without the policy: the quadrant
state of every rover, one kinematic step, and the stepwise team reward.
"""

from __future__ import annotations

import numpy as np

from rover_mj.commands.options import floats, ints, seed


def add_arguments(parser) -> None:
    parser.add_argument("--teams", type=ints(1, 10_000), default=30, help="teams in the batch (30)")
    parser.add_argument("--seconds", type=floats(0, 600, lo_open=True), default=1.0,
                        help="time per measurement")
    parser.add_argument("--seed", type=seed, default=0)


def run(args) -> dict:
    from rover_mj.bench import reference, time_per_call
    from rover_mj.domain import DomainConfig, KinematicRovers, clip_displacements
    from rover_mj.domain.rewards import stepwise_reward_unchecked
    from rover_mj.domain.state import quadrant_state_unchecked

    if args.teams < 1:
        raise ValueError(f"--teams must be >= 1, got {args.teams}")
    cfg = DomainConfig()
    rng = np.random.default_rng(args.seed)
    worlds = [cfg.random_world(rng) for _ in range(args.teams)]
    poi_xy = np.stack([w.poi_xy for w in worlds])
    poi_v = np.stack([w.poi_value for w in worlds])
    actions = clip_displacements(rng.uniform(-1, 1, size=(args.teams, cfg.n_rovers, 2)))

    def batched(n: int):
        k = KinematicRovers()
        k.reset(worlds[:n])
        pxy, pv, a = poi_xy[:n], poi_v[:n], actions[:n]

        def step():
            quadrant_state_unchecked(k.xy, k.heading, pxy, pv, cfg.delta_min, None, True)
            k.step_unchecked(a)
            stepwise_reward_unchecked(k.xy[:, None], pxy, pv, cfg.obs_radius, cfg.delta_min)
        return step

    w0 = worlds[0]
    xy = [tuple(p) for p in w0.rover_xy]
    hd = list(w0.rover_heading)

    def loop_team_step():
        reference.state(xy, hd, w0.poi_xy, w0.poi_value, cfg.delta_min)
        for i in range(cfg.n_rovers):
            xy[i], hd[i] = reference.kinematic_step(xy[i], hd[i], actions[0, i], cfg.size)
        reference.stepwise_g([xy], w0.poi_xy, w0.poi_value, cfg.obs_radius, cfg.delta_min)

    t_loop = time_per_call(loop_team_step, min_seconds=args.seconds)
    t_batch = time_per_call(batched(args.teams), min_seconds=args.seconds)
    t_one = time_per_call(batched(1), min_seconds=args.seconds)
    loop_rate = 1 / t_loop
    batch_rate = args.teams / t_batch
    one_rate = 1 / t_one
    print(f"domain, {cfg.n_rovers} rovers x {cfg.n_pois} POIs (state + step + stepwise G):")
    print(f"  Python loop (baseline)  {loop_rate:12,.0f} team-steps/s")
    print(f"  batched, {args.teams:3d} teams     {batch_rate:12,.0f} team-steps/s"
          f"  ({batch_rate / loop_rate:,.0f}x the loop)")
    print(f"  batched, 1 team         {one_rate:12,.0f} team-steps/s"
          f"  ({one_rate / loop_rate:,.1f}x the loop)")
    return {
        "teams": args.teams,
        "loop_team_steps_per_s": loop_rate,
        "batched_team_steps_per_s": batch_rate,
        "one_team_steps_per_s": one_rate,
        "batched_vs_loop": batch_rate / loop_rate,
        "one_team_vs_loop": one_rate / loop_rate,
    }
