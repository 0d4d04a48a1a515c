"""The waypoint controller's law, case by case against hand-worked values."""

from __future__ import annotations

import numpy as np
import pytest

from rover_mj.physics import ControllerConfig, WaypointController

CFG = ControllerConfig()


def cmd(goal, xy=(0.0, 0.0), heading=0.0, velocity=(0.0, 0.0), yaw_rate=0.0, config=CFG):
    ctl = WaypointController(config)
    out = ctl.command(np.array([xy], float), np.array([heading], float),
                      np.array([velocity], float), np.array([yaw_rate], float),
                      np.array([goal], float))
    return out[0]


def profile(x, gain, decel, limit):
    """min(gain x, sqrt(2 decel x), limit), the law's speed profile, by hand."""
    return min(gain * x, np.sqrt(2 * decel * x), limit)


def test_waypoints_rotate_the_body_frame_displacement_and_clamp_into_the_arena():
    ctl = WaypointController()
    xy = np.array([[10.0, 10.0], [10.0, 10.0], [0.5, 50.0]])
    heading = np.array([0.0, np.pi / 2, np.pi])
    a = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    g = ctl.waypoints(xy, heading, a, 100.0)
    assert g[0] == pytest.approx([11.0, 10.0])
    assert g[1] == pytest.approx([10.0, 11.0])  # facing +y, forward is +y
    assert g[2] == pytest.approx([CFG.margin, 50.0])  # would be -0.5: clamped
    left = ctl.waypoints(np.array([[5.0, 5.0]]), np.array([np.pi / 2]),
                         np.array([[0.0, 1.0]]), 100.0)
    assert left[0] == pytest.approx([4.0, 5.0])  # body +y while facing +y is world -x


def test_far_goal_straight_ahead_gives_full_speed_and_no_turn():
    v, w = cmd((10.0, 0.0))
    assert v == pytest.approx(CFG.max_speed)
    assert w == pytest.approx(0.0)


def test_speed_follows_the_braking_profile_near_the_goal():
    for rho in (0.15, 0.3, 0.6):
        v, w = cmd((rho, 0.0))
        assert v == pytest.approx(profile(rho, CFG.k_distance, CFG.accel, CFG.max_speed))
        assert w == 0.0


def test_goal_behind_turns_in_place_with_the_turn_profile():
    v, w = cmd((-5.0, 0.01))  # just left of straight behind: alpha ~ +pi
    alpha = np.pi - np.arctan2(0.01, 5.0)
    assert v == pytest.approx(0.0, abs=1e-12)
    assert w == pytest.approx(profile(alpha, CFG.k_heading, CFG.angular_accel,
                                      CFG.max_turn_rate))
    _, w_right = cmd((-5.0, -0.01))
    assert w_right == pytest.approx(-w)


def test_goal_to_the_side_turns_towards_it_and_slows_by_cos_cubed():
    alpha = np.radians(30)
    goal = 3.0 * np.array([np.cos(alpha), np.sin(alpha)])
    v, w = cmd(goal)
    assert v == pytest.approx(CFG.max_speed * np.cos(alpha) ** CFG.cos_power)
    assert w == pytest.approx(profile(alpha, CFG.k_heading, CFG.angular_accel,
                                      CFG.max_turn_rate))
    assert w > 0  # counter-clockwise towards a goal on the left


def test_inside_near_radius_it_backs_up_without_turning():
    v, w = cmd((-0.05, 0.0))  # overshot by 5 cm
    assert w == 0.0
    assert v == pytest.approx(-profile(0.05, CFG.k_distance, CFG.accel, CFG.max_speed))
    v0, w0 = cmd((0.0, 0.0))
    assert (v0, w0) == (0.0, 0.0)


def test_heading_is_relative_to_the_rover():
    # Rover at (2, 2) facing +y, goal 5 m further along +y: straight ahead.
    v, w = cmd((2.0, 7.0), xy=(2.0, 2.0), heading=np.pi / 2)
    assert v == pytest.approx(CFG.max_speed)
    assert w == pytest.approx(0.0, abs=1e-9)
    # The same geometry at heading -pi / 2 + 2 pi wraps to the same command.
    v2, w2 = cmd((2.0, -3.0), xy=(2.0, 2.0), heading=-np.pi / 2 + 2 * np.pi)
    assert (v2, w2) == pytest.approx((v, w), abs=1e-9)


def test_lookahead_extrapolates_the_pose_by_the_current_velocity():
    cfg = ControllerConfig(lookahead=0.1)
    # Moving at 2 m/s towards a goal 0.5 m ahead: the law sees 0.5 - 0.2 = 0.3 m left.
    v, _ = cmd((0.5, 0.0), velocity=(2.0, 0.0), config=cfg)
    assert v == pytest.approx(profile(0.3, cfg.k_distance, cfg.accel, cfg.max_speed))
    # Turning at 3 rad/s towards a goal at 0.5 rad: it sees 0.5 - 0.3 = 0.2 rad left.
    goal = 5.0 * np.array([np.cos(0.5), np.sin(0.5)])
    _, w = cmd(goal, yaw_rate=3.0, config=cfg)
    assert w == pytest.approx(profile(0.2, cfg.k_heading, cfg.angular_accel,
                                      cfg.max_turn_rate))


