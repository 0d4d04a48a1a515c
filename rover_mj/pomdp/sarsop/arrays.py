"""A row store that grows: the dense engine's vectors and sawtooth points."""

from __future__ import annotations

import numpy as np

__all__ = ["GrowableRows"]


class GrowableRows:
    """A (capacity, width) array and the count of rows in use; doubles when full."""

    def __init__(self, width: int, cap: int = 64, dtype=np.float64):
        self.data = np.zeros((cap, width), dtype=dtype)
        self.n = 0

    def append(self, row: np.ndarray) -> int:
        """Stores ``row``; returns its index."""
        if self.n == len(self.data):
            self.data = np.concatenate([self.data, np.zeros_like(self.data)])
        self.data[self.n] = row
        self.n += 1
        return self.n - 1

    @property
    def view(self) -> np.ndarray:
        """The rows in use (a view, not a copy)."""
        return self.data[: self.n]
