"""The conformal detector's calibration: no-change missions of the mission's own length.

Split conformal prediction bounds the false-alarm probability of a run that is
exchangeable with the calibration runs. A mission's run is 1000 s of a test team in a new
world, so the calibration runs are exactly that: missions of the same duration, window,
thresholds, grace, signal and team rule, flown by teams drawn from the final-epoch
populations (``populations.test_teams``) in worlds from the domain's own distribution,
without introspection, keeping those in which the target is never observed (no change:
the missions a false alarm is counted on). Rejection keeps them exchangeable with a test
mission whose twin without introspection never sees the target: both are draws of
(team, world) conditioned on the same event.

A run's score (:func:`stretch_scores`) is what the detector thresholds: the smallest
patience at which the team would not have asked in it. Until its first request a mission
with introspection flies exactly as its twin without, so the team raises a false alarm
under patience q if and only if its score exceeds q (``any`` rule; for ``majority`` and
``all`` only if, which keeps the bound). The patience is the k-th smallest of n scores,
k = ceil((1 - alpha)(n + 1)) (:func:`~rover_mj.mission.detectors.conformal_patience`).

The calibration runs on the kinematic backend whatever the mission's backend: a physics
mission takes about 100 times as long, and n = 100 no-change runs take about twenty times as
many missions (most teams see the target). For physics missions the guarantee rests on
the kinematic twin's no-change runs being like the physics ones; docs/results.md measures it.

The worlds come from their own generator, ``SeedSequence(seed).spawn(1)[0]``, a stream
apart from the test worlds' ``default_rng(seed)``. The missions run in fixed batches on one
process, so the scores depend on (policies, settings, seed, n) only. They are cached in
the training folder, ``calibration/<digest>.json``, written atomically; a folder that
cannot be written to is only not cached.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

import numpy as np

from .backends import make_backend
from .detectors import ConformalDetector, DetectorConfig
from .introspection import Introspection, IntrospectionConfig, rovers_needed
from .mission import MissionConfig, run_missions
from .thresholds import running_averages

__all__ = ["CALIBRATION_BACKEND", "cached_derivation", "cached_no_change_scores",
           "calibration_rng", "derive_mission_thresholds", "derived_thresholds",
           "first_requests", "mission_batch", "no_change_scores", "paper_domain",
           "scenario_missions",
           "stretch_scores"]

CALIBRATION_BACKEND = "kinematic"
BATCH_PERMUTATIONS = 4  # a batch is this many permutations of the populations' members
MAX_MISSIONS_PER_RUN = 100  # give up after n * this many missions (then fewer scores)
VERSION = 1  # of the cached scores' computation


def stretch_scores(signals: np.ndarray, config: IntrospectionConfig) -> np.ndarray:
    """Returns each run's score, shape (runs,): 1 + the largest patience under which the
    conformal detector would have had the team ask during the run (0: never, whatever
    the patience). ``signals`` (runs, T+1, R) is the signal each rover received.

    The runs are replayed through :class:`Introspection` with a detector that never asks
    (patience +inf), so its stretch is the judged LowReward counter c of each rover; a
    rover with patience p asks when c reaches p + 1, 2(p + 1), ... For the ``any`` rule
    the score is max c."""
    signals = np.asarray(signals, dtype=np.float64)
    if signals.ndim != 3:
        raise ValueError(f"signals must be (runs, T+1, R), got shape {signals.shape}")
    runs, steps, rovers = signals.shape
    layer = Introspection(runs * rovers, dataclasses.replace(config, team_rule="any"),
                          ConformalDetector(runs * rovers, config.low_threshold, math.inf, 0.5))
    counts = np.empty((steps, runs * rovers), dtype=np.int64)
    for t in range(steps):
        layer.step(signals[:, t].reshape(-1))
        counts[t] = layer.detector.stretch
    counts = counts.reshape(steps, runs, rovers).transpose(1, 0, 2)  # (runs, T+1, R)
    longest = counts.max(axis=(1, 2))
    if config.team_rule == "any":
        return longest
    need = rovers_needed(config.team_rule, rovers)
    out = np.zeros(runs, dtype=np.int64)
    for i in range(runs):
        c = counts[i][(counts[i] > 0).sum(axis=1) >= need]  # the steps where enough count
        for p in range(int(longest[i]) - 1, -1, -1):
            if (((c > 0) & (c % (p + 1) == 0)).sum(axis=1) >= need).any():
                out[i] = p + 1
                break
    return out


def calibration_rng(seed: int) -> np.random.Generator:
    """Returns the calibration's generator for mission seed ``seed``: a stream apart from
    the test teams' and worlds' ``default_rng(seed)``."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])


