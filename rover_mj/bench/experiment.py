"""The physics experiment's wall time against its physics floor, and against the numpy controller.

The floor is the experiment's own physics and nothing else: the seconds spent inside
MuJoCo's step calls (``mj_step``, ``mj_step1``, ``mj_step2``), timed in a run of the same
experiment in this process, divided by the workers (cores) the timed runs had; no backend
can run the experiment faster than that on those cores. The timed runs are the experiment
as ``rover-mj experiment --backend physics`` runs it (its worker processes, their start
included), once with each engine of the waypoint controller, in alternation; the team
tables must be the same (the engines agree to the bit on this project's machines).
"""

from __future__ import annotations

import hashlib
import json
import time


class _TimedMuJoCo:
    """While entered, MuJoCo's step calls in this process add their seconds to ``seconds``."""

    NAMES = ("mj_step", "mj_step1", "mj_step2")

    def __init__(self) -> None:
        self.seconds = 0.0

    def __enter__(self):
        import mujoco

        self._saved = {name: getattr(mujoco, name) for name in self.NAMES}
        clock = time.perf_counter

        def timed(fn):
            def call(*args):
                t0 = clock()
                try:
                    return fn(*args)
                finally:
                    self.seconds += clock() - t0
            return call

        for name, fn in self._saved.items():
            setattr(mujoco, name, timed(fn))
        return self

    def __exit__(self, *exc) -> None:
        import mujoco

        for name, fn in self._saved.items():
            setattr(mujoco, name, fn)


def _digest(result) -> str:
    from rover_mj.mission.experiment import team_table

    text = json.dumps(team_table(result), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def run(*, policies: str, teams: int, duration: int, workers: int | None, rounds: int,
        seed: int) -> dict:
    """Times the experiment of ``teams`` physics teams x ``duration`` s with the policies
    in ``policies`` on ``workers`` processes (default: the cores), ``rounds`` times with
    each controller engine, and its physics floor; prints the table and returns it."""
    from rover_mj.learning import load_policies
    from rover_mj.mission.experiment import experiment_workers, run_experiment
    from rover_mj.mission.mission import MissionConfig

    pops, domain = load_policies(policies)
    workers = experiment_workers(workers, teams)
    config = MissionConfig(duration=duration)

    def experiment(engine: str, n_workers: int, n_teams: int = teams, run_config=config):
        return run_experiment(pops, n_teams=n_teams, backend="physics", seed=seed,
                              config=run_config, domain=domain, workers=n_workers,
                              backend_kwargs={"engine": engine})

    # A few seconds of one team first: the kernels compiled and cached before any timing.
    experiment("compiled", 1, 1, MissionConfig(duration=min(duration, 5)))
    with _TimedMuJoCo() as physics:
        t0 = time.perf_counter()
        alone = experiment("compiled", 1)
        alone_wall = time.perf_counter() - t0
    floor = physics.seconds / workers
    walls: dict[str, list[float]] = {"compiled": [], "numpy": []}
    digests = {_digest(alone)}
    for _ in range(rounds):
        for engine in walls:
            t0 = time.perf_counter()
            result = experiment(engine, workers)
            walls[engine].append(time.perf_counter() - t0)
            digests.add(_digest(result))
    best = {engine: min(times) for engine, times in walls.items()}
    out = {
        "teams": teams, "duration": duration, "workers": workers,
        "physics_seconds": physics.seconds, "floor_s": floor,
        "one_process_s": alone_wall, "one_process_over_physics": alone_wall / physics.seconds,
        "wall_s": walls, "best_s": best,
        "over_floor": {engine: t / floor for engine, t in best.items()},
        "compiled_speedup": best["numpy"] / best["compiled"],
        "same_team_table": len(digests) == 1,
    }
    print(f"the physics experiment, {teams} teams x {duration} s, {workers} workers, "
          f"best of {rounds}:")
    print(f"  physics floor: {physics.seconds:.1f} s of MuJoCo calls / {workers} = "
          f"{floor:.1f} s (one process: {alone_wall:.1f} s, "
          f"{out['one_process_over_physics']:.2f}x its physics)")
    for engine, t in best.items():
        print(f"  controller {engine:8s}: {t:6.1f} s   {t / floor:.2f}x the floor   "
              f"(runs: {', '.join(f'{x:.1f}' for x in walls[engine])})")
    print(f"  compiled controller {out['compiled_speedup']:.2f}x the numpy one; team tables "
          f"{'the same' if out['same_team_table'] else 'DIFFER'}")
    return out
