"""Env-steps per second of the Gymnasium env and its vector env, against the bare backend step.

Each env is timed next to the backend it runs on, stepped bare with the same batch
(interleaved, best of two each), so the ratio env time / backend time is the envs' own
overhead whatever the machine's load:
the quadrant state, G, G-hat, D and their bookkeeping, info, and Gymnasium's wrappers
(``gym.make`` adds TimeLimit, OrderEnforcing and the passive checker). Episodes are 100
steps; the single env resets at truncation and the vector env autoresets, both timed.
The vector env is timed twice more, without and with ``agent_rewards=True`` (each rover's
difference reward in ``info["agent_reward"]``), interleaved, for the cost of those rewards.

The vector env runs on both engines (``engine="compiled"``, the default, and ``"numpy"``),
each next to its own bare backend. The physics vector env (BatchedPhysicsRovers) is timed
at ``--physics-num-envs`` against the single physics env's rate and the bare mj_step floor
of its teams (the batch's physics replayed on one core, over the cores for the best a
backend can do). With ``--vmas`` (needs the ``vmas`` package), VMAS's
5-agent ``discovery`` scenario on the CPU with as many envs and one torch thread is timed
in the same run, for scale.
"""

from __future__ import annotations

import numpy as np

N_ACTIONS = 32  # a bank of random actions, cycled, so that sampling is not timed


def _cycler(step, actions: np.ndarray):
    """Returns a zero-argument call that steps with the next action of the bank."""
    k = [0]

    def call():
        k[0] = (k[0] + 1) % len(actions)
        return step(actions[k[0]])
    return call


def _single_env_call(env, actions):
    def step(a):
        if env.step(a)[3]:
            env.reset()
    return _cycler(step, actions)


def run(*, seconds: float, num_envs: list[int], no_physics: bool, vmas: bool,
        seed: int, physics_num_envs: list[int]) -> dict:
    import gymnasium as gym

    from rover_mj.bench import time_per_call
    from rover_mj.domain import DomainConfig
    from rover_mj.envs.core import EnvConfig, make_backend
    from rover_mj.envs.rover_exploration import ENV_ID

    if seconds <= 0:
        raise ValueError(f"--seconds must be > 0, got {seconds}")
    if any(n < 1 for n in num_envs):
        raise ValueError(f"--num-envs must all be >= 1, got {num_envs}")
    domain = DomainConfig()
    rng = np.random.default_rng(seed)

    def bare(backend_name: str, n: int, engine: str = "compiled"):
        backend = make_backend(EnvConfig(domain=domain, backend=backend_name, engine=engine))
        backend.reset([domain.random_world(rng) for _ in range(n)])
        acts = rng.uniform(-1, 1, size=(N_ACTIONS, n, domain.n_rovers, 2))
        return _cycler(backend.step, acts)

    def pair(env_call, bare_call) -> tuple[float, float]:
        # Interleaved, best of two each: a burst of load on the shared cores hits both.
        times = [time_per_call(call, min_seconds=seconds / 2)
                 for call in (env_call, bare_call, env_call, bare_call)]
        return min(times[0::2]), min(times[1::2])

    rows, out = [], {}

    def report(name: str, key: str, n: int, t_env: float, t_bare: float) -> None:
        rate = n / t_env
        rows.append(f"  {name:36s} {rate:12,.0f} env-steps/s  {t_env / t_bare:6.2f}x the bare "
                    f"backend step's time ({n / t_bare:,.0f}/s)")
        out[key] = {"env_steps_per_s": rate, "backend_steps_per_s": n / t_bare,
                     "time_ratio_to_backend": t_env / t_bare}

    backends = ["kinematic"] + ([] if no_physics else ["physics"])
    for backend in backends:
        env = gym.make(ENV_ID, backend=backend)
        env.reset(seed=seed)
        acts = rng.uniform(-1, 1, size=(N_ACTIONS, domain.n_rovers, 2)).astype(np.float32)
        report(f"gym env, {backend}", f"gym_{backend}", 1,
               *pair(_single_env_call(env, acts), bare(backend, 1)))
        env.close()
    agent_rows = []
    for n in num_envs:
        for engine in ("compiled", "numpy"):
            venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                                engine=engine)
            venv.reset(seed=seed)
            acts = rng.uniform(-1, 1, size=(N_ACTIONS, n, domain.n_rovers, 2)).astype(np.float32)
            key = f"vector_{n}" + ("" if engine == "compiled" else "_numpy")
            report(f"vector env, num_envs={n}, {engine}", key, n,
                   *pair(_cycler(venv.step, acts), bare("kinematic", n, engine)))
            venv.close()
        out[f"vector_{n}"]["compiled_vs_numpy"] = (out[f"vector_{n}"]["env_steps_per_s"]
                                                   / out[f"vector_{n}_numpy"]["env_steps_per_s"])
        if vmas:
            t_vmas = _vmas_step_time(n, domain.n_rovers, seconds, seed)
            rate = n / t_vmas
            out[f"vmas_{n}"] = {"env_steps_per_s": rate}
            out[f"vector_{n}"]["vs_vmas"] = out[f"vector_{n}"]["env_steps_per_s"] / rate
            rows.append(f"  {f'VMAS discovery, num_envs={n}':36s} {rate:12,.0f} env-steps/s  "
                        f"(the compiled vector env is "
                        f"{out[f'vector_{n}']['vs_vmas']:.1f}x this)")
        for reward in ("global", "stepwise"):
            venvs = [gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                                  reward=reward, agent_rewards=agent) for agent in (False, True)]
            for v in venvs:
                v.reset(seed=seed)
            t_agent, t_team = pair(_cycler(venvs[1].step, acts), _cycler(venvs[0].step, acts))
            agent_rows.append(f"  {f'num_envs={n}, reward={reward}':28s} {n / t_agent:12,.0f} "
                              f"env-steps/s with agent_rewards, {n / t_team:,.0f} without: "
                              f"{t_agent / t_team:.2f}x the time")
            out[f"vector_{n}_{reward}_agent_rewards"] = {
                "env_steps_per_s": n / t_agent, "without_env_steps_per_s": n / t_team,
                "time_ratio_to_without": t_agent / t_team}
            for v in venvs:
                v.close()
    physics_rows = [] if no_physics else _physics_vector(
        out, physics_num_envs, seconds=seconds, rng=rng, seed=seed, pair=pair)
    print(f"envs, {domain.n_rovers} rovers x {domain.n_pois} POIs, 100-step episodes:")
    print("\n".join(rows))
    for n in num_envs:
        print(f"  vector env, num_envs={n}: compiled engine "
              f"{out[f'vector_{n}']['compiled_vs_numpy']:.2f}x the numpy engine's env-steps/s")
    print("per-agent rewards (difference evaluations) in the vector env, same run:")
    print("\n".join(agent_rows))
    if physics_rows:
        print(f"the physics vector env ({out.get('physics_cores', 1)} threads) against the "
              "single physics env and the bare mj_step floor, same run:")
        print("\n".join(physics_rows))
    return out


