"""rover-mj train: cooperative coevolution of the rover policies, from a named preset."""

from __future__ import annotations

import dataclasses

from rover_mj.learning.coevolution import DEFAULT_PRESET as DEFAULT
from rover_mj.learning.coevolution import FITNESSES, PRESETS

from .options import floats, ints, lists, seed

PRESET_NAMES = tuple(PRESETS)

# Flag -> TrainConfig field, for the flags that override a preset.
OVERRIDES = {"epochs": "epochs", "pop": "pop_size", "steps": "steps", "fitness": "fitness",
             "hidden": "hidden", "sigma": "sigma", "new_world": "new_world_per_epoch",
             "selection": "selection", "input_transform": "input_transform",
             "world_pois": "world_pois", "homing_steps": "homing_steps",
             "homing_worlds": "homing_worlds", "homing_weight": "homing_weight",
             "engine": "engine", "dwell": "dwell"}


def train_config(args):
    """Returns the TrainConfig of a parsed ``rover-mj train``: the preset, then each flag
    that was given."""
    from rover_mj.learning import PRESETS

    scenario = None
    typed = {k: getattr(args, k) for k in ("preset", "seed", "epochs", "pop")
             if getattr(args, k, None) is not None}
    given = {}
    if getattr(args, "scenario", None) is not None:
        from rover_mj.scenario import load_scenario

        scenario = load_scenario(args.scenario)
        p = scenario.policies
        given = {k: v for k, v in (("preset", p.preset), ("seed", p.seed),
                                   ("epochs", p.epochs), ("pop", p.pop)) if v is not None}
    from rover_mj.scenario.merge import precedence

    for k, v in precedence(typed, given, {"preset": DEFAULT, "seed": 0}).items():
        setattr(args, k, v)
    config = PRESETS[args.preset]
    changes = {field: getattr(args, flag) for flag, field in OVERRIDES.items()
               if getattr(args, flag) is not None}
    base = config.domain if scenario is None else scenario.domain()
    domain = {k: v for k, v in (("n_rovers", args.rovers), ("n_pois", args.pois),
                                ("coupling", args.coupling), ("obs_radius", args.obs_radius),
                                ("size", args.size), ("start_radius", args.start_radius),
                                ("sensor_range", args.sensor_range))
              if v is not None}
    if scenario is not None:
        changes.update(scenario_world(args, scenario))
        # The scenario's layout sets each world's POIs: a preset's field worlds of other
        # POI counts (the target preset's one-POI worlds) give way to it.
        changes.setdefault("world_pois", ())
        domain.setdefault("sensor_range", changes.pop("sensor_range"))
    if domain or scenario is not None:
        _check_coupling(domain.get("coupling", base.coupling),
                        domain.get("n_rovers", base.n_rovers), scenario is not None)
        changes["domain"] = dataclasses.replace(base, **domain)
    return dataclasses.replace(config, **changes)


def scenario_world(args, scenario) -> dict:
    """Returns the TrainConfig fields (and the domain's sensor_range) of training in the
    world of ``args.scenario``: its TOML text, the objective (``--objective``, else the
    scenario's ``policies.objective``) and the obstacle sensor's range (``--sensor-range``,
    else on where obstacles are in force)."""
    from pathlib import Path

    from rover_mj.learning.world import default_sensor_range

    text = Path(args.scenario).read_text(encoding="utf-8")
    objective = scenario.policies.objective if args.objective is None else args.objective
    if objective > len(scenario.changes):
        raise ValueError(f"--objective must be in [0, {len(scenario.changes)}] (the "
                         f"scenario's changes), got {objective}")
    sensor = (default_sensor_range(text, objective) if args.sensor_range is None
              else args.sensor_range)
    return {"scenario": text, "objective": objective, "sensor_range": sensor}


def add_world_flags(p) -> None:
    """The flags of training in a scenario's world."""
    p.add_argument("--objective", type=ints(0, 1_000_000), metavar="N",
                   help="with --scenario: train for the objective after the scenario's "
                        "first N changes (their POI values, blocking obstacles and faults; "
                        "default: its policies.objective, 0: before the first change)")
    p.add_argument("--sensor-range", type=floats(0, 1e6), metavar="M",
                   help="the obstacle sensor's range (0: none, the paper's 8-input "
                        "networks; default with --scenario: 10 where obstacles are in "
                        "force, else 0)")


def _check_coupling(coupling: int, rovers: int, scenario: bool) -> None:
    """Refuses a coupling above the team's size (every reward would be 0)."""
    if coupling > rovers:
        from rover_mj.errors import UserError

        team = "the scenario's team.count" if scenario else "--rovers"
        raise UserError(f"--coupling: must be at most the team's {rovers} rovers ({team}): "
                        f"a POI needs that many rovers at once, got {coupling}")


