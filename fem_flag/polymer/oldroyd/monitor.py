"""Breakdown error and monitor record of the Oldroyd-B solver.

The monitor records, at every check, the time (units 1/ω) and the minimum
eigenvalue of the conformation c = I + λτ/η_p over the stress nodes
(dimensionless); :class:`ViscoelasticBreakdown` is raised when that value drops
below the solver's threshold or a field is non-finite.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

logger = logging.getLogger(__name__)

__all__ = ["Monitor", "ViscoelasticBreakdown"]


class ViscoelasticBreakdown(RuntimeError):
    """The Oldroyd-B integration cannot continue.

    Attributes
    ----------
    time : float
        Time of the step that failed, units 1/ω (the solver keeps the state before it).
    reason : str
        'conformation lost positive definiteness', 'non-finite' or
        'log-conformation diverged'.
    min_eigenvalue : float or None
        Minimum conformation eigenvalue at failure (when known).
    """

    def __init__(self, reason: str, time: float, min_eigenvalue: float | None = None, detail: str = ""):
        self.reason, self.time, self.min_eigenvalue = reason, float(time), min_eigenvalue
        msg = f"viscoelastic breakdown at t = {time:.6g}: {reason}"
        if min_eigenvalue is not None:
            msg += f" (min eig(c) = {min_eigenvalue:.3e})"
        if detail:
            msg += f"; {detail}"
        super().__init__(msg)


@dataclass
class Monitor:
    """Checked states: times ``t`` (1/ω) and minimum conformation eigenvalues ``min_eig``."""

    t: list = field(default_factory=list)
    min_eig: list = field(default_factory=list)
    extra: dict = field(default_factory=dict)
