"""Homing after the operator's update: networks alone and test teams, per target distance.

Not a speed bench: it measures whether the paper's update (every rover sees only the
target POI) realigns the policies in DIR (see :mod:`rover_mj.mission.homing`). ``--json``
gives, per distance, the fraction reached and the median time, and every network's own
fraction (``per_network_reached``, (R, N) nested lists).
"""

from __future__ import annotations

import time

from rover_mj.commands.options import floats, ints, seed


def add_arguments(parser) -> None:
    from rover_mj.mission.homing import HOMING_DISTANCES

    parser.add_argument("--policies", required=True, metavar="DIR", help="a training folder")
    parser.add_argument("--backend", choices=["kinematic", "physics"], default="kinematic")
    parser.add_argument("--distances", default=",".join(f"{d:g}" for d in HOMING_DISTANCES),
                        help="target distances in m, comma-separated")
    parser.add_argument("--trials", type=ints(1, 10_000), default=4,
                        help="placements per network and per test team at each distance")
    parser.add_argument("--steps", type=ints(1, 100_000), default=300,
                        help="policy steps after the update")
    parser.add_argument("--seed", type=seed, default=0, help="seed of the placements")


def parse_distances(text: str) -> tuple[float, ...]:
    parse = floats(0, 1e6)
    try:
        return tuple(parse(x) for x in text.split(","))
    except Exception:  # noqa: BLE001 - argparse's error, said as one ValueError
        raise ValueError(f"--distances must be comma-separated finite numbers in [0, 1e6], "
                         f"got {text!r}") from None


def run(args) -> dict:
    from rover_mj.commands.mission import load_policies
    from rover_mj.mission.homing import run_homing

    pops, domain = load_policies(args.policies)
    t0 = time.perf_counter()
    result = run_homing(pops, backend=args.backend, distances=parse_distances(args.distances),
                        trials=args.trials, team_trials=args.trials, steps=args.steps,
                        seed=args.seed, domain=domain)
    s = result.summary()
    s["wall_s"] = time.perf_counter() - t0
    print(f"homing after the update ({args.backend}, {args.steps} steps, reached = within "
          f"{domain.obs_radius:g} m):")
    print("  distance   alone reached  median t   team reached  median t   team at end")
    for row in s["rows"]:
        print(f"  {row['distance']:6.0f} m   {100 * row['alone_reached']:9.0f} %  "
              f"{_t(row['alone_median_time'])}   {100 * row['team_reached']:9.0f} %  "
              f"{_t(row['team_median_time'])}   {100 * row['team_at_target_end']:8.0f} %")
    return s


def _t(x) -> str:
    return "      -" if x is None else f"{x:5.0f} s"
