"""The compiled engine (:mod:`rover_mj.pomdp.kernels`): a belief is (sorted state
indices, probabilities), the transitions one stacked CSR, the vectors stored by state,
the sawtooth points chained by their first state. Nothing costs S x S: a backup costs the
successors' support times the vectors, plus one pass over T's entries for the new vector.

Each node caches the bounds at its successors and at itself (:class:`CachedBounds`).
Vectors are only added between prunes and upper-bound values only fall, so a cached batch
is brought up to date against the vectors added and the points touched since, instead of
all of them; a prune renumbers the vectors in every cache.
"""

from __future__ import annotations

import hashlib
from typing import NamedTuple

import numpy as np

from ..jit import kernels
from ..model import POMDP
from .initial import initial_bounds
from .lower import SparseVectors
from .options import SolverOptions
from .tree import Evaluation, Node
from .upper import SparseSawtooth

__all__ = ["CachedBounds", "SparseEngine"]


class CachedBounds(NamedTuple):
    """The bounds at a batch of beliefs, as of a moment of the solve."""

    epoch: int  # the vector set's prune count then (-1: renumbering lost it)
    n_vectors: int  # vectors 0..n_vectors-1 are counted in lower
    n_touched: int  # sawtooth points touched before are counted in saw
    lower: np.ndarray  # best vector value at each belief ...
    best: np.ndarray  # ... and that vector
    fib: np.ndarray  # the initial upper bound (never changes)
    saw: np.ndarray  # the sawtooth value


