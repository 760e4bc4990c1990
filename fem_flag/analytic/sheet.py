"""Swimming-sheet reference results (Taylor 1951; Lauga 2007).

Units: wave number k, frequency ω, so lengths 1/k and speeds ω/k; ε = b k is
the amplitude of the shape y = b sin(kx − ωt).  The sheet swims opposite to
the wave; speeds here are magnitudes.
"""

from __future__ import annotations

from fractions import Fraction

__all__ = ["taylor_speed", "lauga_ratio", "TRANSVERSE_SERIES", "INEXTENSIBLE_SERIES"]

#: U/c = Σ_j c_j ε^{2j} (j = 1, 2, 3) for material points that move only transversely
#: (the sheet fem_flag simulates), derived in ``studies/sheet_series.py``.
TRANSVERSE_SERIES = (Fraction(1, 2), Fraction(-1, 2), Fraction(7, 12))
#: The same for an inextensible sheet (points also move tangentially): Taylor's (1951)
#: ε²/2 (1 − 19/16 ε²), continued to ε⁶ by the same script.
INEXTENSIBLE_SERIES = (Fraction(1, 2), Fraction(-19, 32), Fraction(41, 64))


def taylor_speed(eps: float, order: int = 2, kinematics: str = "transverse") -> float:
    """Newtonian swimming speed U/c of Taylor's sheet, c = ω/k, truncated after ε^order.

    ``order`` 2, 4 or 6.  At order 2 (ε²/2) the kinematics do not matter; from ε⁴
    on they do: ``'transverse'`` (each material point moves only vertically: U/c =
    ε²/2 − ε⁴/2 + 7ε⁶/12) or ``'inextensible'`` (Taylor's ε²/2 − 19ε⁴/32 + 41ε⁶/64).
    """
    series = {"transverse": TRANSVERSE_SERIES, "inextensible": INEXTENSIBLE_SERIES}
    if kinematics not in series:
        raise ValueError(f"kinematics must be 'transverse' or 'inextensible', got {kinematics!r}")
    if order not in (2, 4, 6):
        raise ValueError(f"order must be 2, 4 or 6, got {order}")
    return float(sum(float(c) * eps ** (2 * j) for j, c in enumerate(series[kinematics][: order // 2], start=1)))


def lauga_ratio(De: float, gamma: float) -> float:
    """U/U_N of a small-amplitude sheet in an Oldroyd-B fluid (Lauga 2007, Phys. Fluids 19, 083104).

    U/U_N = (1 + De² η_s/η)/(1 + De²), η = η_s + η_p, De = λω, γ = η_p/η_s; valid at O(ε²)
    for transverse and tangential waves alike and for constitutive models that share
    Oldroyd-B's second-order fluid limit.
    """
    if De < 0 or gamma < 0:
        raise ValueError(f"De and gamma must be >= 0, got {De}, {gamma}")
    return (1 + De**2 / (1 + gamma)) / (1 + De**2)
