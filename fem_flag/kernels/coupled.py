"""Numba kernels of the coupled dumbbell step (element-wise over dumbbells, no reductions).

State is kept as mid-points ``rc`` (N, 3, flow units) and connectors ``Q`` (N, 3) in the spring
units of :mod:`fem_flag.kernels.dumbbells` (length ``s = sqrt(k_BT/H)``).  Bead arrays are
(2N, 3): rows ``0..N-1`` are bead 1 (``rc − s Q/2``), rows ``N..2N-1`` bead 2 (``rc + s Q/2``).
Every kernel writes each output row from the same input row only, so results do not depend on
the numba thread count.
"""

from __future__ import annotations

import numba
import numpy as np

from fem_flag.kernels.dumbbells import _ball_scale, fene_corrector_length, spring_factor
from fem_flag.kernels.philox import STREAM_STEP, gauss_pair
from fem_flag.kernels.points import _gather_rows, _phi, _spread_sorted, sort_by_cell

_PAR = dict(parallel=True, fastmath=False, cache=True)


@numba.njit(**_PAR)
def beads_from(rc, Q, s, out):
    """out[i] = rc[i] − s Q[i]/2 (bead 1), out[N+i] = rc[i] + s Q[i]/2 (bead 2)."""
    n = rc.shape[0]
    h = 0.5 * s
    for i in numba.prange(n):
        for k in range(3):
            out[i, k] = rc[i, k] - h * Q[i, k]
            out[n + i, k] = rc[i, k] + h * Q[i, k]


@numba.njit(**_PAR)
def from_beads(r, s, xmin, period, rc, Q):
    """Inverse of :func:`beads_from`: rc = (r1 + r2)/2 with x wrapped into [xmin, xmin + period)
    (no wrap if period <= 0), Q = (r2 − r1)/s (the beads are stored unwrapped relative to each
    other, so no minimum image is needed)."""
    n = rc.shape[0]
    inv = 1.0 / s
    for i in numba.prange(n):
        for k in range(3):
            rc[i, k] = 0.5 * (r[i, k] + r[n + i, k])
            Q[i, k] = (r[n + i, k] - r[i, k]) * inv
        if period > 0.0:
            x = rc[i, 0] - xmin
            x = x - period * np.floor(x / period)
            if x >= period:
                x -= period
            if x < 0.0:
                x = 0.0
            rc[i, 0] = xmin + x


@numba.njit(**_PAR)
def bead_loads(F, c, out):
    """Point forces on the fluid: out[i] = +c F[i] at bead 1, out[N+i] = −c F[i] at bead 2."""
    n = F.shape[0]
    for i in numba.prange(n):
        for k in range(3):
            out[i, k] = c * F[i, k]
            out[n + i, k] = -c * F[i, k]


@numba.njit(**_PAR)
def relative_and_mean(vel, rel_scale, drift, V, vbar):
    """V = rel_scale (v(r2) − v(r1)) (connector units per λ_H), vbar = (v(r1) + v(r2))/2 + drift."""
    n = V.shape[0]
    for i in numba.prange(n):
        for k in range(3):
            V[i, k] = rel_scale * (vel[n + i, k] - vel[i, k])
            vbar[i, k] = 0.5 * (vel[i, k] + vel[n + i, k]) + drift[k]


@numba.njit(**_PAR)
def centre_predictor(rc, vbar, dt, xi, sc, out):
    """out = rc + vbar dt + sc ξ[:, 3:6] (sc = sqrt(k_BT/ζ · dt), the mid-point noise)."""
    n = rc.shape[0]
    for i in numba.prange(n):
        for k in range(3):
            out[i, k] = rc[i, k] + vbar[i, k] * dt + sc * xi[i, 3 + k]


@numba.njit(**_PAR)
def centre_corrector(rc, vbar0, vbar1, dt, xi, sc, out):
    """out = rc + ½(vbar0 + vbar1) dt + sc ξ[:, 3:6] (trapezoidal, same noise as the predictor)."""
    n = rc.shape[0]
    for i in numba.prange(n):
        for k in range(3):
            out[i, k] = rc[i, k] + 0.5 * (vbar0[i, k] + vbar1[i, k]) * dt + sc * xi[i, 3 + k]


@numba.njit(**_PAR)
def hookean_predictor(Q, V, dtau, xi, sqrt_dtau, out):
    """Euler–Maruyama: out = Q + (V − Q/2) dτ + sqrt(dτ) ξ[:, 0:3]."""
    n = Q.shape[0]
    for i in numba.prange(n):
        for k in range(3):
            out[i, k] = Q[i, k] + (V[i, k] - 0.5 * Q[i, k]) * dtau + sqrt_dtau * xi[i, k]


