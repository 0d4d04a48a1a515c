"""rover-mj mission and rover-mj thresholds."""

from __future__ import annotations

import argparse

from .options import floats, ints


def param_flag(p, name: str) -> None:
    """Adds the flag of the flat parameter ``name`` (:data:`rover_mj.mission.params.PARAMS`)
    to ``p``: its type, range or choices and help from the table, and no default in the
    Namespace (``SUPPRESS``), so that a flag is there exactly when the user typed it."""
    from rover_mj.cli import default_text
    from rover_mj.mission.params import PARAMS

    param = PARAMS[name]
    default = param.default_value()
    shown = "" if default is None else default_text(default)
    kw = {"dest": name, "default": argparse.SUPPRESS, "metavar": param.metavar,
          "help": " ".join(x for x in (param.help, shown and f"(default: {shown})") if x)}
    if param.kind == "choice":
        kw["choices"] = param.choices
    else:
        kw["type"] = _flag_type(param)
    p.add_argument(param.flag, **kw)


def _flag_type(param):
    def parse(text: str):
        try:
            return param.parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = param.kind
    return parse


def add_mission_options(p: argparse.ArgumentParser, *, policies_required: bool = True) -> None:
    """Adds the options shared by ``mission``, ``experiment`` and ``sweep``."""
    p.add_argument("--policies", required=False,
                   help="folder written by rover-mj train" + (
                       " (required unless the --scenario names one)" if policies_required
                       else ""))
    from rover_mj.mission.params import PARAMS

    for name in PARAMS:  # every flat parameter but --teams, which an experiment adds
        if name == "teams":
            continue
        if name == "update":
            param_flag(p, name)
            p.add_argument("--update-policies", metavar="DIR",
                           help="with --update policy: a folder written by rover-mj train "
                                "--preset target, the networks the operator sends")
        elif name == "scenario":
            p.add_argument("--pomdp", metavar="FILE.pomdp",
                           help="with --detector pomdp: another expertise model (solved "
                                "with rover_mj's SARSOP into FILE.policy beside it when "
                                "missing or stale)")
            param_flag(p, name)
        else:
            param_flag(p, name)


def typed_params(args) -> dict:
    """Returns the flat parameters (:data:`rover_mj.mission.params.PARAMS`) the user typed
    (the flags have no defaults in the Namespace)."""
    from rover_mj.mission.params import PARAMS

    return {k: getattr(args, k) for k in PARAMS if hasattr(args, k)}


def _pomdp(args, params: dict) -> str | None:
    """Returns the --pomdp model file (checked), or None; ``params`` are the resolved
    flat parameters."""
    from rover_mj.io import check_input_file

    if args.pomdp is None:
        return None
    if params.get("detector", "pomdp") != "pomdp":
        raise ValueError("--pomdp goes with --detector pomdp")
    return str(check_input_file(args.pomdp, "--pomdp"))


def _merged(args):
    from rover_mj.scenario.merge import merged_params

    typed = typed_params(args)
    if "scenario" not in typed and args.policies is None:
        raise ValueError("--policies is required (or a --scenario that names its "
                         "policies.folder)")
    return merged_params(typed, args.policies, args.update_policies)


def experiment_spec(args):
    """Returns the ExperimentSpec of the parsed options of ``rover-mj experiment``: the
    flags typed, over the scenario's values, over the defaults
    (:func:`rover_mj.scenario.merge.precedence`)."""
    from rover_mj.mission.params import build_experiment_spec as spec

    scenario, params, policies, update = _merged(args)
    return spec(params, policies=policies, scenario=scenario, update_policies=update,
                pomdp=_pomdp(args, params), workers=getattr(args, "workers", None))


def mission_spec(args):
    """Returns the MissionSpec of the parsed options of one team's mission."""
    from rover_mj.mission.params import build_mission_spec as spec

    scenario, params, policies, update = _merged(args)
    return spec(params, team=args.team, policies=policies, scenario=scenario,
                update_policies=update, pomdp=_pomdp(args, params),
                introspection=not args.no_introspection)


def render_arena(args) -> dict:
    """Returns the render options (RenderConfig's obstacles and terrain) of the parsed
    ``--scenario``, or {} without one."""
    if getattr(args, "scenario", None) is None:
        return {}
    from rover_mj.scenario import load_scenario

    sc = load_scenario(args.scenario)
    return {"obstacles": sc.setting().obstacles, "terrain": sc.arena.terrain}


