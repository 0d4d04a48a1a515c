"""POMDP toolkit: Cassandra ``.pomdp`` files, a SARSOP solver, APPL ``.policy`` files,
beliefs, and the paper's expertise model.

Pure numpy: nothing here imports torch, MuJoCo or rendering. A mission step::

    from rover_mj.pomdp import QueryPolicy, expertise_observation, load_expertise
    model, policy = load_expertise()          # solved again if the .pomdp changed
    team = QueryPolicy(model, policy, n=5)    # one belief per rover, start belief
    prev = team.act()                         # (5,) action indices
    ...                                       # each 1 s step:
    team.update(prev, expertise_observation(running_average))   # (5,) each
    prev = team.act()                         # model.action_index("request") asks

The names below load their module when first used (PEP 562): ``rover-mj pomdp solve``
reads, solves and writes without the beliefs, the simulator or the expertise model.
"""

from __future__ import annotations

from rover_mj.lazy import lazy_names

_WHERE = {
    "Belief": "belief", "QueryPolicy": "belief",
    "PomdpFormatError": "cassandra", "format_pomdp": "cassandra", "parse_pomdp": "cassandra",
    "read_pomdp": "cassandra", "write_pomdp": "cassandra",
    "ASSETS_DIR": "expertise", "EXPERTISE_MODEL": "expertise", "EXPERTISE_POLICY": "expertise",
    "EXPERTISE_THRESHOLDS": "expertise", "expertise_observation": "expertise",
    "expertise_variant": "expertise", "load_expertise": "expertise",
    "POMDP": "model", "SparseTransitions": "model",
    "AlphaVectorPolicy": "policy", "PolicyFormatError": "policy", "read_policy": "policy",
    "write_policy": "policy",
    "SolverOptions": "sarsop", "solve": "sarsop",
    "SimulationResult": "simulate", "simulate": "simulate",
}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = lazy_names(__name__, _WHERE)
