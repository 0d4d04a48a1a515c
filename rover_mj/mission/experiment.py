"""The paper's experiment (Sec. III-B, IV): 15 teams, each in a new world, with and without
introspection in the same world; the request table and the paper's statistics."""

from __future__ import annotations

import functools
import multiprocessing
import os
import time
from dataclasses import dataclass

import numpy as np

from rover_mj.domain import DomainConfig, World
from rover_mj.errors import marked_checks
from rover_mj.processes import run_in_processes
from rover_mj.progress import Progress

from .mission import MissionConfig, MissionRecord, make_backend, run_missions

__all__ = [
    "ExperimentResult",
    "PAPER_RESULT",
    "experiment_workers",
    "pick_figure_team",
    "run_experiment",
    "summarize",
    "team_table",
    "test_setup",
]

# Sec. IV: across 15 teams, 9 asked exactly once, 5 never (the target was never seen), 1
# asked three times; no team asked before the change.
PAPER_RESULT = {"teams": 15, "asked_once": 9, "asked_never": 5, "asked_more_than_once": 1,
                "requests_before_change": 0}


@dataclass
class ExperimentResult:
    """Both arms of every team: ``with_intro[k]`` and ``without_intro[k]`` share world k."""

    members: np.ndarray  # (teams, R)
    worlds: list[World]
    with_intro: list[MissionRecord]
    without_intro: list[MissionRecord]
    seconds: float
    backend: str
    oracle: list[MissionRecord] | None = None  # the oracle arm, where it ran
    # With the team rule "adjust": the same teams asking at once (the rule "any").
    ask_at_once: list[MissionRecord] | None = None


# The count of team-seconds done, shared with the worker processes (set by _start_worker).
_done = None


def _start_worker(done) -> None:
    global _done
    _done = done


def _count(n: int):
    """Returns the progress callback of a chunk of ``n`` teams, or None in no pool."""
    if _done is None:
        return None

    def step() -> None:
        with _done.get_lock():
            _done.value += n
    return step


def _run_chunk(populations, members, worlds, config, backend, backend_kwargs,
               update_populations=None, setting=None, replan=None, progress=None):
    """Runs both arms of some teams as one batch on a fresh backend (one worker's share).
    ``replan``: the :class:`rover_mj.mission.replan.Replanner` of every arm's teams
    (:func:`arm_names`) for the update ``replan``, the oracle or the team rule "adjust",
    else None. Returns each arm's records by name."""
    with marked_checks():
        return _run_both_arms(populations, members, worlds, config, backend, backend_kwargs,
                              update_populations, setting, replan, progress)


def arm_names(config: MissionConfig) -> list[str]:
    """The arms of an experiment in their order in a batch: with introspection, without,
    asking at once (with the team rule "adjust"), the oracle (where it runs)."""
    return (["with", "without"]
            + (["ask"] if config.introspection_config.team_rule == "adjust" else [])
            + (["oracle"] if config.oracle_epochs else []))


def _run_both_arms(populations, members, worlds, config, backend, backend_kwargs,
                   update_populations, setting, replan, progress):
    n = len(worlds)
    names = arm_names(config)
    both = np.concatenate([members] * len(names))
    each = np.repeat(names, n)
    records = run_missions(
        make_backend(backend, setting=setting, **backend_kwargs),
        list(worlds) * len(names),
        lambda state: populations.team_actions(both, state),
        config,
        introspection=np.isin(each, ["with", "ask"]),
        oracle=each == "oracle",
        self_adjust=each == "with",
        update_controller=None if update_populations is None
        else lambda state: update_populations.team_actions(both, state),
        replanner=replan,
        progress=progress or _count(n),
        setting=setting,
    )
    return {name: records[k * n:(k + 1) * n] for k, name in enumerate(names)}


def pick_figure_team(result: ExperimentResult) -> int:
    """Returns the team for the figures: the first that saw the target and asked, else 0."""
    for k, rec in enumerate(result.with_intro):
        if rec.change_time is not None and rec.requests:
            return k
    return 0