@numba.njit(**_PAR)
def hookean_corrector(Q, V0, V1, dtau, xi, sqrt_dtau, out):
    """Semi-implicit trapezoidal corrector (the FENE corrector with F = Q):
    out (1 + dτ/4) = Q (1 − dτ/4) + ½(V0 + V1) dτ + sqrt(dτ) ξ[:, 0:3]."""
    n = Q.shape[0]
    a = 1.0 - 0.25 * dtau
    inv = 1.0 / (1.0 + 0.25 * dtau)
    for i in numba.prange(n):
        for k in range(3):
            out[i, k] = (a * Q[i, k] + 0.5 * (V0[i, k] + V1[i, k]) * dtau + sqrt_dtau * xi[i, k]) * inv


@numba.njit(**_PAR)
def clip_fene(Q, b, frac):
    """In place: connectors with |Q|² ≥ b (possible only after a bounce/reflection moved one bead)
    are shortened to |Q| = frac·sqrt(b) along their direction. Returns the number clipped."""
    n = Q.shape[0]
    hit = np.zeros(n, dtype=np.int64)
    lim = frac * np.sqrt(b)
    for i in numba.prange(n):
        q2 = Q[i, 0] * Q[i, 0] + Q[i, 1] * Q[i, 1] + Q[i, 2] * Q[i, 2]
        if q2 >= b:
            sc = lim / np.sqrt(q2)
            for k in range(3):
                Q[i, k] *= sc
            hit[i] = 1
    return hit.sum()


@numba.njit(**_PAR)
def bad_state(rc, Q, half_period_q, b):
    """Per-dumbbell code: 0 fine, 1 non-finite, 2 connector x-extent |Q_x| ≥ half_period_q (the
    engine passes max(period/s, its runaway limit): a runaway stretch), 3 FENE |Q|² ≥ b."""
    n = rc.shape[0]
    out = np.zeros(n, dtype=np.int8)
    for i in numba.prange(n):
        ok = True
        for k in range(3):
            if not (np.isfinite(rc[i, k]) and np.isfinite(Q[i, k])):
                ok = False
        if not ok:
            out[i] = 1
        elif half_period_q > 0.0 and abs(Q[i, 0]) >= half_period_q:
            out[i] = 2
        elif Q[i, 0] * Q[i, 0] + Q[i, 1] * Q[i, 1] + Q[i, 2] * Q[i, 2] >= b:
            out[i] = 3
    return out


# ------------------------------------------------------------------------------------------------
# Fused step kernels: P2 evaluation at both beads + counter-based noise + predictor / corrector
# ------------------------------------------------------------------------------------------------
# The noise of dumbbell i at step n is a pure function of (seed key, i, n) (kernels.philox), so the
# predictor, every corrector and the equilibrium twins recompute it where they need it: no noise
# array, no sequential draw, nothing that depends on the thread partition.
@numba.njit(cache=True, inline="always")
def noise6(k0, k1, i, step):
    """The six standard normals of dumbbell i at ``step``: connector (0–2), mid-point (3–5)."""
    z0, z1 = gauss_pair(k0, k1, i, step, STREAM_STEP, 0)
    z2, z3 = gauss_pair(k0, k1, i, step, STREAM_STEP, 1)
    z4, z5 = gauss_pair(k0, k1, i, step, STREAM_STEP, 2)
    return z0, z1, z2, z3, z4, z5


@numba.njit(cache=True, inline="always")
def _p2_at(cells, bary, edofs, u, row):
    """P2 vector field u (n_u, 3) at the located point ``row`` (the order of
    :func:`fem_flag.kernels.points.evaluate`)."""
    c = cells[row]
    v0 = 0.0
    v1 = 0.0
    v2 = 0.0
    for j in range(10):
        p = _phi(j, bary, row, 4, 2)
        d = edofs[c, j]
        v0 += p * u[d, 0]
        v1 += p * u[d, 1]
        v2 += p * u[d, 2]
    return v0, v1, v2


@numba.njit(cache=True, inline="always")
def _bead_velocities(cells, bary, edofs, u, i, m, rel_scale, drift):
    """V̂ = rel_scale (v(r2) − v(r1)) and v̄ = (v(r1) + v(r2))/2 + drift of dumbbell i of m."""
    a0, a1, a2 = _p2_at(cells, bary, edofs, u, i)
    b0, b1, b2 = _p2_at(cells, bary, edofs, u, m + i)
    return (rel_scale * (b0 - a0), rel_scale * (b1 - a1), rel_scale * (b2 - a2),
            0.5 * (a0 + b0) + drift[0], 0.5 * (a1 + b1) + drift[1], 0.5 * (a2 + b2) + drift[2])


