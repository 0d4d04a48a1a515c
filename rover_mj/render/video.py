"""MP4s and PNG stills of recorded missions: H.264, yuv420p, through imageio-ffmpeg.

imageio-ffmpeg ships an ffmpeg with libx264 (OpenCV's own writer only makes MPEG-4 part 2,
which browsers do not play). Every file is written to a temporary name beside its target
and renamed when complete, so a crash never leaves half a video under the final name.
"""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rover_mj.progress import Progress

from ._gl import prefer_single_threaded_gl
from .config import RenderConfig
from .frames import MissionView

__all__ = [
    "Mp4Writer",
    "hstack_videos",
    "probe_video",
    "render_comparison",
    "render_mission",
    "render_still",
    "write_png",
]


class Mp4Writer:
    """Writes RGB frames (height, width, 3) uint8 to an H.264 yuv420p MP4, atomically.

    Use as a context manager; the file appears at ``path`` only when the block ends
    without an exception.
    """

    def __init__(self, path: str | os.PathLike, width: int, height: int, fps: float, *,
                 preset: str = "veryfast", crf: int = 20) -> None:
        if width % 2 or height % 2:
            raise ValueError(f"width and height must be even for yuv420p, got {width}x{height}")
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ValueError(f"path must end in .mp4, got {str(path)!r}")
        self.width, self.height, self.fps = int(width), int(height), float(fps)
        self.preset, self.crf = preset, int(crf)
        self.frames = 0
        self._gen = None
        self._tmp: str | None = None

    def __enter__(self) -> Mp4Writer:
        import imageio_ffmpeg

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self._tmp = tempfile.mkstemp(prefix=f".{self.path.stem}.", suffix=".mp4",
                                         dir=self.path.parent)
        os.close(fd)
        self._gen = imageio_ffmpeg.write_frames(
            self._tmp, (self.width, self.height), fps=self.fps, codec="libx264",
            pix_fmt_in="rgb24", pix_fmt_out="yuv420p", quality=None, macro_block_size=2,
            ffmpeg_log_level="error",
            output_params=["-preset", self.preset, "-crf", str(self.crf),
                           "-movflags", "+faststart"])
        self._gen.send(None)
        return self

    def write(self, frame: np.ndarray) -> None:
        """Appends one frame, (height, width, 3) uint8 RGB."""
        if frame.shape != (self.height, self.width, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame must be ({self.height}, {self.width}, 3) uint8, got "
                             f"{frame.shape} {frame.dtype}")
        self._gen.send(np.ascontiguousarray(frame))
        self.frames += 1

    def __exit__(self, exc_type, exc, tb) -> None:
        gen, tmp = self._gen, self._tmp
        self._gen = self._tmp = None
        try:
            gen.close()  # waits for ffmpeg to finish the file
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        if exc_type is not None or self.frames == 0:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            if exc_type is None:
                raise ValueError(f"no frames were written to {self.path}")
            return
        os.replace(tmp, self.path)


def write_png(path: str | os.PathLike, frame: np.ndarray) -> None:
    """Writes an RGB frame to a PNG atomically."""
    import cv2

    from rover_mj.io import atomic_open

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(frame[..., ::-1]))
    if not ok:
        raise RuntimeError(f"could not encode a PNG for {path}")
    with atomic_open(path, "wb") as f:
        f.write(buf.tobytes())


def render_mission(record, path: str | os.PathLike, *, config: RenderConfig | None = None,
                   label: str | None = None, still: str | os.PathLike | None = None,
                   **options) -> dict:
    """Writes an MP4 of one recorded mission and returns what was written.

    Args:
        record: a ``MissionRecord`` (either backend).
        path: the ``.mp4`` to write.
        config: a RenderConfig; ``options`` (its field names: ``camera``, ``width``,
            ``speedup``, ``fps``, ...) override it.
        label: the title in the frame's corner (default: with / without introspection).
        still: where to write a PNG of the last frame (the whole mission's trails), if given.

    Returns:
        ``{"path", "frames", "width", "height", "fps", "video_seconds", "render_seconds"}``
        and ``"still"`` when one was written.
    """
    cfg = RenderConfig.from_options(config, **options)
    out = _render([record], cfg, [label], {"video": (None, path)}, {"still": (None, still)})
    return {**out.pop("video"), **out}


