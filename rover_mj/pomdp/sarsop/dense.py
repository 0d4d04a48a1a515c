"""The numpy engine: beliefs as dense (S,) arrays; every backup a handful of vectorised
operations over all actions and observations at once. For two-state models (where it
runs by default) and as the reference of the sparse engine."""

from __future__ import annotations

import time

import numpy as np

from ..model import POMDP
from .initial import back, initial_bounds
from .lower import DenseVectors, surface_1d
from .options import SolverOptions
from .tree import Evaluation, Node
from .upper import DenseSawtooth, Hull1D

__all__ = ["DenseEngine"]

SMALL_CELLS = 100_000  # models of at most this many A*O*S*S cells precompute T Z


class DenseEngine:
    def __init__(self, model: POMDP, precision: float, options: SolverOptions,
                 deadline: float):
        self.model = model
        self.precision = precision
        self.S, self.A, self.O = model.n_states, model.n_actions, model.n_observations
        self.gamma = model.discount
        self.Z, self.R, self.terminal = model.Z, model.R, model.terminal
        self.initial = initial_bounds(model, precision, options.fib, deadline)
        self.vectors = DenseVectors(self.initial.blind, self.O)
        hull = options.hull_1d and self.S == 2
        self.upper = (Hull1D if hull else DenseSawtooth)(self.initial.Q, self.initial.corner)
        # Small models: M[a*O + o, s, s'] = T[a, s, s'] Z[a, s', o], so that a belief's
        # A*O unnormalised successors are one product, b @ M.
        self.M = None
        if not model.is_sparse and self.A * self.O * self.S ** 2 <= SMALL_CELLS:
            self.M = np.ascontiguousarray(
                (model.T[:, None] * self.Z.transpose(0, 2, 1)[:, :, None, :])
                .reshape(self.A * self.O, self.S, self.S))
        # Two-state models: pruning keeps the vectors best at some belief of the whole
        # simplex (the upper surface, exact in one dimension), so it needs no closure.
        self.keeps_surface = self.S == 2

    # ------------------------------------------------------------------ beliefs
    def start_belief(self) -> np.ndarray:
        return np.array(self.model.start, dtype=np.float64)

    def belief_key(self, b: np.ndarray) -> bytes:
        return np.round(b, 12).tobytes()

    def bin_features(self, b: np.ndarray) -> tuple[float, np.ndarray]:
        return float((b @ self.initial.Q).max()), b[b > 0]

    def predict_all(self, b: np.ndarray) -> np.ndarray:
        """(A, S): the distribution of s' after each action from belief b."""
        if not self.model.is_sparse:
            return np.einsum("s,ast->at", b, self.model.T)
        return np.stack([self.model.predict(a, b) for a in range(self.A)])

    def successor(self, X: np.ndarray, a: int, o: int, p: float) -> np.ndarray:
        return X[a * self.O + o] / p

    def reward(self, node: Node, a: int) -> float:
        return float(self.R[a] @ node.b)

    # ------------------------------------------------------------------ bounds
    def evaluate(self, node: Node) -> Evaluation:
        if self.M is not None:
            X = node.b @ self.M
        else:
            P = self.predict_all(node.b)
            X = (P[:, None, :] * self.Z.transpose(0, 2, 1)).reshape(self.A * self.O, self.S)
        total = np.add.reduce(X, axis=1)
        p = total.reshape(self.A, self.O)
        rb = self.R @ node.b
        lo, best = self.vectors.values(X)
        up = self.upper.at(X, total)
        lo, up = lo.reshape(self.A, self.O), up.reshape(self.A, self.O)
        g = self.gamma
        return Evaluation(X, p, lo, up, best, rb + g * lo.sum(axis=1), rb + g * up.sum(axis=1))

    def bounds_at(self, node: Node) -> tuple[float, float]:
        b = node.b
        node.L = max(node.L, float((self.vectors.view @ b).max()))
        node.U = min(node.U, self.upper.at_belief(b))
        return node.L, node.U

    def add_vector(self, node: Node, a: int, best: np.ndarray) -> float:
        """Adds the backed-up vector of a whose successor after o is vector best[o]:
        R_a + g * T_a sum_o diag(Z_a[:, o]) alpha_{best[o]}; returns its value at node."""
        W = (self.Z[a].T * self.vectors.view[best]).sum(axis=0)
        alpha = self.R[a] + self.gamma * back(self.model, a, W)
        alpha[self.terminal] = 0.0
        self.vectors.add(alpha, a, best)
        return float(alpha @ node.b)

    def add_upper(self, node: Node, value: float) -> None:
        self.upper.add(node, value)

    # ------------------------------------------------------------------ pruning
    def best_vectors(self, nodes: list[Node]) -> np.ndarray:
        """The vectors best at some node's belief; for two-state models those best at
        some belief at all (:func:`.lower.surface_1d`)."""
        if self.keeps_surface:
            return surface_1d(self.vectors.view)
        B = np.stack([n.b for n in nodes])
        return np.unique(np.argmax(B @ self.vectors.view.T, axis=1))

    def keep_vectors(self, kept: np.ndarray, nodes: list[Node]) -> None:
        self.vectors.keep(kept)

    def memory_parts(self, nodes: list[Node]) -> dict[str, int]:
        """The bytes held, by what holds them."""
        return {"vectors": self.vectors.nbytes, "upper_bound": self.upper.nbytes,
                "beliefs": sum(n.b.nbytes for n in nodes)}

    # ------------------------------------------------------------------ two-state polish
    def polish(self, deadline: float, prune, n: int = 201, sweeps: int = 200) -> None:
        """Two-state models: point-based backups at n evenly spaced beliefs until no
        vector improves. SARSOP's vectors are accurate at the beliefs it reaches; between
        them (where the mission may still start a belief) a switch of action can be off.
        A backup at every grid belief gives each its own optimal vector, and then the
        switches fall where the optimal vectors cross. Vectors only get added, so the
        bounds at the start belief stay valid; ``prune()`` runs after each sweep (the
        upper surface: a vector best at every grid belief stays). Off by default
        (``SolverOptions.polish_1d``)."""
        x = np.linspace(0.0, 1.0, n)
        B = np.stack([1.0 - x, x], axis=1)
        A, g = self.A, self.gamma
        P = np.stack([self.predict_all(b) for b in B])  # (n, A, S)
        X = P[:, :, None, :] * self.Z.transpose(0, 2, 1)[None]  # (n, A, O, S)
        # Gains below a thousandth of the precision move no switch that matters.
        tol = max(1e-9 * (1.0 + float(np.abs(self.R).max()) / (1.0 - g)),
                  1e-3 * self.precision)
        for _ in range(sweeps):
            G = self.vectors.view
            best = np.argmax(X @ G.T, axis=3)  # (n, A, O)
            W = (self.Z.transpose(0, 2, 1)[None] * G[best]).sum(axis=2)  # (n, A, S')
            alpha = self.R[None] + g * np.stack(
                [back(self.model, a, W[:, a].T).T for a in range(A)], axis=1)  # (n, A, S)
            alpha[:, :, self.terminal] = 0.0
            q = np.einsum("nas,ns->na", alpha, B)
            pick = np.argmax(q, axis=1)
            gain = q[np.arange(n), pick] - (B @ G.T).max(axis=1)
            better = np.flatnonzero(gain > tol)
            if len(better) == 0 or time.perf_counter() > deadline:
                break
            fresh = np.unique(np.round(alpha[better, pick[better]], 12), axis=0,
                              return_index=True)[1]
            for k in better[fresh]:
                self.vectors.add(alpha[k, pick[k]], int(pick[k]), best[k, pick[k]])
            prune()