def test_setup(populations, domain: DomainConfig, n_teams: int, seed: int, scenario=None):
    """Returns (members (n_teams, R), worlds): the test teams, sampled without replacement,
    and a new world for each, from one generator seeded with ``seed``: the domain's
    random world, or the ``scenario``'s (:meth:`rover_mj.scenario.Scenario.world`).

    Team k and its world are the same for any ``n_teams > k``, so ``rover-mj mission --team
    K --seed S`` replays team K of ``rover-mj experiment --seed S``.
    """
    rng = np.random.default_rng(seed)
    members = populations.test_teams(rng, n_teams)
    draw = domain.random_world if scenario is None else scenario.world
    worlds = [draw(rng) for _ in range(n_teams)]
    return members, worlds


def experiment_workers(workers: int | None, n_teams: int) -> int:
    """The worker processes an experiment of ``n_teams`` runs on: ``workers``, by default
    the cores this process may use, at most one a team."""
    return max(1, min(workers or len(os.sched_getaffinity(0)), n_teams))


def run_experiment(
    populations,
    *,
    n_teams: int = 15,
    backend: str = "physics",
    seed: int = 0,
    config: MissionConfig | None = None,
    domain: DomainConfig | None = None,
    workers: int | None = None,
    backend_kwargs: dict | None = None,
    update_populations=None,
    progress: bool = False,
    scenario=None,
) -> ExperimentResult:
    """Runs the paper's protocol and returns both arms of every team.

    Teams are sampled without replacement (``populations.test_teams``); each gets a new
    world from the same seeded generator. Teams are split across ``workers`` processes
    (default: the available cores). With ``config.update == "policy"``,
    ``update_populations`` are the networks the operator sends: team k's rover r gets
    the same member of its population there as here. ``progress`` shows the
    team-seconds done (:class:`rover_mj.progress.Progress`). ``scenario`` (a
    :class:`rover_mj.scenario.Scenario`): its worlds, team and changes (None: the
    paper's, drawn from ``domain``).
    """
    config = config or MissionConfig()
    if (config.update == "policy") != (update_populations is not None):
        raise ValueError("update_populations are needed exactly when the update is 'policy'")
    if update_populations is not None and (
            update_populations.n_rovers, update_populations.pop_size) != (
            populations.n_rovers, populations.pop_size):
        raise ValueError(
            f"the update's policies have {update_populations.n_rovers} rovers x "
            f"{update_populations.pop_size} networks, the team's {populations.n_rovers} x "
            f"{populations.pop_size}: they must match")
    domain = domain or DomainConfig(n_rovers=populations.n_rovers)
    if domain.n_rovers != populations.n_rovers:
        raise ValueError(f"domain has {domain.n_rovers} rovers but the policies have "
                         f"{populations.n_rovers}")
    if not 1 <= n_teams <= populations.pop_size:
        raise ValueError(f"n_teams must be in [1, {populations.pop_size}] (the population "
                         f"size: teams are sampled without replacement), got {n_teams}")
    config = config.for_domain(domain)  # the coupling: the training folder's domain's
    members, worlds = test_setup(populations, domain, n_teams, seed, scenario)
    setting = None if scenario is None else scenario.setting()
    workers = experiment_workers(workers, n_teams)
    chunks = np.array_split(np.arange(n_teams), workers)
    t0 = time.perf_counter()
    replan = [None] * len(chunks)
    arms = len(arm_names(config))
    if config.update == "replan" or arms > 2:
        from .replan import Replanner

        replan = [Replanner.for_teams(populations, np.concatenate([members[c]] * arms),
                                      [worlds[i] for i in c] * arms,
                                      np.concatenate([c] * arms), seed, config, domain,
                                      scenario) for c in chunks]
    args = [(populations, members[c], [worlds[i] for i in c], config, backend,
             backend_kwargs or {}, update_populations, setting, plan)
            for c, plan in zip(chunks, replan, strict=True)]
    with Progress(n_teams * config.duration, "experiment", "team-seconds",
                  enabled=progress) as bar:
        if workers == 1:
            results = [_run_chunk(*a, progress=functools.partial(bar.update, len(a[2])))
                       for a in args]
        else:
            done = multiprocessing.get_context("spawn").Value("q", 0)
            results = run_in_processes(_run_chunk, args, workers, initializer=_start_worker,
                                       initargs=(done,),
                                       tick=lambda: bar.update(done.value - bar.done))
    arm = {name: [r for chunk in results for r in chunk[name]]
           for name in arm_names(config)}
    return ExperimentResult(members, worlds, arm["with"], arm["without"],
                            time.perf_counter() - t0, backend, arm.get("oracle"),
                            arm.get("ask"))