def render_comparison(with_intro, without_intro, *, side_by_side: str | os.PathLike | None,
                      with_path: str | os.PathLike | None = None,
                      without_path: str | os.PathLike | None = None,
                      stills: dict | None = None, config: RenderConfig | None = None,
                      workers: int = 1, **options) -> dict:
    """Renders the same team and world with and without introspection.

    Writes the side-by-side MP4 (with introspection on the left) and, where given, the
    video of each arm alone. ``stills`` may name PNGs of the last frame under the keys
    ``with``, ``without`` and ``side_by_side``. Returns the figures of each video under
    ``side_by_side``, ``with`` and ``without``, the stills' paths under ``<key>_still``,
    and ``render_seconds``.

    ``workers`` 1 renders both arms in one pass, frame by frame; 2 renders each arm in a
    process of its own (each its own MP4, a temporary one where its path is None), and
    the side-by-side is then the two videos stacked by ffmpeg (``hstack_videos``): the
    same frames, encoded once more.
    """
    if with_intro.world is not without_intro.world and not _same_world(with_intro.world,
                                                                       without_intro.world):
        raise ValueError("with_intro and without_intro must share one world")
    if with_intro.positions.shape != without_intro.positions.shape:
        raise ValueError("with_intro and without_intro must have the same duration and rovers")
    cfg = RenderConfig.from_options(config, **options)
    stills = dict(stills or {})
    unknown = sorted(set(stills) - {"with", "without", "side_by_side"})
    if unknown:
        raise ValueError(f"stills keys must be with, without, side_by_side; got {unknown}")
    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    if workers > 1:
        return _render_arms_apart([with_intro, without_intro], cfg, side_by_side,
                                  [with_path, without_path], stills)
    videos = {"side_by_side": (None, side_by_side), "with": (0, with_path),
              "without": (1, without_path)}
    pngs = {f"{name}_still": (slot, stills.get(name)) for name, (slot, _) in videos.items()}
    return _render([with_intro, without_intro], cfg, [None, None], videos, pngs)


def _render_arm(record, path, still, cfg: RenderConfig) -> dict:
    """One arm alone (a worker process's job, beside the other's)."""
    prefer_single_threaded_gl()
    return _render([record], cfg, [None], {"video": (None, path)}, {"still": (None, still)})


def _render_arms_apart(records, cfg: RenderConfig, side_by_side, paths, stills) -> dict:
    """render_comparison's ``workers`` > 1: one process per arm, then ffmpeg's hstack."""
    import cv2

    from rover_mj.processes import run_in_processes

    t0 = time.perf_counter()
    names = ("with", "without")
    with tempfile.TemporaryDirectory(prefix=".arms.", dir=_folder(side_by_side, *paths)) as tmp:
        videos = [Path(p) if p is not None else Path(tmp) / f"{n}.mp4"
                  for p, n in zip(paths, names, strict=True)]
        pngs = [Path(tmp) / f"{n}.png" for n in names]
        # Spawned workers: no GL or ffmpeg state inherited from this one; they stop with it.
        arms = run_in_processes(_render_arm, [(r, v, p, cfg) for r, v, p in
                                              zip(records, videos, pngs, strict=True)], 2)
        result = {}
        if side_by_side is not None:
            frames = {arm["video"]["frames"] for arm in arms}
            if len(frames) != 1:
                raise RuntimeError(f"the arms' videos have different frame counts: {frames}")
            result["side_by_side"] = hstack_videos(videos[0], videos[1], side_by_side,
                                                   preset=cfg.preset, crf=cfg.crf,
                                                   frames=frames.pop())
        for name, path, arm in zip(names, paths, arms, strict=True):
            if path is not None:
                result[name] = arm["video"]
        last = [cv2.imread(str(p))[..., ::-1] for p in pngs]
        frames = {"with": last[0], "without": last[1],
                  "side_by_side": np.concatenate(last, axis=1)}
        for name, path in (stills or {}).items():
            if path is not None:
                write_png(path, frames[name])
                result[f"{name}_still"] = str(path)
    result["render_seconds"] = time.perf_counter() - t0
    return result


def _folder(*paths) -> str:
    """Returns the folder of the first path given (for temporary files beside it)."""
    for p in paths:
        if p is not None:
            folder = Path(p).parent
            folder.mkdir(parents=True, exist_ok=True)
            return str(folder)
    return tempfile.gettempdir()


def hstack_videos(left: str | os.PathLike, right: str | os.PathLike,
                  path: str | os.PathLike, *, preset: str = "veryfast", crf: int = 20,
                  frames: int | None = None) -> dict:
    """Writes ``left`` and ``right`` (MP4s of the same height, frame count and rate) side by
    side into the MP4 ``path`` with ffmpeg's hstack (H.264, yuv420p), atomically; returns
    its figures as ``render_mission`` does (``path``, ``frames``, ``width``, ``height``,
    ``fps``, ``video_seconds``). ``frames``, where the caller knows both videos' frame
    count, spares decoding them to count."""
    import imageio_ffmpeg

    count = frames is None
    a, b = probe_video(left, count=count), probe_video(right, count=count)
    if (a["height"], a["frames"], a["fps"]) != (b["height"], b["frames"], b["fps"]):
        raise ValueError(f"videos to stack must share height, frames and fps: {left} is "
                         f"{a}, {right} is {b}")
    n = a["frames"] if count else int(frames)
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"path must end in .mp4, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".mp4", dir=path.parent)
    os.close(fd)
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y",
           "-i", str(left), "-i", str(right), "-filter_complex", "hstack=inputs=2",
           "-c:v", "libx264", "-preset", preset, "-crf", str(int(crf)), "-pix_fmt", "yuv420p",
           "-movflags", "+faststart", tmp]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise RuntimeError(f"ffmpeg could not stack {left} and {right}: "
                           f"{proc.stderr.strip()[-300:]}")
    os.replace(tmp, path)
    return {"path": str(path), "frames": n, "width": a["width"] + b["width"],
            "height": a["height"], "fps": a["fps"], "video_seconds": n / a["fps"]}


