"""Analytic references: resistive-force theory for a helix, prolate-spheroid
Stokes resistance, and the Purcell-type bacterium swimming model (seed paper
Sec. IV.3-IV.4, Eqs. 17-30).

Submodules
----------
rft
    RFT resistance coefficients â, b̂, d̂ of a rotating helix (Eqs. 17-22).
spheroid
    Exact (Oberbeck / Jeffery / Chwang-Wu) and slender (Eqs. 24-25) axial
    drag and torque of a prolate spheroid.
swimming
    Flagellum + body + motor model (Eqs. 23-30), linear solve and closed forms
    (Eq. 29 corrected).
sheet
    Taylor's swimming sheet (series for transverse and inextensible
    kinematics) and Lauga's small-amplitude Oldroyd-B ratio.
"""

from . import rft, sheet, spheroid, swimming
from .rft import force_free_torque, resistance_coefficients, swimming_speed
from .spheroid import drag_axial_exact, slender_relative_error, torque_axial_exact
from .swimming import optimal_viscosity_ratio, solve_bacterium

__all__ = [
    "drag_axial_exact",
    "force_free_torque",
    "optimal_viscosity_ratio",
    "resistance_coefficients",
    "rft",
    "sheet",
    "slender_relative_error",
    "solve_bacterium",
    "spheroid",
    "swimming",
    "swimming_speed",
    "torque_axial_exact",
]
