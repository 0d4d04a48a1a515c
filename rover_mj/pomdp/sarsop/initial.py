"""The bounds SARSOP starts from, common to both engines.

- Lower: the blind policies, "do a forever", each one alpha vector: (I - g T_a) alpha = R_a.
- Upper: QMDP by value iteration from the largest possible value, then the fast informed
  bound (FIB, Hauskrecht 2000), whose every iterate from QMDP is again an upper bound.

Terminal states (every action loops to itself with zero reward) are 0 in both.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from ..model import POMDP

__all__ = ["InitialBounds", "initial_bounds"]

# Blind policies are solved exactly (a linear system) up to this many states.
EXACT_BLIND_STATES = 2000


class InitialBounds(NamedTuple):
    blind: np.ndarray  # (A, S): the value of "always do a", row a
    Q: np.ndarray  # (S, A): the upper bound's Q-values at the corner beliefs (FIB or QMDP)
    corner: np.ndarray  # (S,): the upper bound at each corner belief e_s, max over Q's row
    q_low: float  # the smallest and largest of Q (the range the value bins cover)
    q_high: float


def back(model: POMDP, a: int, x: np.ndarray) -> np.ndarray:
    """T[a] @ x, on dense or sparse storage."""
    return model.back(a, x) if model.is_sparse else model.T[a] @ x


def iterations(gamma: float, tol: float) -> int:
    """Enough sweeps of a gamma-contraction to shrink a unit error below tol, capped."""
    if gamma <= 0.0:
        return 2
    return int(min(100_000, math.ceil(math.log(tol) / math.log(gamma)) + 10))


def initial_bounds(model: POMDP, precision: float, fib: bool, deadline: float) -> InitialBounds:
    """Returns the blind-policy vectors and the FIB (``fib``) or QMDP upper bound; each
    iteration stops early at ``deadline`` (what it has is a valid bound)."""
    S, A, O, g = model.n_states, model.n_actions, model.n_observations, model.discount
    R, Z, term = model.R, model.Z, model.terminal
    span_tol = 1e-10 * (1.0 + float(np.abs(R).max()) / (1.0 - g))

    blind = np.empty((A, S))
    for a in range(A):
        if not model.is_sparse and S <= EXACT_BLIND_STATES:
            alpha = np.linalg.solve(np.eye(S) - g * model.T[a], R[a])
        else:
            alpha = np.full(S, R.min() / (1.0 - g))
            for _ in range(iterations(g, span_tol)):
                new = R[a] + g * back(model, a, alpha)
                done = np.max(np.abs(new - alpha)) < span_tol
                alpha = new
                if done or time.perf_counter() > deadline:
                    break
        alpha[term] = 0.0
        blind[a] = alpha

    V = np.full(S, max(R.max(), 0.0) / (1.0 - g))
    V[term] = 0.0
    for _ in range(iterations(g, span_tol)):
        Q = R + g * np.stack([back(model, a, V) for a in range(A)])  # (A, S)
        new = Q.max(axis=0)
        new[term] = 0.0
        done = np.max(np.abs(new - V)) < span_tol
        V = new
        if done or time.perf_counter() > deadline:
            break
    Q = R + g * np.stack([back(model, a, V) for a in range(A)])
    Q[:, term] = 0.0
    if fib:
        tol = max(precision * (1.0 - g) * 0.1, span_tol)
        for _ in range(iterations(g, tol)):
            new = np.empty_like(Q)
            for a in range(A):
                M = Z[a][:, :, None] * Q.T[:, None, :]  # (S', O, A')
                nxt = back(model, a, M.reshape(S, -1)).reshape(S, O, A)
                new[a] = R[a] + g * nxt.max(axis=2).sum(axis=1)
            new[:, term] = 0.0
            new = np.minimum(new, Q)
            done = np.max(Q - new) < tol
            Q = new
            if done or time.perf_counter() > deadline:
                break
    return InitialBounds(blind, Q.T.copy(), Q.max(axis=0), float(Q.min()), float(Q.max()))
