"""Off-screen renders of hand-made mission records: videos decode back, the camera agrees
with the physics, trails lie where the rovers went, text says what happened."""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import rover_mj.render as render
from rover_mj.domain import World
from rover_mj.mission import MissionRecord
from rover_mj.physics import POI_COLOR, ROVER_COLORS, TARGET_COLOR
from rover_mj.render import MissionView, RenderConfig, probe_video, render_mission
from rover_mj.render.frames import FLOOR_RGB

SMALL = dict(width=320, height=240)


def make_record(positions, headings, *, pois=((85.0, 85.0), (15.0, 80.0)), values=(5.0, 2.0),
                target=0, requests=(), update_time=None, change_time=None,
                introspection=True, running_average=None, p_novice=None) -> MissionRecord:
    """A MissionRecord with the given trajectory (T+1, R, 2) and events; other series 0."""
    xy = np.asarray(positions, dtype=np.float64)
    steps, n = xy.shape[:2]
    hd = np.broadcast_to(np.asarray(headings, dtype=np.float64), (steps, n)).copy()
    world = World(100.0, np.array(pois, float), np.array(values, float), target, xy[0].copy(),
                  hd[0].copy())
    asked = np.zeros(steps, dtype=bool)
    asked[list(requests)] = True
    zeros = np.zeros((steps, n))
    avg = zeros if running_average is None else np.asarray(running_average, float)
    if p_novice is None:
        p_novice = np.full((steps, n), 0.3 if introspection else np.nan)
    return MissionRecord(
        world=world, introspection=introspection, positions=xy, headings=hd, signal=zeros,
        running_average=avg, observation=zeros.astype(np.int64), p_novice=p_novice,
        request=np.zeros((steps, n), dtype=bool), team_asked=asked,
        stepwise_g=np.zeros(steps), stepwise_g_hat=np.zeros(steps),
        target_distance=np.linalg.norm(xy - np.array(pois[target]), axis=-1),
        change_time=change_time, update_time=update_time, obs_radius=4.0)


# Five rovers far apart and far from the POIs, at places that a flipped or shifted
# camera would not map onto each other.
SPOTS = np.array([[20.0, 75.0], [78.0, 22.0], [50.0, 50.0], [12.0, 12.0], [88.0, 60.0]])


def parked_record(steps: int = 3) -> MissionRecord:
    return make_record(np.repeat(SPOTS[None], steps, axis=0), [0.3, 2.0, -1.0, 3.0, -2.5])


def chromaticity(rgb) -> np.ndarray:
    rgb = np.asarray(rgb, dtype=np.float64)
    return rgb / max(rgb.sum(), 1e-9)


def closest_colour(pixel, palette: dict) -> str:
    """Returns the palette name whose colour has the nearest chromaticity to ``pixel``
    (lighting scales brightness, not the ratio of the channels)."""
    c = chromaticity(pixel)
    return min(palette, key=lambda k: np.linalg.norm(c - chromaticity(palette[k])))


def palette(n_rovers: int) -> dict:
    out = {f"rover_{i}": np.array(ROVER_COLORS[i][:3]) for i in range(n_rovers)}
    out["floor"] = FLOOR_RGB / 255
    out["poi"] = np.array(POI_COLOR[:3])
    out["target"] = np.array(TARGET_COLOR[:3])
    return out


def assert_no_warnings(data) -> None:
    counts = [int(w.number) for w in data.warning]
    assert sum(counts) == 0, f"MuJoCo warned: {counts}"


# -- configuration -------------------------------------------------------------------------

def test_frame_times_hand_worked():
    cfg = RenderConfig(speedup=4.0, fps=8.0, end_hold=0.5)
    times = cfg.frame_times(10)
    # 0, 0.5, ..., 9.5 (20 frames), then 10, then 0.5 s x 8 fps of the last frame again.
    assert len(times) == 20 + 1 + 4
    assert times[:3] == [0.0, 0.5, 1.0] and times[19] == 9.5
    assert times[20:] == [10.0] * 5
    # A period that does not divide the mission still ends on it.
    assert RenderConfig(speedup=3.0, fps=1.0, end_hold=0).frame_times(10) == [0, 3, 6, 9, 10]


