"""A scenario's values under the user's: the one precedence rule, and the specifications.

Every command and the envs resolve a parameter the same way (:func:`precedence`): a value
the user typed (a flag given, a keyword argument passed, a ``--set`` value) wins,
whatever it is, even the default; else the scenario's; else the default. "Typed" means
given: the command line's flags default to nothing (argparse's ``SUPPRESS``), so a flag
typed at its default value still wins over the scenario.
"""

from __future__ import annotations

from rover_mj.mission import params as flat

from .load import load_scenario
from .schema import Scenario

__all__ = ["experiment_spec", "load", "merged_params", "mission_spec", "precedence"]


def precedence(typed: dict, scenario: dict, defaults: dict | None = None) -> dict:
    """Returns the values of every key of the three: ``typed``'s (what the user gave),
    else ``scenario``'s, else ``defaults``'s."""
    return {**(defaults or {}), **scenario, **typed}


def load(scenario) -> Scenario | None:
    """Returns ``scenario`` (a file's path, a Scenario, or None) loaded."""
    if scenario is None or isinstance(scenario, Scenario):
        return scenario
    return load_scenario(scenario)


def merged_params(typed: dict, policies=None, update_policies=None):
    """Returns (the scenario or None, the flat parameters, the policies folder, the
    operator's) of the flat parameters the user gave, ``typed``
    (:data:`rover_mj.mission.params.PARAMS` names; ``typed["scenario"]`` a scenario file's
    path, a Scenario, or absent): the scenario's duration and introspection values under
    the typed ones (:func:`precedence`), and its policies folders where ``policies`` and
    ``update_policies`` are None."""
    scenario = load(typed.get("scenario"))
    params = {k: v for k, v in typed.items() if k != "scenario"}
    if scenario is None:
        if policies is None:
            raise ValueError("policies (a training folder) is needed without a scenario")
        return None, params, policies, update_policies
    params = precedence(params, scenario.params())
    if policies is None:
        policies = scenario.policies.folder
        if policies is None:
            raise ValueError(f"{scenario.source}: policies.folder: no training folder given "
                             f"(pass --policies, or train one: rover-mj train --scenario "
                             f"{scenario.source} --out DIR)")
    if update_policies is None and params.get("update") == "policy":
        update_policies = scenario.policies.update_folder
    return scenario, params, policies, update_policies


def experiment_spec(typed: dict, *, policies=None, update_policies=None, pomdp=None,
                    workers: int | None = None):
    """Returns the :class:`~rover_mj.mission.spec.ExperimentSpec` of the flat parameters
    ``typed`` (:func:`merged_params`; a parameter neither typed nor the scenario's keeps
    its default). ``policies`` None: the scenario's folder."""
    scenario, params, policies, update_policies = merged_params(typed, policies,
                                                                update_policies)
    return flat.build_experiment_spec(params, policies=policies, scenario=scenario,
                                      update_policies=update_policies, pomdp=pomdp,
                                      workers=workers)


def mission_spec(typed: dict, *, team: int, policies=None, update_policies=None,
                 pomdp=None, introspection: bool = True):
    """Returns the :class:`~rover_mj.mission.spec.MissionSpec` of team ``team`` with the
    flat parameters ``typed`` (as for :func:`experiment_spec`)."""
    scenario, params, policies, update_policies = merged_params(typed, policies,
                                                                update_policies)
    return flat.build_mission_spec(params, team=team, policies=policies,
                                   scenario=scenario, update_policies=update_policies,
                                   pomdp=pomdp, introspection=introspection)
