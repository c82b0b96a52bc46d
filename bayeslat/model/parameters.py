"""Named model parameters: values, free/fixed flags, bounds, Gaussian priors, and the
free-vector map.

A parameter's bounds are its uniform prior (and the box the MLE is held in); ``prior``
adds an independent Gaussian (mean, sd) on top of them, a penalty in the MLE (MAP) and a
log-prior term in the posterior (:mod:`bayeslat.inference.priors`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from bayeslat.errors import ModelError
from bayeslat.names import DERIVATIVE_NAMES

#: prior/optimiser bound on the magnitude of a stability or control derivative (1/rad)
DERIVATIVE_BOUND = 5.0

#: where each derivative sits: (matrix "x" or "u", coefficient row CY/Cl/Cn, column,
#: whether it multiplies a rate and so carries b/(2U))
DERIVATIVE_SLOTS: dict[str, tuple[str, int, int, bool]] = {}
for _row, _c in enumerate(("Cy", "Cl", "Cn")):
    for _col, (_suffix, _rate) in enumerate((("b", False), ("p", True), ("r", True))):
        DERIVATIVE_SLOTS[_c + _suffix] = ("x", _row, _col, _rate)
    for _col, _suffix in enumerate(("dr", "da")):
        DERIVATIVE_SLOTS[_c + _suffix] = ("u", _row, _col, False)
assert tuple(sorted(DERIVATIVE_SLOTS)) == tuple(sorted(DERIVATIVE_NAMES))


@dataclass(frozen=True)
class Parameter:
    """A named model parameter: value (start or truth), free or fixed, bounds, unit, and an
    optional Gaussian prior ``(mean, sd)``."""

    name: str
    value: float
    free: bool = True
    lower: float = -math.inf
    upper: float = math.inf
    unit: str = "-"
    description: str = ""
    prior: tuple[float, float] | None = None

    def __post_init__(self):
        if self.prior is not None:
            mean, sd = (float(x) for x in self.prior)
            if not (math.isfinite(mean) and math.isfinite(sd) and sd > 0):
                raise ModelError(f"{self.name}: Gaussian prior (mean {mean:g}, sd {sd:g}) "
                                 "needs a finite mean and a positive finite sd")
            object.__setattr__(self, "prior", (mean, sd))


@dataclass(frozen=True)
class ParameterSet:
    """All parameters of a model in order, with the free subset as a vector."""

    parameters: tuple[Parameter, ...]

    # The vectors below are computed once per set and read-only (a set never changes).

    @cached_property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @cached_property
    def free_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters if p.free)

    @cached_property
    def free_mask(self) -> np.ndarray:
        return _frozen(np.array([p.free for p in self.parameters], dtype=bool))

    @cached_property
    def _free_index(self) -> np.ndarray:
        return _frozen(np.flatnonzero(self.free_mask))

    @cached_property
    def values(self) -> np.ndarray:
        return _frozen(np.array([p.value for p in self.parameters]))

    @cached_property
    def theta0(self) -> np.ndarray:
        """The free parameters' current values as a vector."""
        return _frozen(self.values[self.free_mask])

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        free = [p for p in self.parameters if p.free]
        return (_frozen(np.array([p.lower for p in free])),
                _frozen(np.array([p.upper for p in free])))

    @cached_property
    def priors(self) -> tuple[np.ndarray, np.ndarray]:
        """The free parameters' Gaussian priors as (mean, sd) vectors; sd is inf (and the
        mean 0) for a parameter without one."""
        free = [p for p in self.parameters if p.free]
        return (_frozen(np.array([p.prior[0] if p.prior else 0.0 for p in free])),
                _frozen(np.array([p.prior[1] if p.prior else math.inf for p in free])))

    @cached_property
    def columns(self) -> np.ndarray:
        """Per parameter, its index in the free vector (-1 when fixed)."""
        mask = self.free_mask
        return _frozen(np.where(mask, np.cumsum(mask) - 1, -1))

    def __getitem__(self, name: str) -> Parameter:
        for p in self.parameters:
            if p.name == name:
                return p
        raise ModelError(f"no parameter '{name}'; parameters are {', '.join(self.names)}")

    def full(self, theta: np.ndarray) -> np.ndarray:
        """Free vector(s) ``(..., n_free)`` -> all parameters ``(nb, n_all)``."""
        theta = np.asarray(theta, dtype=float)
        mask = self.free_mask
        if theta.shape[-1] != mask.sum():
            raise ModelError(
                f"theta has {theta.shape[-1]} entries; the model has {mask.sum()} free "
                f"parameters ({', '.join(self.free_names)})")
        batch = theta.reshape(-1, theta.shape[-1])
        out = np.repeat(self.values[None], batch.shape[0], axis=0)
        out[:, self._free_index] = batch
        return out

    def as_dict(self, theta: np.ndarray) -> dict[str, float]:
        """One free vector -> {name: value} for all parameters."""
        return dict(zip(self.names, self.full(theta)[0].tolist()))


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a
