"""A bounded memo for values computed once per frequency grid or parameter layout."""

from __future__ import annotations

import numpy as np


class BoundedCache(dict):
    """A small memo: values computed once per key (a frequency grid, a parameter layout);
    emptied when it would hold more than ``size`` entries, so long runs over many grids
    cannot grow it without bound."""

    def __init__(self, size: int = 16):
        super().__init__()
        self.size = size

    def get_or_compute(self, key, compute):
        if key not in self:
            if len(self) >= self.size:
                self.clear()
            self[key] = compute()
        return self[key]


def grid_key(omega: np.ndarray) -> bytes:
    """Cache key of a frequency grid."""
    return np.ascontiguousarray(omega, dtype=float).tobytes()
