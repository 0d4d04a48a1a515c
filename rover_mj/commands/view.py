"""rover-mj view: one team's mission played in MuJoCo's interactive viewer.

The mission runs first (as ``rover-mj mission`` runs it), then plays
(:class:`rover_mj.render.frames.Playback`, the renderer's) in
``mujoco.viewer.launch_passive`` at ``--speed`` mission seconds per second (1: real
time): each rover at its recorded pose, its wheels rolled along the path, on the
renderer's scene (white wheel spokes, the low sun of the close views; the floor is
plain, without trails). The moments that matter are printed as playback reaches them:
the target first observed, each request for help, the operator's update. The viewer
needs a display; without one the command says so and exits with status 2.
"""

from __future__ import annotations

import os
import sys
import threading
import time

from rover_mj.errors import UserError

from .mission import add_team_options
from .options import floats, ints


def register(sub, common) -> None:
    p = sub.add_parser("view", parents=[common],
                       help="play one team's mission in MuJoCo's interactive viewer")
    add_team_options(p)
    p.add_argument("--speed", type=floats(0, 1e9, lo_open=True), default=1.0,
                   help="mission seconds per second of playback (1: real time)")
    p.add_argument("--rover", type=ints(0, 10_000), default=None,
                   help="follow rover K with the viewer's camera (default: a free camera)")
    p.add_argument("--exit-at-end", action="store_true",
                   help="close the viewer when the mission ends (default: when closed)")
    p.set_defaults(func=run_view, exit_at_once=True)


def display_problem() -> str | None:
    """Returns why no window can open here (no X11 or Wayland display), or None."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        return "no display: DISPLAY and WAYLAND_DISPLAY are unset"
    return None


NO_DISPLAY_HINT = ("run it on a desktop, under a virtual display (xvfb-run -a rover-mj "
                   "view ...), or write a video instead: rover-mj mission --render FILE.mp4")


def events(record) -> list[tuple[int, str]]:
    """Returns the mission's moments (step, what happened), in order of time."""
    out = []
    if record.change_time is not None:
        out.append((record.change_time, "the target is first observed"))
    out += [(r, "the team asks for help") for r in record.requests]
    if record.update_time is not None:
        out.append((record.update_time, "the operator's update arrives"))
    return sorted(out)


def run_view(args) -> dict:
    import math

    import numpy as np

    from rover_mj.render import RenderConfig
    from rover_mj.render.frames import FLOOR_RGB, Playback

    if not (math.isfinite(args.speed) and args.speed > 0):
        raise ValueError(f"--speed must be > 0, got {args.speed}")
    problem = display_problem()
    if problem is not None:
        raise UserError(f"the viewer needs a window, and there is {problem}; {NO_DISPLAY_HINT}")
    from .mission import render_arena, run_team

    record, team, spec = run_team(args)
    import mujoco
    import mujoco.viewer

    world = record.world
    playback = Playback(record, RenderConfig(camera="oblique", floor_texels=64,
                                             **render_arena(args)))
    model, data = playback.model, playback.data
    tex = model.texture("trail_floor").id
    adr, n = int(model.tex_adr[tex]), int(model.tex_width[tex])
    model.tex_data[adr:adr + n * n * 3] = np.tile(FLOOR_RGB.astype(np.uint8), n * n)
    duration = playback.duration
    playback.place(0.0)
    moments = events(record)
    print(f"team {args.team} (members {team[0].tolist()}), seed {spec.seed}, {spec.backend}, "
          f"introspection {'on' if record.introspection else 'off'}: {duration} s at "
          f"{args.speed:g}x; requests at t = {record.requests} s", flush=True)
    try:
        viewer = mujoco.viewer.launch_passive(model, data, show_left_ui=False,
                                              show_right_ui=False)
    except Exception as exc:  # noqa: BLE001 - GLFW's many ways to fail without a display
        raise UserError(f"the viewer could not open a window ({type(exc).__name__}: {exc}); "
                        f"{NO_DISPLAY_HINT}") from exc
    shown = []
    before = set(threading.enumerate())  # the viewer's own thread is the one it adds
    with viewer:
        centre = world.rover_xy.mean(axis=0)
        if args.rover is not None:
            viewer.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            viewer.cam.trackbodyid = model.body(f"rover_{args.rover}/chassis").id
            viewer.cam.distance = 3.0
        else:
            viewer.cam.lookat[:] = [centre[0], centre[1], 0.0]
            viewer.cam.distance = 25.0
        viewer.cam.azimuth, viewer.cam.elevation = 90.0, -45.0
        start = time.perf_counter()
        t = 0.0
        while viewer.is_running() and t < duration:
            t = min((time.perf_counter() - start) * args.speed, float(duration))
            while moments and moments[0][0] <= t:
                step, what = moments.pop(0)
                shown.append(step)
                print(f"  t = {step:4d} s: {what}", flush=True)
            with viewer.lock():
                playback.place(t)
            viewer.sync()
            time.sleep(1 / 60)
        print(f"  t = {duration:4d} s: the mission ends"
              + ("" if args.exit_at_end else "; close the window to exit"), flush=True)
        while not args.exit_at_end and viewer.is_running():
            time.sleep(0.1)
    # The viewer's render thread tears its window and GL context down after close(): join
    # it, so that the interpreter does not exit under it (a segmentation fault at exit).
    for thread in set(threading.enumerate()) - before:
        thread.join(timeout=5.0)
    return {"requests": record.requests, "duration": duration, "played_to": t,
            "events": shown}
