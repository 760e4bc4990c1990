"""Numba kernels of the log-conformation local step (fem_flag.polymer.oldroyd).

At every point (quadrature point of the stress space) with log-conformation ψ (d×d
symmetric) and frozen velocity gradient G (G_ij = ∂u_i/∂x_j), :func:`local_step`
returns ψ* = log c*, where c* advances dc/dt = G c + c Gᵀ + (I − c)/λ over dt from
c = exp ψ::

    c* = e^{−dt/λ} F c Fᵀ + (1 − e^{−dt/λ}) F_h F_hᵀ,
    F = (I − G dt/2)⁻¹ (I + G dt/2),   F_h the same with dt/2,

(the solver's docstring gives the reasons).  Matrix functions of the symmetric
ψ and c* use a cyclic Jacobi eigen-decomposition (robust for the repeated
eigenvalues of c = I at rest; converges quadratically, < 10 sweeps for 3×3).
Element-wise over points (``prange``): results do not depend on the thread count.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_PAR = dict(parallel=True, fastmath=False, cache=True)
_SER = dict(parallel=False, fastmath=False, cache=True)

#: Jacobi sweeps are stopped when the off-diagonal norm is below this times the matrix norm.
JACOBI_TOL = 1e-15
JACOBI_MAX_SWEEPS = 30


@numba.njit(**_SER)
def sym_eig(A, w, V):
    """Eigen-decomposition of the symmetric d×d ``A`` (overwritten): A = V diag(w) Vᵀ."""
    d = A.shape[0]
    for i in range(d):
        for j in range(d):
            V[i, j] = 1.0 if i == j else 0.0
    scale = 0.0
    for i in range(d):
        for j in range(d):
            scale += A[i, j] * A[i, j]
    scale = math.sqrt(scale)
    for _ in range(JACOBI_MAX_SWEEPS):
        off = 0.0
        for i in range(d):
            for j in range(i + 1, d):
                off += A[i, j] * A[i, j]
        if math.sqrt(off) <= JACOBI_TOL * scale or off == 0.0:
            break
        for p in range(d):
            for q in range(p + 1, d):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * apq)
                t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(d):  # A ← Jᵀ A J
                    akp, akq = A[k, p], A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
                for k in range(d):
                    apk, aqk = A[p, k], A[q, k]
                    A[p, k] = c * apk - s * aqk
                    A[q, k] = s * apk + c * aqk
                for k in range(d):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    for i in range(d):
        w[i] = A[i, i]


@numba.njit(**_SER)
def _fun_sym(A, out, use_exp, w, V):
    """out = V f(w) Vᵀ for f = exp (use_exp) or log; A is destroyed.  Returns min and max of w."""
    d = A.shape[0]
    sym_eig(A, w, V)
    wmin, wmax = w[0], w[0]
    for i in range(d):
        wmin = min(wmin, w[i])
        wmax = max(wmax, w[i])
        w[i] = math.exp(w[i]) if use_exp else (math.log(w[i]) if w[i] > 0 else -math.inf)
    for i in range(d):
        for j in range(d):
            s = 0.0
            for k in range(d):
                s += V[i, k] * w[k] * V[j, k]
            out[i, j] = s
    return wmin, wmax


@numba.njit(**_SER)
def _inv(M, out):
    """Inverse of a 2×2 or 3×3 matrix (adjugate / determinant)."""
    d = M.shape[0]
    if d == 2:
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        out[0, 0], out[1, 1] = M[1, 1] / det, M[0, 0] / det
        out[0, 1], out[1, 0] = -M[0, 1] / det, -M[1, 0] / det
        return
    for i in range(3):
        for j in range(3):
            a1, a2 = (j + 1) % 3, (j + 2) % 3
            b1, b2 = (i + 1) % 3, (i + 2) % 3
            out[i, j] = M[a1, b1] * M[a2, b2] - M[a1, b2] * M[a2, b1]
    det = M[0, 0] * out[0, 0] + M[0, 1] * out[1, 0] + M[0, 2] * out[2, 0]
    for i in range(3):
        for j in range(3):
            out[i, j] /= det


@numba.njit(**_SER)
def _pade(G, a, out, tmp, tmp2):
    """out = (I − aG)⁻¹ (I + aG)."""
    d = G.shape[0]
    for i in range(d):
        for j in range(d):
            tmp[i, j] = (1.0 if i == j else 0.0) - a * G[i, j]
    _inv(tmp, tmp2)
    for i in range(d):
        for j in range(d):
            s = 0.0
            for k in range(d):
                s += tmp2[i, k] * ((1.0 if k == j else 0.0) + a * G[k, j])
            out[i, j] = s


@numba.njit(**_PAR)
def local_step(psi, G, dt, lam, psi_out, wminmax):
    """ψ* for every point: psi (n, d, d), G (n, d, d) -> psi_out (n, d, d).

    ``wminmax`` (n, 2) receives the smallest and largest eigenvalue of c* (≤ 0 means failure).
    """
    n, d = psi.shape[0], psi.shape[1]
    e = math.exp(-dt / lam)
    for p in numba.prange(n):
        A = np.empty((d, d))
        C = np.empty((d, d))
        F = np.empty((d, d))
        Fh = np.empty((d, d))
        T1 = np.empty((d, d))
        T2 = np.empty((d, d))
        w = np.empty(d)
        V = np.empty((d, d))
        for i in range(d):
            for j in range(d):
                A[i, j] = psi[p, i, j]
        _fun_sym(A, C, True, w, V)
        Gp = G[p]
        _pade(Gp, 0.5 * dt, F, T1, T2)
        _pade(Gp, 0.25 * dt, Fh, T1, T2)
        # T1 = F C
        for i in range(d):
            for j in range(d):
                s = 0.0
                for k in range(d):
                    s += F[i, k] * C[k, j]
                T1[i, j] = s
        for i in range(d):
            for j in range(i, d):
                s = 0.0
                h = 0.0
                for k in range(d):
                    s += T1[i, k] * F[j, k]
                    h += Fh[i, k] * Fh[j, k]
                A[i, j] = e * s + (1.0 - e) * h
                A[j, i] = A[i, j]
        wmin, wmax = _fun_sym(A, T2, False, w, V)
        wminmax[p, 0] = wmin
        wminmax[p, 1] = wmax
        for i in range(d):
            for j in range(d):
                psi_out[p, i, j] = 0.5 * (T2[i, j] + T2[j, i])


@numba.njit(**_PAR)
def exp_sym(psi, out, wmax):
    """out = exp(psi) for every point; ``wmax`` (n,) receives the largest eigenvalue of psi."""
    n, d = psi.shape[0], psi.shape[1]
    for p in numba.prange(n):
        A = np.empty((d, d))
        C = np.empty((d, d))
        w = np.empty(d)
        V = np.empty((d, d))
        for i in range(d):
            for j in range(d):
                A[i, j] = psi[p, i, j]
        _, hi = _fun_sym(A, C, True, w, V)
        wmax[p] = hi
        for i in range(d):
            for j in range(d):
                out[p, i, j] = 0.5 * (C[i, j] + C[j, i])
