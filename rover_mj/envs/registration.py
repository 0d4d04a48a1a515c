"""Registers ``rover_mj/RoverExploration-v0`` with Gymnasium; imports nothing heavy."""

from __future__ import annotations

ENV_ID = "rover_mj/RoverExploration-v0"
INTROSPECTION_ENV_ID = "rover_mj/RoverExplorationIntrospection-v0"


def register_envs() -> None:
    """Registers the envs once, by entry-point strings, so nothing of them is imported yet.

    ``ENV_ID`` is the env (with its native vector env for ``gym.make_vec``),
    ``INTROSPECTION_ENV_ID`` the same wrapped in ``IntrospectionWrapper`` (keyword
    arguments ``config`` and ``query_policy`` go to the wrapper, the rest to the env).

    ``import rover_mj.envs`` calls this; so does importing the env's module, so that
    ``gym.make("rover_mj.envs.gym_env:rover_mj/RoverExploration-v0")`` works too.
    """
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="rover_mj.envs.gym_env:RoverExplorationEnv",
            vector_entry_point="rover_mj.envs.gym_env:RoverExplorationVectorEnv",
            max_episode_steps=100,
        )
    if INTROSPECTION_ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=INTROSPECTION_ENV_ID,
            entry_point="rover_mj.envs.introspection:introspective_env",
            max_episode_steps=100,
        )
