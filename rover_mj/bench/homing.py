"""Homing after the operator's update: networks alone and test teams, per target distance.

Not a speed bench: it measures whether the paper's update (every rover sees only the
target POI) realigns the policies in DIR (see :mod:`rover_mj.mission.homing`). ``--json``
gives, per distance, the fraction reached and the median time, and every network's own
fraction (``per_network_reached``, (R, N) nested lists).
"""

from __future__ import annotations

import time


def run(*, policies: str, backend: str, distances: tuple[float, ...], trials: int,
        steps: int, seed: int) -> dict:
    """Runs the homing bench of the training folder ``policies``: ``trials`` placements
    per network and per test team at each target distance (m), ``steps`` policy steps
    after the update; prints the table and returns its figures."""
    from rover_mj.learning import load_policies
    from rover_mj.mission.homing import run_homing

    pops, domain = load_policies(policies)
    t0 = time.perf_counter()
    result = run_homing(pops, backend=backend, distances=distances, trials=trials,
                        team_trials=trials, steps=steps, seed=seed, domain=domain)
    s = result.summary()
    s["wall_s"] = time.perf_counter() - t0
    print(f"homing after the update ({backend}, {steps} steps, reached = within "
          f"{domain.obs_radius:g} m):")
    print("  distance   alone reached  median t   team reached  median t   team at end")
    for row in s["rows"]:
        print(f"  {row['distance']:6.0f} m   {100 * row['alone_reached']:9.0f} %  "
              f"{_t(row['alone_median_time'])}   {100 * row['team_reached']:9.0f} %  "
              f"{_t(row['team_median_time'])}   {100 * row['team_at_target_end']:8.0f} %")
    return s


def _t(x) -> str:
    return "      -" if x is None else f"{x:5.0f} s"