def render_still(record, path: str | os.PathLike | None = None, *, t: float | None = None,
                 config: RenderConfig | None = None, label: str | None = None,
                 **options) -> np.ndarray:
    """Returns the frame of ``record`` at mission time ``t`` (default: the end), and writes
    it to the PNG ``path`` when given."""
    cfg = RenderConfig.from_options(config, **options)
    with MissionView(record, cfg, label=label) as view:
        frame = view.frame(view.duration if t is None else t).copy()
    if path is not None:
        write_png(path, frame)
    return frame


def _same_world(a, b) -> bool:
    return (a.size == b.size and a.target == b.target
            and np.array_equal(a.poi_xy, b.poi_xy) and np.array_equal(a.poi_value, b.poi_value)
            and np.array_equal(a.rover_xy, b.rover_xy))


def _render(records: Sequence, cfg: RenderConfig, labels: Sequence, videos: dict,
            stills: dict) -> dict:
    """Renders ``records`` frame by frame into ``videos`` and, from the last frame,
    ``stills``: both map a name to (slot, path), slot k being record k's frames alone and
    None all of them side by side; entries with path None are skipped. Returns each
    video's figures and each still's path under its name, and ``render_seconds``."""
    durations = {r.positions.shape[0] - 1 for r in records}
    times = cfg.frame_times(durations.pop())
    w = cfg.width

    def part(img, slot):
        return img if slot is None else img[:, slot * w:(slot + 1) * w]

    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        views = [stack.enter_context(MissionView(r, cfg, label=lab))
                 for r, lab in zip(records, labels, strict=True)]
        writers = {name: (slot, stack.enter_context(Mp4Writer(
            path, w * (len(views) if slot is None else 1), cfg.height, cfg.fps,
            preset=cfg.preset, crf=cfg.crf)))
            for name, (slot, path) in videos.items() if path is not None}
        wide = np.empty((cfg.height, w * len(views), 3), np.uint8)
        shown = None
        names = " and ".join(v.label for v in views)
        bar = stack.enter_context(Progress(len(times), f"video ({cfg.camera}, {names})",
                                           "frames"))
        for t in times:
            bar.update()
            if t != shown:  # the end hold repeats the last frames without drawing them
                for k, view in enumerate(views):
                    wide[:, k * w:(k + 1) * w] = view.frame(t)
                shown = t
            for slot, writer in writers.values():
                writer.write(part(wide, slot))
    result = {name: {"path": str(wr.path), "frames": wr.frames, "width": wr.width,
                     "height": wr.height, "fps": cfg.fps, "video_seconds": wr.frames / cfg.fps}
              for name, (_, wr) in writers.items()}
    result["render_seconds"] = time.perf_counter() - t0
    for name, (slot, path) in stills.items():  # the last frame shows every trail
        if path is not None:
            write_png(path, part(wide, slot))
            result[name] = str(path)
    return result


_STREAM = re.compile(r"Stream #\S+.*?Video: (\w+).*?, (\w+)(?:\([^)]*\))?, (\d+)x(\d+)")
_FPS = re.compile(r"([\d.]+) fps")


def probe_video(path: str | os.PathLike, *, count: bool = True) -> dict:
    """Returns ``{"codec", "pix_fmt", "width", "height", "fps", "frames"}`` of a video, read
    by imageio-ffmpeg's ffmpeg (frames by decoding the whole stream; None where ``count``
    is False)."""
    import imageio_ffmpeg

    path = str(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(path)
    proc = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", path],
                          capture_output=True, text=True, check=False)
    m = _STREAM.search(proc.stderr)
    if m is None:
        raise ValueError(f"no video stream found in {path}: {proc.stderr.strip()[-300:]}")
    fps = _FPS.search(proc.stderr[m.start():])
    frames = imageio_ffmpeg.count_frames_and_secs(path)[0] if count else None
    return {"codec": m.group(1), "pix_fmt": m.group(2), "width": int(m.group(3)),
            "height": int(m.group(4)), "fps": float(fps.group(1)) if fps else None,
            "frames": None if frames is None else int(frames)}
