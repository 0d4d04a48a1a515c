"""The physics backend: one policy step against a bare mj_step loop, real-time factor, tracking."""

from __future__ import annotations


class _Recording:
    """Wraps a WaypointController and keeps a copy of every command it gives."""

    def __init__(self, inner) -> None:
        self.inner, self.log = inner, []

    def waypoints(self, *args, **kwargs):
        return self.inner.waypoints(*args, **kwargs)

    def command(self, *args, **kwargs):
        out = self.inner.command(*args, **kwargs)
        self.log.append(out.copy())
        return out


def _interleaved(fns: dict, *, seconds: float, rounds: int = 7) -> dict[str, float]:
    """Returns the best seconds per call of each function, timed in alternating rounds of
    about ``seconds / rounds`` each, so that a burst of load on a shared machine hits all
    of them alike rather than whichever happened to run then."""
    import time

    best = dict.fromkeys(fns, float("inf"))
    for fn in fns.values():
        fn()  # warm up
    for _ in range(rounds):
        for name, fn in fns.items():
            n, t0 = 0, time.perf_counter()
            while True:
                fn()
                n += 1
                elapsed = time.perf_counter() - t0
                if elapsed >= seconds / rounds / len(fns) and n >= 2:
                    break
            best[name] = min(best[name], elapsed / n)
    return best


def run(*, rovers: int, seed: int, timestep: float, control_rate: float,
        min_seconds: float, tracking_steps: int) -> dict:
    import mujoco
    import numpy as np

    from rover_mj.bench import time_per_call
    from rover_mj.domain import KinematicRovers, random_world
    from rover_mj.physics import PhysicsRovers
    from rover_mj.physics.twin import compare_backends

    if rovers < 1:
        raise ValueError(f"--rovers must be >= 1, got {rovers}")
    if tracking_steps < 1:
        raise ValueError(f"--tracking-steps must be >= 1, got {tracking_steps}")
    rng = np.random.default_rng(seed)
    world = random_world(rng, n_rovers=rovers)
    options = dict(timestep=timestep, control_rate=control_rate)
    backend = PhysicsRovers(**options)
    backend.reset(world)
    commands = rng.uniform(-1.0, 1.0, size=(5, 1, rovers, 2))
    for a in commands[:-1]:  # under way, not at rest
        backend.step(a)
    command = commands[-1]
    m, d = backend.model, backend.data
    substeps, ticks = backend.substeps, backend.ticks
    n = substeps * ticks

    # Every timed call restores the same start state, then runs one policy step's physics:
    # the backend; a bare mj_step loop replaying, ctrl for ctrl, what the backend's
    # controller wrote at each tick (recorded once), which is the same physics, so the
    # ratio is the cost of control; one mj_step call of all substeps with ctrl held.
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    controller = backend.controller
    backend.controller = recorder = _Recording(controller)
    backend.step(command)
    backend.controller = controller
    recorded = np.array(recorder.log).reshape(ticks, m.nu)
    after_policy = d.qpos.copy()
    replay_data, held_data = mujoco.MjData(m), mujoco.MjData(m)

    def policy_step() -> None:
        mujoco.mj_setState(m, d, state, spec)
        backend.step(command)

    def bare_replay() -> None:
        mujoco.mj_setState(m, replay_data, state, spec)
        for k in range(ticks):
            replay_data.ctrl[:] = recorded[k]
            mujoco.mj_step(m, replay_data, substeps)

    def bare_held() -> None:
        mujoco.mj_setState(m, held_data, state, spec)
        held_data.ctrl[:] = recorded[0]
        mujoco.mj_step(m, held_data, n)

    bare_replay()
    same_physics = bool(np.array_equal(replay_data.qpos, after_policy))
    best = _interleaved({"policy": policy_step, "replay": bare_replay, "held": bare_held},
                        seconds=min_seconds)
    t_policy, t_replay, t_held = best["policy"], best["replay"], best["held"]
    twin = KinematicRovers()
    twin.reset(world)
    t_twin = time_per_call(lambda: twin.step(command), min_seconds=0.2)

    gaps = compare_backends(world, rng.uniform(-1, 1, (tracking_steps, 1, rovers, 2)),
                            PhysicsRovers(**options))
    err, turn = gaps["step_error"].ravel(), gaps["turn"].ravel()
    by_turn = {}
    for lo, hi in ((0, 45), (45, 90), (90, 135), (135, 180)):
        sel = (turn >= np.radians(lo)) & (turn <= np.radians(hi) + 1e-12)
        by_turn[f"step_error_turn_{lo}_{hi}"] = float(err[sel].mean()) if sel.any() else None

    result = {
        "rovers": rovers,
        "timestep_s": backend.timestep,
        "control_rate_hz": backend.control_rate,
        "substeps_per_policy_step": n,
        "policy_step_ms": t_policy * 1e3,
        "bare_replay_ms": t_replay * 1e3,
        "bare_held_ms": t_held * 1e3,
        "replay_is_bit_identical": same_physics,
        "overhead_vs_replay": t_policy / t_replay - 1.0,
        "overhead_vs_held": t_policy / t_held - 1.0,
        "mj_step_us": t_replay / n * 1e6,
        "real_time_factor": 1.0 / t_policy,
        "mission_1000s_s": 1000.0 * t_policy,
        "physics_over_kinematic": t_policy / t_twin,
        "step_error_mean_m": float(err.mean()),
        "step_error_p95_m": float(np.quantile(err, 0.95)),
        "heading_error_median_deg": float(np.degrees(np.median(gaps["heading_error"]))),
        "twin_gap_final_mean_m": float(gaps["gap"][-1].mean()),
        **by_turn,
    }
    print(f"physics bench, {rovers} rovers, timestep {backend.timestep} s, "
          f"control {backend.control_rate} Hz ({n} substeps a policy step)")
    print(f"  policy step        {t_policy * 1e3:8.3f} ms   real-time factor "
          f"{1.0 / t_policy:7.1f}   1000 s mission {1000 * t_policy:6.2f} s")
    print(f"  bare mj_step replay {t_replay * 1e3:7.3f} ms   overhead "
          f"{t_policy / t_replay - 1:+.1%}   (held ctrl, one call: {t_held * 1e3:.3f} ms, "
          f"{t_policy / t_held - 1:+.1%})")
    print(f"  tracking over {tracking_steps} random steps: mean {err.mean():.3f} m, "
          f"p95 {np.quantile(err, 0.95):.3f} m; by turn "
          + ", ".join(f"{k.split('turn_')[1]} deg {v:.3f}" for k, v in by_turn.items()
                      if v is not None))
    print(f"  twin gap after {tracking_steps} open-loop steps: "
          f"{gaps['gap'][-1].mean():.3f} m mean")
    return result
