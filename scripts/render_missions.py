#!/usr/bin/env python
"""Videos and figures of one test team with and without introspection (the paper's Fig. 1
and Fig. 2, as MP4 and PNG).

With ``--records FILE`` (what ``rover-mj experiment --save-records`` writes), films a team
of that experiment from its recorded missions, running nothing: the team that saw the
target and asked for help most clearly, or ``--team``. Without it, samples the test teams
and their worlds as ``rover-mj experiment`` does (same seed, same teams), picks such a team
in a quick pass on the kinematic twin, runs it on physics with and without introspection
in the same world. Writes into --out (default renders/):

  with_introspection.mp4, without_introspection.mp4, side_by_side.mp4  H.264 videos
  with_introspection.png, without_introspection.png, side_by_side.png  last frames
  still.png                                                            the README's image
  side_by_side_3d.mp4, still_3d.png    the same team in 3-D (--view3d), around the request
  fig1_running_average.png, fig2_paths.png                             the paper's figures
  timings.json                                                         seconds per stage

The 3-D video films --span3d mission seconds from 15 s before the target is first seen
(from the start if it never is) at --speedup3d, slow enough that the wheels are seen to
turn. The top view is drawn without GL; each arm of each video renders in a process of
its own (--workers 2, the default where there are 2 cores or more).

Usage: python scripts/render_missions.py [--policies runs/train] [--records FILE] [--seed 0]
       [--duration 1000] [--team K] [--camera top|oblique|chase] [--rover K]
       [--speedup 16] [--fps 32] [--view3d oblique|chase] [--no-3d] [--workers N]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policies", default=str(ROOT / "runs" / "train"),
                    help="folder written by rover-mj train (default runs/train)")
    ap.add_argument("--records", default=None,
                    help="film a team of these recorded missions (rover-mj experiment "
                         "--save-records writes them) instead of running one")
    ap.add_argument("--seed", type=int, default=0, help="seed of the test teams and worlds")
    ap.add_argument("--duration", type=int, default=1000, help="mission length in 1 s steps")
    ap.add_argument("--teams", type=int, default=15, help="test teams to choose from")
    ap.add_argument("--team", type=int, default=None,
                    help="render this test team instead of choosing one")
    ap.add_argument("--backend", choices=["physics", "kinematic"], default="physics")
    ap.add_argument("--camera", choices=["top", "oblique", "chase"], default="top",
                    help="the camera of the main videos (top)")
    ap.add_argument("--rover", type=int, default=None,
                    help="the rover that a chase camera follows (default: the centroid)")
    ap.add_argument("--speedup", type=float, default=16.0,
                    help="mission seconds per video second (16: 1000 s in about a minute)")
    ap.add_argument("--fps", type=float, default=32.0, help="video frames per second")
    ap.add_argument("--view3d", choices=["oblique", "chase"], default="oblique",
                    help="the camera of side_by_side_3d.mp4 (oblique)")
    ap.add_argument("--speedup3d", type=float, default=4.0,
                    help="mission seconds per video second of the 3-D video (4)")
    ap.add_argument("--span3d", type=float, default=120.0,
                    help="mission seconds that the 3-D video films (120)")
    ap.add_argument("--no-3d", dest="three_d", action="store_false",
                    help="skip the 3-D video")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                    help="processes rendering the arms (2 where there are 2 cores)")
    ap.add_argument("--out", default=str(ROOT / "renders"), help="output folder")
    return ap.parse_args(argv)


def rank_teams(records) -> list[int]:
    """Returns the teams that saw the target and asked for help, the clearest first: one
    request soon after the change, then the most rovers at the target at the end."""
    asked = [k for k, r in enumerate(records) if r.change_time is not None and r.requests]

    def key(k):
        r = records[k]
        delay = r.requests[0] - r.change_time
        return (len(r.requests) != 1, delay < 0, -r.rovers_at_target_end, delay, k)

    return sorted(asked, key=key)


def run_pair(populations, members, world, config, backend: str):
    """Returns (with, without): one team in one world, with and without introspection."""
    import numpy as np

    from rover_mj.mission import make_backend, run_missions

    both = np.concatenate([members, members])
    return run_missions(make_backend(backend), [world, world],
                        lambda state: populations.team_actions(both, state), config,
                        introspection=[True, False])


def describe(name: str, rec) -> str:
    s = rec.summary()
    seen = f"target seen at t = {s['change_time']} s" if s["target_seen"] else "target unseen"
    asked = f"asked at t = {s['request_times']}" if s["n_requests"] else "never asked"
    return (f"  {name:24s} {seen}, {asked}, {s['rovers_at_target_end']} of "
            f"{rec.positions.shape[1]} rovers at the target at the end")


def span_3d(record, duration: int, span: float) -> tuple[float, float]:
    """Returns (start, end) of the 3-D video: ``span`` s from 15 s before the target is
    first seen (from 0 if it never is), within the mission."""
    start = 0.0 if record.change_time is None else max(record.change_time - 15.0, 0.0)
    start = min(start, max(duration - span, 0.0))
    return start, min(start + span, float(duration))


def render_3d(with_intro, without, video: Path, still: Path, start: float, end: float,
              options: dict, workers: int) -> tuple[int, float]:
    """Writes the 3-D side-by-side ``video`` of both arms from ``start`` to ``end`` and its
    ``still``: the moment 2 s after the first request (the span's end if none, or if
    it lies outside). Returns (frames, seconds taken)."""
    import numpy as np

    import rover_mj.render as render

    t0 = time.perf_counter()
    result = render.render_comparison(with_intro, without, side_by_side=video, start=start,
                                      end=end, workers=workers, **options)
    moment = with_intro.requests[0] + 2 if with_intro.requests else end
    moment = moment if start <= moment <= end else end
    frames = [render.render_still(r, t=moment, **options) for r in (with_intro, without)]
    render.write_png(still, np.concatenate(frames, axis=1))
    return result["side_by_side"]["frames"], time.perf_counter() - t0


def recorded_team(path: str, team: int | None):
    """Returns (with, without, team) from the records of an experiment: ``team``, or the
    one that saw the target and asked for help most clearly."""
    from rover_mj.mission.records import load_records

    try:
        records = load_records(path)
    except ValueError as exc:
        raise SystemExit(f"render_missions.py: error: {exc}") from None
    n = len(records) // 2  # both arms of every team: with introspection, then without
    if n == 0 or len(records) != 2 * n:
        raise SystemExit(f"render_missions.py: error: {path} does not hold both arms of "
                         "each team")
    if team is None:
        ranked = rank_teams(records[:n])
        team = ranked[0] if ranked else 0
        print(f"{len(ranked)} of the {n} recorded teams saw the target and asked"
              + ("" if ranked else ": filming team 0 anyway"), flush=True)
    elif not 0 <= team < n:
        raise SystemExit(f"--team must be in [0, {n - 1}] (the recorded teams), got {team}")
    return records[team], records[n + team], team


def run_team(args, policies: Path):
    """Returns (with, without, team): a team chosen on the kinematic twin (or ``--team``),
    run on ``--backend`` with and without introspection."""
    from rover_mj.domain import KinematicRovers
    from rover_mj.learning import load_policies
    from rover_mj.mission import MissionConfig, run_missions
    from rover_mj.mission.experiment import test_setup

    t0 = time.perf_counter()
    pops, domain = load_policies(str(policies))
    n_teams = min(args.teams, pops.pop_size)
    if args.team is not None and not 0 <= args.team < pops.pop_size:
        raise SystemExit(f"--team must be in [0, {pops.pop_size - 1}], got {args.team}")
    members, worlds = test_setup(pops, domain, max(n_teams, (args.team or 0) + 1), args.seed)
    config = MissionConfig(duration=args.duration)
    if args.team is not None:
        candidates = [args.team]
    else:
        quick = run_missions(KinematicRovers(), worlds[:n_teams],
                             lambda state: pops.team_actions(members[:n_teams], state), config)
        candidates = rank_teams(quick)
        print(f"kinematic pass over {n_teams} teams ({time.perf_counter() - t0:.0f} s): "
              f"{len(candidates)} saw the target and asked", flush=True)
        if not candidates:
            print("  none did: rendering team 0 anyway")
            candidates = [0]
    # The twin and physics can differ; try the best few on physics.
    for tries, team in enumerate(candidates[:3]):
        with_intro, without = run_pair(pops, members[team:team + 1], worlds[team], config,
                                       args.backend)
        if args.team is not None or (with_intro.change_time is not None
                                     and with_intro.requests):
            break
        print(f"  team {team} did not see the target and ask on {args.backend}", flush=True)
        if tries == len(candidates[:3]) - 1:
            print("  rendering it anyway")
    print(f"team {team} (members {members[team].tolist()}), seed {args.seed}, "
          f"{args.backend}, {args.duration} s")
    return with_intro, without, team


def main(argv=None) -> int:
    args = parse_args(argv)
    import rover_mj.render as render  # first: MUJOCO_GL before mujoco
    from rover_mj.io import atomic_open

    if args.duration < 1:
        raise SystemExit(f"--duration must be >= 1, got {args.duration}")
    policies = Path(args.policies)
    if args.records is None and not (policies / "populations.npz").exists():
        raise SystemExit(f"no trained policies in {policies}: run `rover-mj train --out "
                         f"{policies}` first (or bash scripts/main.sh, which trains)")
    if args.workers < 1:
        raise SystemExit(f"--workers must be >= 1, got {args.workers}")
    if args.span3d <= 0:
        raise SystemExit(f"--span3d must be > 0, got {args.span3d}")
    options = dict(camera=args.camera, rover=args.rover, speedup=args.speedup, fps=args.fps)
    options3d = dict(camera=args.view3d, rover=args.rover, speedup=args.speedup3d,
                     fps=args.fps)
    try:  # bad values fail now, not after the missions
        render.RenderConfig(**options)
        render.RenderConfig(**options3d)
    except ValueError as exc:
        raise SystemExit(f"render_missions.py: error: {exc}") from None
    t0 = time.perf_counter()
    stages = {}
    if args.records is not None:
        with_intro, without, team = recorded_team(args.records, args.team)
        stages["read the recorded missions"] = time.perf_counter() - t0
    else:
        with_intro, without, team = run_team(args, policies)
        stages["choose the team and run it"] = time.perf_counter() - t0

    duration = with_intro.positions.shape[0] - 1
    print(f"team {team}, {duration} s:")
    print(describe("with introspection:", with_intro))
    print(describe("without introspection:", without))

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {name: out / f"{name}.mp4" for name in
             ("with_introspection", "without_introspection", "side_by_side")}
    stills = {"with": out / "with_introspection.png",
              "without": out / "without_introspection.png",
              "side_by_side": out / "side_by_side.png"}
    written = [*paths.values(), *stills.values(), out / "still.png"]
    t1 = time.perf_counter()
    result = render.render_comparison(
        with_intro, without, side_by_side=paths["side_by_side"],
        with_path=paths["with_introspection"],
        without_path=paths["without_introspection"], stills=stills,
        workers=args.workers, **options)
    render_s = stages[f"{args.camera} videos (both arms)"] = time.perf_counter() - t1
    with atomic_open(out / "still.png", "wb") as f:  # the README's image
        f.write(stills["side_by_side"].read_bytes())
    frames = result["side_by_side"]["frames"]
    print(f"wrote ({frames} frames each, {frames / args.fps:.1f} s of video at "
          f"{args.fps:g} fps, {args.speedup:g}x; rendered in {render_s:.0f} s, "
          f"{frames / render_s:.1f} frames/s for both arms)", flush=True)
    if args.three_d:
        start, end = span_3d(with_intro, duration, args.span3d)
        video3d, still3d = out / "side_by_side_3d.mp4", out / "still_3d.png"
        frames3d, seconds3d = render_3d(with_intro, without, video3d, still3d, start, end,
                                        options3d, args.workers)
        stages[f"3-D video ({args.view3d}, both arms)"] = seconds3d
        print(f"  3-D ({args.view3d}): t = {start:g}..{end:g} s at {args.speedup3d:g}x, "
              f"{frames3d} frames, rendered in {seconds3d:.0f} s")
        written += [video3d, still3d]
    t1 = time.perf_counter()
    fig1, fig2 = out / "fig1_running_average.png", out / "fig2_paths.png"
    render.save_figure(render.plot_running_average(with_intro, without), fig1)
    render.save_figure(render.plot_paths(with_intro, without), fig2)
    stages["figures"] = time.perf_counter() - t1
    for p in [*written, fig1, fig2]:
        print(f"  {p}  ({p.stat().st_size / 1e6:.2f} MB)")
    total = time.perf_counter() - t0
    stages["total"] = total
    with atomic_open(out / "timings.json", "w") as f:
        json.dump({k: round(v, 2) for k, v in stages.items()}, f, indent=1)
    print(f"done in {total:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
