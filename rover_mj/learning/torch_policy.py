"""The rover's policy network as a torch module, and torch's thread count for small loops.

Kept apart from :mod:`rover_mj.learning.policy` so that training, which runs no torch,
does not import it (torch's import is most of the start-up of ``rover-mj train``). The
genome layout is :mod:`rover_mj.learning.policy`'s.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import torch
from torch import nn

from .policy import (
    INPUT_SCALE,
    N_ACTION,
    N_STATE,
    check_hidden,
    check_transform,
    n_inputs,
    n_params,
    unpack,
)

__all__ = ["PolicyNet", "policy_net", "torch_threads"]


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Runs the block with ``torch.set_num_threads(n)``, then restores the previous count.

    Torch work in a per-step loop here is tiny (one 8 -> H -> 2 forward per rover, or one
    ``baddbmm`` over a team batch): intra-op threads only add hand-over cost, and the
    machine's two cores are shared with the rest of the process. Use 1 for such loops.
    """
    previous = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(previous)


class PolicyNet(nn.Module):
    """One rover's policy: ``n_in -> hidden (tanh) -> 2 (tanh)`` (n_in 8, the paper's, or
    12 with the obstacle sensor), after its fixed input transform (:data:`INPUT_TRANSFORMS`).

    The output is a body-frame displacement in [-1, 1]^2; the backends scale it down to
    norm <= 1.
    """

    def __init__(self, hidden: int, input_transform: str = "none", n_in: int = N_STATE
                 ) -> None:
        super().__init__()
        self.hidden_size = check_hidden(hidden)
        self.n_in = int(n_in)
        self.input_transform = check_transform(input_transform)
        self.hidden = nn.Linear(self.n_in, self.hidden_size)
        self.out = nn.Linear(self.hidden_size, N_ACTION)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        """Returns the displacement (..., 2) for a state (..., n_in)."""
        if self.input_transform == "log":
            state = torch.log1p(state / INPUT_SCALE)
        return torch.tanh(self.out(torch.tanh(self.hidden(state))))

    def genome(self) -> np.ndarray:
        """Returns this network's parameters as one flat float64 genome (see module doc)."""
        with torch.no_grad():
            return torch.cat([p.reshape(-1) for p in self.state_dict().values()]).double().numpy()

    def load_genome(self, genome: np.ndarray) -> PolicyNet:
        """Loads a flat genome into this network's parameters; returns self."""
        genome = np.asarray(genome, dtype=np.float64)
        want = n_params(self.hidden_size, self.n_in)
        if genome.shape != (want,):
            raise ValueError(f"genome must have shape ({want},) for hidden="
                             f"{self.hidden_size} and {self.n_in} inputs, got {genome.shape}")
        parts = unpack(genome, self.hidden_size)
        dtype = self.hidden.weight.dtype
        self.load_state_dict({k: torch.from_numpy(np.array(v)).to(dtype) for k, v in parts.items()})
        return self


def policy_net(genome: np.ndarray, hidden: int, input_transform: str = "none") -> PolicyNet:
    """Returns a float64 PolicyNet holding ``genome`` (n_params,), its input width from the
    genome's length."""
    n_in = n_inputs(np.shape(genome)[-1], hidden)
    return PolicyNet(hidden, input_transform, n_in).double().load_genome(genome)
