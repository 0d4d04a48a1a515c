"""rover-mj bench TARGET: speed, always as a ratio against a baseline measured in the same run."""

from __future__ import annotations

import importlib

# Each module has ``add_arguments(parser)`` and ``run(args) -> dict``; light at import.
BENCHES = {
    "domain": "rover_mj.bench.domain",
    "physics": "rover_mj.bench.physics",
    "train": "rover_mj.bench.train",
    "pomdp": "rover_mj.bench.pomdp",
    "render": "rover_mj.bench.render",
    "envs": "rover_mj.bench.envs",
    "homing": "rover_mj.bench.homing",
}


def register(sub, common) -> None:
    p = sub.add_parser("bench", help="benchmarks against same-run baselines")
    targets = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    for name, module_name in BENCHES.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue
        q = targets.add_parser(name, parents=[common], help=module.__doc__.splitlines()[0])
        module.add_arguments(q)
        q.set_defaults(func=module.run)