def no_change_scores(populations, domain, config: MissionConfig, rng: np.random.Generator,
                     n: int, scenario=None) -> tuple[np.ndarray, int]:
    """Returns (scores (<= n,), missions run): the :func:`stretch_scores` of the first n
    missions in which the target is never observed, drawn (teams, then their worlds) from
    ``rng`` in batches of :data:`BATCH_PERMUTATIONS` permutations of the members, on the
    kinematic backend, with ``config``'s settings and no introspection, in the worlds of
    ``scenario`` (None: the domain's). Fewer than n scores after ``n *
    MAX_MISSIONS_PER_RUN`` missions."""
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an int >= 1, got {n!r}")
    signals, missions = [], 0
    while len(signals) < n and missions < n * MAX_MISSIONS_PER_RUN:
        records = mission_batch(populations, domain, config, rng, BATCH_PERMUTATIONS,
                                scenario)
        signals += [r.signal for r in records if r.change_time is None]
        missions += len(records)
    signals = signals[:n]
    if not signals:
        return np.zeros(0, dtype=np.int64), missions
    return stretch_scores(np.stack(signals), config.introspection_config), missions


def cached_no_change_scores(policies: str | Path, populations, domain,
                            config: MissionConfig, seed: int, n: int,
                            scenario=None) -> dict:
    """Returns {"scores", "missions", "n", "seed"}: :func:`no_change_scores` with
    :func:`calibration_rng` (``seed``), from the cache in the training folder
    ``policies`` when it is there."""
    from rover_mj.io import to_json, write_json

    settings = dataclasses.replace(config, introspection=False, update="mask",
                                   detector=DetectorConfig()).to_dict()
    key = {"version": VERSION, "backend": CALIBRATION_BACKEND, "seed": int(seed), "n": int(n),
           "populations": populations.config["files"]["populations.npz"],
           "domain": dataclasses.asdict(domain), "mission": settings}
    if scenario is not None:  # the paper's keys stay as they were: their caches hold
        key["scenario"] = scenario_key(scenario)
    text = to_json(key)
    key = json.loads(text)  # as it reads back: lists for tuples
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = Path(policies) / "calibration" / f"{digest}.json"
    try:
        cached = json.loads(path.read_text())
        if cached["key"] == key:
            return {k: cached[k] for k in ("scores", "missions", "n", "seed")}
    except (OSError, ValueError, KeyError, TypeError):
        pass
    scores, missions = no_change_scores(populations, domain, config, calibration_rng(seed), n,
                                        scenario)
    out = {"scores": scores.tolist(), "missions": missions, "n": int(n), "seed": int(seed)}
    try:
        write_json(path, {"key": key, **out})
    except OSError:
        pass  # a read-only training folder: calibrate again next time
    return out


# ---------------------------------------------------------------------------------------
# Observation thresholds from missions of the scenario.
#
# The paper read its thresholds off the training record of its own world (coupling 1, the
# open square, one target change). A team trained elsewhere (coupled POIs, walls, its own
# speeds) has another stepwise signal: at coupling 3 the team's G is 0 most of the time, so
# the paper's LowReward (below 0.01) holds from the start and the team asks before anything
# has changed. ``derived`` thresholds are read off missions of the policies in the mission's
# own world, without introspection: until its first request a mission with introspection
# flies exactly as its twin without, so replaying such a mission's signal through the
# introspection layer gives, for any window and thresholds, the step of its first request,
# hence whether it is a false alarm (before the first change) or a detection (after it).
# The derivation keeps the most sensitive setting whose false alarms stay rare.

FALSE_ALARM_SHARE = 0.02  # the derived setting's largest share of calibration missions
#                           that ask before the first change
WINDOW_FACTORS = (1, 2, 4, 8, 16, 32)  # windows tried: the configured one times these
LOW_QUANTILES = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3)  # of the positive
#                                                  running averages
HIGH_QUANTILE = 0.5
THRESHOLD_RUNS = 100  # calibration missions of the derivation
THRESHOLDS_VERSION = 2


def scenario_key(scenario) -> dict:
    """Returns what of ``scenario`` its missions depend on (all but its file's name and its
    policies), for a cache's key."""
    return dataclasses.asdict(dataclasses.replace(scenario, source="", policies=None))