def team_table(result: ExperimentResult) -> list[dict]:
    """Returns one row per team: the target, the requests, convergence, G-hat, both arms."""
    rows = []
    for k, (a, b) in enumerate(zip(result.with_intro, result.without_intro, strict=True)):
        sa, sb = a.summary(), b.summary()
        rows.append({
            "team": k,
            "members": " ".join(map(str, result.members[k])),
            "target_seen": sa["target_seen"],
            "target_seen_without": sb["target_seen"],
            "change_time": sa["change_time"],
            "n_requests": sa["n_requests"],
            "request_times": " ".join(map(str, sa["request_times"])),
            "first_request_delay": sa["first_request_delay"],
            "requests_before_change": sa["requests_before_change"],
            "converged": sa["converged"],
            "converged_time": sa["converged_time"],
            "rovers_reached": sa["rovers_reached"],
            "rovers_reached_without": sb["rovers_reached"],
            "rovers_at_target_end": sa["rovers_at_target_end"],
            "rovers_at_target_end_without": sb["rovers_at_target_end"],
            "converged_without": sb["converged"],
            "mean_g_hat_after_change": sa["mean_g_hat_after_change"],
            "mean_g_hat_after_change_without": sb["mean_g_hat_after_change"],
            "g_hat": sa["g_hat"],
            "g_hat_without": sb["g_hat"],
        })
    return rows


def summarize(result: ExperimentResult) -> dict:
    """Returns the paper's figures and ours over the teams of ``result``: the counts of
    :func:`rover_mj.mission.statistics.team_statistics` under its names (its ``k``; the
    share where the statistic is over the teams that saw the target), the requests before
    the change (the paper's figure: requests, not teams), medians and the rovers' shares."""
    from .statistics import ASK_WITHIN, team_statistics

    rows = team_table(result)
    stats = team_statistics(rows)
    seen = [r for r in rows if r["target_seen"]]
    n_req = np.array([r["n_requests"] for r in rows])
    n_rovers = result.members.shape[1]
    reached = sum(r["rovers_reached"] for r in seen)
    reached_without = sum(r["rovers_reached_without"] for r in seen)
    at_end = sum(r["rovers_at_target_end"] for r in seen)
    at_end_without = sum(r["rovers_at_target_end_without"] for r in seen)
    within = f"seen_asked_within_{ASK_WITHIN}"
    return {
        "teams": len(rows),
        "backend": result.backend,
        **{k: stats[k]["k"] for k in ("target_seen", "asked_once", "asked_never")},
        "asked_never_target_unseen": sum(r["n_requests"] == 0 and not r["target_seen"]
                                         for r in rows),
        "asked_more_than_once": stats["asked_more_than_once"]["k"],
        "request_counts": n_req.tolist(),
        "requests_before_change": int(sum(r["requests_before_change"] for r in rows)),
        **{k: stats[k]["k"] for k in ("request_before_change", "superfluous",
                                      "false_alarm")},
        within: stats[within]["p"] if seen else None,
        "seen_median_requests": float(np.median([r["n_requests"] for r in seen]))
        if seen else None,
        "seen_median_first_request_delay": stats["median_first_request_delay"]["median"]
        if stats["median_first_request_delay"]["n"] else None,
        "seen_fraction_rovers_reached": reached / (n_rovers * len(seen)) if seen else None,
        "seen_fraction_rovers_reached_without": reached_without / (n_rovers * len(seen))
        if seen else None,
        "seen_fraction_rovers_at_target_end": at_end / (n_rovers * len(seen)) if seen else None,
        "seen_fraction_rovers_at_target_end_without": at_end_without / (n_rovers * len(seen))
        if seen else None,
        "changed_fraction_rovers_on_objective_end": _on_objective(result.with_intro),
        "changed_fraction_rovers_on_objective_end_without": _on_objective(
            result.without_intro),
        "seen_converged": sum(r["converged"] for r in seen),
        "seen_converged_without": sum(r["converged_without"] for r in seen),
        # G-hat at the mission's coupling (eq. 5; coupled where k > 1), team mean.
        "coupling": result.with_intro[0].coupling if result.with_intro else 1,
        "mean_g_hat": float(np.mean([r["g_hat"] for r in rows])) if rows else None,
        "mean_g_hat_without": float(np.mean([r["g_hat_without"] for r in rows]))
        if rows else None,
        **_post_change(result),
        "seconds": result.seconds,
        "paper": PAPER_RESULT,
    }


