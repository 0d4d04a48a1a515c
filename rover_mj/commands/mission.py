"""rover-mj mission and rover-mj thresholds."""

from __future__ import annotations

import argparse

from .options import floats, ints, seed

# Mission lengths beyond this are refused: a record holds every step of every rover.
MAX_STEPS = 1_000_000


def add_mission_options(p: argparse.ArgumentParser, *, policies_required: bool = True) -> None:
    """Adds the options shared by ``mission``, ``experiment`` and ``sweep``."""
    p.add_argument("--policies", required=policies_required,
                   help="folder written by rover-mj train")
    p.add_argument("--seed", type=seed, default=0, help="seed of team sampling and worlds")
    p.add_argument("--backend", choices=["physics", "kinematic"], default="physics")
    p.add_argument("--duration", type=ints(1, MAX_STEPS), default=1000,
                   help="mission length in 1 s steps")
    p.add_argument("--window", type=ints(1, MAX_STEPS), default=10,
                   help="running-average window W")
    p.add_argument("--low", type=floats(-1e12, 1e12), default=0.01, help="LowReward threshold")
    p.add_argument("--high", type=floats(-1e12, 1e12), default=0.3, help="HighReward threshold")
    p.add_argument("--signal", choices=["team", "local"], default="team",
                   help="belief update from the team signal (paper) or each rover's own D")
    p.add_argument("--team-rule", choices=["any", "majority", "all"], default="any")
    p.add_argument("--latency", type=ints(0, MAX_STEPS), default=1,
                   help="operator latency in steps")
    p.add_argument("--update", choices=["mask", "policy"], default="mask",
                   help="what the operator sends: the paper's observation mask (only the "
                        "target visible), or the networks of --update-policies")
    p.add_argument("--update-policies", metavar="DIR",
                   help="with --update policy: a folder written by rover-mj train --preset "
                        "target, the networks the operator sends")
    p.add_argument("--detector", choices=["pomdp", "threshold", "cusum", "conformal"],
                   default="pomdp",
                   help="when a rover asks: the paper's query policy (pomdp), a fixed "
                        "threshold on the running average, Page's CUSUM on the stepwise "
                        "signal, or a stretch of LowReward (--low) longer than a patience "
                        "calibrated on no-change missions of this length and these settings "
                        "for a false-alarm probability of at most --alpha (conformal)")
    p.add_argument("--pomdp", metavar="FILE.pomdp",
                   help="with --detector pomdp: another expertise model (solved with "
                        "rover_mj's SARSOP into FILE.policy beside it when missing or stale)")
    p.add_argument("--threshold", type=floats(-1e12, 1e12), default=0.01,
                   help="with --detector threshold: ask while the running average is below")
    p.add_argument("--cusum-k", type=floats(0, 1e12, lo_open=True), default=0.3,
                   help="with --detector cusum: reference level of the stepwise signal")
    p.add_argument("--cusum-h", type=floats(0, 1e12, lo_open=True), default=3.0,
                   help="with --detector cusum: decision threshold of the CUSUM statistic")
    p.add_argument("--alpha", type=floats(0, 0.5, lo_open=True), default=0.1,
                   help="with --detector conformal: the false-alarm probability it is "
                        "calibrated to")
    p.add_argument("--calibration-runs", type=ints(1, 100_000), default=100,
                   help="with --detector conformal: no-change missions (the target never "
                        "seen, kinematic, worlds apart from the test ones) it is calibrated "
                        "on; cached in the --policies folder")


def detector_config(args, populations=None, domain=None, mission=None, *,
                    calibrate: bool = True):
    """Returns the DetectorConfig that the parsed options describe; the conformal one is
    calibrated on no-change missions of ``populations`` in ``domain`` with the settings
    of ``mission`` (:mod:`rover_mj.mission.calibration`), or, with ``calibrate=False``
    (checking options only), gets patience +inf."""
    from rover_mj.io import check_input_file
    from rover_mj.mission.detectors import DetectorConfig, conformal_patience

    if args.pomdp is not None and args.detector != "pomdp":
        raise ValueError("--pomdp goes with --detector pomdp")
    threshold, patience, alpha, runs = args.threshold, None, None, None
    if args.detector == "conformal":
        from rover_mj.mission.calibration import cached_no_change_scores

        scores = [] if not calibrate else cached_no_change_scores(
            args.policies, populations, domain, mission, args.seed,
            args.calibration_runs)["scores"]
        threshold, alpha, runs = args.low, args.alpha, len(scores)
        patience = conformal_patience(scores, args.alpha)
    config = DetectorConfig(
        kind=args.detector,
        pomdp=None if args.pomdp is None else str(check_input_file(args.pomdp, "--pomdp")),
        threshold=threshold, cusum_k=args.cusum_k, cusum_h=args.cusum_h, alpha=alpha,
        patience=patience, calibration_runs=runs)
    config.check()
    return config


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


