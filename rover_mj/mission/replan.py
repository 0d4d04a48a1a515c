"""The operator who replans (``update = "replan"``): networks trained, at the request, for
the objective in force, in the team's own world, from the team's poses.

The operator knows what the rovers do not: every POI and its value under the objective
after the changes that have happened, the obstacles in force, each rover's speed and
radius (a faulted rover's cap). On a request at step t it trains networks for that
objective with the project's coevolution (:func:`rover_mj.learning.train`) on the twin,
in one world: the team's, the rovers starting where they are at t. The training starts
from the team's own networks (each rover's population is copies of its network), so that
a few epochs adapt what the team knows to the new objective instead of learning from
nothing; a coupled mission trains at its coupling with D++. After the latency each rover
acts with its best network of the last epoch, on its full state: every POI at its value
under the objective, its teammates (the faulted one too: the team trained with it), and
the obstacle sensor where the networks read one (:func:`rover_mj.mission.step.team_state`).

A replan's random draws come from a generator seeded with (the experiment's seed, the
team's index, the request's step), so a team's mission does not depend on how the teams
are split over workers. The wall time of every replan is recorded
(:attr:`rover_mj.mission.MissionRecord.replan_seconds`).

The **oracle** (``oracle_epochs`` > 0) is the reference a replan is measured against: the
same training with a full budget (``oracle_epochs``, 1000 by default where it runs: the
default preset's), at the change itself, from the team's poses then, acting from that step
with no request and no latency.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from rover_mj.domain import DomainConfig, World

__all__ = ["REPLAN_POP", "REPLAN_STEPS", "Replanner", "domain_scenario_text",
           "replan_config"]


def domain_scenario_text(domain: DomainConfig) -> str:
    """Returns the TOML of the scenario whose world is ``domain``'s open square (the
    paper's change), for a replan of a mission that names no scenario."""
    c = domain.size / 2
    # The replan's world is fixed (the team's poses): the disc only has to be a valid one.
    radius = min(domain.start_radius, c - 1.0)
    return "\n".join([
        "[arena]", f"size = {domain.size!r}",
        "[pois]", f"count = {domain.n_pois}",
        f"value_range = [{domain.value_low!r}, {domain.value_high!r}]",
        "[team]", f"count = {domain.n_rovers}", f"obs_radius = {domain.obs_radius!r}",
        f"start = {{ centre = [{c!r}, {c!r}], radius = {radius!r} }}",
        "[mission]", f"delta_min = {domain.delta_min!r}", f"coupling = {domain.coupling}",
        "",
    ])


# Each rover's population in a replan, and its episodes' length (steps): long enough to
# cross the paper's arena from its centre to a corner at a rover's top speed.
REPLAN_POP = 8
REPLAN_STEPS = 150


def replan_config(base, scenario, domain: DomainConfig, coupling: int, epochs: int,
                  pop_size: int = REPLAN_POP, steps: int = REPLAN_STEPS):
    """Returns the :class:`rover_mj.learning.TrainConfig` of a replan: the networks of
    ``base`` (the team's training: hidden units, input transform, obstacle sensor), in
    ``scenario``'s world (None: ``domain``'s open square) at ``coupling``, with D++ where
    it is above 1, for ``epochs`` epochs of ``pop_size`` networks a rover and episodes of
    ``steps`` steps, one world, no rehearsal, the fitness of the stepwise G averaged over
    the episode (``dwell``: what the mission's G-hat after the change is). Its objective
    is set per request. A scenario with terrain is refused: the replan trains on the
    kinematic twin, which has no friction."""
    if scenario is not None and scenario.arena.terrain:
        raise ValueError(f"update 'replan' (and the oracle, the team rule 'adjust') "
                         f"trains on the kinematic twin, which has no terrain, and scenario "
                         f"{scenario.name!r} has {len(scenario.arena.terrain)} terrain "
                         f"patches: choose update 'mask' or 'policy' for it")
    text = domain_scenario_text(domain) if scenario is None or not scenario.text \
        else scenario.text
    world_domain = domain if scenario is None else scenario.domain()
    world_domain = dataclasses.replace(world_domain, coupling=coupling,
                                       sensor_range=base.domain.sensor_range)
    return dataclasses.replace(
        base, domain=world_domain, epochs=epochs, pop_size=pop_size, steps=steps,
        fitness="dpp" if coupling > 1 else "difference", new_world_per_epoch=False,
        world_pois=(), homing_steps=0, scenario=text, objective=0, dwell=True)