@numba.njit(cache=True, parallel=True)
def predict(cells, bary, edofs, u, rc, Q, first, k0, k1, step, rel_scale, drift, dt, dtau, b, sc,
            V0, vbar0, rc_out, Q_out):
    """Explicit Euler–Maruyama predictor of dumbbells first..first+m at their located beads
    (``cells``/``bary`` (2m,): bead 1 of all, then bead 2): Q̂* = Q̂ + (V̂ − ½F̂(Q̂)) dτ + √dτ ξ_Q,
    rc* = rc + v̄ dt + sc ξ_c (F̂ = f Q̂, b = inf for Hookean: f = 1 exactly).  V̂, v̄ are written
    to ``V0``, ``vbar0`` when those have m rows (the correctors need them), else not stored."""
    m = rc.shape[0]
    keep = V0.shape[0] == m
    sq = np.sqrt(dtau)
    ka = np.uint64(k0)
    kb = np.uint64(k1)
    for i in numba.prange(m):
        V_0, V_1, V_2, w0, w1, w2 = _bead_velocities(cells, bary, edofs, u, i, m, rel_scale, drift)
        if keep:
            V0[i, 0] = V_0
            V0[i, 1] = V_1
            V0[i, 2] = V_2
            vbar0[i, 0] = w0
            vbar0[i, 1] = w1
            vbar0[i, 2] = w2
        z0, z1, z2, z3, z4, z5 = noise6(ka, kb, first + i, step)
        q0 = Q[i, 0]
        q1 = Q[i, 1]
        q2 = Q[i, 2]
        hf = 0.5 * spring_factor(q0 * q0 + q1 * q1 + q2 * q2, b)
        Q_out[i, 0] = q0 + (V_0 - hf * q0) * dtau + sq * z0
        Q_out[i, 1] = q1 + (V_1 - hf * q1) * dtau + sq * z1
        Q_out[i, 2] = q2 + (V_2 - hf * q2) * dtau + sq * z2
        rc_out[i, 0] = rc[i, 0] + w0 * dt + sc * z3
        rc_out[i, 1] = rc[i, 1] + w1 * dt + sc * z4
        rc_out[i, 2] = rc[i, 2] + w2 * dt + sc * z5


@numba.njit(cache=True, inline="always")
def _trapezoid_Q(q0, q1, q2, g0, g1, g2, dtau, b, fene):
    """Semi-implicit trapezoidal corrector from Γ-parts: FENE Q' + (dτ/4)F(Q') = Q − (dτ/4)F(Q) + g
    (Öttinger; :func:`fem_flag.kernels.dumbbells.fene_corrector`), Hookean the same with F = Q in
    closed form; g = ½(V̂0 + V̂1)dτ + √dτ ξ."""
    if fene:
        qf = 0.25 * dtau * spring_factor(q0 * q0 + q1 * q1 + q2 * q2, b)
        h0 = q0 - qf * q0 + g0
        h1 = q1 - qf * q1 + g1
        h2 = q2 - qf * q2 + g2
        R = np.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
        L = fene_corrector_length(R, b, dtau)
        s = _ball_scale(h0, h1, h2, L, R, b)
        return s * h0, s * h1, s * h2
    a = 1.0 - 0.25 * dtau
    inv = 1.0 / (1.0 + 0.25 * dtau)
    return (a * q0 + g0) * inv, (a * q1 + g1) * inv, (a * q2 + g2) * inv


@numba.njit(cache=True, parallel=True)
def correct(cells, bary, edofs, u, rc, Q, V0, vbar0, first, k0, k1, step, rel_scale, drift, dt, dtau,
            b, fene, sc, rc_out, Q_out):
    """Trapezoidal corrector of dumbbells first..first+m from the start-of-step state (rc, Q̂) with
    V̂0, v̄0 of the start of the step and the field u at the located iterate (``cells``/``bary``),
    the same noise as the predictor: rc' = rc + ½(v̄0 + v̄1) dt + sc ξ_c."""
    m = rc.shape[0]
    sq = np.sqrt(dtau)
    ka = np.uint64(k0)
    kb = np.uint64(k1)
    for i in numba.prange(m):
        V_0, V_1, V_2, w0, w1, w2 = _bead_velocities(cells, bary, edofs, u, i, m, rel_scale, drift)
        z0, z1, z2, z3, z4, z5 = noise6(ka, kb, first + i, step)
        n0, n1, n2 = _trapezoid_Q(Q[i, 0], Q[i, 1], Q[i, 2], 0.5 * (V0[i, 0] + V_0) * dtau + sq * z0,
                                  0.5 * (V0[i, 1] + V_1) * dtau + sq * z1,
                                  0.5 * (V0[i, 2] + V_2) * dtau + sq * z2, dtau, b, fene)
        Q_out[i, 0] = n0
        Q_out[i, 1] = n1
        Q_out[i, 2] = n2
        rc_out[i, 0] = rc[i, 0] + 0.5 * (vbar0[i, 0] + w0) * dt + sc * z3
        rc_out[i, 1] = rc[i, 1] + 0.5 * (vbar0[i, 1] + w1) * dt + sc * z4
        rc_out[i, 2] = rc[i, 2] + 0.5 * (vbar0[i, 2] + w2) * dt + sc * z5


