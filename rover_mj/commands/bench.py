"""rover-mj bench TARGET: speed, always as a ratio against a baseline measured in the same run.

The options of each bench are here; the bench itself (``rover_mj.bench.TARGET``) is a
function ``run(**values) -> dict`` of their plain values.
"""

from __future__ import annotations

import functools
import importlib

from .options import floats, ints, lists, seed


def _domain(parser) -> None:
    parser.add_argument("--teams", type=ints(1, 10_000), default=30, help="teams in the batch (30)")
    parser.add_argument("--seconds", type=floats(0, 600, lo_open=True), default=1.0,
                        help="time per measurement")
    parser.add_argument("--seed", type=seed, default=0)


def _physics(parser) -> None:
    parser.add_argument("--rovers", type=ints(1, 100), default=5, help="rovers in the world (5)")
    parser.add_argument("--seed", type=seed, default=0, help="seed of the world and commands")
    parser.add_argument("--timestep", type=floats(0, 1, lo_open=True), default=0.01,
                        help="physics timestep (s)")
    parser.add_argument("--control-rate", type=floats(0, 10_000, lo_open=True), default=20.0,
                        help="controller rate (Hz)")
    parser.add_argument("--min-seconds", type=floats(0, 600, lo_open=True), default=3.0,
                        help="wall time for the interleaved timing rounds together (s)")
    parser.add_argument("--tracking-steps", type=ints(1, 1_000_000), default=100,
                        help="policy steps for the tracking and twin-gap figures")
    parser.add_argument("--teams", type=ints(1, 100_000), nargs="*", default=[1, 16, 64, 256],
                        help="team counts of the batched backend's timing (1 16 64 256; "
                             "none: skip it)")


def _train(parser) -> None:
    parser.add_argument("--epochs", type=ints(1, 1_000_000), default=1000,
                        help="epochs of the timed run")
    parser.add_argument("--numpy-epochs", type=ints(1, 1_000_000), default=200,
                        help="epochs of the numpy engine's timed run (per-epoch time compared)")
    parser.add_argument("--compile-cost", action="store_true",
                        help="also time the first compilation in a fresh process and cache")
    parser.add_argument("--baseline-epochs", type=ints(1, 100_000), default=2,
                        help="epochs of the unbatched per-network baseline")
    parser.add_argument("--hidden", type=ints(1, 4096), default=32, help="hidden units per network")
    parser.add_argument("--seconds", type=floats(0, 600, lo_open=True), default=0.3,
                        help="time per component measurement")
    parser.add_argument("--coupling", type=ints(1, 100), default=3,
                        help="coupling of the D++ against D timing (3; 1: skip it)")
    parser.add_argument("--scenario", metavar="FILE.toml",
                        help="the world of the open-against-walled epoch timing (default: "
                             "the gallery's walled scenario)")
    parser.add_argument("--world-epochs", type=ints(0, 100_000), default=50,
                        help="epochs of each run of that timing (0: skip it)")
    parser.add_argument("--seed", type=seed, default=0)


def _pomdp(parser) -> None:
    from rover_mj.bench.pomdp import SUITES

    parser.add_argument("--suite", choices=SUITES, default="solver",
                        help="solver: speed-ups against baselines; standard: the standard "
                             "benchmarks, with APPL beside where pomdpsol is installed")
    parser.add_argument("--budget", type=floats(0, 86_400, lo_open=True), default=60.0,
                        metavar="S", help="standard suite: seconds per model (60)")
    parser.add_argument("--models", default=None, metavar="A,B,...",
                        help="standard suite: these models only (names of the suite, or "
                             "rocksample-N-K for a published layout)")
    parser.add_argument("--no-appl", action="store_true",
                        help="standard suite: do not run pomdpsol even where it is installed")
    parser.add_argument("--appl", default=None, metavar="PATH",
                        help="standard suite: APPL's pomdpsol to run beside (default: "
                             "$POMDPSOL, else the PATH's)")
    parser.add_argument("--precision", type=floats(1e-12, 1e12), default=1e-3,
                        help="target gap")
    parser.add_argument("--repeat", type=ints(1, 1000), default=3,
                        help="runs of the fast solver; the best counts (3)")
    parser.add_argument("--timeout", type=floats(0, 86_400, lo_open=True), default=120.0,
                        help="seconds after which a baseline run is cut off (120)")


