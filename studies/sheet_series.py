"""Taylor's swimming sheet to O(ε⁶) for two kinematics of its material points (sympy).

Which ε⁴ correction belongs to the sheet that fem_flag simulates?  Taylor (1951)
gives U/c = ε²/2 (1 − 19/16 ε²); that coefficient assumes an *inextensible*
sheet, whose material points also move along it.  The sheet scene (and the
reference study's DLM sheet) prescribes *transverse* kinematics: each material
point moves only vertically.  This script carries the classical expansion to
O(ε⁶) for both and prints the series used by :mod:`fem_flag.analytic.sheet`.

Method.  One-sided Stokes flow above the shape y = ε sin x in the frame of the
wave (steady; c = ω/k = 1), stream function ψ (u = ψ_y, v = −ψ_x)::

    ψ = Σ_k ε^k ψ_k,   ψ_k = a_k y + Σ_n [(A + B y) cos nx + (C + D y) sin nx] e^{−ny},

biharmonic with bounded velocity as y → ∞.  The no-slip condition on y = ε sin x
is Taylor-expanded about y = 0, each power of ε collected and projected onto
Fourier modes exactly (z = e^{ix}); the overdetermined linear system of each
order is solved and checked for consistency.  Sheet velocity in the wave frame:

    transverse:    (−1, −ε cos x)
    inextensible:  −q (1, ε cos x)/sqrt(1 + ε² cos² x),   q = L/2π (arclength per period / 2π),

so that in both the material points' mean x-velocity is −1.  The swimming speed
is U = 1 + a(ε), a the uniform flow at infinity (U > 0: the sheet moves against
the wave).

Run:  python studies/sheet_series.py [max order, default 6]   (needs sympy: pip install '.[studies]')

From a test or a notebook: ``main(**SMALL)`` carries the series to O(ε⁴) only (seconds).
"""

# %% [markdown]
# ## Parameters
# Every knob of the derivation; `main(**overrides)` and the command line override them.

# %%
from __future__ import annotations

import sys
from types import SimpleNamespace

import sympy as sp

from fem_flag.studies import literate

max_order = 6  # highest power K of ε = b k carried [-]; the ε⁴ checks need K ≥ 4
kinematics = ("transverse", "inextensible")  # the material-point kinematics compared; the checks need both
full = True  # the settings the checks were written for (each check applies where its order is reached)

PARAMETERS = ("max_order", "kinematics", "full")
# small settings for a quick run (tests): O(ε⁴), which still reaches every check
SMALL = {"max_order": 4, "full": False}


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Problem
# The one-sided Stokes flow above the sheet y = ε sin x in the wave frame, expanded in ε as in
# the docstring; each order is a linear system for the stream-function coefficients.  Reference:
# Taylor's leading order ε²/2, vanishing odd orders, Taylor's −19/32 ε⁴ for the inextensible
# sheet, and the transverse series tabulated in `fem_flag.analytic.sheet`.

# %%
EPS, X, Y, Z = sp.symbols("eps x y z")


def to_z(expr):
    """Trigonometric polynomial in x -> Laurent polynomial in z = e^{ix}."""
    e = expr.rewrite(sp.exp).subs(sp.exp(sp.I * X), Z).subs(sp.exp(-sp.I * X), 1 / Z)
    return sp.expand(sp.powsimp(sp.expand(e)))


def truncate(expr, K):
    expr = sp.expand(expr)
    return sum(expr.coeff(EPS, j) * EPS**j for j in range(K + 1))


