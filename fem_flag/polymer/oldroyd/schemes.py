"""Time schemes of the stress equation as data (BDF1, BDF2 with extrapolation).

A step n → n+1 of ``dτ/dt = F(τ; u, G)`` with time step dt (units 1/ω) reads

    (a0 τⁿ⁺¹ − Σ_k h_k τⁿ⁻ᵏ) / dt = F(τⁿ⁺¹; u*, G*),   u* = Σ_k e_k uⁿ⁻ᵏ,  G* alike,

so a scheme is its leading coefficient ``a0``, the history weights ``h`` and the
extrapolation weights ``e`` (newest level first).  BDF2 needs one past level:
its first step is a BDF1 step (:func:`compute_coefficients`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["BDF", "Coefficients", "combine", "compute_coefficients"]


@dataclass(frozen=True)
class Coefficients:
    """One step's coefficients: ``a0``, history weights, extrapolation weights (newest first)."""

    a0: float
    history: tuple
    extrapolation: tuple

    @property
    def levels(self) -> int:
        """Number of time levels the step reads."""
        return len(self.history)


#: Backward differentiation formulas by order: BDF1 (backward Euler) and BDF2
#: with second-order extrapolation u* = 2uⁿ − uⁿ⁻¹.
BDF: dict[int, Coefficients] = {
    1: Coefficients(a0=1.0, history=(1.0,), extrapolation=(1.0,)),
    2: Coefficients(a0=1.5, history=(2.0, -0.5), extrapolation=(2.0, -1.0)),
}


def compute_coefficients(order: int, step_index: int) -> Coefficients:
    """Coefficients of step ``step_index`` (0 = the first) of the BDF scheme of ``order``.

    The order is capped by the levels available: step k can use k + 1 levels,
    so BDF2 starts with one BDF1 step.
    """
    if order not in BDF:
        raise ValueError(f"order must be one of {sorted(BDF)}, got {order}")
    return BDF[min(order, step_index + 1)]


def combine(weights: tuple, levels: tuple) -> np.ndarray:
    """Σ_k w_k xᵏ over the levels (newest first); one level with weight 1 is returned as is."""
    if len(weights) == 1 and weights[0] == 1.0:
        return levels[0]
    out = weights[0] * levels[0]
    for w, x in zip(weights[1:], levels[1:]):
        out = out + w * x
    return out
