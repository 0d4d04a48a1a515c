"""The belief tree: nodes, one per distinct belief reached, and the value bins of
SARSOP's selective deep sampling."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

__all__ = ["BeliefTree", "Evaluation", "Node", "ValueBins"]


@dataclass(eq=False, slots=True)
class Node:
    """A belief of the tree and what the solver knows there."""

    b: Any  # the belief, in the engine's form (dense (S,) or sparse (indices, values))
    children: dict[tuple[int, int], Node] = field(default_factory=dict)  # by (a, o)
    L: float = -math.inf  # lower and upper bound at b
    U: float = math.inf
    point: int = -1  # the upper bound's point at b, -1 while it has none
    bin: tuple[int, int] | None = None  # value bin (deep sampling)
    bin_value: float | None = None  # what this node last put in its bin
    best: int = -1  # the best vector at b (sparse engine)
    # The sparse engine's cached bounds at b's successors and at b itself.
    successor_cache: Any = None
    own_cache: Any = None


class Evaluation(NamedTuple):
    """A node's successors and the bounds there (an engine's ``evaluate``)."""

    successors: Any  # the A*O unnormalised successor beliefs (row a*O + o), engine's form
    p: np.ndarray  # (A, O): p(o | b, a)
    lower: np.ndarray  # (A, O): lower bound at each unnormalised successor
    upper: np.ndarray  # (A, O): upper bound there
    best: np.ndarray  # (A*O,): the best vector at each successor
    q_lower: np.ndarray  # (A,): R(b, a) + g sum_o lower[a, o]
    q_upper: np.ndarray  # (A,): the same with upper


class ValueBins:
    """SARSOP's value prediction: nodes are binned by their initial upper bound and their
    belief's entropy; a bin predicts the mean of its nodes' (L + U) / 2."""

    def __init__(self, n_bins: int, n_states: int, q_low: float, q_high: float):
        self.n_bins = n_bins
        self.log_states = max(math.log(n_states), 1e-300)
        self.q_low = q_low
        self.span = max(q_high - q_low, 1e-300)
        self.sums: dict[tuple[int, int], tuple[float, int]] = {}  # bin -> (total, count)

    def bin_of(self, u0: float, probs: np.ndarray) -> tuple[int, int]:
        """The bin of a belief with initial upper bound u0 and nonzero probabilities probs."""
        h = float(-(probs * np.log(probs)).sum()) / self.log_states
        nb = self.n_bins
        return (min(int((u0 - self.q_low) / self.span * nb), nb - 1), min(int(h * nb), nb - 1))

    def predicted(self, node: Node) -> float:
        total, count = self.sums.get(node.bin, (0.0, 0))
        return total / count if count else math.inf

    def record(self, node: Node) -> None:
        value = 0.5 * (node.L + node.U)
        total, count = self.sums.get(node.bin, (0.0, 0))
        if node.bin_value is None:
            count += 1
        else:
            total -= node.bin_value
        self.sums[node.bin] = (total + value, count)
        node.bin_value = value


class BeliefTree:
    """Every node made, and (with ``merge``) one node per distinct belief: ``key(b)`` is
    equal for beliefs that are equal to 12 decimals. With ``bins``, each new node is put
    in its bin by ``features(b)`` = (initial upper bound at b, b's nonzero probabilities)."""

    def __init__(self, key: Callable[[Any], bytes],
                 features: Callable[[Any], tuple[float, np.ndarray]],
                 merge: bool, bins: ValueBins | None):
        self.key = key
        self.features = features
        self.merge = merge
        self.bins = bins
        self.nodes: list[Node] = []
        self.index: dict[bytes, Node] = {}

    def node(self, b) -> Node:
        """The node of belief b (made if new)."""
        if not self.merge:
            return self._new(b)
        key = self.key(b)
        node = self.index.get(key)
        if node is None:
            node = self.index[key] = self._new(b)
        return node

    def _new(self, b) -> Node:
        node = Node(b)
        self.nodes.append(node)
        if self.bins is not None:
            node.bin = self.bins.bin_of(*self.features(b))
        return node