@numba.njit(cache=True, parallel=True)
def twin_advance(rce, Qe, theta_main, first, k0, k1, step, dtau, b, mode, sc, rc_out, Q_out):
    """Equilibrium twins first..first+m (engine doc, control variate): the main scheme with V̂ = 0
    and no advection, driven by the main dumbbells' noise rotated about x by θ_twin − θ_main.
    ``mode`` 0: FENE corrector, 1: Hookean Euler–Maruyama, 2: Hookean trapezoidal corrector."""
    m = rce.shape[0]
    sq = np.sqrt(dtau)
    ka = np.uint64(k0)
    kb = np.uint64(k1)
    for i in numba.prange(m):
        z0, z1, z2, z3, z4, z5 = noise6(ka, kb, first + i, step)
        d = np.arctan2(rce[i, 2], rce[i, 1]) - theta_main[i]
        c = np.cos(d)
        s = np.sin(d)
        x1 = c * z1 - s * z2
        x2 = s * z1 + c * z2
        x4 = c * z4 - s * z5
        x5 = s * z4 + c * z5
        q0 = Qe[i, 0]
        q1 = Qe[i, 1]
        q2 = Qe[i, 2]
        if mode == 1:
            n0 = q0 + (0.0 - 0.5 * q0) * dtau + sq * z0
            n1 = q1 + (0.0 - 0.5 * q1) * dtau + sq * x1
            n2 = q2 + (0.0 - 0.5 * q2) * dtau + sq * x2
        else:
            n0, n1, n2 = _trapezoid_Q(q0, q1, q2, sq * z0, sq * x1, sq * x2, dtau, b, mode == 0)
        Q_out[i, 0] = n0
        Q_out[i, 1] = n1
        Q_out[i, 2] = n2
        rc_out[i, 0] = rce[i, 0] + sc * z3
        rc_out[i, 1] = rce[i, 1] + sc * x4
        rc_out[i, 2] = rce[i, 2] + sc * x5


@numba.njit(cache=True, parallel=True)
def azimuths(rc, out):
    """out[i] = atan2(z_i, y_i) of the mid-points (the twins' rotation reference)."""
    for i in numba.prange(rc.shape[0]):
        out[i] = np.arctan2(rc[i, 2], rc[i, 1])


@numba.njit(cache=True, parallel=True)
def _gather_spring_loads(perm, Q, c, b, out):
    """out[k] = the point force of sorted point perm[k]: +c F(Q[i]) at bead 1 (perm < m), −c F(Q[i])
    at bead 2 (perm = m + i); F = f Q with f of :func:`~fem_flag.kernels.dumbbells.spring_factor`
    (the arithmetic of ``spring_forces`` followed by :func:`bead_loads`)."""
    m = Q.shape[0]
    for k in numba.prange(perm.shape[0]):
        p = perm[k]
        i = p if p < m else p - m
        q0 = Q[i, 0]
        q1 = Q[i, 1]
        q2 = Q[i, 2]
        f = spring_factor(q0 * q0 + q1 * q1 + q2 * q2, b)
        F0 = f * q0
        F1 = f * q1
        F2 = f * q2
        if p < m:
            out[k, 0] = c * F0
            out[k, 1] = c * F1
            out[k, 2] = c * F2
        else:
            out[k, 0] = -c * F0
            out[k, 1] = -c * F1
            out[k, 2] = -c * F2


def spread_spring_loads(cells, bary, Q, c, b, d_off, d_cell, d_loc, ncells, out):
    """P2 load (3, n_dofs) → ``out`` of the weighted spring forces of m dumbbells at their located
    beads (``cells``/``bary`` (2m,): bead 1 of all, then bead 2): the deterministic gather of
    :func:`fem_flag.kernels.points.spread_gather` with the forces computed while gathering (no
    force arrays; the same bits as spreading ``bead_loads`` of ``spring_forces``)."""
    cell_off, perm = sort_by_cell(cells, ncells)
    bary_s = np.empty((perm.shape[0], bary.shape[1]))
    f_s = np.empty((perm.shape[0], 3))
    _gather_rows(perm, bary, bary_s)
    _gather_spring_loads(perm, Q, c, b, f_s)
    _spread_sorted(cell_off, bary_s, f_s, d_off, d_cell, d_loc, 2, out)
