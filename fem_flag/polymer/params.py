"""Parameters of a coupled dumbbell run and the rules they obey.

Flow units: length 1/k (the scene's length unit), time 1/ω, η_s = 1; the model parameters are
De = λ_H ω, Gd = sqrt(3 k_BT/H)·k, gamma = η_p/η_s and b = H Q_m²/k_BT (see
:mod:`fem_flag.polymer.engine`).

The value rules are written once, in :func:`first_violation`: :class:`PolymerParams` applies them
on construction, and the scene's ``[polymer]`` and ``[time]`` tables (:mod:`fem_flag.scene`)
apply them to the keys they hold, so a scene that validates builds valid parameters.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from fem_flag.polymer.dumbbells import DumbbellModel

__all__ = ["PolymerParams", "first_violation", "DUMBBELL_MODELS"]

logger = logging.getLogger(__name__)

#: Spring models of the Brownian-dynamics dumbbells.
DUMBBELL_MODELS = ("hookean", "fene")


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(v)


def _integer(v: Any) -> bool:
    return isinstance(v, (int, np.integer))


_POSITIVE = (lambda v: _finite(v) and v > 0, "a finite number > 0")

#: Rules on single values, in the order they are checked: name -> (test, what the value must be).
RULES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "model": (lambda v: v in DUMBBELL_MODELS, "'hookean' or 'fene'"),
    "De": _POSITIVE,
    "Gd": _POSITIVE,
    "dt": _POSITIVE,
    "t_end": _POSITIVE,
    "region_radius": _POSITIVE,
    "gamma": (lambda v: _finite(v) and v >= 0, "a finite number >= 0"),
    "dumbbells": (lambda v: _integer(v) and v >= 1, "an integer >= 1"),
    "seed": (lambda v: _integer(v) and v >= 0, "an integer >= 0"),
    "iterations": (lambda v: _integer(v) and v >= 1, "an integer >= 1"),
    "checkpoint_every": (lambda v: v is None or (_integer(v) and v >= 1), "None or an integer >= 1"),
}


def first_violation(values: Mapping[str, Any]) -> tuple[str, str] | None:
    """The first rule that ``values`` breaks, as (name, what the value must be), or None.

    The single-value :data:`RULES` first, in their order, then the rules on two values: ``b``
    (a FENE extensibility > 3, None for Hookean springs) with ``model``, and at least one step
    ``dt`` up to ``t_end``.  Only the rules whose names are all in ``values`` are checked, so one
    scene table can be checked alone.

    Parameters
    ----------
    values : mapping
        Parameter name -> value, names as the fields of :class:`PolymerParams`.

    Returns
    -------
    tuple of str or None
        ``(name, rule)``, for the message ``f"{name} = {value!r}: must be {rule}"``.
    """
    for name, (ok, rule) in RULES.items():
        if name in values and not ok(values[name]):
            return name, rule
    if "model" in values and "b" in values:
        b = values["b"]
        if values["model"] == "fene" and (b is None or not (_finite(b) and b > 3)):
            return "b", "a finite number > 3 for FENE (the paper start |Q|² = 3 k_BT/H needs b > 3)"
        if values["model"] == "hookean" and b is not None:
            return "b", "None (not given) for Hookean springs, which are infinitely extensible"
    if "dt" in values and "t_end" in values and round(values["t_end"] / values["dt"]) < 1:
        return "t_end", f"at least one step dt = {values['dt']}"
    return None


@dataclass
class PolymerParams:
    """Dumbbell model and run parameters (flow units: length 1/k, time 1/ω, η_s = 1).

    Attributes
    ----------
    model : {'hookean', 'fene'}
        Spring law.
    De : float
        Deborah number λ_H ω (λ_H = ζ/4H, relaxation time in units 1/ω), > 0.
    Gd : float
        sqrt(3 k_BT/H) (equilibrium connector length, units 1/k), > 0.
    gamma : float
        η_p/η_s, >= 0 (0: the dumbbells exert no force).
    b : float or None
        FENE extensibility H Q_m²/k_BT, > 3; None for Hookean springs.
    dumbbells : int
        Number of simulated dumbbells N, >= 1.
    seed : int
        Seed of the run's PCG64 generator, >= 0.
    dt, t_end : float
        Time step and end time (units 1/ω), > 0, at least one step.
    region_radius : float
        Radius of the seeded cylinder (units 1/k), > 0.
    iterations : int
        Fixed-point iterations per step, >= 1 (module doc of :mod:`fem_flag.polymer.engine`).
    checkpoint_every : int or None
        Steps between checkpoints, >= 1, or None for none.
    control_variate : bool
        Equilibrium twins subtracted from the observables.
    self_exclusion : bool
        Each half of the ensemble advected by the other half's doubled flow.

    Raises
    ------
    ValueError
        ``"PolymerParams.<name> = <value>: must be ..."`` for the first rule broken
        (:func:`first_violation`).
    """

    model: str = "hookean"
    De: float = 1.0
    Gd: float = 0.55
    gamma: float = 0.05
    b: float | None = None
    dumbbells: int = 10_000
    seed: int = 0
    dt: float = 0.01
    t_end: float = 1.0
    region_radius: float = 2.4
    iterations: int = 1
    checkpoint_every: int | None = None
    control_variate: bool = False
    self_exclusion: bool = True

    def __post_init__(self) -> None:
        bad = first_violation(vars(self))
        if bad is not None:
            name, rule = bad
            raise ValueError(f"PolymerParams.{name} = {getattr(self, name)!r}: must be {rule}")

    @property
    def n_steps(self) -> int:
        """Number of steps, round(t_end/dt)."""
        return int(round(self.t_end / self.dt))

    @property
    def spring(self) -> DumbbellModel:
        """The spring law as a :class:`fem_flag.polymer.dumbbells.DumbbellModel`."""
        return DumbbellModel(self.model, self.b if self.model == "fene" else None)

    @property
    def b_kernel(self) -> float:
        """b as the kernels take it (inf for Hookean springs)."""
        return self.spring.b_kernel

    @property
    def s(self) -> float:
        """sqrt(k_BT/H) = Gd/√3 (flow length units)."""
        return self.Gd / math.sqrt(3.0)

    def weight_H(self, volume: float) -> float:
        """w·H = 3 γ V / (De Gd² N) (module doc of :mod:`fem_flag.polymer.engine`); ``volume`` V
        of the seeded region (units 1/k³)."""
        return 3.0 * self.gamma * volume / (self.De * self.Gd**2 * self.dumbbells)