def _post_change(result: ExperimentResult) -> dict:
    """The figures after the change, over the teams whose mission changed: the mean
    post-change G-hat (each mission's mean stepwise G-hat from its first change on) and the
    share of rovers on the new objective at the end, with introspection, without and of
    the oracle (None where it did not run); the replans' wall times."""
    changed = [k for k, r in enumerate(result.with_intro) if r.change_time is not None]
    seconds = [s for r in result.with_intro for s in r.replan_seconds]
    records = {"with": result.with_intro, "ask_at_once": result.ask_at_once,
               "without": result.without_intro, "oracle": result.oracle}
    arms = {name: _arm(r, changed) for name, r in records.items() if r is not None}

    def post(name: str) -> float | None:
        return arms[name]["post_change_g_hat"] if name in arms else None

    return {
        "arms": arms,
        "changed": len(changed),
        "changed_post_change_g_hat": post("with"),
        "changed_post_change_g_hat_without": post("without"),
        "changed_post_change_g_hat_oracle": post("oracle"),
        "changed_fraction_rovers_on_objective_end_oracle": None if result.oracle is None
        else _on_objective(result.oracle),
        "replans": len(seconds),
        "replan_seconds_median": float(np.median(seconds)) if seconds else None,
        "replan_seconds_max": float(np.max(seconds)) if seconds else None,
    }


def _arm(records, changed: list[int]) -> dict:
    """One arm's figures over the teams whose mission changed: human requests per team,
    requests before the change (all teams), the team's own adjustments per team, the median
    delay from the change to the realigned networks (the first adjustment or answer), and
    the post-change G-hat."""
    delays = []
    for k in changed:
        r = records[k]
        start = [t for t in (*r.adjust_times, r.update_time) if t is not None]
        if start:
            delays.append(min(start) - r.change_time)
    n = max(len(changed), 1)
    return {
        "requests_per_changed_team": sum(len(records[k].requests) for k in changed) / n,
        "requests_before_change": int(sum(r.summary()["requests_before_change"]
                                          for r in records)),
        "adjustments_per_changed_team": sum(len(records[k].adjust_times) for k in changed) / n,
        "median_delay_to_realignment": float(np.median(delays)) if delays else None,
        "post_change_g_hat": float(np.mean([records[k].summary()["mean_g_hat_after_change"]
                                            for k in changed])) if changed else None,
    }


def _on_objective(records) -> float | None:
    """The share of the rovers of the teams whose mission changed that observe a POI of
    the new objective at the end (None where no mission changed or it was not recorded)."""
    ends = [r.on_objective[-1] for r in records
            if r.change_time is not None and r.on_objective is not None]
    return float(np.mean(np.concatenate(ends))) if ends else None
