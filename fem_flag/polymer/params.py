"""Parameters of a coupled dumbbell run (flow units; see :mod:`fem_flag.polymer.engine`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fem_flag.polymer.dumbbells import DumbbellModel

__all__ = ["PolymerParams"]


@dataclass
class PolymerParams:
    """Dumbbell model and run parameters (flow units, see module doc)."""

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

    def __post_init__(self):
        def bad(name, rule):
            raise ValueError(f"PolymerParams.{name} = {getattr(self, name)!r}: must be {rule}")

        if self.model not in ("hookean", "fene"):
            bad("model", "'hookean' or 'fene'")
        for name in ("De", "Gd", "dt", "t_end", "region_radius"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                bad(name, "a finite number > 0")
        if not (isinstance(self.gamma, (int, float)) and math.isfinite(self.gamma) and self.gamma >= 0):
            bad("gamma", "a finite number >= 0")
        if self.model == "fene":
            if self.b is None or not (math.isfinite(self.b) and self.b > 3):
                bad("b", "a finite number > 3 for FENE (the paper start |Q|² = 3 k_BT/H needs b > 3)")
        elif self.b is not None:
            bad("b", "None for Hookean springs")
        if not (isinstance(self.dumbbells, (int, np.integer)) and self.dumbbells >= 1):
            bad("dumbbells", "an integer >= 1")
        if not (isinstance(self.seed, (int, np.integer)) and self.seed >= 0):
            bad("seed", "an integer >= 0")
        if not (isinstance(self.iterations, (int, np.integer)) and self.iterations >= 1):
            bad("iterations", "an integer >= 1")
        if self.checkpoint_every is not None and not (
                isinstance(self.checkpoint_every, (int, np.integer)) and self.checkpoint_every >= 1):
            bad("checkpoint_every", "None or an integer >= 1")
        if round(self.t_end / self.dt) < 1:
            bad("t_end", f"at least one step dt = {self.dt}")

    @property
    def n_steps(self) -> int:
        return int(round(self.t_end / self.dt))

    @property
    def spring(self) -> DumbbellModel:
        return DumbbellModel(self.model, self.b if self.model == "fene" else None)

    @property
    def b_kernel(self) -> float:
        return self.spring.b_kernel

    @property
    def s(self) -> float:
        """sqrt(k_BT/H) = Gd/√3 (flow length units)."""
        return self.Gd / math.sqrt(3.0)

    def weight_H(self, volume: float) -> float:
        """w·H = 3 γ V / (De Gd² N) (module doc)."""
        return 3.0 * self.gamma * volume / (self.De * self.Gd**2 * self.dumbbells)


# ------------------------------------------------------------------------------------------------


def _from_scene(cls, scene) -> "PolymerParams":
    """The dumbbell parameters of a validated scene (its ``[polymer]`` and ``[time]``)."""
    ps, ts = scene.polymer, scene.time
    dt, t_end = (ts.dt, ts.t_end) if ts is not None else (0.01, 1.0)  # the scene's [time] defaults
    return cls(model=ps.model, De=ps.De, Gd=ps.Gd, gamma=ps.gamma, b=ps.b, dumbbells=ps.dumbbells, seed=ps.seed,
               dt=dt, t_end=t_end, region_radius=ps.region_radius, iterations=ps.iterations,
               checkpoint_every=ps.checkpoint_every, control_variate=ps.control_variate,
               self_exclusion=ps.self_exclusion)


PolymerParams.from_scene = classmethod(_from_scene)
