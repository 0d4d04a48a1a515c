"""Team-steps per second of the batched domain against a per-rover, per-POI Python loop.

One team-step is what a policy step costs the domain without the policy: the quadrant
state of every rover, one kinematic step, and the stepwise team reward. The batched domain
runs on both engines: numpy (the reference) and compiled (the numba kernels, three calls
a step: state, step, closest distances; the reward's sum in numpy).
"""

from __future__ import annotations

import numpy as np


def run(*, teams: int, seconds: float, seed: int) -> dict:
    from rover_mj.bench import reference, time_per_call
    from rover_mj.domain import (
        DomainConfig,
        KinematicRovers,
        clip_displacements,
        observed_value,
        quadrant_state_unchecked,
        stepwise_reward_unchecked,
    )
    from rover_mj.domain.kernels import closest_trajectory, quadrant_state_batch

    if teams < 1:
        raise ValueError(f"--teams must be >= 1, got {teams}")
    cfg = DomainConfig()
    rng = np.random.default_rng(seed)
    worlds = [cfg.random_world(rng) for _ in range(teams)]
    poi_xy = np.stack([w.poi_xy for w in worlds])
    poi_v = np.stack([w.poi_value for w in worlds])
    actions = clip_displacements(rng.uniform(-1, 1, size=(teams, cfg.n_rovers, 2)))

    def batched(n: int, engine: str = "numpy"):
        k = KinematicRovers(engine)
        k.reset(worlds[:n])
        pxy, pv, a = poi_xy[:n], poi_v[:n], actions[:n]
        see = np.ones(n, dtype=bool)

        def step():
            quadrant_state_unchecked(k.xy, k.heading, pxy, pv, cfg.delta_min, None, True)
            k.step_unchecked(a)
            stepwise_reward_unchecked(k.xy[:, None], pxy, pv, cfg.obs_radius, cfg.delta_min)

        def compiled_step():
            quadrant_state_batch(k.xy, k.heading, pxy, pv, see, cfg.delta_min)
            k.step_unchecked(a)
            now = closest_trajectory(k.xy[:, None], pxy, cfg.delta_min)  # (B, R, P)
            observed_value(now.min(axis=1), pv, cfg.obs_radius)
        return step if engine == "numpy" else compiled_step

    w0 = worlds[0]
    xy = [tuple(p) for p in w0.rover_xy]
    hd = list(w0.rover_heading)

    def loop_team_step():
        reference.state(xy, hd, w0.poi_xy, w0.poi_value, cfg.delta_min)
        for i in range(cfg.n_rovers):
            xy[i], hd[i] = reference.kinematic_step(xy[i], hd[i], actions[0, i], cfg.size)
        reference.stepwise_g([xy], w0.poi_xy, w0.poi_value, cfg.obs_radius, cfg.delta_min)

    calls = {"loop": loop_team_step,
             "batched": batched(teams), "one": batched(1),
             "compiled": batched(teams, "compiled"), "compiled_one": batched(1, "compiled")}
    per_call = {"loop": 1, "batched": teams, "one": 1, "compiled": teams,
                "compiled_one": 1}
    # Two rounds, interleaved, best of each: a burst of load on the shared cores hits all.
    times = dict.fromkeys(calls, float("inf"))
    for _ in range(2):
        for k, c in calls.items():
            times[k] = min(times[k], time_per_call(c, min_seconds=seconds / 2))
    rate = {k: per_call[k] / times[k] for k in calls}
    loop_rate = rate["loop"]
    print(f"domain, {cfg.n_rovers} rovers x {cfg.n_pois} POIs (state + step + stepwise G):")
    print(f"  Python loop (baseline)            {loop_rate:12,.0f} team-steps/s")
    for key, name in (("compiled", f"compiled, {teams:3d} teams"),
                      ("batched", f"numpy, {teams:3d} teams"),
                      ("compiled_one", "compiled, 1 team"), ("one", "numpy, 1 team")):
        print(f"  {name:32s}  {rate[key]:12,.0f} team-steps/s  "
              f"({rate[key] / loop_rate:,.1f}x the loop)")
    return {
        "teams": teams,
        "loop_team_steps_per_s": loop_rate,
        "batched_team_steps_per_s": rate["batched"],
        "one_team_steps_per_s": rate["one"],
        "compiled_team_steps_per_s": rate["compiled"],
        "compiled_one_team_steps_per_s": rate["compiled_one"],
        "batched_vs_loop": rate["batched"] / loop_rate,
        "one_team_vs_loop": rate["one"] / loop_rate,
        "compiled_vs_loop": rate["compiled"] / loop_rate,
        "compiled_one_team_vs_loop": rate["compiled_one"] / loop_rate,
        "compiled_vs_numpy": rate["compiled"] / rate["batched"],
    }
