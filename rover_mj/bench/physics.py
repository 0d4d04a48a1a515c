"""The physics backend: one policy step against a bare mj_step loop, real-time factor, tracking;
the batched backend at several team counts against PhysicsRovers and the bare mj_step floor.

The floor of B teams (:func:`floor_call`) is the backend's own physics without anything
else: each team's recorded ctrl replayed through ``mj_step``, team after team on one core
(bit for bit the backend's states); on C cores the best a backend can do is that time / C,
against which the batched backend's time is given.
"""

from __future__ import annotations

N_ACTIONS = 8  # a bank of random commands, cycled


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


def _interleaved(fns: dict, *, seconds: float, rounds: int = 7,
                 cpu: dict | None = None) -> dict[str, float]:
    """Returns the best seconds per call of each function, timed in alternating rounds of
    about ``seconds / rounds`` each, so that a burst of load on a shared machine hits all
    of them alike rather than whichever happened to run then. ``cpu``, if given, gets
    each function's best CPU seconds per call (the process's, all its threads), which
    other programs' load does not inflate."""
    import time

    best = dict.fromkeys(fns, float("inf"))
    best_cpu = dict.fromkeys(fns, float("inf"))
    for fn in fns.values():
        fn()  # warm up
    for _ in range(rounds):
        for name, fn in fns.items():
            n, t0, c0 = 0, time.perf_counter(), time.process_time()
            while True:
                fn()
                n += 1
                elapsed = time.perf_counter() - t0
                if elapsed >= seconds / rounds / len(fns) and n >= 2:
                    break
            best[name] = min(best[name], elapsed / n)
            best_cpu[name] = min(best_cpu[name], (time.process_time() - c0) / n)
    if cpu is not None:
        cpu.update(best_cpu)
    return best


def floor_call(worlds, commands, **options):
    """Returns ``(call, same)``: a call that steps B teams in ``worlds`` by one policy step
    of bare physics, and whether that physics is the batched backend's bit for bit.

    A BatchedPhysicsRovers (``options``) is stepped by ``commands[0]`` (under way), then
    by ``commands[1]`` with its controller's ctrl recorded; the call replays from the
    state between the two, team after team on one core, each tick's recorded ctrl
    through ``mj_step`` of that tick's substeps: the backend's physics without its
    controller, its Python or its batch.
    """
    import mujoco
    import numpy as np

    from rover_mj.physics import BatchedPhysicsRovers

    backend = BatchedPhysicsRovers(threads=1, **options)  # one thread: the log in order
    backend.reset(worlds)
    backend.step(commands[0])
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    models, datas = backend.models, backend.datas
    states = []
    for m, d in zip(models, datas, strict=True):
        states.append(np.empty(mujoco.mj_stateSize(m, spec)))
        mujoco.mj_getState(m, d, states[-1], spec)
    controller = backend.controller
    backend.controller = recorder = _Recording(controller)
    backend.step(commands[1])
    backend.controller = controller
    if not np.array_equal(backend.leaders, np.arange(len(models))):
        raise ValueError("the floor's worlds must differ from one another")
    # The log holds each group of teams' ticks in turn: (ticks, group, R, 2) side by side.
    ticks, log = backend.ticks, recorder.log
    recorded = np.concatenate([np.stack(log[i: i + ticks]) for i in range(0, len(log), ticks)],
                              axis=1).reshape(ticks, len(models), -1)
    scratch = [mujoco.MjData(m) for m in models]
    substeps = backend.substeps

    def call() -> None:
        for b, (m, d, state) in enumerate(zip(models, scratch, states, strict=True)):
            mujoco.mj_setState(m, d, state, spec)
            for ctrl in recorded[:, b]:
                d.ctrl[:] = ctrl
                mujoco.mj_step(m, d, substeps)

    call()
    same = all(np.array_equal(d.qpos, e.qpos) for d, e in zip(scratch, backend.datas,
                                                             strict=True))
    return call, same