def add_team_options(p: argparse.ArgumentParser) -> None:
    """Adds the options of one test team's mission (``run_team``'s)."""
    add_mission_options(p)
    p.add_argument("--team", type=ints(0, 10_000), default=0, help="test team index K")
    p.add_argument("--no-introspection", action="store_true")


def add_camera_options(p: argparse.ArgumentParser) -> None:
    """Adds --camera and --rover (the render's camera, and the rover a chase follows)."""
    from rover_mj.render.config import CAMERAS

    p.add_argument("--camera", choices=CAMERAS, default="top",
                   help="top: the arena from above; oblique: 45 degrees, framing the team; "
                        "chase: behind one rover (--rover) or the team's centroid")
    p.add_argument("--rover", type=ints(0, 10_000), default=None,
                   help="the rover K that --camera chase follows (default: the centroid)")


def register(sub, common) -> None:
    p = sub.add_parser("mission", parents=[common],
                       help="run one team's mission, with or without introspection")
    add_team_options(p)
    p.add_argument("--render", metavar="FILE.mp4", help="write an MP4 of the mission")
    add_camera_options(p)
    p.set_defaults(func=run_mission)

    from rover_mj.mission.params import PARAMS

    q = sub.add_parser("thresholds", parents=[common],
                       help="derive observation thresholds from a training record")
    q.add_argument("--policies", required=True, help="folder written by rover-mj train")
    q.add_argument("--window", type=_flag_type(PARAMS["window"]),
                   default=PARAMS["window"].default_value())
    q.add_argument("--low-quantile", type=floats(0, 1), default=0.05)
    q.add_argument("--high-quantile", type=floats(0, 1), default=0.5)
    q.set_defaults(func=run_thresholds)


def run_team(args):
    """Returns (record, team members (1, R), the MissionSpec) of test team ``args.team``'s
    mission."""
    from rover_mj.mission.spec import prepare, run_mission_spec

    spec = mission_spec(args)
    prepared = prepare(spec)
    n_rovers = prepared.domain.n_rovers
    if args.rover is not None and not 0 <= args.rover < n_rovers:
        raise ValueError(f"--rover must be in [0, {n_rovers - 1}], got {args.rover}")
    return (*run_mission_spec(spec, prepared=prepared), spec)


def run_mission(args) -> dict:
    from rover_mj.io import check_output_file

    if args.render is not None:
        check_output_file(args.render, "--render")
        if not args.render.lower().endswith(".mp4"):
            raise ValueError(f"--render must name an .mp4 file, got {args.render!r}")
        from rover_mj.render import RenderConfig

        RenderConfig(camera=args.camera, rover=args.rover)  # bad values fail before the run
    record, team, spec = run_team(args)
    config_on = record.introspection
    summary = record.summary()
    print(f"team {args.team} (members {team[0].tolist()}), seed {spec.seed}, "
          f"{spec.backend}, introspection {'on' if config_on else 'off'}")
    if summary["target_seen"]:
        print(f"  target first observed at t = {summary['change_time']} s")
    else:
        print("  the target was never observed")
    print(f"  requests: {summary['n_requests']} at {summary['request_times']}")
    print(f"  rovers that reached the target: {summary['rovers_reached']} of {len(team[0])}, "
          f"at the target at the end: {summary['rovers_at_target_end']}")
    coupled = f", coupling {record.coupling}" if record.coupling > 1 else ""
    print(f"  G-hat (eq. 5{coupled}): {summary['g_hat']:.3f}")
    if args.render is not None:
        from rover_mj.render.video import render_mission

        render_mission(record, args.render, camera=args.camera, rover=args.rover,
                       **render_arena(args))
        print(f"  wrote {args.render} ({args.camera} camera)")
        summary["render"] = args.render
    return summary


def run_thresholds(args) -> dict:
    import numpy as np

    from rover_mj.learning import load_training_record
    from rover_mj.mission.thresholds import derive_thresholds

    stepwise = load_training_record(args.policies)
    if args.window >= stepwise.shape[1]:
        raise ValueError(f"--window must be less than the record's {stepwise.shape[1]} "
                         f"steps, got {args.window}")
    out = derive_thresholds(np.asarray(stepwise), window=args.window,
                            low_quantile=args.low_quantile, high_quantile=args.high_quantile)
    print(f"from {stepwise.shape[0]} final-epoch teams x {stepwise.shape[1]} steps, W = "
          f"{args.window}:")
    print(f"  derived: low < {out['low']:.4g} <= average < {out['high']:.4g} <= high   "
          f"shares {out['shares']}")
    print(f"  paper:   low < 0.01 <= average < 0.3 <= high   shares {out['paper_shares']}")
    return out