def test_frame_times_of_a_span():
    cfg = RenderConfig(speedup=4.0, fps=8.0, end_hold=0.25, start=3.0, end=6.2)
    assert cfg.frame_times(10) == [3.0 + 0.5 * k for k in range(7)] + [6.2] * 3
    # An end past the mission is the mission's end; a rover beyond the team is refused.
    assert RenderConfig(start=8.0, end=50.0, speedup=2, fps=1, end_hold=0).frame_times(10) == [
        8.0, 10.0]
    with pytest.raises(ValueError, match="rover must be in"):
        MissionView(parked_record(), RenderConfig(camera="chase", rover=5, **SMALL))


def test_default_speedup_makes_a_1000_s_mission_about_a_minute():
    cfg = RenderConfig()
    assert 50 <= (len(cfg.frame_times(1000)) - cfg.end_hold * cfg.fps) / cfg.fps <= 70


@pytest.mark.parametrize("options, field", [
    (dict(width=321), "width"), (dict(height=100), "height"), (dict(camera="side"), "camera"),
    (dict(fps=0), "fps"), (dict(speedup=-1.0), "speedup"), (dict(samples=3), "samples"),
    (dict(trail_min_intensity=1.5), "trail_min_intensity"), (dict(crf=60), "crf"),
    (dict(poi_radius=(0.0, 0.1)), "poi_radius"), (dict(floor_texels=10), "floor_texels"),
    (dict(rover=-1), "rover"), (dict(start=-2.0), "start"), (dict(start=5.0, end=5.0), "end"),
])
def test_config_rejects_bad_values_by_name(options, field):
    with pytest.raises(ValueError, match=field):
        RenderConfig(**options)


def test_unknown_render_option_lists_the_known_ones():
    with pytest.raises(ValueError, match="speedup"):
        RenderConfig.from_options(None, speedp=8)


# -- video files ---------------------------------------------------------------------------

def test_short_render_decodes_back_with_frame_count_size_and_codec(tmp_path):
    import imageio_ffmpeg

    steps = 13  # t = 0..12
    xy = np.stack([SPOTS + [k * 0.8, 0.0] for k in range(steps)])
    rec = make_record(xy, 0.0, requests=[6], update_time=7, change_time=5)
    path = tmp_path / "mission.mp4"
    out = render_mission(rec, path, speedup=4.0, fps=8.0, end_hold=0.25, **SMALL)
    expected = math.ceil(12 / 0.5) + 1 + 2  # every 0.5 s, the end, 0.25 s x 8 fps held
    info = probe_video(path)
    assert info == {"codec": "h264", "pix_fmt": "yuv420p", "width": 320, "height": 240,
                    "fps": 8.0, "frames": expected}
    assert out["frames"] == expected and out["path"] == str(path)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert tuple(meta["size"]) == (320, 240)
    assert sum(1 for _ in reader) == expected
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mission.mp4"]  # no temp file left


def test_failed_write_leaves_no_file_and_keeps_the_old_one(tmp_path):
    path = tmp_path / "v.mp4"
    path.write_bytes(b"old")
    frame = np.zeros((240, 320, 3), np.uint8)
    with pytest.raises(RuntimeError, match="boom"), render.Mp4Writer(path, 320, 240, 8) as w:
        w.write(frame)
        raise RuntimeError("boom")
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]
    with pytest.raises(ValueError, match="frame must be"), render.Mp4Writer(
            tmp_path / "w.mp4", 320, 240, 8) as w:
        w.write(np.zeros((240, 322, 3), np.uint8))
    assert not (tmp_path / "w.mp4").exists()


def two_arms(steps: int) -> tuple[MissionRecord, MissionRecord]:
    """Two records of one world: rovers driving north, the second arm's rovers reversed."""
    xy = np.stack([SPOTS + [0.0, k * 0.7] for k in range(steps)])
    with_rec = make_record(xy, 1.57, requests=[3], update_time=4, change_time=2)
    without = make_record(xy[:, ::-1], 1.57, introspection=False, change_time=2)
    without.world = with_rec.world
    return with_rec, without