def mission_config(args, populations, domain, *, introspection: bool = True,
                   calibrate: bool = True):
    """Returns the MissionConfig that the parsed options describe, for ``populations``
    in ``domain`` (which the conformal detector is calibrated on, unless ``calibrate``
    is False: :func:`detector_config`)."""
    import dataclasses

    from rover_mj.mission import IntrospectionConfig, MissionConfig

    config = MissionConfig(
        duration=args.duration,
        introspection=introspection,
        update=args.update,
        introspection_config=IntrospectionConfig(
            window=args.window, low_threshold=args.low, high_threshold=args.high,
            signal=args.signal, team_rule=args.team_rule, latency=args.latency),
    )
    return dataclasses.replace(config, detector=detector_config(
        args, populations, domain, config, calibrate=calibrate))


def load_policies(path: str):
    """Returns (populations, domain config) from a training folder."""
    from rover_mj.learning import load_populations

    pops = load_populations(path)
    return pops, pops.domain_config()


def load_update_policies(args, pops, *, load=load_policies):
    """Returns the populations the operator sends (``--update policy``), or None; ``load``
    reads the folder."""
    if (args.update == "policy") != (args.update_policies is not None):
        raise ValueError("--update-policies DIR goes with --update policy, and only with it")
    if args.update_policies is None:
        return None
    update, _ = load(args.update_policies)
    if (update.n_rovers, update.pop_size) != (pops.n_rovers, pops.pop_size):
        raise ValueError(f"--update-policies has {update.n_rovers} rovers x {update.pop_size} "
                         f"networks, --policies {pops.n_rovers} x {pops.pop_size}")
    return update


def register(sub, common) -> None:
    p = sub.add_parser("mission", parents=[common],
                       help="run one team's mission, with or without introspection")
    add_team_options(p)
    p.add_argument("--render", metavar="FILE.mp4", help="write an MP4 of the mission")
    add_camera_options(p)
    p.set_defaults(func=run_mission)

    q = sub.add_parser("thresholds", parents=[common],
                       help="derive observation thresholds from a training record")
    q.add_argument("--policies", required=True, help="folder written by rover-mj train")
    q.add_argument("--window", type=ints(1, MAX_STEPS), default=10)
    q.add_argument("--low-quantile", type=floats(0, 1), default=0.05)
    q.add_argument("--high-quantile", type=floats(0, 1), default=0.5)
    q.set_defaults(func=run_thresholds)


def run_team(args):
    """Returns (record, team members (1, R)) of test team ``args.team``'s mission."""
    from rover_mj.mission import make_backend, run_missions
    from rover_mj.mission.experiment import test_setup

    pops, domain = load_policies(args.policies)
    if not 0 <= args.team < pops.pop_size:
        raise ValueError(f"--team must be in [0, {pops.pop_size - 1}], got {args.team}")
    if args.rover is not None and not 0 <= args.rover < domain.n_rovers:
        raise ValueError(f"--rover must be in [0, {domain.n_rovers - 1}], got {args.rover}")
    members, worlds = test_setup(pops, domain, args.team + 1, args.seed)
    config = mission_config(args, pops, domain, introspection=not args.no_introspection)
    update = load_update_policies(args, pops)
    team = members[args.team:args.team + 1]
    (record,) = run_missions(
        make_backend(args.backend), [worlds[args.team]], lambda s: pops.team_actions(team, s),
        config, update_controller=None if update is None
        else lambda s: update.team_actions(team, s))
    return record, team


def run_mission(args) -> dict:
    from rover_mj.io import check_output_file

    if args.render is not None:
        check_output_file(args.render, "--render")
        if not args.render.lower().endswith(".mp4"):
            raise ValueError(f"--render must name an .mp4 file, got {args.render!r}")
        from rover_mj.render import RenderConfig

        RenderConfig(camera=args.camera, rover=args.rover)  # bad values fail before the run
    record, team = run_team(args)
    config_on = record.introspection
    summary = record.summary()
    print(f"team {args.team} (members {team[0].tolist()}), seed {args.seed}, "
          f"{args.backend}, introspection {'on' if config_on else 'off'}")
    if summary["target_seen"]:
        print(f"  target first observed at t = {summary['change_time']} s")
    else:
        print("  the target was never observed")
    print(f"  requests: {summary['n_requests']} at {summary['request_times']}")
    print(f"  rovers that reached the target: {summary['rovers_reached']} of {len(team[0])}, "
          f"at the target at the end: {summary['rovers_at_target_end']}")
    print(f"  G-hat (eq. 5): {summary['g_hat']:.3f}")
    if args.render is not None:
        from rover_mj.render.video import render_mission

        render_mission(record, args.render, camera=args.camera, rover=args.rover)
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