def paper_domain(domain, scenario=None) -> bool:
    """Returns whether missions of policies trained in ``domain``, in ``scenario`` (None:
    the domain's own worlds), are the paper's kind: coupling 1, and a scenario (if any)
    with the paper's arena (no obstacles), team (speeds 1, one radius), POI and arena
    sizes and changes. There the paper's thresholds stand; elsewhere they are derived."""
    if domain.coupling != 1:
        return False
    if scenario is None:
        return True
    from rover_mj.domain import DomainConfig

    from .changes import PAPER_CHANGES

    t = scenario.team
    return (scenario.coupling == 1 and scenario.arena.empty
            and scenario.changes == PAPER_CHANGES and scenario.domain() == DomainConfig()
            and all(s == 1.0 for s in t.speed) and len(set(t.obs_radius)) == 1)


def scenario_missions(populations, domain, config: MissionConfig, rng: np.random.Generator,
                      n: int, scenario=None) -> list:
    """Returns ``n`` mission records without introspection, on the kinematic backend,
    with ``config``'s settings: teams drawn from ``rng`` (permutations of the members) and
    a world for each from the ``scenario`` (None: the domain's random worlds), in its
    setting (speeds, obstacles, changes)."""
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an int >= 1, got {n!r}")
    records = []
    while len(records) < n:
        records += mission_batch(populations, domain, config, rng, 1, scenario)
    return records[:int(n)]


def mission_batch(populations, domain, config: MissionConfig, rng: np.random.Generator,
                  permutations: int, scenario=None) -> list:
    """Returns the records of one batch of missions without introspection, on the
    kinematic backend, with ``config``'s settings: ``permutations`` permutations of the
    populations' members drawn from ``rng``, then a world for each (the ``scenario``'s,
    in its setting; None: the domain's)."""
    config = dataclasses.replace(config.for_domain(domain), introspection=False,
                                 update="mask", detector=DetectorConfig())
    setting = None if scenario is None else scenario.setting()
    draw = domain.random_world if scenario is None else scenario.world
    members = np.concatenate([populations.test_teams(rng, populations.pop_size)
                              for _ in range(permutations)])
    worlds = [draw(rng) for _ in range(len(members))]
    return run_missions(make_backend(CALIBRATION_BACKEND, engine=config.engine,
                                     setting=setting),
                        worlds, lambda s: populations.team_actions(members, s), config,
                        setting=setting)


def first_requests(signals: np.ndarray, config: IntrospectionConfig, detector) -> np.ndarray:
    """Returns (runs,) int: the step of each run's first team request (-1: none) when the
    signals (runs, T+1, R) each rover received are replayed through the introspection
    layer with ``config`` and the detector ``detector`` (a DetectorConfig). Exact for the
    first request: until it, nothing of the layer acts on the mission."""
    signals = np.asarray(signals, dtype=np.float64)
    if signals.ndim != 3:
        raise ValueError(f"signals must be (runs, T+1, R), got shape {signals.shape}")
    runs, steps, rovers = signals.shape
    # One layer for all rovers of all runs; an operator that never answers within the
    # replay keeps it from restarting them.
    layer = Introspection(runs * rovers,
                          dataclasses.replace(config, team_rule="any", latency=steps + 1),
                          detector.build(runs * rovers))
    need = rovers_needed(config.team_rule, rovers)
    first = np.full(runs, -1, dtype=np.int64)
    for t in range(steps):
        layer.step(signals[:, t].reshape(-1))
        asked = layer.asking.reshape(runs, rovers).sum(axis=1) >= need
        first[asked & (first < 0)] = t
        if (first >= 0).all():  # only the first requests are wanted
            break
    return first