def _render(parser) -> None:
    parser.add_argument("--width", type=ints(16, 8192), default=640)
    parser.add_argument("--height", type=ints(16, 8192), default=480)
    parser.add_argument("--camera", choices=["all", "top", "oblique", "chase"], default="all",
                        help="the view to time (all: each in turn)")
    parser.add_argument("--rover", type=ints(0, 10_000), default=0,
                        help="the rover that chase follows")
    parser.add_argument("--frames", type=ints(1, 100_000), default=60, help="frames per round (60)")
    parser.add_argument("--rounds", type=ints(1, 1000), default=4,
                        help="rounds of each (best counts)")
    parser.add_argument("--preset", default="veryfast", help="libx264 preset (veryfast)")
    parser.add_argument("--seed", type=seed, default=0)


def _envs(parser) -> None:
    parser.add_argument("--seconds", type=floats(0, 600, lo_open=True), default=0.5,
                        help="time per measurement (0.5)")
    parser.add_argument("--num-envs", type=ints(1, 100_000), nargs="+", default=[1, 256],
                        help="vector env sizes (1 256)")
    parser.add_argument("--no-physics", action="store_true",
                        help="skip the physics backend (it needs mujoco)")
    parser.add_argument("--physics-num-envs", type=ints(1, 100_000), nargs="*",
                        default=[1, 16, 64, 256],
                        help="physics vector env sizes (1 16 64 256; none: skip them)")
    parser.add_argument("--vmas", action="store_true",
                        help="also time VMAS's discovery scenario (needs the vmas package)")
    parser.add_argument("--seed", type=seed, default=0)


def _homing(parser) -> None:
    from rover_mj.mission.homing import HOMING_DISTANCES

    parser.add_argument("--policies", required=True, metavar="DIR", help="a training folder")
    parser.add_argument("--backend", choices=["kinematic", "physics"], default="kinematic")
    parser.add_argument("--distances",
                        type=lists(floats(0, 1e6), "finite numbers in [0, 1e6]"),
                        default=",".join(f"{d:g}" for d in HOMING_DISTANCES),
                        help="target distances in m, comma-separated")
    parser.add_argument("--trials", type=ints(1, 10_000), default=4,
                        help="placements per network and per test team at each distance")
    parser.add_argument("--steps", type=ints(1, 100_000), default=300,
                        help="policy steps after the update")
    parser.add_argument("--seed", type=seed, default=0, help="seed of the placements")


def _experiment(parser) -> None:
    parser.add_argument("--policies", required=True, metavar="DIR", help="a training folder")
    parser.add_argument("--teams", type=ints(1, 10_000), default=15, help="test teams (15)")
    parser.add_argument("--duration", type=ints(1, 1_000_000), default=1000,
                        help="seconds of each mission (1000)")
    parser.add_argument("--workers", type=ints(1, 1024), default=None,
                        help="worker processes (default: the cores)")
    parser.add_argument("--rounds", type=ints(1, 100), default=2,
                        help="timed runs of each controller engine, alternated (2)")
    parser.add_argument("--seed", type=seed, default=0, help="seed of the experiment")


# TARGET -> (its module, which has ``run(**values) -> dict`` and is light at import; the
# function adding its options, whose values ``run`` takes by their names).
BENCHES = {
    "domain": ("rover_mj.bench.domain", _domain),
    "physics": ("rover_mj.bench.physics", _physics),
    "train": ("rover_mj.bench.train", _train),
    "pomdp": ("rover_mj.bench.pomdp", _pomdp),
    "render": ("rover_mj.bench.render", _render),
    "envs": ("rover_mj.bench.envs", _envs),
    "homing": ("rover_mj.bench.homing", _homing),
    "experiment": ("rover_mj.bench.experiment", _experiment),
}


def register(sub, common) -> None:
    p = sub.add_parser("bench", help="benchmarks against same-run baselines")
    targets = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    for name, (module_name, add) in BENCHES.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue
        q = targets.add_parser(name, parents=[common], help=module.__doc__.splitlines()[0])
        q.set_defaults(func=functools.partial(_run, module.run, _added(add, q)))


def _added(add, parser) -> tuple[str, ...]:
    """Runs ``add(parser)``; returns the dests of the options it added (add_argument
    returns each one's Action)."""
    dests = []
    add_argument = parser.add_argument

    def recording(*args, **kwargs):
        action = add_argument(*args, **kwargs)
        dests.append(action.dest)
        return action

    parser.add_argument = recording
    try:
        add(parser)
    finally:
        del parser.add_argument
    return tuple(dests)


def _run(run, dests: tuple[str, ...], args) -> dict:
    return run(**{k: getattr(args, k) for k in dests})
