"""SARSOP's search: trials down the belief tree, backups up it, pruning, the main loop.

Engine-agnostic: an engine (:class:`~.dense.DenseEngine` or :class:`~.sparse.SparseEngine`)
holds the bounds and computes with its own belief form; this module decides where to
sample and when to stop.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..model import POMDP
from ..policy import AlphaVectorPolicy
from .dense import DenseEngine
from .options import SolverOptions
from .sparse import SparseEngine
from .tree import BeliefTree, Node, ValueBins

__all__ = ["DenseSolver", "Sarsop", "SparseSolver"]


class Sarsop:
    """One solve of ``model`` on ``engine`` (a class): the clock starts here, the initial
    bounds get a quarter of ``timeout``; :meth:`run` searches until the gap at the start
    belief is at most ``precision``, the timeout, or the memory limit. The search stops
    early enough for the final pruning to end within ``timeout`` too: it keeps back the
    last pruning's seconds scaled by the tree's size and the vectors added since, against
    those of the last one (a pruning brings each tree belief's bounds up to date against
    the vectors added since it was last weighed), with a margin of half, at most a tenth
    of the budget."""

    def __init__(self, model: POMDP, precision: float, options: SolverOptions,
                 timeout: float | None = None, engine=SparseEngine):
        self.t0 = time.perf_counter()
        self.deadline = math.inf if timeout is None else self.t0 + timeout
        self.budget = math.inf if timeout is None else timeout
        # the last pruning: its seconds, the tree's nodes, the vectors added before it;
        # and the vectors it kept
        self.last_prune = (0.0, 1, 1)
        self.kept = 0
        self.precision = precision
        self.options = options
        init_deadline = math.inf if timeout is None else self.t0 + 0.25 * timeout
        self.engine = engine(model, precision, options, init_deadline)
        e = self.engine
        bins = (ValueBins(options.n_bins, e.S, e.initial.q_low, e.initial.q_high)
                if options.deep_sampling else None)
        self.tree = BeliefTree(e.belief_key, e.bin_features, options.merge_beliefs, bins)
        self.root = self.tree.node(e.start_belief())
        self.backups = 0
        self.trials = 0

    # ------------------------------------------------------------------ backup
    def backup(self, node: Node) -> None:
        """A point-based backup at node: a new vector if it lifts the lower bound, a new
        upper-bound value if it lowers the upper."""
        self.backups += 1
        ev = self.engine.evaluate(node)
        O = self.engine.O
        a = int(ev.q_lower.argmax())
        if ev.q_lower[a] > node.L + 1e-12 * (1.0 + abs(node.L)):
            node.L = self.engine.add_vector(node, a, ev.best[a * O:(a + 1) * O])
        u = float(ev.q_upper.max())
        if u < node.U:
            node.U = u
            self.engine.add_upper(node, u)
        if self.tree.bins is not None:
            self.tree.bins.record(node)

    # ------------------------------------------------------------------ sampling
    def trial(self, eps: float) -> int:
        """One path from the root: the action of the best upper bound, the observation of
        the largest weighted excess gap, until the gap is within eps * g**-depth or, by
        selective deep sampling, the predicted value cannot lift the root to its target;
        then backups from the leaf up. Returns the depth reached. Near discount 1 a trial
        can go very deep: it stops at the deadline too (the bounds stay valid whatever
        is backed up)."""
        e, g, bins = self.engine, self.engine.gamma, self.tree.bins
        node = self.root
        L_root, _ = e.bounds_at(node)
        L_t, U_t = L_root, L_root + eps  # the targets at the current node
        path = []
        t = 0
        while True:
            L, U = e.bounds_at(node)
            width = eps * g ** (-t)
            if U - L <= width or t >= self.options.max_depth \
                    or time.perf_counter() > self.stop_at:
                break
            if bins is not None and t > 0 and bins.predicted(node) <= L_t \
                    and U <= max(U_t, L + width):
                break
            ev = e.evaluate(node)
            lo, up, p = ev.lower, ev.upper, ev.p
            a = int(ev.q_upper.argmax())
            excess = (up[a] - lo[a]) - p[a] * width / g
            o = int(excess.argmax())
            if p[a, o] <= 0.0 or excess[o] <= 0.0:
                break
            q_best = float(ev.q_lower.max())
            L_next = max(L_t, q_best)
            U_next = max(U_t, q_best + width)
            rb = e.reward(node, a)
            others_lo = float(lo[a].sum() - lo[a, o])
            others_up = float(up[a].sum() - up[a, o])
            L_t = ((L_next - rb) / g - others_lo) / p[a, o]
            U_t = ((U_next - rb) / g - others_up) / p[a, o]
            path.append(node)
            child = node.children.get((a, o))
            if child is None:
                child = node.children[a, o] = self.tree.node(
                    e.successor(ev.successors, a, o, p[a, o]))
            node = child
            t += 1
        path.append(node)
        for n in reversed(path):
            if time.perf_counter() > self.stop_at:
                break
            self.backup(n)
        return t

    # ------------------------------------------------------------------ pruning
    def prune(self) -> None:
        """SARSOP's pruning, one rule for both engines: keep the vectors best at some tree
        belief and the blind ones, closed under successors (:meth:`Plans.closure`). Where
        the engine finds the vectors best at some belief of the whole simplex (two-state
        models, ``keeps_surface``), those alone: the set's value is then kept everywhere,
        and with it what the policy of any kept vector's plan earns."""
        t = time.perf_counter()
        e = self.engine
        vectors = e.vectors
        added = max(1, vectors.n - self.kept)
        if e.keeps_surface:
            kept = e.best_vectors(self.tree.nodes)
        else:
            keep = np.zeros(vectors.n, dtype=bool)
            keep[:e.A] = True
            keep[e.best_vectors(self.tree.nodes)] = True
            kept = vectors.plans.closure(np.flatnonzero(keep))
        e.keep_vectors(kept, self.tree.nodes)
        self.last_prune = (time.perf_counter() - t, len(self.tree.nodes), added)
        self.kept = vectors.n

    @property
    def stop_at(self) -> float:
        """The search's own deadline: the final pruning's time kept back."""
        seconds, nodes, added = self.last_prune
        grown = len(self.tree.nodes) * (self.engine.vectors.n - self.kept) / (nodes * added)
        # 1.5: a margin for what the scaling misses (the closure, the renumbering)
        return self.deadline - min(1.5 * seconds * max(grown, 0.0), 0.1 * self.budget)

    def memory_bytes(self) -> int:
        """The bytes the solver holds in vectors, bound points, beliefs and caches."""
        return sum(self.engine.memory_parts(self.tree.nodes).values())

    # ------------------------------------------------------------------ main loop
    def run(self) -> AlphaVectorPolicy:
        opt, e = self.options, self.engine
        depth_max = 0
        pruned_at = e.vectors.n
        limit = math.inf if opt.max_memory_mb is None else opt.max_memory_mb * 2**20
        stopped = "precision"
        surface = e.keeps_surface
        while True:
            L, U = e.bounds_at(self.root)
            if U - L <= self.precision:
                break
            if time.perf_counter() > self.stop_at:
                stopped = "timeout"
                break
            if self.trials % 16 == 0 and self.memory_bytes() > limit:
                self.prune()
                pruned_at = e.vectors.n
                if self.memory_bytes() > limit:
                    stopped = "memory"
                    break
            eps = self.precision
            if opt.adaptive_precision:
                eps = max(self.precision, opt.zeta * (U - L))
            depth_max = max(depth_max, self.trial(eps))
            self.trials += 1
            # Prune once the set has grown by 200 and doubled, or by 200 and a quarter when
            # its store is about to fill: the store then grows only for vectors kept. The
            # surface of a two-state model costs little: pruned once grown by 16 and half.
            grown = e.vectors.n - pruned_at
            if surface and grown > 16 and grown > pruned_at / 2:
                self.prune()
                pruned_at = e.vectors.n
            elif grown > 200 and (grown > pruned_at
                                or grown > pruned_at / 4 and e.vectors.spare < 64):
                self.prune()
                pruned_at = e.vectors.n
        to_gap = time.perf_counter() - self.t0
        if opt.polish_1d and e.S == 2 and isinstance(e, DenseEngine):
            e.polish(self.deadline, self.prune)
        self.prune()
        L, U = e.bounds_at(self.root)
        info = {"seconds": time.perf_counter() - self.t0, "seconds_to_gap": to_gap,
                "trials": self.trials, "backups": self.backups,
                "nodes": len(self.tree.nodes), "max_depth": depth_max, "gap": U - L,
                "precision": self.precision, "converged": bool(U - L <= self.precision),
                "stopped": stopped, "vectors": e.vectors.n}
        vectors = e.vectors.matrix()  # the store, shrunk to its vectors, not a copy
        parts = e.memory_parts(self.tree.nodes)
        info["memory_bytes"] = sum(parts.values())
        info.update({f"memory_{k}_bytes": v for k, v in parts.items()})
        return AlphaVectorPolicy(vectors, np.array(e.vectors.plans.actions), lower_bound=L,
                                 upper_bound=U, info=info, copy=False)


class DenseSolver(Sarsop):
    """SARSOP on the numpy engine (dense beliefs)."""

    def __init__(self, model: POMDP, precision: float, options: SolverOptions,
                 timeout: float | None = None):
        super().__init__(model, precision, options, timeout, engine=DenseEngine)


class SparseSolver(Sarsop):
    """SARSOP on the compiled engine (sparse beliefs)."""

    def __init__(self, model: POMDP, precision: float, options: SolverOptions,
                 timeout: float | None = None):
        super().__init__(model, precision, options, timeout, engine=SparseEngine)
