"""Swimming speed of E. coli against the viscosity ratio Λ (the reference study's Fig. 8c).

The flagellum feels the solvent viscosity, the cell body η_c = Λ η_s (study, IV.4).
Force balance flagellum + body and the linear motor law T = A − B(ω + Ω) give U(Λ);
the speed peaks at Λ_c (Eq. 30), so polymer enhances motility only where Λ_c > 1.
This script uses the corrected closed form of Eq. 29 (the printed one has B/(â0Λ)
where the derivation gives B/(d̂0Λ)); it ends in checks.

    python studies/bacterium_speed.py [--png fig8c.png]

From a test or a notebook: ``main(**SMALL)`` runs the same cells on a coarser Λ grid.
"""

# %% [markdown]
# ## Parameters
# Every knob of the study; `main(**overrides)` and the command line override them.

# %%
import argparse
from types import SimpleNamespace

import numpy as np
from scipy.optimize import minimize_scalar

from fem_flag.analytic import swimming
from fem_flag.studies import literate

n_ws = [6, 10, 14, 20]  # flagellar wavelengths n_w [-]; the checks need 6 and 20 among them
lam_min, lam_max = 1.0, 6.0  # Λ = η_c/η_s range of the curves [-]
n_lam = 101  # points of the Λ grid [-]
xatol = 1e-8  # absolute tolerance of the numerical argmax of U(Λ) [-]
png = None  # write the U(Λ)/U(1) curves to this PNG (path), or None
full = True  # the settings the checks were written for (all checks hold at any grid here)

PARAMETERS = ("n_ws", "lam_min", "lam_max", "n_lam", "xatol", "png", "full")
# small settings for a quick run (tests): a coarser grid; every check still applies
SMALL = {"n_lam": 21, "full": False}


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Problem
# U(Λ) of a cell body plus n_w wavelengths of flagellum from the 3×3 force/torque/motor
# balance with resistive-force coefficients (`fem_flag.analytic.swimming.ecoli_model`).
# Reference: the closed-form optimum Λ_c of Eq. 30 (corrected) must equal the numerical
# argmax of the linear solve; Λ_c grows with n_w and crosses 1 between n_w = 6 and 20.

# %%
def speed(n_w: int, Lam: float) -> float:
    """Swimming speed U [µm/ms] at viscosity ratio Λ."""
    return swimming.ecoli_model(n_w=n_w, Lam=Lam)["U"]


def argmax_speed(n_w: int, xatol: float) -> float:
    """Numerical argmax of U(Λ) on Λ ∈ (0.05, 50)."""
    res = minimize_scalar(lambda L: -speed(n_w, L), bounds=(0.05, 50), method="bounded", options={"xatol": xatol})
    return res.x


# %% [markdown]
# ## Run

# %%
def run(p: SimpleNamespace) -> dict:
    lams = np.linspace(p.lam_min, p.lam_max, p.n_lam)
    curves = {n: np.array([speed(n, L) for L in lams]) for n in p.n_ws}
    lam_c = {n: swimming.ecoli_model(n_w=n)["Lambda_c"] for n in p.n_ws}
    numeric = {n: argmax_speed(n, p.xatol) for n in p.n_ws}
    print("n_w   U(Λ=1) [µm/ms]   Λ_c (derived)   Λ_c (numerical argmax)")
    for n in p.n_ws:
        print(f"{n:3d}   {curves[n][0]:14.5f}   {lam_c[n]:13.4f}   {numeric[n]:13.4f}")

    if p.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        plt.figure()
        for n in p.n_ws:
            plt.plot(lams, curves[n] / curves[n][0], label=f"n_w = {n}")
        plt.xlabel("Λ = η_c/η_s")
        plt.ylabel("U(Λ)/U(1)")
        plt.legend()
        plt.savefig(p.png, dpi=120)
        plt.close()
    return {"lams": lams, "curves": curves, "Lambda_c": lam_c, "Lambda_c_numerical": numeric}


# %% [markdown]
# ## Checks

# %%
def checks(r: dict, p: SimpleNamespace) -> None:
    lam_c, numeric, curves, n_ws = r["Lambda_c"], r["Lambda_c_numerical"], r["curves"], p.n_ws
    for n in n_ws:
        # Eq. 30 (derived optimum) equals the numerical argmax of the linear solve (to the optimiser's xtol)
        assert abs(lam_c[n] - numeric[n]) < 1e-5 * max(1, lam_c[n]), (n, lam_c[n], numeric[n])
    # Λ_c grows with n_w; enhancement (Λ_c > 1) needs enough flagellar wavelengths
    assert all(lam_c[a] < lam_c[b] for a, b in zip(n_ws, n_ws[1:]))
    assert lam_c[6] < 1 < lam_c[20]
    # where Λ_c > 1 the speed first rises with Λ, where Λ_c < 1 it only falls
    # (Λ_c(20) ≈ 1.72, so this holds for any first grid step up to ≈ 0.7)
    assert curves[20][1] > curves[20][0] and curves[6][1] < curves[6][0]
    print("checks passed")


def main(**overrides) -> dict:
    """Run the study with the Parameters overridden; returns its numbers after the checks."""
    p = settings(**overrides)
    r = run(p)
    checks(r, p)
    return r


def parse_args(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", default=png, help="write the U(Λ) curves to this PNG")
    return vars(ap.parse_args(argv))


if __name__ == "__main__":
    main(**parse_args())