def sheet_velocity(kinematics: str, K: int):
    """(u_b, v_b) of the sheet's material points in the wave frame, series in ε to O(ε^K)."""
    c = sp.cos(X)
    if kinematics == "transverse":
        return -sp.Integer(1), -EPS * c
    w = sp.Symbol("w")
    inv_sqrt = sp.series(1 / sp.sqrt(1 + w), w, 0, K // 2 + 2).removeO()
    sqrt = sp.series(sp.sqrt(1 + w), w, 0, K // 2 + 2).removeO()
    W = EPS**2 * c**2
    # q = mean over x of sqrt(1 + ε² cos² x): the z⁰ coefficient
    shift = 2 * K + 4
    q = sp.Poly(sp.expand(to_z(sp.expand(sqrt.subs(w, W))) * Z**shift), Z).as_dict().get((shift,), 0)
    fac = sp.expand(inv_sqrt.subs(w, W))
    return truncate(-q * fac, K), truncate(-q * EPS * c * fac, K)


def swimming_speed(kinematics: str, K: int = 6):
    """U(ε) to O(ε^K) (sympy expression)."""
    ub, vb = sheet_velocity(kinematics, K)
    shape = sp.sin(X)
    N = K + 1
    known, a = [], []
    for k in range(K + 1):
        unknowns = [sp.Symbol(f"a{k}")]
        psik = unknowns[0] * Y
        for n in range(1, N + 1):
            A, B, C, D = sp.symbols(f"A{k}_{n} B{k}_{n} C{k}_{n} D{k}_{n}")
            unknowns += [A, B, C, D]
            psik += ((A + B * Y) * sp.cos(n * X) + (C + D * Y) * sp.sin(n * X)) * sp.exp(-n * Y)
        # coefficient of ε^k of (u, v) at y = ε sin x
        uk = vk = 0
        for j, p in enumerate(known + [psik]):
            m = k - j
            du = sp.diff(p, Y, m + 1).subs(Y, 0)
            dv = (-sp.diff(p, X, Y, m) if m > 0 else -sp.diff(p, X)).subs(Y, 0)
            uk += shape**m / sp.factorial(m) * du
            vk += shape**m / sp.factorial(m) * dv
        target_u = ub.coeff(EPS, k) if k > 0 else ub.subs(EPS, 0)
        target_v = vb.coeff(EPS, k) if k > 0 else vb.subs(EPS, 0)
        eqs = []
        for r in (to_z(sp.expand(uk - target_u)), to_z(sp.expand(vk - target_v))):
            eqs += [sp.expand(cf) for cf in sp.Poly(sp.expand(r * Z ** (4 * N + 4)), Z).coeffs()]
        eqs = [e for e in eqs if e != 0]
        sol = sp.solve(eqs, unknowns, dict=True)
        assert len(sol) == 1, (kinematics, k, sol)
        sol = sol[0]
        assert all(sp.simplify(e.subs(sol)) == 0 for e in eqs), "inconsistent order"
        free = [s for s in unknowns if s not in sol]
        sub = {s: sp.nsimplify(sp.simplify(sp.sympify(sol.get(s, 0)).subs({f: 0 for f in free}))) for s in unknowns}
        known.append(psik.subs(sub))
        a.append(sub[unknowns[0]])
    return sp.expand(1 + sum(ak * EPS**k for k, ak in enumerate(a)))


# %% [markdown]
# ## Run

# %%
def run(p: SimpleNamespace) -> dict:
    series = {}
    for kin in p.kinematics:
        U = swimming_speed(kin, p.max_order)
        series[kin] = U
        print(f"{kin:>12}: U/c = {U}    U/(ε²c/2) = {sp.expand(U / (EPS**2 / 2))}")
    return series


# %% [markdown]
# ## Checks

# %%
def checks(series: dict, p: SimpleNamespace) -> None:
    K = p.max_order
    half = sp.Rational(1, 2)
    for kin, U in series.items():
        assert U.coeff(EPS, 2) == half, (kin, "leading order is Taylor's ε²/2")
        assert U.coeff(EPS, 1) == 0 and U.coeff(EPS, 3) == 0, "odd orders vanish (ε → −ε is a shift by π)"
    if K >= 4:
        # Taylor's classical correction is the inextensible sheet's
        assert series["inextensible"].coeff(EPS, 4) == -sp.Rational(19, 32), series["inextensible"]
        from fem_flag.analytic.sheet import TRANSVERSE_SERIES

        got = [series["transverse"].coeff(EPS, 2 * j) for j in range(1, len(TRANSVERSE_SERIES) + 1)
               if 2 * j <= K]
        assert [sp.Rational(c) for c in TRANSVERSE_SERIES[: len(got)]] == got, (got, TRANSVERSE_SERIES)
    print("checks passed")


def main(**overrides) -> dict:
    """Derive the series with the Parameters overridden; returns {kinematics: U(ε)} after the checks."""
    p = settings(**overrides)
    series = run(p)
    checks(series, p)
    return series


if __name__ == "__main__":
    main(**({"max_order": int(sys.argv[1])} if len(sys.argv) > 1 else {}))