def batch_table(teams: list[int], *, rovers: int, seed: int, seconds: float,
                options: dict) -> tuple[list[str], dict]:
    """Times BatchedPhysicsRovers against PhysicsRovers (its teams one after the other) and
    the bare floor at each team count (interleaved rounds); returns the printed rows and
    the figures by team count."""
    import numpy as np

    from rover_mj.domain import random_world
    from rover_mj.physics import BatchedPhysicsRovers, PhysicsRovers, default_threads

    cores = default_threads()
    rng = np.random.default_rng(seed)
    rows, out = [], {}
    for n in teams:
        worlds = [random_world(rng, n_rovers=rovers) for _ in range(n)]
        commands = rng.uniform(-1.0, 1.0, size=(N_ACTIONS, n, rovers, 2))
        calls = {}
        for name, backend in (("batched", BatchedPhysicsRovers(**options)),
                              ("batched_1", BatchedPhysicsRovers(threads=1, **options)),
                              ("alone", PhysicsRovers(**options))):
            backend.reset(worlds)
            backend.step(commands[0])  # under way
            calls[name] = _cycling(backend.step, commands)
        calls["floor"], same = floor_call(worlds, commands, **options)
        cpu: dict[str, float] = {}
        best = _interleaved(calls, seconds=seconds, rounds=3, cpu=cpu)
        rate = {k: n / t for k, t in best.items()}
        out[n] = {
            "batched_team_steps_per_s": rate["batched"],
            "batched_1_thread_team_steps_per_s": rate["batched_1"],
            "alone_team_steps_per_s": rate["alone"],
            "floor_team_steps_per_s": rate["floor"],
            "cores": cores,
            "floor_is_bit_identical": same,
            "batched_over_alone": rate["batched"] / rate["alone"],
            "time_over_floor_cores": best["batched"] / (best["floor"] / cores),
            "cpu_team_steps_per_s": {k: n / t for k, t in cpu.items()},
        }
        rows.append(f"  {n:5d} teams  {rate['batched']:8,.0f} {rate['batched_1']:8,.0f} "
                    f"{rate['alone']:8,.0f} {rate['floor']:8,.0f}  "
                    f"{rate['batched'] / rate['alone']:5.2f}x  "
                    f"{out[n]['time_over_floor_cores']:5.2f}x     "
                    + " ".join(f"{n / cpu[k]:6,.0f}" for k in calls))
    head = (f"  {'':11s}  {'batched':>8s} {'1 thread':>8s} {'alone':>8s} {'floor':>8s}  "
            f"{'b/alone':>6s} {f'b/floor{cores}':>7s}   per CPU-second: batched, 1 thread, "
            "alone, floor")
    return [head, *rows], out


def _cycling(step, commands):
    k = [0]

    def call():
        k[0] = (k[0] + 1) % len(commands)
        step(commands[k[0]])
    return call


def run(*, rovers: int, seed: int, timestep: float, control_rate: float,
        min_seconds: float, tracking_steps: int, teams: list[int]) -> dict:
    import mujoco
    import numpy as np

    from rover_mj.bench import time_per_call
    from rover_mj.domain import KinematicRovers, random_world
    from rover_mj.physics import HAVE_BATCH, PhysicsRovers, default_threads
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

    # The same policy step with the numpy reference controller (same physics, same bits
    # on this project's machines), for the compiled controller's gain.
    numpy_backend = PhysicsRovers(**options, engine="numpy")
    numpy_backend.reset(world)
    m_np, d_np = numpy_backend.model, numpy_backend.data

    def policy_step_numpy() -> None:
        mujoco.mj_setState(m_np, d_np, state, spec)
        numpy_backend.step(command)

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
    policy_step_numpy()
    same_numpy = bool(np.array_equal(d_np.qpos, after_policy))
    best = _interleaved({"policy": policy_step, "numpy": policy_step_numpy,
                         "replay": bare_replay, "held": bare_held}, seconds=min_seconds)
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
        "policy_step_numpy_controller_ms": best["numpy"] * 1e3,
        "compiled_controller_speedup": best["numpy"] / t_policy,
        "numpy_controller_is_bit_identical": same_numpy,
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
    print(f"  numpy controller   {best['numpy'] * 1e3:8.3f} ms   the compiled one "
          f"{best['numpy'] / t_policy:.2f}x as fast, "
          f"{'the same' if same_numpy else 'not the same'} physics to the bit")
    print(f"  bare mj_step replay {t_replay * 1e3:7.3f} ms   overhead "
          f"{t_policy / t_replay - 1:+.1%}   (held ctrl, one call: {t_held * 1e3:.3f} ms, "
          f"{t_policy / t_held - 1:+.1%})")
    print(f"  tracking over {tracking_steps} random steps: mean {err.mean():.3f} m, "
          f"p95 {np.quantile(err, 0.95):.3f} m; by turn "
          + ", ".join(f"{k.split('turn_')[1]} deg {v:.3f}" for k, v in by_turn.items()
                      if v is not None))
    print(f"  twin gap after {tracking_steps} open-loop steps: "
          f"{gaps['gap'][-1].mean():.3f} m mean")
    if teams and not HAVE_BATCH:
        print(f"  (no batched timing: mujoco.batch came with MuJoCo 3.17, this is "
              f"{mujoco.__version__})")
    elif teams:
        rows, result["batched"] = batch_table(teams, rovers=rovers, seed=seed,
                                              seconds=min_seconds, options=options)
        print(f"  team-steps/s (1 s policy steps, wall clock), BatchedPhysicsRovers on "
              f"{default_threads()} threads and on 1, PhysicsRovers (alone: the teams one "
              f"after the other), the bare mj_step floor on 1 core; the batch's time over "
              f"the floor's on {default_threads()} cores; same run:")
        print("\n".join(rows))
    return result
