"""The rover's policy network as genomes, and teams of them as stacked weights (numpy).

A network maps the 8-number quadrant state to a body-frame displacement:
``8 -> H (tanh) -> 2 (tanh)`` (docs/design.md, "policy"); a network trained in a world
with obstacles also reads the 4 entries of the obstacle sensor after them
(:func:`rover_mj.domain.state.obstacle_state`), ``12 -> H -> 2``. Its input width n_in
follows from the genome's length (:func:`n_inputs`). A population of networks is kept as
one array of flat parameter vectors, a *genome* per network, laid out as the concatenation
of :class:`PolicyNet`'s ``state_dict`` in its order:

=================  ============  =====================================
key                shape         genome slice
=================  ============  =====================================
``hidden.weight``  (H, n_in)     ``[0, n H)``
``hidden.bias``    (H,)          ``[n H, (n + 1) H)``
``out.weight``     (2, H)        ``[(n + 1) H, (n + 3) H)``
``out.bias``       (2,)          ``[(n + 3) H, (n + 3) H + 2)``
=================  ============  =====================================

so that any member can be loaded into a ``PolicyNet``
(:func:`rover_mj.learning.torch_policy.policy_net`, the torch module, imported only where
used) and the stacked evaluation is checked against the module in the tests. The compiled
forward pass is :func:`rover_mj.learning.kernels.team_forward`.

Why the stacked evaluation is numpy and not torch: a team step at the paper's size is
B = 30 teams x R = 5 networks of 8 -> 32 -> 2, about 40 thousand multiply-adds. That is
far below what either library needs to pay for its per-call overhead, so the cost is the
number of calls times the overhead. Measured by ``rover-mj bench train`` on this shared
2-core machine: the four numpy calls of :meth:`TeamWeights.__call__` take 24-40 us a step,
the same stacked weights through ``torch.baddbmm`` and ``tanh_`` 69-76 us with one torch
thread and 410-560 us with two (the threads wait for each other and for the other
processes on the cores), and the unbatched loop of one ``PolicyNet`` forward per network
is part of a baseline 25x slower than the batched epoch. Over the 100 000 steps of a
1000-epoch run torch would add 4-5 s. :meth:`TeamWeights.torch_forward` keeps the torch
path (the bench times it; the tests check it against the numpy path).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "INPUT_SCALE",
    "INPUT_TRANSFORMS",
    "N_ACTION",
    "N_STATE",
    "TeamWeights",
    "check_hidden",
    "check_transform",
    "init_genomes",
    "n_inputs",
    "n_params",
    "transform_state",
    "unpack",
]

N_STATE = 8
N_ACTION = 2

# The fixed input transforms a network may apply to its 8-number state before its first
# layer (part of the network: the same in training, missions and envs):
#   "none": the state as it is (the paper's);
#   "log":  log(1 + s / INPUT_SCALE), entry by entry. A lone POI 60 m away gives s ~ 0.1,
#           a POI 1 m away s ~ 10: a range of 100 becomes one of 7 (0.69 to 4.6), so a far,
#           faint POI moves the network as clearly as a near field does.
INPUT_TRANSFORMS = ("none", "log")
INPUT_SCALE = 0.1


def check_transform(kind: str) -> str:
    if kind not in INPUT_TRANSFORMS:
        raise ValueError(f"input_transform must be one of {INPUT_TRANSFORMS}, got {kind!r}")
    return kind


def transform_state(state: np.ndarray, kind: str) -> np.ndarray:
    """Returns the network's input for states (..., 8) under the input transform ``kind``
    (a new array for "log", ``state`` itself for "none")."""
    if kind == "none":
        return state
    out = state / INPUT_SCALE
    return np.log1p(out, out=out)


def n_params(hidden: int, n_in: int = N_STATE) -> int:
    """Returns the length of one network's genome: n_in H + H + 2H + 2 (n_in 8: the
    paper's)."""
    return n_in * hidden + hidden + N_ACTION * hidden + N_ACTION


def n_inputs(length: int, hidden: int) -> int:
    """Returns the input width n_in of a network of ``hidden`` units whose genome has
    ``length`` parameters, or raises ValueError when there is none."""
    h = check_hidden(hidden)
    n, rest = divmod(length - (1 + N_ACTION) * h - N_ACTION, h)
    if rest or n < 1:
        raise ValueError(f"genomes must have a last axis of n_in x {h} + {3 * h + 2} "
                         f"(n_in = 8, or 12 with the obstacle sensor) for hidden={h}, "
                         f"got {length}")
    return int(n)


def check_hidden(hidden) -> int:
    if isinstance(hidden, bool) or int(hidden) != hidden or hidden < 1:
        raise ValueError(f"hidden must be an int >= 1, got {hidden!r}")
    return int(hidden)


def unpack(genomes: np.ndarray, hidden: int) -> dict[str, np.ndarray]:
    """Returns views of ``genomes`` (..., n_params) as PolicyNet's ``state_dict`` shapes.

    Keys and shapes: ``hidden.weight`` (..., H, n_in), ``hidden.bias`` (..., H),
    ``out.weight`` (..., 2, H), ``out.bias`` (..., 2); n_in from the genome's length.
    """
    h = check_hidden(hidden)
    lead = genomes.shape[:-1]
    n = n_inputs(genomes.shape[-1], h)
    a, b, c = n * h, n * h + h, n * h + h + N_ACTION * h
    return {
        "hidden.weight": genomes[..., :a].reshape(lead + (h, n)),
        "hidden.bias": genomes[..., a:b],
        "out.weight": genomes[..., b:c].reshape(lead + (N_ACTION, h)),
        "out.bias": genomes[..., c:],
    }