def register(sub, common) -> None:
    p = sub.add_parser(
        "train", parents=[common],
        help="train the rovers' policies by cooperative coevolution",
        description="Train one population of policy networks per rover on the kinematic "
                    "twin and write the final populations, the final epoch's stepwise team "
                    "performance, a learning curve and the resolved configuration into DIR.",
    )
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (must be empty, or --overwrite)")
    p.add_argument("--preset", choices=sorted(PRESET_NAMES),
                   help="named configuration; 'paper' is the paper's (bit-identical to the "
                        "first releases), the default adds the homing rehearsal and the log "
                        "input transform that make the operator's update realign the team; "
                        f"the options below override single fields (default: {DEFAULT})")
    # Defaults of None: a flag given overrides the preset's field, one not given keeps it.
    p.add_argument("--epochs", type=ints(1, 1_000_000), help="training epochs (1000)")
    p.add_argument("--pop", type=ints(1, 10_000), help="networks per rover population (15)")
    p.add_argument("--rovers", type=ints(1, 100), help="rovers in the team (5)")
    p.add_argument("--pois", type=ints(1, 10_000), help="POIs in each world (25)")
    p.add_argument("--steps", type=ints(1, 100_000), help="policy steps per episode (100)")
    p.add_argument("--fitness", choices=list(FITNESSES),
                   help="fitness of each network: D, G, D++ as published (D at coupling 1; "
                        "at coupling > 1 it can end behind D where D learns), D++ read as "
                        "the best over n, rover_mj's D with D++ breaking D's ties (for "
                        "coupling > 1: never behind D in docs/coupling.md's grid, D++'s lead "
                        "where D starves) or a random baseline (difference)")
    p.add_argument("--coupling", type=ints(1, 100),
                   help="rovers a POI needs within the observation radius at once (1: the "
                        "paper's domain; docs/coupling.md)")
    p.add_argument("--obs-radius", type=floats(0, 1e6, lo_open=True),
                   help="the observation radius r_POI (4)")
    p.add_argument("--size", type=floats(0, 1e6, lo_open=True), help="the arena's side (100)")
    p.add_argument("--start-radius", type=floats(0, 1e6),
                   help="radius of the rovers' start disc around the centre (5; at most "
                        "size / 2)")
    p.add_argument("--hidden", type=ints(1, 4096), help="hidden units per network (32)")
    p.add_argument("--seed", type=seed, help="seed of the whole run (0)")
    p.add_argument("--sigma", type=floats(0, 100),
                   help="standard deviation of the Gaussian mutation (0.1)")
    p.add_argument("--selection", choices=["elitist", "tournament"],
                   help="survivor selection (elitist)")
    world = p.add_mutually_exclusive_group()
    world.add_argument("--new-world-per-epoch", dest="new_world", action="store_true",
                       default=None, help="a new random world every epoch (the default)")
    world.add_argument("--fixed-world", dest="new_world", action="store_false",
                       help="one random world for the whole run")
    p.add_argument("--input-transform", choices=["none", "log"],
                   help="the networks' fixed input transform")
    p.add_argument("--world-pois", type=lists(ints(1, 10_000), "ints in [1, 10000]"),
                   metavar="K,K,...",
                   help="POI counts the epoch's field world is drawn from")
    p.add_argument("--homing-steps", type=ints(0, 100_000),
                   help="steps of the homing rehearsal each epoch (0: none)")
    p.add_argument("--homing-worlds", type=ints(1, 10_000),
                   help="worlds of the homing rehearsal per epoch")
    p.add_argument("--homing-weight", type=floats(0, 1e6),
                   help="weight of the rehearsal's fitness")
    p.add_argument("--dwell", action="store_true", default=None,
                   help="score each network by the stepwise G averaged over the episode "
                        "(pays for arriving early and staying, as a mission's mean G "
                        "does) instead of the episode's G (each POI's closest approach)")
    p.add_argument("--engine", choices=["compiled", "numpy"],
                   help="the episodes' implementation: compiled kernels (numba, cached on "
                        "disk; the default) or the numpy reference (with --preset paper, the "
                        "populations of before the kernels, bit for bit)")
    p.add_argument("--scenario", metavar="FILE.toml",
                   help="train in the scenario's world (its arena and obstacles, POI layout "
                        "and starts, each rover's speed and observation radius, coupling) "
                        "with its [policies] preset, epochs, pop, seed and objective; a flag "
                        "given overrides them, whatever its value")
    add_world_flags(p)
    p.add_argument("--overwrite", action="store_true", help="write into a non-empty DIR")
    p.set_defaults(func=run)


def run(args) -> dict:
    from rover_mj.learning import train_into
    from rover_mj.memory import resident
    from rover_mj.progress import Progress

    config = train_config(args)
    with Progress(config.epochs, "train", "epochs") as bar:
        def progress(epoch: int, best: float, mean: float) -> None:
            bar.update(1, f"best G {best:.2f}" if epoch % 10 == 0 else None)

        result, paths = train_into(config, args.seed, args.out, overwrite=args.overwrite,
                                   progress=progress)
    figures = {
        "out": str(args.out),
        "preset": args.preset,
        "epochs": config.epochs,
        "fitness": config.fitness,
        "seed": args.seed,
        "engine": config.engine,
        "wall_s": round(result.wall_s, 3),
        "final_best_g": float(result.best_g[-1]),
        "final_mean_g": float(result.mean_g[-1]),
        "last50_best_g": float(result.best_g[-50:].mean()),
        "last50_mean_g": float(result.mean_g[-50:].mean()),
        "files": sorted(p.name for p in paths.values()),
        "peak_rss_mb": round(resident()["peak_mb"], 1),
    }
    print(f"trained {config.epochs} epochs (preset {args.preset}, {config.fitness} fitness, "
          f"seed {args.seed}, {config.engine} engine) in {result.wall_s:.1f} s; peak RSS "
          f"{figures['peak_rss_mb']:.0f} MB")
    print(f"  team G, last 50 epochs: best {figures['last50_best_g']:.2f}, "
          f"mean {figures['last50_mean_g']:.2f}")
    print(f"  wrote {', '.join(figures['files'])} into {args.out}")
    return figures
