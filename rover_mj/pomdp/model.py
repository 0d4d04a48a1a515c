"""The POMDP model: names, transition, observation and reward arrays, discount, start.

Conventions (those of Cassandra's format and APPL):

- ``T[a, s, s']`` = P(s' | s, a), shape (A, S, S); a dense ndarray, or a
  :class:`SparseTransitions` for large models (one CSR matrix per action).
- ``Z[a, s', o]`` = P(o | s', a), shape (A, S, O), always dense (O is small in practice).
- ``R[a, s]``, shape (A, S): the *expected* immediate reward of doing ``a`` in ``s``,
  ``sum_{s', o} T[a, s, s'] Z[a, s', o] R(a, s, s', o)`` where ``R(a, s, s', o)`` is the
  Cassandra file's reward. The value of every policy depends on the file's rewards only
  through this expectation, so the model keeps it and nothing else; a file that makes
  rewards depend on s' or o reads into an equivalent model and is written back as
  ``R: a : s : * : *`` lines.
- ``discount`` in [0, 1]; ``start`` the start belief, shape (S,).

The arrays are made read-only: a model is a value, shared freely between beliefs,
policies and solvers.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["POMDP", "SparseTransitions", "ROW_TOLERANCE", "NAME_PATTERN", "RESERVED_NAMES"]

#: Probability rows must sum to 1 within this (Cassandra's and APPL's tolerance).
ROW_TOLERANCE = 1e-5
#: A state, action or observation name as the file format allows it.
NAME_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_\-]*\Z")
#: Words of the file format that cannot be names.
RESERVED_NAMES = frozenset(
    {"discount", "values", "states", "actions", "observations", "start", "include",
     "exclude", "reward", "cost", "uniform", "identity", "reset", "T", "O", "R"}
)

# Rewards beyond this overflow float64 once discounted values sum them.
MAX_ABS_REWARD = 1e100


class SparseTransitions:
    """Returns nothing; holds ``T[a, s, s']`` as one CSR matrix per action.

    ``rows[a] = (indptr (S+1,), indices (nnz,), data (nnz,))``. Indexing works like the
    dense array for single entries and rows: ``T[a, s, s2]`` is a float, ``T[a, s]`` a dense
    row (S,), ``T[a]`` a dense (S, S) matrix (only sensible for moderate S).
    """

    def __init__(self, n_states: int, rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]]):
        self.n_states = int(n_states)
        self._csr = []
        self._csc = []
        for indptr, indices, data in rows:
            indptr = np.asarray(indptr, dtype=np.int64)
            indices = np.asarray(indices, dtype=np.int64)
            data = np.asarray(data, dtype=np.float64)
            if indptr.shape != (self.n_states + 1,) or indices.shape != data.shape:
                raise ValueError("T: CSR arrays have inconsistent shapes")
            if indptr[0] != 0 or indptr[-1] != len(data) or np.any(np.diff(indptr) < 0):
                raise ValueError("T: CSR indptr must rise from 0 to nnz")
            if len(indices) and (indices.min() < 0 or indices.max() >= self.n_states):
                raise ValueError(f"T: column indices must be in [0, {self.n_states})")
            for arr in (indptr, indices, data):
                arr.setflags(write=False)
            self._csr.append((indptr, indices, data))
            row_of = np.repeat(np.arange(self.n_states), np.diff(indptr))
            order = np.lexsort((row_of, indices))
            counts = np.bincount(indices, minlength=self.n_states)
            cptr = np.concatenate([[0], np.cumsum(counts)])
            self._csc.append((cptr, row_of[order], data[order], counts > 0))

    @property
    def shape(self) -> tuple[int, int, int]:
        return (len(self._csr), self.n_states, self.n_states)

    @property
    def nnz(self) -> int:
        return sum(len(d) for _, _, d in self._csr)

    def csr(self, a: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Returns action ``a``'s (indptr, indices, data)."""
        return self._csr[a]

    def row(self, a: int, s: int) -> np.ndarray:
        """Returns the dense row ``T[a, s, :]``, shape (S,)."""
        indptr, indices, data = self._csr[a]
        out = np.zeros(self.n_states)
        out[indices[indptr[s]:indptr[s + 1]]] = data[indptr[s]:indptr[s + 1]]
        return out

    def __getitem__(self, key):
        if isinstance(key, tuple) and len(key) == 3:
            return float(self.row(int(key[0]), int(key[1]))[int(key[2])])
        if isinstance(key, tuple) and len(key) == 2:
            return self.row(int(key[0]), int(key[1]))
        if isinstance(key, tuple) and len(key) == 1:
            key = key[0]
        a = int(key)
        return np.stack([self.row(a, s) for s in range(self.n_states)])

    def toarray(self) -> np.ndarray:
        """Returns the dense (A, S, S) array."""
        out = np.zeros(self.shape)
        for a, (indptr, indices, data) in enumerate(self._csr):
            rows = np.repeat(np.arange(self.n_states), np.diff(indptr))
            out[a, rows, indices] = data
        return out

    def matvec(self, a: int, x: np.ndarray) -> np.ndarray:
        """Returns ``T[a] @ x`` for x of shape (S,) or (S, K)."""
        indptr, indices, data = self._csr[a]
        x = np.asarray(x, dtype=np.float64)
        terms = x[indices] * (data if x.ndim == 1 else data[:, None])
        # Every row of a stochastic matrix has an entry, so reduceat sees no empty segment.
        return np.add.reduceat(terms, indptr[:-1], axis=0)

    def rmatvec(self, a: int, b: np.ndarray) -> np.ndarray:
        """Returns ``b @ T[a]`` for b of shape (S,) or (N, S)."""
        cptr, rows, data, nonempty = self._csc[a]
        b = np.asarray(b, dtype=np.float64)
        out = np.zeros(b.shape)
        if len(data) == 0:
            return out
        terms = b[..., rows] * data
        starts = np.minimum(cptr[:-1], len(data) - 1)
        sums = np.add.reduceat(terms, starts, axis=-1)
        out[..., nonempty] = sums[..., nonempty]
        return out


def _names(field: str, names) -> tuple[str, ...]:
    names = tuple(str(n) for n in names)
    if not names:
        raise ValueError(f"{field} must name at least one element")
    for i, n in enumerate(names):
        if n != str(i) and (not NAME_PATTERN.match(n) or n in RESERVED_NAMES):
            raise ValueError(
                f"{field}[{i}] = {n!r} must be a letter then letters, digits, '_' or '-' "
                f"(not a keyword of the format), or the index {i!r} itself"
            )
    if len(set(names)) != len(names):
        raise ValueError(f"{field} must be distinct, got {names}")
    return names


def _readonly(x: np.ndarray) -> np.ndarray:
    x = np.array(x, dtype=np.float64)
    x.setflags(write=False)
    return x


@dataclass(frozen=True, eq=False)
class POMDP:
    """A discrete POMDP; see the module docstring for the arrays' conventions.

    A bad field raises ValueError that names it and the allowed range.
    """

    states: tuple[str, ...]
    actions: tuple[str, ...]
    observations: tuple[str, ...]
    T: np.ndarray | SparseTransitions
    Z: np.ndarray
    R: np.ndarray
    discount: float
    start: np.ndarray

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "states", _names("states", self.states))
        set_(self, "actions", _names("actions", self.actions))
        set_(self, "observations", _names("observations", self.observations))
        S, A, O = len(self.states), len(self.actions), len(self.observations)
        tol = ROW_TOLERANCE

        if isinstance(self.T, SparseTransitions):
            if self.T.shape != (A, S, S):
                raise ValueError(f"T must have shape {(A, S, S)}, got {self.T.shape}")
            for a in range(A):
                indptr, _, data = self.T.csr(a)
                if not np.all(np.isfinite(data)) or np.any(data < 0) or np.any(data > 1 + tol):
                    raise ValueError(f"T[{a}] entries must be probabilities in [0, 1]")
                sums = np.add.reduceat(data, indptr[:-1]) if len(data) else np.zeros(S)
                sums[np.diff(indptr) == 0] = 0.0
                _check_rows(f"T[{self.actions[a]!r}]", sums, self.states)
        else:
            set_(self, "T", self._stochastic("T", self.T, (A, S, S)))
        set_(self, "Z", self._stochastic("Z", self.Z, (A, S, O)))

        R = _readonly(self.R)
        if R.shape != (A, S):
            raise ValueError(f"R must have shape {(A, S)} (expected reward of a in s), "
                             f"got {R.shape}")
        if not np.all(np.isfinite(R)) or np.abs(R).max() > MAX_ABS_REWARD:
            raise ValueError(f"R must be finite and at most {MAX_ABS_REWARD:g} in magnitude "
                             f"(larger rewards overflow the discounted values), got up to "
                             f"{np.abs(R).max():.3g}")
        set_(self, "R", R)

        d = float(self.discount)
        if not (0.0 <= d <= 1.0):
            raise ValueError(f"discount must be in [0, 1], got {self.discount!r}")
        set_(self, "discount", d)

        start = _readonly(self.start)
        if start.shape != (S,):
            raise ValueError(f"start must have shape {(S,)}, got {start.shape}")
        if not np.all(np.isfinite(start)) or np.any(start < 0) or abs(start.sum() - 1) > tol:
            raise ValueError(f"start must be a probability vector summing to 1 within {tol}")
        set_(self, "start", start)

    def _stochastic(self, field: str, x, shape: tuple[int, int, int]) -> np.ndarray:
        x = _readonly(x)
        if x.shape != shape:
            raise ValueError(f"{field} must have shape {shape}, got {x.shape}")
        if not np.all(np.isfinite(x)) or np.any(x < 0) or np.any(x > 1 + ROW_TOLERANCE):
            raise ValueError(f"{field} entries must be probabilities in [0, 1]")
        for a in range(shape[0]):
            _check_rows(f"{field}[{self.actions[a]!r}]", x[a].sum(axis=1), self.states)
        return x

    # ----------------------------------------------------------------- sizes and names
    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @property
    def n_observations(self) -> int:
        return len(self.observations)

    @property
    def is_sparse(self) -> bool:
        return isinstance(self.T, SparseTransitions)

    def state_index(self, state: int | str) -> int:
        """Returns the index of a state given by name or index."""
        return _index("state", self.states, state)

    def action_index(self, action: int | str) -> int:
        """Returns the index of an action given by name or index."""
        return _index("action", self.actions, action)

    def observation_index(self, observation: int | str) -> int:
        """Returns the index of an observation given by name or index."""
        return _index("observation", self.observations, observation)

    # ----------------------------------------------------------------- dynamics
    def transition_row(self, a: int, s: int) -> np.ndarray:
        """Returns ``T[a, s, :]`` as a dense row (S,)."""
        return self.T.row(a, s) if self.is_sparse else self.T[a, s]

    def transition_csr(self, a: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Returns ``T[a]`` as CSR (indptr (S+1,), columns, probabilities), zeros left out."""
        if self.is_sparse:
            return self.T.csr(a)
        rows, cols = np.nonzero(self.T[a])
        indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=self.n_states))])
        return indptr, cols, self.T[a][rows, cols]

    def dense_T(self) -> np.ndarray:
        """Returns T as a dense (A, S, S) array (a copy for sparse models)."""
        return self.T.toarray() if self.is_sparse else self.T

    def predict(self, a: int, b: np.ndarray) -> np.ndarray:
        """Returns ``b @ T[a]``: the distribution of s' after ``a`` from belief(s) b (..., S)."""
        return self.T.rmatvec(a, b) if self.is_sparse else np.asarray(b) @ self.T[a]

    def back(self, a: int, x: np.ndarray) -> np.ndarray:
        """Returns ``T[a] @ x`` for x of shape (S,) or (S, K): expectation over s'."""
        return self.T.matvec(a, x) if self.is_sparse else self.T[a] @ np.asarray(x)

    @cached_property
    def terminal(self) -> np.ndarray:
        """Returns the mask (S,) of terminal states: every action loops to the state itself
        with probability 1 and zero reward (APPL's convention)."""
        S = self.n_states
        stay = np.ones(S, dtype=bool)
        for a in range(self.n_actions):
            if self.is_sparse:
                indptr, indices, data = self.T.csr(a)
                diag = np.zeros(S)
                rows = np.repeat(np.arange(S), np.diff(indptr))
                hit = indices == rows
                diag[rows[hit]] = data[hit]
            else:
                diag = np.diagonal(self.T[a])
            stay &= diag >= 1.0 - 1e-12
        return stay & np.all(self.R == 0.0, axis=0)


def _index(kind: str, names: tuple[str, ...], key: int | str) -> int:
    if isinstance(key, str):
        try:
            return names.index(key)
        except ValueError:
            raise ValueError(f"unknown {kind} {key!r}; expected one of {names}") from None
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        if 0 <= key < len(names):
            return int(key)
    raise ValueError(f"{kind} must be a name in {names} or an index in [0, {len(names)}), "
                     f"got {key!r}")


def _check_rows(what: str, sums: np.ndarray, states: tuple[str, ...]) -> None:
    bad = np.flatnonzero(np.abs(sums - 1.0) > ROW_TOLERANCE)
    if len(bad):
        s = bad[0]
        raise ValueError(f"{what} row for state {states[s]!r} sums to {sums[s]:.9g}; "
                         f"rows must sum to 1 within {ROW_TOLERANCE}")