class Replanner:
    """Replans for the teams of one batch of missions.

    Args:
        config: the replan's :class:`rover_mj.learning.TrainConfig` (:func:`replan_config`).
        worlds: each team's world (B).
        genomes: (B, R, n_params) each team's networks, where every replan starts.
        teams: (B,) each team's index in its experiment (its replans' seeds).
        seed: the experiment's seed.
    """

    def __init__(self, config, worlds: list[World], genomes: np.ndarray, teams, seed: int):
        self.config = config
        self.worlds = list(worlds)
        self.genomes = np.asarray(genomes, dtype=np.float64)
        self.teams = np.asarray(teams, dtype=np.int64)
        self.seed = int(seed)
        if self.genomes.shape[0] != len(self.worlds) or self.teams.shape != (len(worlds),):
            raise ValueError("worlds, genomes and teams must have one entry per team")

    @classmethod
    def for_teams(cls, populations, members: np.ndarray, worlds: list[World], teams,
                  seed: int, mission, domain: DomainConfig, scenario=None) -> Replanner:
        """Returns the replanner of the teams ``members`` (B, R) of ``populations`` in
        ``worlds``, the teams ``teams`` (B,) of an experiment of ``seed``, for the
        ``mission`` (its coupling and ``replan_epochs``) in ``scenario``'s world (None:
        the open square of ``domain``)."""
        config = replan_config(populations.train_config(), scenario, domain,
                               mission.coupling or 1, mission.replan_epochs)
        genomes = populations.genomes[np.arange(populations.n_rovers), members]
        return cls(config, worlds, genomes, teams, seed)

    def plan(self, b: int, t: int, positions: np.ndarray, headings: np.ndarray,
             objective: int, epochs: int | None = None, values=None, stopped=()):
        """Returns (the networks (1, R) that team ``b`` acts with once they arrive, as
        :class:`rover_mj.learning.TeamWeights`; the seconds the replan took), trained for
        the objective after ``objective`` changes from the rovers' ``positions`` (R, 2)
        and ``headings`` (R,) at step ``t``, for ``epochs`` (None: the configuration's);
        ``values`` (P,) and ``stopped`` rovers: a team's own estimate of the POI values and
        of its rovers that lost their motors, for its own replan
        (:mod:`rover_mj.mission.adjust`), instead of the objective's."""
        from rover_mj.learning import TeamWeights, train

        t0 = time.perf_counter()
        w = self.worlds[b]
        start = World(w.size, w.poi_xy, w.poi_value, w.target,
                      np.clip(positions, 0.0, w.size), headings)
        config = dataclasses.replace(self.config, objective=int(objective),
                                     epochs=self.config.epochs if epochs is None
                                     else int(epochs))
        n = config.pop_size
        parents = np.repeat(self.genomes[b][:, None], n, axis=1)  # (R, N, n_params)
        rng = np.random.default_rng([self.seed, int(self.teams[b]), int(t)])
        arena = None
        if values is not None or len(stopped):
            from rover_mj.learning.world import with_estimate

            arena = with_estimate(config.world(), values, stopped)
        result = train(config, rng, world=start, parents=parents, arena=arena)
        best = result.populations[:, 0][None]  # elitist: each rover's fittest first
        team = TeamWeights(best, config.hidden, config.input_transform)
        return team, time.perf_counter() - t0