def test_command_is_vectorised_and_writes_in_place():
    ctl = WaypointController()
    rng = np.random.default_rng(0)
    n = 7
    xy, goal = rng.uniform(0, 10, (n, 2)), rng.uniform(0, 10, (n, 2))
    heading, vel, yaw = rng.uniform(-3, 3, n), rng.uniform(-1, 1, (n, 2)), rng.uniform(-2, 2, n)
    out = np.full((n, 2), np.nan)
    res = ctl.command(xy, heading, vel, yaw, goal, out=out)
    assert res is out
    for i in range(n):
        single = cmd(goal[i], xy[i], heading[i], vel[i], yaw[i])
        assert out[i] == pytest.approx(single, abs=1e-12)
    assert np.all(np.abs(out[:, 0]) <= CFG.max_speed)
    assert np.all(np.abs(out[:, 1]) <= CFG.max_turn_rate)


@pytest.mark.parametrize("field", ["max_speed", "k_heading", "accel", "lookahead", "margin"])
def test_config_rejects_non_positive_values_naming_the_field(field):
    with pytest.raises(ValueError, match=field):
        ControllerConfig(**{field: 0.0})
    with pytest.raises(ValueError, match=field):
        ControllerConfig(**{field: float("nan")})


def test_config_rejects_even_cos_power():
    with pytest.raises(ValueError, match="cos_power"):
        ControllerConfig(cos_power=2)


def elementwise_functions_agree(rng) -> bool:
    """Whether the compiled stages' cos, sin and hypot are numpy's to the bit here (the
    C library's on this project's machines), read through the stages themselves."""
    from rover_mj.physics import kernels

    n = 4096
    alpha, goal = rng.uniform(-7, 7, n), rng.uniform(-50, 50, (n, 2))
    s, c = np.empty((len(kernels.ROWS), n)), np.zeros(len(kernels.CONSTANTS))
    s[kernels.ROWS.index("alpha")] = alpha
    kernels.bearing_stage(np.zeros(n), np.zeros(n), c, s)
    cos, sin = s[kernels.ROWS.index("cos")].copy(), s[kernels.ROWS.index("gate")].copy()
    kernels.error_stage(np.zeros((n, 2)), goal, np.zeros((n, 2)), c, s)
    rho = s[kernels.ROWS.index("rho")]
    return (np.array_equal(cos, np.cos(alpha)) and np.array_equal(sin, np.sin(alpha))
            and np.array_equal(rho, np.hypot(goal[:, 0], goal[:, 1])))


def random_states(rng, shape):
    """Poses, velocities and goals at every distance the law tells apart (inside
    near_radius, on the braking profiles, at the speed limits), headings past +-pi."""
    xy = rng.uniform(0, 100, (*shape, 2))
    scale = rng.choice([0.02, 0.3, 3.0, 30.0], size=(*shape, 1))
    goal = xy + rng.normal(size=(*shape, 2)) * scale
    return (xy, rng.uniform(-4, 4, shape), rng.normal(size=(*shape, 2)),
            rng.normal(size=shape) * 3, goal)


@pytest.mark.parametrize("shape", [(5,), (3, 5), (1, 1)])
def test_the_compiled_engine_gives_the_numpy_references_commands(shape):
    rng = np.random.default_rng(7)
    exact = elementwise_functions_agree(rng)
    compiled, reference = WaypointController(), WaypointController(engine="numpy")
    assert compiled.engine == "compiled"
    far = near = 0
    for _ in range(300):
        xy, heading, vel, yaw, goal = random_states(rng, shape)
        ours = compiled.command(xy, heading, vel, yaw, goal)
        ref = reference.command(xy, heading, vel, yaw, goal)
        if exact:
            assert np.array_equal(ours, ref)
        else:  # another machine's numpy: the same law, rounded elsewhere
            np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12)
        rho = np.hypot(*np.moveaxis(goal - xy - 0.1 * vel, -1, 0))
        far, near = far + (rho >= CFG.near_radius).sum(), near + (rho < CFG.near_radius).sum()
    assert min(far, near) >= 20  # both branches of the law were compared


def test_the_compiled_engine_writes_views_and_strided_outputs_as_the_reference():
    # The backend's arrays: views into MjData with strides (every third body's xpos, every
    # sixth qvel), and B teams' ctrl seen as (B, R, 2), contiguous or not.
    rng = np.random.default_rng(8)
    exact = elementwise_functions_agree(rng)
    xy, heading, vel, yaw, goal = random_states(rng, (5,))
    bodies, qvel = np.zeros((16, 3)), np.zeros((5, 6))
    bodies[1::3, :2], qvel[:, :2], qvel[:, 5] = xy, vel, yaw
    views = (bodies[1::3, :2], heading, qvel[:, :2], qvel[:, 5], goal)
    ref = WaypointController(engine="numpy").command(xy, heading, vel, yaw, goal)
    out = np.full((5, 2), np.nan)
    assert WaypointController().command(*views, out=out) is out
    strided = np.full((2, 5, 4), np.nan)  # (B, R, 2) views with a stride of 4 floats
    both = [np.stack([v, v]) for v in (xy, heading, vel, yaw, goal)]
    WaypointController().command(*both, out=strided[..., :2])
    for got in (out, strided[0, :, :2], strided[1, :, :2]):
        if exact:
            assert np.array_equal(got, ref)
        else:
            np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
    assert np.isnan(strided[..., 2:]).all()  # nothing written beside the view


def test_an_unknown_engine_is_refused_naming_it():
    with pytest.raises(ValueError, match="engine.*'fast'"):
        WaypointController(engine="fast")
