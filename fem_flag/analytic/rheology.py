"""Analytic material functions of dumbbell models in homogeneous flows.

Units and normalisation as the paper (Eq. 15–16): time λ_H, stress n_p k_BT,
[η] = η_p/(n k_BT λ_H), [Ψ1] = Ψ1/(2 n k_BT λ_H²), [Ψ2] = Ψ2/(2 n k_BT λ_H²) (same normalisation as Ψ1),
[η_E] = η_E/(n k_BT λ_H) with η_E = (τ_xx − τ_yy)/ε̇ in uniaxial extension v = ε̇(x, −y/2, −z/2);
Wi = λ_H γ̇ (shear) or λ_H ε̇ (extension).

Derivations (conformation A = ⟨QQ⟩ in units k_BT/H; dQ = [κ·Q − ½F]dt + dW):

* Hookean (= Oldroyd-B / UCM polymer stress): dA/dt = κA + Aκᵀ − A + δ, τ = A − δ.
  Shear start-up from equilibrium: A_xy = Wi(1 − e^{−t}), A_xx − 1 = 2Wi²[1 − (1 + t)e^{−t}], so
  [η](t) = 1 − e^{−t}, [Ψ1](t) = 1 − (1 + t)e^{−t}, [Ψ2] = 0; steady [η] = [Ψ1] = 1.
  Uniaxial extension: A_xx = 1/(1 − 2Wi), A_yy = 1/(1 + Wi) ⇒ [η_E] = 3/((1 − 2Wi)(1 + Wi)),
  unbounded for Wi ≥ ½; start-up A_xx(t) = e^{−at} + (1 − e^{−at})/a, a = 1 − 2Wi (a = 1 + Wi for yy).
* Euler–Maruyama Hookean with step dt: Q' = (δ + M dt)Q + √dt ξ, M = κ − ½δ, has the stationary
  covariance A_dt solving the discrete Lyapunov equation A = P A Pᵀ + dt δ, P = δ + M dt (exact for
  the discrete chain — gives the EM bias in closed form; e.g. in shear A_yy = 1/(1 − dt/4)).
* FENE (exact, no closure) zero-shear limits, from the Giesekus/retarded-motion results
  η_p0 = (nζ/12)⟨Q²⟩_eq and Ψ1,0 = (nζ²/120 k_BT)⟨Q⁴⟩_eq, with ψ_eq ∝ (1 − Q²/b)^{b/2}, i.e.
  u = Q²/b ~ Beta(3/2, b/2 + 1): ⟨Q²⟩_eq = 3b/(b+5), ⟨Q⁴⟩_eq = 15b²/((b+5)(b+7)) ⇒
  [η]_0 = b/(b+5), [Ψ1]_0 = b²/((b+5)(b+7)) (Bird et al. 1987, Vol. 2, §13.5), [Ψ2]_0 = 0.
* FENE-P (Peterlin closure, F = Q/(1 − ⟨Q²⟩/b) ≡ Z Q): dA/dt = κA + Aκᵀ − Z A + δ, τ = Z A − δ.
  Steady shear: A_yy = 1/Z, A_xy = Wi/Z², A_xx = 1/Z + 2Wi²/Z³ and tr A = b(1 − 1/Z) give, for
  s = 1/Z, the cubic 2Wi² s³ + (b + 3) s − b = 0 (one real positive root, the left side being
  monotone) and [η] = s, [Ψ1] = s², [Ψ2] = 0 (Bird, Dotson & Johnson 1980). [η]_0 = b/(b + 3).
  Steady extension: A_xx = 1/(Z − 2Wi), A_yy = 1/(Z + Wi), tr A = b(1 − 1/Z) (solved for Z > 2Wi).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize

__all__ = [
    "hookean_shear_steady",
    "hookean_shear_startup",
    "hookean_extension_steady",
    "hookean_extension_startup",
    "hookean_em_stationary_conformation",
    "hookean_em_material_functions",
    "fene_zero_shear",
    "fenep_shear_steady",
    "fenep_extension_steady",
    "material_functions_from_tau",
]


def _check_wi(wi):
    wi = np.asarray(wi, dtype=float)
    if np.any(wi < 0):
        raise ValueError("Wi must be >= 0")
    return wi


def material_functions_from_tau(tau: np.ndarray, flow: str, wi: float) -> dict:
    """Normalised material functions from τ/(n k_BT) (3×3). Shear: η, ψ1, ψ2; extension: eta_e."""
    if flow == "shear":
        return {
            "eta": tau[0, 1] / wi,
            "psi1": (tau[0, 0] - tau[1, 1]) / (2.0 * wi**2),
            "psi2": (tau[1, 1] - tau[2, 2]) / (2.0 * wi**2),
        }
    if flow == "extension":
        return {"eta_e": (tau[0, 0] - tau[1, 1]) / wi}
    raise ValueError(f"flow must be 'shear' or 'extension', got {flow!r}")


# ------------------------------------------------------------------------------------------ Hookean
def hookean_shear_steady(wi=1.0) -> dict:
    """Steady shear of Hookean dumbbells: [η] = [Ψ1] = 1, [Ψ2] = 0 for every Wi."""
    wi = _check_wi(wi)
    one = np.ones_like(wi)
    return {"eta": one, "psi1": one.copy(), "psi2": np.zeros_like(wi)}


def hookean_shear_startup(t, wi=1.0) -> dict:
    """Start-up of shear from equilibrium at t = 0: [η](t) = 1 − e^{−t}, [Ψ1](t) = 1 − (1+t)e^{−t},
    [Ψ2] = 0 (independent of Wi)."""
    _check_wi(wi)
    t = np.asarray(t, dtype=float)
    return {"eta": -np.expm1(-t), "psi1": -np.expm1(-t) - t * np.exp(-t), "psi2": np.zeros_like(t)}


def hookean_extension_steady(wi) -> dict:
    """Steady uniaxial extension: [η_E] = 3/((1 − 2Wi)(1 + Wi)); Trouton ratio η_E/η_0 (η_0 = 1).
    Raises ValueError for Wi ≥ ½ (the Hookean dumbbell stretches without bound: no steady state)."""
    wi = _check_wi(wi)
    if np.any(wi >= 0.5):
        raise ValueError("Hookean dumbbells have no steady state in uniaxial extension for Wi >= 1/2")
    eta_e = 3.0 / ((1.0 - 2.0 * wi) * (1.0 + wi))
    return {"eta_e": eta_e, "trouton": eta_e, "a_xx": 1.0 / (1.0 - 2.0 * wi), "a_yy": 1.0 / (1.0 + wi)}


def _relax(a, t):
    """e^{−at} + (1 − e^{−at})/a, continuous at a = 0 (→ 1 + t)."""
    at = a * t
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(np.abs(at) > 1e-12, -np.expm1(-at) / np.where(a == 0, 1.0, a), t)
    return np.exp(-at) + g


def hookean_extension_startup(t, wi) -> dict:
    """Start-up of uniaxial extension from equilibrium (any Wi > 0; grows exponentially for Wi > ½)."""
    t = np.asarray(t, dtype=float)
    axx = _relax(1.0 - 2.0 * wi, t)
    ayy = _relax(1.0 + wi, t)
    return {"eta_e": (axx - ayy) / wi, "a_xx": axx, "a_yy": ayy}


def velocity_gradient(flow: str, wi: float) -> np.ndarray:
    """κ = (∇v)ᵀ (κ_ij = ∂v_i/∂x_j) in units of 1/λ_H.

    shear: v = γ̇ y x̂, Wi = λ_H γ̇ → κ_xy = Wi. extension (uniaxial): v = ε̇ (x, −y/2, −z/2), Wi = λ_H ε̇.
    """
    k = np.zeros((3, 3))
    if flow == "shear":
        k[0, 1] = wi
    elif flow == "extension":
        k[0, 0], k[1, 1], k[2, 2] = wi, -0.5 * wi, -0.5 * wi
    else:
        raise ValueError(f"flow must be 'shear' or 'extension', got {flow!r}")
    return k


def hookean_em_stationary_conformation(kappa: np.ndarray, dt: float) -> np.ndarray:
    """Stationary ⟨QQ⟩ of the Euler–Maruyama chain Q' = (δ + (κ − ½δ)dt)Q + √dt ξ (discrete Lyapunov).
    Raises ValueError if the chain is unstable (spectral radius of P ≥ 1)."""
    P = np.eye(3) + (np.asarray(kappa, float) - 0.5 * np.eye(3)) * dt
    if np.max(np.abs(np.linalg.eigvals(P))) >= 1.0:
        raise ValueError("Euler–Maruyama chain has no stationary state for this κ, dt")
    return scipy.linalg.solve_discrete_lyapunov(P, dt * np.eye(3))


def hookean_em_material_functions(flow: str, wi: float, dt: float) -> dict:
    """Material functions of the *discrete* EM chain (exact EM steady state incl. its O(dt) bias)."""
    A = hookean_em_stationary_conformation(velocity_gradient(flow, wi), dt)
    out = material_functions_from_tau(A - np.eye(3), flow, wi)
    out["q2"] = float(np.trace(A))
    return out


# --------------------------------------------------------------------------------------------- FENE
def fene_zero_shear(b: float) -> dict:
    """Exact FENE limits: [η]_0 = b/(b+5), [Ψ1]_0 = b²/((b+5)(b+7)), ⟨Q²⟩_eq = 3b/(b+5)."""
    b = float(b)
    return {
        "eta0": b / (b + 5.0),
        "psi1_0": b * b / ((b + 5.0) * (b + 7.0)),
        "psi2_0": 0.0,
        "q2_eq": 3.0 * b / (b + 5.0),
        "q4_eq": 15.0 * b * b / ((b + 5.0) * (b + 7.0)),
    }


def _fenep_s(wi: float, b: float) -> float:
    if wi == 0:
        return b / (b + 3.0)
    # 2Wi² s³ + (b+3)s − b = 0, monotone increasing in s, root in (0, b/(b+3)].
    return scipy.optimize.brentq(lambda s: 2.0 * wi * wi * s**3 + (b + 3.0) * s - b, 0.0, b / (b + 3.0),
                                 xtol=1e-15, rtol=1e-15, maxiter=200)


def fenep_shear_steady(wi, b: float) -> dict:
    """FENE-P steady shear: [η] = s, [Ψ1] = s², [Ψ2] = 0, s the root of 2Wi² s³ + (b+3)s − b = 0."""
    wi = _check_wi(wi)
    s = np.vectorize(lambda w: _fenep_s(float(w), float(b)))(wi)
    s = np.asarray(s, float)
    return {"eta": s, "psi1": s * s, "psi2": np.zeros_like(s), "q2": b * (1.0 - s)}


def fenep_extension_steady(wi, b: float) -> dict:
    """FENE-P steady uniaxial extension: [η_E], Trouton ratio η_E/η_0 with η_0 = b/(b+3)."""
    wi = _check_wi(wi)
    b = float(b)

    def one(w):
        if w == 0:
            return 3.0 * b / (b + 3.0)
        f = lambda z: 1.0 / (z - 2 * w) + 2.0 / (z + w) - b * (1.0 - 1.0 / z)
        lo = max(2.0 * w, 1.0)
        lo = lo + 1e-14 * lo
        hi = lo + 1.0
        while f(hi) > 0:
            hi = lo + 2.0 * (hi - lo)
        z = scipy.optimize.brentq(f, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=500)
        return z * (1.0 / (z - 2 * w) - 1.0 / (z + w)) / w

    eta_e = np.asarray(np.vectorize(one)(wi), float)
    return {"eta_e": eta_e, "trouton": eta_e * (b + 3.0) / b}