def test_side_by_side_puts_with_introspection_left_and_matches_the_stills(tmp_path):
    with_rec, without = two_arms(9)
    stills = {k: tmp_path / f"{k}.png" for k in ("with", "without", "side_by_side")}
    out = render.render_comparison(
        with_rec, without, side_by_side=tmp_path / "both.mp4", with_path=tmp_path / "a.mp4",
        without_path=tmp_path / "b.mp4", stills=stills, speedup=4.0, fps=4.0, end_hold=0,
        **SMALL)
    both, a, b = (probe_video(tmp_path / f) for f in ("both.mp4", "a.mp4", "b.mp4"))
    assert (both["width"], both["height"]) == (640, 240)
    assert (a["width"], b["width"]) == (320, 320)
    assert both["frames"] == a["frames"] == b["frames"] == 9
    assert out["side_by_side"]["frames"] == 9
    import cv2

    img = {k: cv2.imread(str(p)) for k, p in stills.items()}
    assert np.array_equal(img["side_by_side"][:, :320], img["with"])
    assert np.array_equal(img["side_by_side"][:, 320:], img["without"])
    assert not np.array_equal(img["with"], img["without"])


def test_arms_rendered_apart_stack_into_the_same_side_by_side(tmp_path):
    with_rec, without = two_arms(7)
    opts = dict(speedup=4.0, fps=4.0, end_hold=0, **SMALL)
    stills = {k: tmp_path / f"{k}.png" for k in ("with", "side_by_side")}
    one = render.render_comparison(with_rec, without, side_by_side=tmp_path / "one.mp4",
                                   **opts)
    two = render.render_comparison(with_rec, without, side_by_side=tmp_path / "two.mp4",
                                   without_path=tmp_path / "b.mp4", stills=stills,
                                   workers=2, **opts)
    a, b = probe_video(tmp_path / "one.mp4"), probe_video(tmp_path / "two.mp4")
    assert a == b and (b["width"], b["frames"]) == (640, 7)
    assert two["side_by_side"]["frames"] == one["side_by_side"]["frames"] == 7
    assert probe_video(tmp_path / "b.mp4")["width"] == 320 and "with" not in two
    import cv2

    img = {k: cv2.imread(str(p)) for k, p in stills.items()}
    assert np.array_equal(img["side_by_side"][:, :320], img["with"])
    # The only files left are those asked for: no temporary arm videos.
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "b.mp4", "one.mp4", "side_by_side.png", "two.mp4", "with.png"]
    # Frames decoded from both side-by-sides agree up to the second encoding.
    import imageio_ffmpeg

    def frames(path):
        gen = imageio_ffmpeg.read_frames(str(path))
        next(gen)
        return [np.frombuffer(f, np.uint8).reshape(240, 640, 3).astype(int) for f in gen]

    for f1, f2 in zip(frames(tmp_path / "one.mp4"), frames(tmp_path / "two.mp4"), strict=True):
        assert np.mean(np.abs(f1 - f2)) < 3


# -- the camera and the physics agree ------------------------------------------------------

def top_pinhole(model, xyz: np.ndarray, width: int, height: int) -> np.ndarray:
    """The top camera by hand: straight down from its position, image up = world +y."""
    cam = model.camera("top")
    cx, cy, cz = model.cam_pos[cam.id]
    f = 0.5 * height / math.tan(math.radians(model.cam_fovy[cam.id]) / 2)
    depth = cz - xyz[:, 2]
    return np.stack([width / 2 + f * (xyz[:, 0] - cx) / depth,
                     height / 2 - f * (xyz[:, 1] - cy) / depth], axis=1)


def render_parked(camera: str):
    """Renders the parked rovers from ``camera``; returns (image, beacon positions (R, 3),
    their projected pixels (R, 2), the view, its config), checking that MuJoCo did not warn
    and that the pose is the record's."""
    cfg = RenderConfig(camera=camera, **SMALL)
    with MissionView(parked_record(), cfg) as view:
        image = view.render_view(1.0)
        beacons = np.stack([view.data.site(f"rover_{i}/beacon").xpos for i in range(5)])
        px = render.project(view.model, view.data, camera, beacons, cfg.width,
                            cfg.view_height)
        assert_no_warnings(view.data)
    np.testing.assert_allclose(beacons[:, :2], SPOTS, atol=1e-9)
    assert image.shape == (cfg.view_height, cfg.width, 3)
    return image, beacons, px, view, cfg