def init_genomes(rng: np.random.Generator, shape: tuple[int, ...], hidden: int,
                 n_in: int = N_STATE) -> np.ndarray:
    """Returns random genomes (*shape, n_params) of networks of ``n_in`` inputs, drawn as
    torch's ``nn.Linear`` draws them.

    Every weight and bias of a layer with ``fan_in`` inputs is U(-1/sqrt(fan_in),
    1/sqrt(fan_in)), drawn from ``rng`` (not torch's global generator) so that a seed fixes
    the run.
    """
    h = check_hidden(hidden)
    g = np.empty(tuple(shape) + (n_params(h, n_in),))
    parts = unpack(g, h)
    for key, part in parts.items():
        bound = 1.0 / np.sqrt(n_in if key.startswith("hidden") else h)
        part[...] = rng.uniform(-bound, bound, size=part.shape)
    return g


class TeamWeights:
    """The networks of B teams of R rovers as stacked weights, evaluated in one batch.

    Built from genomes (B, R, n_params): team b's rover r is the network
    ``genomes[b, r]``, after the input transform ``input_transform``; or, without copying
    them out, from a pool (R, M, n_params) of each rover's networks and the teams' members
    (B, R) (:meth:`from_pool`). Calling it on states (B, R, 8) gives displacements
    (B, R, 2) in [-1, 1] with four numpy calls per layer pair, whatever B and R are; the
    compiled kernels take :meth:`pool_members`.
    """

    def __init__(self, genomes: np.ndarray, hidden: int, input_transform: str = "none"
                 ) -> None:
        genomes = np.asarray(genomes, dtype=np.float64)
        if genomes.ndim != 3:
            raise ValueError(f"genomes must have shape (B, R, n_params), got {genomes.shape}")
        self.n_in = n_inputs(genomes.shape[-1], hidden)  # checks hidden against the length
        self.hidden = int(hidden)
        self.input_transform = check_transform(input_transform)
        self.shape = genomes.shape[:2]
        self._genomes: np.ndarray | None = genomes
        self._pool: tuple[np.ndarray, np.ndarray] | None = None
        self._layers: tuple[np.ndarray, ...] | None = None
        self._torch: tuple | None = None

    @classmethod
    def from_pool(cls, pool: np.ndarray, members: np.ndarray, hidden: int,
                  input_transform: str = "none") -> TeamWeights:
        """Returns the teams whose rover r is ``pool[r, members[b, r]]``; pool (R, M,
        n_params) float64, members (B, R) int. Unchecked; nothing is copied until a numpy
        call needs the stacked genomes."""
        team = cls.__new__(cls)
        team.n_in = n_inputs(pool.shape[-1], hidden)
        team.hidden = int(hidden)
        team.input_transform = check_transform(input_transform)
        team.shape = members.shape
        team._genomes = None
        team._pool = (np.ascontiguousarray(pool, dtype=np.float64),
                      np.ascontiguousarray(members, dtype=np.int64))
        team._layers = None
        team._torch = None
        return team

    @property
    def genomes(self) -> np.ndarray:
        """(B, R, n_params): team b's rover r's genome."""
        if self._genomes is None:
            pool, members = self._pool
            self._genomes = pool[np.arange(pool.shape[0]), members]
        return self._genomes

    def pool_members(self) -> tuple[np.ndarray, np.ndarray]:
        """Returns (pool (R, M, n_params), members (B, R) int64), contiguous: the networks
        as :func:`rover_mj.learning.kernels.episode_batch` takes them."""
        if self._pool is None:
            n_teams, n_rovers = self.shape
            self._pool = (np.ascontiguousarray(self._genomes.swapaxes(0, 1)),
                          np.tile(np.arange(n_teams, dtype=np.int64)[:, None], (1, n_rovers)))
        return self._pool

    def _numpy_layers(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if self._layers is None:
            parts = unpack(self.genomes, self.hidden)
            # Transposed once so that each step is a row-vector times a contiguous matrix.
            self._layers = (
                np.ascontiguousarray(parts["hidden.weight"].swapaxes(-1, -2)),  # (B,R,8,H)
                np.ascontiguousarray(parts["hidden.bias"][..., None, :]),  # (B,R,1,H)
                np.ascontiguousarray(parts["out.weight"].swapaxes(-1, -2)),  # (B,R,H,2)
                np.ascontiguousarray(parts["out.bias"][..., None, :]),  # (B,R,1,2)
            )
        return self._layers

    def __call__(self, state: np.ndarray) -> np.ndarray:
        """Returns displacements (B, R, 2) for states (B, R, n_in); unchecked (hot loop)."""
        state = transform_state(state, self.input_transform)
        w1, b1, w2, b2 = self._numpy_layers()
        h = state[..., None, :] @ w1
        h += b1
        np.tanh(h, out=h)
        a = h @ w2
        a += b2
        np.tanh(a, out=a)
        return a[..., 0, :]

    def torch_forward(self, state: np.ndarray) -> np.ndarray:
        """Returns the same as calling it, computed with ``torch.baddbmm`` (for comparison)."""
        import torch

        if self._torch is None:
            n = self.shape[0] * self.shape[1]
            self._torch = tuple(
                torch.from_numpy(x.reshape((n,) + x.shape[2:]))
                for x in self._numpy_layers()
            )
        w1, b1, w2, b2 = self._torch
        state = transform_state(state, self.input_transform)
        x = torch.from_numpy(np.ascontiguousarray(state).reshape(-1, 1, self.n_in))
        with torch.no_grad():
            h = torch.baddbmm(b1, x, w1).tanh_()
            a = torch.baddbmm(b2, h, w2).tanh_()
        return a.numpy().reshape(self.shape + (N_ACTION,))
