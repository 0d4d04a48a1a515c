"""Trained populations as the mission and the envs use them: test teams and team actions."""

from __future__ import annotations

import numpy as np

from rover_mj.domain.state import N_SENSOR

from .policy import N_STATE, TeamWeights, check_transform, n_inputs

__all__ = ["Populations"]


class Populations:
    """The final population of every rover, as stacked genomes.

    Attributes:
        n_rovers: R, one population per rover.
        pop_size: N, networks per population.
        hidden: H, hidden units of each network.
        config: the resolved training configuration (``config.json``'s contents).
        genomes: (R, N, n_params) read-only; layout in :mod:`rover_mj.learning.policy`.
    """

    def __init__(self, genomes: np.ndarray, hidden: int, config: dict | None = None) -> None:
        genomes = np.array(genomes, dtype=np.float64, copy=True)
        if genomes.ndim != 3:
            raise ValueError(f"genomes must have shape (R, N, n_params), got {genomes.shape}")
        self.n_in = n_inputs(genomes.shape[-1], hidden)
        if not np.all(np.isfinite(genomes)):
            raise ValueError("genomes contains NaN or infinite values")
        genomes.setflags(write=False)
        self.genomes = genomes
        self.hidden = int(hidden)
        self.n_rovers, self.pop_size = genomes.shape[:2]
        self.config = dict(config or {})
        # The networks' fixed input transform, part of each network (old folders: none).
        self.input_transform = check_transform(
            self.config.get("train", {}).get("input_transform", "none"))
        self._cache: tuple[bytes, TeamWeights] | None = None

    def train_config(self):
        """Returns the TrainConfig the populations were trained with (from ``config``)."""
        from .coevolution import TrainConfig

        if "train" not in self.config:
            raise ValueError("config has no 'train' entry")
        return TrainConfig.from_dict(self.config["train"])

    def domain_config(self):
        """Returns the DomainConfig the populations were trained in."""
        return self.train_config().domain

    def test_teams(self, rng: np.random.Generator, n_teams: int) -> np.ndarray:
        """Returns (n_teams, R) int: team k is member k of each population after an
        independent random permutation of each (sampling without replacement)."""
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if isinstance(n_teams, bool) or int(n_teams) != n_teams \
                or not 1 <= n_teams <= self.pop_size:
            raise ValueError(f"n_teams must be an int in [1, pop_size = {self.pop_size}], "
                             f"got {n_teams!r}")
        order = np.tile(np.arange(self.pop_size), (self.n_rovers, 1))
        return rng.permuted(order, axis=1)[:, : int(n_teams)].T.copy()

    def _check_members(self, members) -> np.ndarray:
        m = np.asarray(members)
        if m.ndim != 2 or m.shape[1] != self.n_rovers or not np.issubdtype(m.dtype, np.integer):
            raise ValueError(f"members must be an int array of shape (B, {self.n_rovers}), "
                             f"got {m.dtype} {m.shape}")
        if m.size and (m.min() < 0 or m.max() >= self.pop_size):
            raise ValueError(f"members must be in [0, {self.pop_size - 1}]")
        return m

    def team_weights(self, members) -> TeamWeights:
        """Returns the stacked networks of the teams ``members`` (B, R) for batched calls."""
        m = self._check_members(members)
        key = m.astype(np.int64).tobytes()  # R is fixed, so the bytes fix the shape
        if self._cache is None or self._cache[0] != key:
            team = TeamWeights(self.genomes[np.arange(self.n_rovers), m], self.hidden,
                               self.input_transform)
            self._cache = (key, team)  # a mission asks for the same teams every step
        return self._cache[1]

    def team_actions(self, members, state) -> np.ndarray:
        """Returns displacements (B, R, 2) in [-1, 1]: the networks' tanh outputs.

        Args:
            members: (B, R) int, team b's member of each rover's population.
            state: (B, R, n_in) float, each rover's quadrant state (and, for networks
                of 12 inputs, its obstacle sensor: ``DomainConfig.sensor_range``).

        The backends scale each displacement down to norm <= 1.
        """
        m = self._check_members(members)
        s = np.asarray(state, dtype=np.float64)
        if self.n_in == N_STATE and s.shape[-1:] == (N_STATE + N_SENSOR,):
            s = s[..., :N_STATE]  # a walled world's state: these networks read the paper's
        if s.shape != m.shape + (self.n_in,):
            raise ValueError(f"state must have shape {m.shape + (self.n_in,)}, got {s.shape}")
        if not np.all(np.isfinite(s)):
            raise ValueError("state contains NaN or infinite values")
        return self.team_weights(m)(s)

    def policy_net(self, rover: int, member: int):
        """Returns member ``member`` of rover ``rover``'s population as a float64 PolicyNet."""
        if not 0 <= rover < self.n_rovers:
            raise ValueError(f"rover must be in [0, {self.n_rovers - 1}], got {rover!r}")
        if not 0 <= member < self.pop_size:
            raise ValueError(f"member must be in [0, {self.pop_size - 1}], got {member!r}")
        from .torch_policy import policy_net

        return policy_net(self.genomes[rover, member], self.hidden, self.input_transform)