def assert_rover_colours(image, px) -> None:
    colours = palette(len(px))
    for i, (c, r) in enumerate(np.floor(px).astype(int)):
        assert 0 <= c < image.shape[1] and 0 <= r < image.shape[0]
        assert closest_colour(image[r, c], colours) == f"rover_{i}", (i, image[r, c])


def test_top_camera_pixel_at_each_rover_has_its_colour():
    image, beacons, px, view, cfg = render_parked("top")
    # The projection agrees with a pinhole written out by hand for this camera.
    np.testing.assert_allclose(px, top_pinhole(view.model, beacons, cfg.width,
                                               cfg.view_height), atol=1e-6)
    assert_rover_colours(image, px)
    # And not just everywhere: 4 m east of each rover is floor.
    off = top_pinhole(view.model, beacons + [4.0, 0.0, -beacons[0, 2]], cfg.width,
                      cfg.view_height)
    for c, r in np.floor(off).astype(int):
        assert closest_colour(image[r, c], palette(5)) == "floor"


# -- the close cameras ----------------------------------------------------------------------

# A team together: five rovers within 3 m of (40, 40), driving north-east at 1 m/s.
HUDDLE = np.array([[40.0, 40.0], [42.5, 40.5], [39.0, 42.0], [41.5, 42.5], [40.5, 38.2]])


def huddle_record(steps: int = 12, **events) -> MissionRecord:
    xy = np.stack([HUDDLE + k * np.array([0.7, 0.7]) for k in range(steps)])
    return make_record(xy, np.pi / 4, **events)


CLOSE = dict(floor_texels=512, **SMALL)  # small textures: the tests' frames, not the look


def body_side_points(view, camera_eye: np.ndarray) -> np.ndarray:
    """(R, 3): on each rover's chassis cylinder, at mid height, the point facing the
    camera (horizontally), 2 cm inside the rim so that it is on the body's side."""
    pts = []
    for i in range(view.n_rovers):
        centre = view.data.geom(f"rover_{i}/chassis").xpos
        radius = view.model.geom(f"rover_{i}/chassis").size[0]
        toward = camera_eye[:2] - centre[:2]
        toward = toward / np.linalg.norm(toward)
        pts.append([*(centre[:2] + (radius - 0.02) * toward), centre[2]])
    return np.array(pts)


@pytest.mark.parametrize("camera", ["oblique", "chase"])
def test_close_camera_pixel_on_each_rover_body_has_its_colour(camera):
    cfg = RenderConfig(camera=camera, rover=2, **CLOSE)
    with MissionView(huddle_record(), cfg) as view:
        image = view.render_view(5.0)
        cam = view.model.camera(camera).id
        eye = view.data.cam_xpos[cam].copy()
        px = render.project(view.model, view.data, camera, body_side_points(view, eye),
                            cfg.width, cfg.view_height)
        assert_no_warnings(view.data)
    colours = palette(5)
    inside = [(i, c, r) for i, (c, r) in enumerate(np.floor(px).astype(int))
              if 0 <= c < cfg.width and 0 <= r < cfg.view_height]
    # The oblique camera frames the whole huddle; the chase camera at least its rover.
    assert len(inside) == 5 if camera == "oblique" else 2 in [i for i, _, _ in inside]
    for i, c, r in inside:
        assert closest_colour(image[r, c], colours) == f"rover_{i}", (camera, i, image[r, c])


def test_the_three_views_of_one_mission_differ_and_each_shows_the_rovers():
    rec = huddle_record()
    views = {}
    for camera in ("top", "oblique", "chase"):
        with MissionView(rec, RenderConfig(camera=camera, rover=0, **CLOSE)) as view:
            views[camera] = view.render_view(6.0).astype(int)
    for a, b in (("top", "oblique"), ("top", "chase"), ("oblique", "chase")):
        assert np.mean(np.abs(views[a] - views[b]).max(axis=-1) > 40) > 0.2, (a, b)
    # The closer the camera, the larger the rovers: pixels of rover 0's colour.
    target = chromaticity(ROVER_COLORS[0][:3])

    def rover_pixels(img):
        c = img / np.maximum(img.sum(axis=-1, keepdims=True), 1)
        return int(np.count_nonzero((np.linalg.norm(c - target, axis=-1) < 0.05)
                                    & (img.sum(axis=-1) > 60)))

    counts = {k: rover_pixels(v) for k, v in views.items()}
    assert 0 < counts["top"] < counts["oblique"] < counts["chase"], counts


