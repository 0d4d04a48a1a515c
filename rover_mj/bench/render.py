"""Frames per second of mission videos against a bare mujoco.Renderer loop on the same scene.

For each view (``top``, ``oblique``, ``chase``; ``--camera`` picks one), the baseline is what
MuJoCo alone costs: ``update_scene`` and ``render()`` of the same render scene, camera
(where the close cameras' rig last put it) and size, with one Renderer reused. The pipeline is what
``render_mission`` does per frame: each rover's pose set from the record and
``mj_forward``, the trails drawn on the floor texture and uploaded when a new step is
reached, MuJoCo's view, the line of text, the timeline, and H.264 encoding through
imageio-ffmpeg's ffmpeg (a second process). Both run in the same process, interleaved,
best of several rounds, so the ratio holds while other work shares the machine.
"""

from __future__ import annotations

import os
import tempfile
import time

import numpy as np


def bench_record(duration: int, seed: int):
    """Returns a MissionRecord of a kinematic mission of wandering rovers (``duration``
    steps), with beliefs and a request filled in so that every overlay is drawn."""
    import dataclasses

    from rover_mj.domain import DomainConfig, KinematicRovers
    from rover_mj.mission import MissionConfig, run_missions

    rng = np.random.default_rng(seed)
    world = DomainConfig().random_world(rng)
    turn = np.zeros(world.n_rovers)

    def wander(state):
        turn[:] = np.clip(turn + rng.normal(scale=0.15, size=turn.shape), -0.5, 0.5)
        return np.stack([np.cos(turn), np.sin(turn)], axis=-1)[None] * 0.9

    (rec,) = run_missions(KinematicRovers(), [world], wander,
                          MissionConfig(duration=duration, introspection=False))
    asked = np.zeros(duration + 1, dtype=bool)
    asked[duration // 3] = True
    p = np.linspace(0.05, 0.95, duration + 1)[:, None].repeat(world.n_rovers, axis=1)
    return dataclasses.replace(rec, introspection=True, team_asked=asked, p_novice=p,
                               update_time=duration // 3 + 1)


def run(*, width: int, height: int, camera: str, rover: int, frames: int, rounds: int,
        preset: str, seed: int) -> dict:
    if frames < 10:
        raise ValueError(f"--frames must be >= 10, got {frames}")
    if rounds < 1:
        raise ValueError(f"--rounds must be >= 1, got {rounds}")
    cameras = ("top", "oblique", "chase") if camera == "all" else (camera,)
    record = bench_record(1000, seed)
    views = {camera: bench_view(record, camera, width=width, height=height,
                                 rover=rover, preset=preset, frames=frames,
                                 rounds=rounds) for camera in cameras}
    return {"width": width, "height": height, "frames": frames,
            "rounds": rounds, "views": views}


def bench_view(record, camera: str, *, width: int, height: int, rover: int, preset: str,
               frames: int, rounds: int) -> dict:
    """Times one view: the bare Renderer loops and the pipeline, interleaved; prints them."""
    import mujoco

    import rover_mj.render  # noqa: F401  (MUJOCO_GL before mujoco)
    from rover_mj.render import MissionView, Mp4Writer, RenderConfig, make_renderer
    from rover_mj.render.frames import build_render_model
    from rover_mj.render.texture import FloorTexture

    cfg = RenderConfig(width=width, height=height, camera=camera,
                       rover=rover if camera == "chase" else None, preset=preset)
    times = cfg.frame_times(1000)
    start = len(times) // 2  # the middle of the mission: long trails, a request behind
    n = frames
    if start + 3 + n * rounds > len(times):
        raise ValueError("--frames x --rounds must be at most "
                         f"{len(times) - start - 3} (half a 1000 s mission)")
    with MissionView(record, cfg) as view, tempfile.TemporaryDirectory() as tmp:
        view.render_view(times[start])  # poses, camera, trails and texture in place
        # The same scene with a buffer of the whole frame, for MuJoCo alone at 640 x 480.
        big = build_render_model(record.world, cfg, record.obs_radius,
                                 buffer_height=cfg.height)
        big.cam_pos[:] = view.model.cam_pos
        big.cam_quat[:] = view.model.cam_quat
        big_data = mujoco.MjData(big)
        big_data.qpos[:] = view.data.qpos
        mujoco.mj_forward(big, big_data)
        big_renderer = make_renderer(big, cfg.height, cfg.width)
        big_renderer.scene.flags[:] = view.renderer.scene.flags
        big.tex_data[:] = view.model.tex_data
        FloorTexture(big_renderer, big, view._tex_id, None,
                     mipmaps=False).upload()  # the view's texture and filter

        def bare(renderer, data):
            def loop(k: int) -> float:
                t0 = time.perf_counter()
                for _ in range(k):
                    renderer.update_scene(data, camera=cfg.camera, scene_option=view.option)
                    renderer.render()
                return time.perf_counter() - t0
            return loop

        path = os.path.join(tmp, "bench.mp4")
        frame_times = iter(times[start:])

        def pipeline(k: int) -> float:
            # A whole video per round, ffmpeg's start and flush included: the encoder runs
            # in another process, and must not be left encoding while a baseline runs.
            t0 = time.perf_counter()
            with Mp4Writer(path, cfg.width, cfg.height, cfg.fps, preset=cfg.preset,
                           crf=cfg.crf) as writer:
                for _ in range(k):
                    writer.write(view.frame(next(frame_times)))
            return time.perf_counter() - t0

        loops = {"bare_view": bare(view.renderer, view.data),
                 "bare_frame": bare(big_renderer, big_data), "pipeline": pipeline}
        best = dict.fromkeys(loops, float("inf"))
        for loop in loops.values():
            loop(3)  # warm up
        # Short interleaved rounds, best of each: the other core's load comes and goes.
        for _ in range(rounds):
            for name, loop in loops.items():
                best[name] = min(best[name], loop(n) / n)
        big_renderer.close()
    fps = {name: 1 / t for name, t in best.items()}
    cost_view = best["pipeline"] / best["bare_view"] - 1
    cost_frame = best["pipeline"] / best["bare_frame"] - 1
    print(f"render, camera {cfg.camera}, {cfg.frame_seconds:g} mission s per frame, "
          f"best of {rounds} rounds x {n} frames:")
    print(f"  bare Renderer loop, {cfg.width} x {cfg.view_height} (the view, baseline)"
          f"  {fps['bare_view']:6.1f} fps")
    print(f"  bare Renderer loop, {cfg.width} x {cfg.height} (a whole frame)"
          f"         {fps['bare_frame']:6.1f} fps")
    print(f"  render_mission frames, {cfg.width} x {cfg.height}, encoded to H.264"
          f"      {fps['pipeline']:6.1f} fps  ({100 * cost_view:+.0f} % time per frame "
          f"against the view, {100 * cost_frame:+.0f} % against a whole frame)")
    return {
        "view_height": cfg.view_height,
        "bare_view_fps": fps["bare_view"], "bare_frame_fps": fps["bare_frame"],
        "pipeline_fps": fps["pipeline"], "overhead_vs_view": cost_view,
        "overhead_vs_frame": cost_frame,
    }