def derive_mission_thresholds(records, config: MissionConfig, *,
                              false_alarm_share: float = FALSE_ALARM_SHARE) -> dict:
    """Returns {"window", "low", "high", "false_alarms", "detections", "candidates"}:
    the observation thresholds read off the mission ``records`` (without introspection).

    For each window W (the configured one times :data:`WINDOW_FACTORS`), over the running
    averages of the signals before each mission's first change (after the first W steps):
    ``high`` is the median of the positive ones and the candidates for ``low`` their
    :data:`LOW_QUANTILES` and half the least of them (LowReward exactly when the window
    holds no positive signal); the configured window and thresholds are a candidate too,
    so that the derived ones are kept only where they do better. Each candidate is
    replayed (:func:`first_requests`, with the mission's detector; the POMDP's for
    ``conformal``, whose level follows ``low``); the
    largest ``low`` whose share of missions asking before their change is at most
    ``false_alarm_share`` is W's. The window whose setting detects the most changes
    (first request at or after the change), then the fewest false alarms, then the
    shortest, is chosen; where no candidate keeps false alarms that rare, the one with the
    fewest. ``false_alarms`` and ``detections`` are shares (of all missions, of the
    missions with a change)."""
    if not records:
        raise ValueError("no mission records to derive thresholds from")
    signals = np.stack([r.signal for r in records])  # (runs, T+1, R)
    steps = signals.shape[1]
    change = np.array([steps if r.change_time is None else r.change_time for r in records])
    changed = change < steps
    icfg = config.introspection_config
    detector = config.detector if config.detector.kind != "conformal" else DetectorConfig(
        pomdp=config.detector.pomdp)
    trials = [(icfg.window, icfg.low_threshold, icfg.high_threshold)]  # as configured
    for factor in WINDOW_FACTORS:
        window = icfg.window * factor
        if window >= steps:
            break
        avg = running_averages(signals.transpose(0, 2, 1), window)  # (runs, R, T+1)
        t = np.arange(steps)
        before = (t[None, :] < change[:, None]) & (t[None, :] >= window)  # (runs, T+1)
        values = avg.transpose(0, 2, 1)[before].ravel()
        positive = values[values > 0]
        if positive.size == 0:
            continue
        high = float(np.quantile(positive, HIGH_QUANTILE))
        # Half the least positive average: LowReward exactly when the window holds no
        # positive signal (a coupled team's G is 0 until k rovers meet at a POI).
        lows = {float(positive.min()) / 2, *(float(np.quantile(positive, q))
                                             for q in LOW_QUANTILES)}
        trials += [(window, low, high) for low in lows if 0 < low < high]
    candidates = []
    for window, low, high in sorted(set(trials)):
        trial = dataclasses.replace(icfg, window=window, low_threshold=low,
                                    high_threshold=high)
        first = first_requests(signals, trial, detector)
        candidates.append({
            "window": window, "low": low, "high": high,
            "false_alarms": float(np.mean((first >= 0) & (first < change))),
            "detections": float(np.mean(first[changed] >= change[changed]))
            if changed.any() else 0.0})
    ok = [c for c in candidates if c["false_alarms"] <= false_alarm_share]
    if ok:
        best = {}
        for c in ok:  # per window, the largest low (the candidates are sorted)
            best[c["window"]] = c
        chosen = min(best.values(), key=lambda c: (-c["detections"], c["false_alarms"],
                                                   c["window"]))
    else:
        chosen = min(candidates, key=lambda c: (c["false_alarms"], -c["detections"],
                                                c["window"]))
    return {**chosen, "candidates": candidates}


def derived_thresholds(mission: MissionConfig, policies, populations, domain, seed: int,
                       scenario=None, n: int = THRESHOLD_RUNS) -> MissionConfig:
    """Returns ``mission`` with its window and thresholds resolved: as given where its
    ``thresholds`` is ``"paper"`` (or None in the paper's domain, :func:`paper_domain`),
    else derived (:func:`derive_mission_thresholds`) from ``n`` missions of the scenario
    (:func:`scenario_missions`, with :func:`calibration_rng` (``seed``)), cached in the
    training folder ``policies`` as the conformal calibration is. The surprise detector
    reads neither: its missions keep them as given."""
    icfg = mission.introspection_config
    mode = icfg.thresholds
    if mode is None:
        mode = "paper" if paper_domain(domain, scenario) else "derived"
    # The surprise detector reads no window or threshold: nothing to derive.
    if mode == "paper" or mission.detector.kind == "surprise":
        return dataclasses.replace(mission, introspection_config=dataclasses.replace(
            icfg, thresholds="paper"))
    out = cached_derivation(policies, populations, domain, mission, seed, n, scenario)
    return dataclasses.replace(mission, introspection_config=dataclasses.replace(
        icfg, thresholds="derived", window=out["window"], low_threshold=out["low"],
        high_threshold=out["high"]))


def cached_derivation(policies, populations, domain, mission: MissionConfig, seed: int,
                      n: int, scenario=None) -> dict:
    """Returns :func:`derive_mission_thresholds`'s result for missions of ``scenario``,
    from the cache in the training folder ``policies`` when it is there."""
    from rover_mj.io import to_json, write_json

    settings = dataclasses.replace(mission, introspection=False, update="mask").to_dict()
    key = {"version": THRESHOLDS_VERSION, "seed": int(seed), "n": int(n),
           "populations": populations.config["files"]["populations.npz"],
           "domain": dataclasses.asdict(domain), "mission": settings,
           "scenario": None if scenario is None else scenario_key(scenario)}
    text = to_json(key)
    key = json.loads(text)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = Path(policies) / "calibration" / f"thresholds-{digest}.json"
    try:
        cached = json.loads(path.read_text())
        if cached["key"] == key:
            return cached["thresholds"]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    records = scenario_missions(populations, domain, mission, calibration_rng(seed), n,
                                scenario)
    out = derive_mission_thresholds(records, mission)
    try:
        write_json(path, {"key": key, "thresholds": out})
    except OSError:
        pass
    return out