def test_chase_camera_keeps_its_rover_in_the_middle_third():
    # Rover 3 drives a wide S across the arena, turning by up to 0.35 rad a step; the
    # others stay parked far away. Found in each frame by MuJoCo's segmentation (which
    # geom each pixel shows), not by projection.
    steps = 60
    k = np.arange(steps)
    heading = 0.35 * np.sin(k / 5.0) + 0.3
    xy = np.repeat(SPOTS[None], steps, axis=0)
    xy[:, 3] = [20.0, 20.0] + np.cumsum(np.stack([np.cos(heading), np.sin(heading)], 1), 0)
    headings = np.tile([0.3, 2.0, -1.0, 3.0, -2.5], (steps, 1))
    headings[:, 3] = heading
    rec = make_record(xy, headings)
    cfg = RenderConfig(camera="chase", rover=3, **CLOSE)
    w, h = cfg.width, cfg.view_height
    import mujoco

    with MissionView(rec, cfg) as view:
        m = view.model
        bodies = {m.body(f"rover_3/{b}").id for b in ("chassis", "left_wheel", "right_wheel")}
        mine = np.array([g for g in range(m.ngeom) if m.geom_bodyid[g] in bodies])
        flags = view.renderer.scene.flags  # each pixel's colour: which scene geom it shows
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
        for t in np.linspace(0, steps - 1, 7):
            rgb = view.render_view(float(t)).astype(np.int64)
            seg = rgb[..., 0] + (rgb[..., 1] << 8) + (rgb[..., 2] << 16) - 1
            scene = view.renderer.scene
            ours = np.array([k for k in range(scene.ngeom)
                             if scene.geoms[k].objtype == mujoco.mjtObj.mjOBJ_GEOM
                             and scene.geoms[k].objid in mine])
            rows, cols = np.nonzero(np.isin(seg, ours))
            assert rows.size > 300, (t, rows.size)  # the rover's body, close up
            assert w / 3 <= cols.mean() <= 2 * w / 3 and h / 3 <= rows.mean() <= 2 * h / 3, (
                t, cols.mean(), rows.mean())
            assert w / 3 <= np.median(cols) <= 2 * w / 3