def _physics_vector(out: dict, sizes: list[int], *, seconds: float, rng, seed: int,
                    pair) -> list[str]:
    """Times the physics vector env at each of ``sizes`` against the bare floor of its
    teams (rover_mj.bench.physics.floor_call) and the single physics env's rate (``out``'s
    ``gym_physics``); adds the figures to ``out``, returns the printed rows."""
    import gymnasium as gym

    from rover_mj.bench.physics import floor_call
    from rover_mj.envs.rover_exploration import ENV_ID
    from rover_mj.physics import HAVE_BATCH, default_threads

    if not HAVE_BATCH:
        return ["  (not timed: mujoco.batch came with MuJoCo 3.17)"] if sizes else []
    cores = out["physics_cores"] = default_threads()
    single = out["gym_physics"]["env_steps_per_s"]
    rows = []
    for n in sizes:
        venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                            backend="physics")
        venv.reset(seed=seed)
        acts = rng.uniform(-1, 1, size=(N_ACTIONS, n, 5, 2)).astype(np.float32)
        floor, _ = floor_call(venv.unwrapped.episodes.worlds, acts)
        t_env, t_floor = pair(_cycler(venv.step, acts), floor)
        venv.close()
        rate = n / t_env
        out[f"physics_vector_{n}"] = row = {
            "env_steps_per_s": rate, "over_single_env": rate / single,
            "floor_env_steps_per_s": n / t_floor,
            "time_over_floor_cores": t_env / (t_floor / cores)}
        rows.append(f"  num_envs={n:<4d} {rate:8,.0f} env-steps/s  {rate / single:5.2f}x the "
                    f"single env's  floor {n / t_floor:6,.0f}/s on 1 core: "
                    f"{row['time_over_floor_cores']:4.2f}x the {cores}-core floor's time")
    return rows


def _vmas_step_time(n: int, n_agents: int, seconds: float, seed: int) -> float:
    """Returns seconds per step of VMAS's discovery scenario, n envs, on the CPU, one torch
    thread, random actions (best of two rounds)."""
    try:
        import vmas
    except ImportError as exc:
        raise ValueError("--vmas needs the vmas package (pip install vmas)") from exc
    import torch

    from rover_mj.bench import time_per_call
    from rover_mj.learning import torch_threads

    with torch_threads(1):
        env = vmas.make_env("discovery", num_envs=n, device="cpu", continuous_actions=True,
                            seed=seed, n_agents=n_agents)
        env.reset()
        gen = torch.Generator().manual_seed(seed)
        bank = [[torch.rand(n, 2, generator=gen) * 2 - 1 for _ in range(n_agents)]
                for _ in range(N_ACTIONS)]
        k = [0]

        def step():
            k[0] = (k[0] + 1) % N_ACTIONS
            env.step(bank[k[0]])
        return min(time_per_call(step, min_seconds=seconds / 2) for _ in range(2))
