"""Messages that say what the user can change: a default too large for a small arena, the
target's choices, the operator's networks for update "policy", a scenario that is not a
path (the envs)."""

from __future__ import annotations

import pytest

from rover_mj.cli import main


@pytest.mark.parametrize(("text", "message"), [
    ("[arena]\nsize = 2.0\n[team]\ncount = 1",
     "team.obs_radius: the default, 4 m, is larger than the 2 m arena: set team.obs_radius "
     "(at most 2)"),
    ("[pois]\ntarget = 'first'",
     "pois.target: must be \"random\" or a POI's index in [0, 24], got 'first'"),
    ("[introspection]\nupdate = 'policy'\n[policies]\nfolder = 'POL'",
     "update 'policy' needs the networks the operator sends: --update-policies DIR "
     "(policies.update_folder in a scenario)"),
])
def test_a_scenario_mistake_is_said_in_the_users_words(tmp_path, capsys, text, message):
    path = tmp_path / "s.toml"
    pol = tmp_path / "pol"
    if "POL" in text:
        assert main(["train", "--out", str(pol), "--epochs", "1", "--pop", "2"]) == 0
        capsys.readouterr()
    path.write_text(text.replace("POL", str(pol)))
    assert main(["mission", "--scenario", str(path), "--backend", "kinematic"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith(message) and len(err.splitlines()) == 1, err


def test_small_arena_with_its_radius_set_is_accepted(tmp_path):
    from rover_mj.scenario import load_scenario

    path = tmp_path / "s.toml"
    path.write_text("[arena]\nsize = 2.0\n[team]\ncount = 1\nobs_radius = 1.5")
    assert load_scenario(path).team.obs_radius == (1.5,)


@pytest.mark.parametrize("value", ["", 42])
def test_the_envs_scenario_that_is_not_a_path_is_refused_in_words(value):
    import gymnasium as gym

    import rover_mj.envs  # noqa: F401

    with pytest.raises(ValueError, match="scenario must be the path of a TOML file or a "
                                         f"rover_mj.scenario.Scenario, got {value!r}"):
        gym.make("rover_mj/RoverExploration-v0", scenario=value)