def test_overlays_are_drawn_in_each_view():
    rec = huddle_record(requests=[4], update_time=5, change_time=3)
    for camera in ("top", "oblique", "chase"):
        cfg = RenderConfig(camera=camera, rover=1, speedup=2.0, flash=1.0, **CLOSE)
        with MissionView(rec, cfg) as view:
            bare = view.render_view(4.5).copy()
            frame = view.frame(4.5)
        band, vh = cfg.band, cfg.view_height
        view_part = frame[band:band + vh].astype(int)
        diff = np.abs(view_part - bare.astype(int)).max(axis=-1)
        # The legend (top-left) and the alert badges (top-right) are drawn over the view.
        assert diff[:vh // 4, :cfg.width // 3].mean() > 10, camera
        right = view_part[:vh // 3, 2 * cfg.width // 3:]
        red = (right[..., 0] > 200) & (right[..., 1] < 80) & (right[..., 2] < 80)
        assert np.count_nonzero(red) > 100, camera  # ASKING FOR HELP
        # Below the corners, the view is MuJoCo's.
        assert diff[vh // 2:].max() == 0, camera
        # The text band says what happened; the timeline is drawn below.
        assert "requests 1" in text_of(view, 4)
        assert frame[band + vh:].std() > 5 and frame[:band].std() > 5


def test_wheels_roll_with_the_recorded_path():
    from rover_mj.render.cameras import wheel_angles

    # Rover 0 drives 2 m straight, then turns in place by +0.5 rad; r = 0.08, W = 0.4.
    xy = np.array([[[0.0, 0.0]], [[2.0, 0.0]], [[2.0, 0.0]]])
    th = np.array([[0.0], [0.0], [0.5]])
    ang = wheel_angles(xy, th, 0.4, 0.08)
    np.testing.assert_allclose(ang[1, 0], [25.0, 25.0])
    np.testing.assert_allclose(ang[2, 0], [25.0 - 0.2 * 0.5 / 0.08, 25.0 + 0.2 * 0.5 / 0.08])
    # Backwards is negative.
    back = wheel_angles(np.array([[[0.0, 0.0]], [[-1.0, 0.0]]]), np.zeros((2, 1)), 0.4, 0.08)
    np.testing.assert_allclose(back[1, 0], [-12.5, -12.5])
    # In the frames, each wheel's spoke turns by that angle about the axle.
    steps = 4
    xy = np.stack([SPOTS + [0.1 * k, 0.0] for k in range(steps)])
    rec = make_record(xy, 0.0)
    with MissionView(rec, RenderConfig(camera="chase", rover=0, **CLOSE)) as view:
        view.render_view(2.5)
        expected = 0.25 / 0.08  # 0.25 m rolled
        for side in ("left", "right"):
            hub = view.data.body(f"rover_0/{side}_wheel").xpos
            spoke = view.data.geom(f"rover_0/{side}_spoke").xpos - hub
            # Rolling forward (+x) turns the spoke from +x towards -z.
            assert math.atan2(-spoke[2], spoke[0]) == pytest.approx(expected, abs=1e-6)


def test_oblique_camera_frames_the_largest_group():
    from rover_mj.render.cameras import group_centres

    # Three rovers together at (20, 20), two at (80, 80); then all five at (80, 80).
    xy = np.array([[[20, 20], [21, 20], [20, 21], [80, 80], [81, 80]],
                   [[80, 80], [81, 80], [80, 81], [80, 80], [81, 80]]], dtype=float)
    centre, radius, anchor = group_centres(xy, 10.0)
    assert anchor.tolist() == [0, 0]
    np.testing.assert_allclose(centre[0], [61 / 3, 61 / 3])
    np.testing.assert_allclose(centre[1], [80.4, 80.2])
    assert radius[0] == pytest.approx(np.hypot(21 - 61 / 3, 20 - 61 / 3))


def test_trail_lies_on_the_floor_where_the_rover_went():
    # Rover 0 drives 24 m east along y = 30; the others stay parked.
    steps = 25
    xy = np.repeat(SPOTS[None], steps, axis=0)
    xy[:, 0] = np.stack([16.0 + np.arange(steps), np.full(steps, 30.0)], axis=1)
    rec = make_record(xy, 0.0)
    cfg = RenderConfig(camera="top", trail_width=1.0, **SMALL)
    with MissionView(rec, cfg) as view:
        image = view.render_view(steps - 1)
        on = render.project(view.model, view.data, "top", np.array([[28.0, 30.0, 0.0]]),
                            cfg.width, cfg.view_height)
        mirrored = render.project(view.model, view.data, "top",
                                  np.array([[28.0, 70.0, 0.0], [72.0, 30.0, 0.0]]),
                                  cfg.width, cfg.view_height)
    colours = palette(5)
    c, r = np.floor(on[0]).astype(int)
    assert closest_colour(image[r, c], colours) == "rover_0"
    for c, r in np.floor(mirrored).astype(int):  # a flipped texture would put it here
        assert closest_colour(image[r, c], colours) == "floor"


@pytest.mark.parametrize("camera", ["top", "oblique"])
def test_trails_drawn_step_by_step_match_a_fresh_drawing(camera):
    # Two rovers drive arcs, a request at step 12; one intensity bin, so that drawing step
    # by step (part uploads) and drawing all at once must give the same picture.
    steps = 30
    k = np.arange(steps)[:, None]
    xy = np.repeat(SPOTS[None], steps, axis=0)
    xy[:, 0] = [30.0, 40.0] + 12 * np.concatenate([np.cos(k / 6), np.sin(k / 6)], axis=1)
    xy[:, 3] = [70.0, 75.0] + np.concatenate([k * 0.7, -k * 0.4], axis=1)
    rec = make_record(xy, 0.0, requests=[12])
    cfg = RenderConfig(camera=camera, trail_bins=1, **SMALL)
    with MissionView(rec, cfg) as stepped, MissionView(rec, cfg) as fresh:
        for t in range(steps):
            late = stepped.render_view(t)
        # The close views upload only the texels a step changed (the top view is drawn
        # on the CPU, no upload).
        assert camera == "top" or stepped._gpu_floor.part_uploads > 0
        once = fresh.render_view(steps - 1)
        np.testing.assert_array_equal(stepped._tex.shape, fresh._tex.shape)
        texel_diff = np.abs(stepped._tex.astype(int) - fresh._tex.astype(int)).max(axis=-1)
    assert np.mean(texel_diff > 40) < 0.002  # joins of segments drawn apart differ a bit
    pixel_diff = np.abs(late.astype(int) - once.astype(int)).max(axis=-1)
    assert np.mean(pixel_diff > 40) < 0.002
    # The trail is there at all: many pixels differ from a frame without it.
    with MissionView(make_record(xy[:1], 0.0), cfg) as bare:
        empty = bare.render_view(0)
    assert np.mean(np.abs(once.astype(int) - empty.astype(int)).max(axis=-1) > 40) > 0.001


def test_poses_between_steps_are_interpolated_the_short_way_round():
    xy = np.stack([SPOTS, SPOTS + [1.0, 0.0]])
    rec = make_record(xy, [[3.0] * 5, [-3.0] * 5])
    # The oblique camera: MuJoCo's scene gets the poses (the top view draws them itself).
    with MissionView(rec, RenderConfig(camera="oblique", **CLOSE)) as view:
        p, h = view.pose(0.5)
        np.testing.assert_allclose(p, SPOTS + [0.5, 0.0])
        # 3.0 to -3.0 passes through pi (0.28 rad), not through 0 (6 rad).
        np.testing.assert_allclose(np.cos(h), -1.0, atol=1e-12)
        view.render_view(0.5)
        yaw = [view.data.body(f"rover_{i}/chassis").xquat for i in range(5)]
        np.testing.assert_allclose(np.abs(np.array(yaw)[:, 3]), 1.0, atol=1e-12)
        p, _ = view.pose(7.0)  # past the end: the last pose
        np.testing.assert_allclose(p, SPOTS + [1.0, 0.0])


# -- what the frame says ---------------------------------------------------------------------

def text_of(view, step: int) -> str:
    return " | ".join(t for t, _ in view._text(step))


def test_text_line_counts_requests_and_shows_the_update():
    steps = 12
    rec = make_record(np.repeat(SPOTS[None], steps, axis=0), 0.0, requests=[5, 9],
                      update_time=6, change_time=4,
                      running_average=np.linspace(0, 1.1, steps)[:, None].repeat(5, 1),
                      p_novice=np.linspace(0.2, 0.8, steps)[:, None].repeat(5, 1))
    with MissionView(rec, RenderConfig(speedup=2.0, flash=1.0, **SMALL)) as view:
        assert text_of(view, 4) == "t 4 s | avg G 0.400 | P(novice) 0.42 | requests 0"
        assert text_of(view, 6) == ("t 6 s | avg G 0.600 | P(novice) 0.53 | requests 1 | "
                                    "update received")
        assert "requests 2" in text_of(view, 11)
        # Alerts stay lit for flash x speedup = 2 mission seconds.
        assert view._alerts(4.5) == []
        assert [a for a, _ in view._alerts(5.0)] == ["ASKING FOR HELP"]
        assert [a for a, _ in view._alerts(6.5)] == ["ASKING FOR HELP", "UPDATE RECEIVED"]
        assert view._alerts(8.0) == []
        # An operator who replanned sends networks: the frame says so.
        view.record = dataclasses.replace(rec, replan_seconds=(1.5,))
        assert text_of(view, 6).endswith("| replanned networks received")
        assert [a for a, _ in view._alerts(6.5)] == ["ASKING FOR HELP",
                                                     "REPLANNED NETWORKS RECEIVED"]
        view.record = rec
        assert [t for t, _ in view._legend(3)] == ["with introspection", "target not seen",
                                                   "x  start"]
        assert [t for t, _ in view._legend(5)] == ["with introspection", "target seen",
                                                   "x  start", "o  asked for help"]
        frame = view.frame(5.0)
        assert frame.shape == (240, 320, 3)
        # The timeline reveals the request (red) only once it has happened.
        tl = view.timeline
        col = tl.x(9)
        rows = slice(tl._top + 1, tl._bottom)
        for t, red in ((8.0, False), (10.0, True)):
            strip = np.zeros((tl.height, tl.width, 3), np.uint8)
            tl.draw(strip, t)
            is_red = (strip[rows, col, 0] > 200) & (strip[rows, col, 1] < 80)
            assert is_red.any() == red


def test_without_introspection_has_no_belief():
    rec = make_record(np.repeat(SPOTS[None], 3, axis=0), 0.0, introspection=False)
    with MissionView(rec, RenderConfig(**SMALL)) as view:
        assert "P(novice) -" in text_of(view, 1)
        assert view.label == "without introspection"


# -- headless GL -----------------------------------------------------------------------------

def run_python(code: str, **env) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**base, **env}, timeout=120, check=False)


RENDER_ONE = """
import numpy as np
from rover_mj.domain import DomainConfig
from rover_mj.physics import build_scene
import mujoco
m = build_scene(DomainConfig().random_world(np.random.default_rng(0)))
d = mujoco.MjData(m); mujoco.mj_forward(m, d)
r = make_renderer(m, 48, 64); r.update_scene(d, camera='top')
print(os.environ['MUJOCO_GL'], float(r.render().mean()) > 0)
"""


def test_mujoco_gl_defaults_to_egl_even_when_mujoco_came_first():
    # mujoco imported with MUJOCO_GL unset picks GLFW, which has no display here.
    code = "import os, mujoco\nfrom rover_mj.render import make_renderer\n" + RENDER_ONE
    proc = run_python(code)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["egl", "True"]


def test_no_gl_context_names_the_missing_debian_packages():
    # An EGL device that does not exist: context creation fails like a missing driver.
    code = "import os\nfrom rover_mj.render import make_renderer\n" + RENDER_ONE
    proc = run_python(code, MUJOCO_GL="egl", MUJOCO_EGL_DEVICE_ID="99")
    assert proc.returncode != 0
    assert "GLUnavailableError" in proc.stderr
    assert "libegl1" in proc.stderr and "libgl1-mesa-dri" in proc.stderr
    msg = render._gl.gl_error_message("osmesa", ImportError("libOSMesa.so: not found"))
    assert "libosmesa6" in msg and "libOSMesa.so" in msg


# -- the scenario script ---------------------------------------------------------------------

def load_script():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "render_missions.py"
    spec = importlib.util.spec_from_file_location("render_missions", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_scenario_script_ranks_teams_that_saw_the_target_and_asked():
    def team(n_near, **events):
        xy = np.repeat(SPOTS[None], 50, axis=0)
        xy[:, :n_near] = [85.0, 86.0]  # within r_POI of the target at (85, 85)
        return make_record(xy, 0.0, **events)

    records = [
        team(5),                                           # 0: never saw the target
        team(5, change_time=10),                           # 1: saw it, never asked
        team(2, change_time=10, requests=[30]),            # 2: asked once, 2 reached
        team(4, change_time=10, requests=[12]),            # 3: asked once, 4 reached
        team(5, change_time=10, requests=[12, 40]),        # 4: asked twice
        team(3, change_time=10, requests=[5]),             # 5: asked before the change
    ]
    assert load_script().rank_teams(records) == [3, 2, 5, 4]


def test_scenario_script_says_how_to_get_policies(tmp_path):
    with pytest.raises(SystemExit, match="rover-mj train --out"):
        load_script().main(["--policies", str(tmp_path / "none"), "--out", str(tmp_path)])
    assert list(tmp_path.iterdir()) == []


def test_bench_render_times_each_view_against_a_bare_renderer(capsys):
    import json

    from rover_mj.cli import main

    # One view here (each costs a few seconds); the default times all three.
    assert main(["bench", "render", "--camera", "chase", "--frames", "10", "--rounds", "1",
                 "--width", "320", "--height", "240", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert sorted(out["views"]) == ["chase"]
    for v in out["views"].values():
        assert v["bare_view_fps"] > 0 and v["pipeline_fps"] > 0
        # The pipeline does what the bare loop does and more: it cannot be much faster.
        assert v["pipeline_fps"] < 1.5 * v["bare_view_fps"]
