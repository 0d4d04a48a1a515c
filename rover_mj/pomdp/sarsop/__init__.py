"""SARSOP (Kurniawati, Hsu and Lee, RSS 2008): point-based POMDP planning that samples
the beliefs an optimal policy reaches, guided by an upper and a lower bound.

The solver keeps

- a lower bound: a set of alpha vectors (each the value of a conditional plan), started
  from the blind policies ("always do a") and grown by point-based backups;
- an upper bound: the fast informed bound (FIB, Hauskrecht 2000) as a start, then values
  at sampled beliefs, interpolated by the sawtooth rule; for two-state models by the exact
  lower convex hull of those values instead (a tighter, equally cheap bound in 1-D);
- a belief tree rooted at the start belief, grown one path per trial: the action of the
  best upper bound, the observation of the largest weighted excess gap, stopping where
  the gap is within precision * discount**-depth or, by SARSOP's selective deep sampling,
  where the predicted optimal value (binned by initial upper bound and entropy) cannot
  lift the root to its target; the path is then backed up from the leaf to the root.

Alpha vectors that are best at no tree belief are pruned, unless a kept vector leads to
them (the kept set is closed under successors, see :meth:`.lower.Plans.closure`). On a
two-state model the vectors best at no belief at all are pruned instead (the upper
surface, :func:`.lower.surface_1d`): the set's value is kept everywhere, and no
successor needs keeping.
Solving stops when the gap U(b0) - L(b0) is at most ``precision`` or at ``timeout``.
States whose every action loops to themselves with zero reward are terminal (APPL's
convention): both bounds are exactly 0 there.

Speed (why this beats pomdpsol on the expertise model; see ``rover-mj bench pomdp``):
every backup is a handful of vectorised numpy operations over all actions and
observations at once; identical beliefs are merged (after a request the expertise belief
is always the same one); the bounds start from FIB and the blind policies instead of
QMDP and a single worst-case vector; the target precision of a trial follows the root's
gap (shallow trials first, deep ones once the near beliefs are settled); and the
two-state upper bound is the exact convex hull, which generalises across the long, dense
belief chain that a small drift makes, where the sawtooth needs many more points.

Modules, in reading order:

- :mod:`.options`: the switches (:class:`SolverOptions`);
- :mod:`.initial`: the starting bounds (blind policies; QMDP then FIB);
- :mod:`.lower`: the lower bound's vector set and its pruning closure;
- :mod:`.upper`: the upper bound (sawtooth, or the two-state hull);
- :mod:`.tree`: belief tree nodes, belief merging, the value bins of deep sampling;
- :mod:`.dense`, :mod:`.sparse`: the engines, the same algorithm on dense beliefs with
  numpy and on sparse beliefs with the compiled kernels (:mod:`rover_mj.pomdp.kernels`);
- :mod:`.search`: trials, backups, pruning and the main loop, common to both engines.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np

from ..model import POMDP
from ..policy import AlphaVectorPolicy
from .options import SolverOptions
from .search import DenseSolver, Sarsop, SparseSolver

__all__ = ["DenseSolver", "Sarsop", "SolverOptions", "SparseSolver", "solve"]


def solve(model: POMDP, *, precision: float = 1e-3, timeout: float | None = None,
          options: SolverOptions | None = None) -> AlphaVectorPolicy:
    """Returns an AlphaVectorPolicy solving ``model`` by SARSOP, with its bounds at the
    start belief (``lower_bound``, ``upper_bound``) and solver figures in ``info``.

    Stops when ``upper - lower <= precision``, after ``timeout`` seconds, or once it holds
    more than ``options.max_memory_mb`` (``info["stopped"]`` says which).
    """
    if not isinstance(model, POMDP):
        raise ValueError(f"model must be a POMDP, got {type(model).__name__}")
    if not (isinstance(precision, (int, float)) and math.isfinite(precision) and precision > 0):
        raise ValueError(f"precision must be a finite number > 0, got {precision!r}")
    if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
        raise ValueError(f"timeout must be None or a number of seconds > 0, got {timeout!r}")
    if not model.discount < 1.0:
        raise ValueError(f"the model's discount must be < 1 for an infinite-horizon solve, "
                         f"got {model.discount}")
    floor = 1e-12 * (1.0 + float(np.abs(model.R).max()) / (1.0 - model.discount))
    if precision < floor:
        raise ValueError(f"precision {precision:g} is below what float64 resolves for this "
                         f"model's values (rewards up to {np.abs(model.R).max():g}, discount "
                         f"{model.discount:g}): it must be >= {floor:.3g}")
    options = options or SolverOptions()
    sparse = model.n_states > 2 if options.sparse is None else options.sparse
    engine = SparseSolver if sparse else DenseSolver
    with _one_blas_thread(model.n_states):
        return engine(model, float(precision), options, timeout).run()


def _one_blas_thread(n_states: int):
    # The solver's matrix products are small (tens of rows): a multi-threaded BLAS only
    # spins on them, and on a busy machine it is several times slower than one thread.
    # A two-state model's products are too small for BLAS to thread at all: no need to
    # load threadpoolctl and inspect the process's libraries (5 ms of a 0.2 s solve).
    if n_states <= 2:
        return contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # an optional speed-up, not a requirement
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")