class SparseEngine:
    keeps_surface = False  # pruning keeps the vectors best at the tree's beliefs, closed

    def __init__(self, model: POMDP, precision: float, options: SolverOptions,
                 deadline: float):
        self.model = model
        self.S, self.A, self.O = model.n_states, model.n_actions, model.n_observations
        self.gamma = model.discount
        self.terminal = model.terminal
        rows = [model.transition_csr(a) for a in range(self.A)]
        offsets = np.cumsum([0] + [len(r[2]) for r in rows[:-1]])
        self.t_ptr = np.stack([r[0] + off for r, off in zip(rows, offsets, strict=True)])
        self.t_ind = np.concatenate([r[1] for r in rows]).astype(np.int64)
        self.t_dat = np.concatenate([r[2] for r in rows]).astype(np.float64)
        self.Z = np.ascontiguousarray(model.Z)
        self.R = np.ascontiguousarray(model.R)
        self.scratch = np.zeros(self.S)  # all zeros between kernel calls
        self.mark = np.full(self.S, -1, dtype=np.int64)  # all -1 between kernel calls
        self.initial = initial_bounds(model, precision, options.fib, deadline)
        self.vectors = SparseVectors(self.initial.blind, self.O)
        self.upper = SparseSawtooth(self.initial.Q, self.initial.corner)

    # ------------------------------------------------------------------ beliefs
    def start_belief(self) -> tuple[np.ndarray, np.ndarray]:
        b = np.array(self.model.start, dtype=np.float64)
        idx = np.flatnonzero(b > 0)
        return idx, b[idx]

    def belief_key(self, b) -> bytes:
        """16 bytes, whatever the support (its bytes themselves were 16 per state held:
        4 KiB for a RockSample(7,8) belief over 256 states)."""
        idx, val = b
        return hashlib.blake2b(idx.tobytes() + np.round(val, 12).tobytes(),
                               digest_size=16).digest()

    def bin_features(self, b) -> tuple[float, np.ndarray]:
        idx, val = b
        return float((val @ self.upper.Q[idx]).max()), val

    def successor(self, X, a: int, o: int, p: float):
        idx, val, ptr = X
        q = a * self.O + o
        return idx[ptr[q]:ptr[q + 1]].copy(), val[ptr[q]:ptr[q + 1]] / p

    def reward(self, node: Node, a: int) -> float:
        idx, val = node.b
        return float(val @ self.R[a, idx])

    # ------------------------------------------------------------------ bounds
    def batch_values(self, cache: CachedBounds | None, idx, val, ptr):
        """Returns (the new cache, lower values, best vectors, upper values) at the batch
        ``(idx, val, ptr)``; ``cache`` is what an earlier call returned for the same batch
        (or None)."""
        vectors, upper = self.vectors, self.upper
        if cache is not None and cache.epoch == vectors.epoch:
            lo, best = cache.lower.copy(), cache.best.copy()
            new_lo, new_best = vectors.values(idx, val, ptr, cache.n_vectors)
            better = new_lo > lo
            lo[better] = new_lo[better]
            best[better] = new_best[better]
        else:
            lo, best = vectors.values(idx, val, ptr)
        upper.refresh()
        if cache is not None:
            fib, saw = cache.fib, cache.saw.copy()
            upper.lower_saw(idx, val, ptr, cache.n_touched, saw, self.scratch)
        else:
            fib, saw = upper.parts(idx, val, ptr, self.scratch)
        cache = CachedBounds(vectors.epoch, vectors.n, upper.n_touched, lo, best, fib, saw)
        return cache, lo, best, np.minimum(fib, saw)

    @staticmethod
    def live_rows(X) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The rows of the batch ``X = (idx, val, ptr)`` that are not empty, and the batch
        of those rows alone (the same entries: an empty row holds none)."""
        idx, val, ptr = X
        live = np.flatnonzero(ptr[1:] > ptr[:-1])
        return live, (idx, val, np.concatenate(([0], ptr[live + 1])))

    def evaluate(self, node: Node) -> Evaluation:
        idx, val = node.b
        *X, p = kernels.expand(idx, val, self.t_ptr, self.t_ind, self.t_dat, self.Z,
                               self.scratch, self.mark)
        # An (a, o) that cannot happen has the empty belief: both bounds are 0 there (and
        # vector 0 its successor). The cache holds the others only: on a model whose
        # observations mostly cannot happen (Tag's: the robot sees its own cell) it is a
        # fraction of A x O.
        live, packed = self.live_rows(X)
        node.successor_cache, lo_live, best_live, up_live = self.batch_values(
            node.successor_cache, *packed)
        n = self.A * self.O
        lo, up, best = np.zeros(n), np.zeros(n), np.zeros(n, dtype=best_live.dtype)
        lo[live], up[live], best[live] = lo_live, up_live, best_live
        rb = self.R[:, idx] @ val
        g = self.gamma
        lo, up = lo.reshape(self.A, self.O), up.reshape(self.A, self.O)
        return Evaluation(X, p, lo, up, best, rb + g * lo.sum(axis=1), rb + g * up.sum(axis=1))

    def bounds_at(self, node: Node) -> tuple[float, float]:
        idx, val = node.b
        ptr = np.array([0, len(idx)], dtype=np.int64)
        # A node keeps its own cached bounds as numpy scalars (four arrays of one value
        # each cost 480 bytes, a third of a node): arrays again for the batch of one.
        own = node.own_cache
        if own is not None:
            own = own._replace(lower=own.lower[None], best=own.best[None], fib=own.fib[None],
                               saw=own.saw[None])
        own, lo, best, up = self.batch_values(own, idx, val, ptr)
        node.own_cache = own._replace(lower=own.lower[0], best=own.best[0], fib=own.fib[0],
                                      saw=own.saw[0])
        if lo[0] > node.L:
            node.L = float(lo[0])
            node.best = int(best[0])
        node.U = min(node.U, float(up[0]))
        return node.L, node.U

    def add_vector(self, node: Node, a: int, best: np.ndarray) -> float:
        alpha = kernels.backup_vector(a, best, self.vectors.GT, self.t_ptr, self.t_ind,
                                      self.t_dat, self.Z, self.R, self.gamma, self.terminal,
                                      self.scratch)
        node.best = self.vectors.add(alpha, a, best)
        idx, val = node.b
        return float(alpha[idx] @ val)

    def add_upper(self, node: Node, value: float) -> None:
        self.upper.add(node, value)

    # ------------------------------------------------------------------ pruning
    def best_vectors(self, nodes: list[Node]) -> np.ndarray:
        """The vectors best at some node's belief. Each node's cached bounds are brought
        up to date against the vectors added since, so the cost is the tree's size times
        the new vectors, not the set's square."""
        for n in nodes:
            self.bounds_at(n)
        return np.array([n.best for n in nodes], dtype=np.int64)

    def keep_vectors(self, kept: np.ndarray, nodes: list[Node]) -> None:
        """Keeps the vectors ``kept`` and renumbers them in the caches (a cache whose best
        vector went is recomputed when next used)."""
        remap = self.vectors.keep(kept)
        for n in nodes:
            n.best = int(remap[n.best])
            n.successor_cache = self._renumbered(n.successor_cache, kept, remap)
            n.own_cache = self._renumbered(n.own_cache, kept, remap)

    def _renumbered(self, cache: CachedBounds | None, kept, remap) -> CachedBounds | None:
        if cache is None:
            return None
        best = remap[cache.best]
        epoch = self.vectors.epoch
        current = cache.epoch == epoch - 1 and np.all(best >= 0)
        return cache._replace(epoch=epoch if current else -1, best=best,
                              n_vectors=int(np.searchsorted(kept, cache.n_vectors)))

    def memory_parts(self, nodes: list[Node]) -> dict[str, int]:
        """The bytes held, by what holds them."""
        caches = sum(c.lower.nbytes + c.best.nbytes + c.fib.nbytes + c.saw.nbytes
                     for n in nodes for c in (n.successor_cache, n.own_cache)
                     if c is not None)
        return {"vectors": self.vectors.nbytes, "upper_bound": self.upper.nbytes,
                "transitions": self.t_ind.nbytes + self.t_dat.nbytes + self.t_ptr.nbytes,
                "beliefs": sum(n.b[0].nbytes + n.b[1].nbytes for n in nodes),
                "cached_bounds": caches}
