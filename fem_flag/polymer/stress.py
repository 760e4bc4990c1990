"""Kramers–Kirkwood polymer stress and helical-symmetry binning (pure functions, no I/O).

Connectors ``Q`` are in spring units (length sqrt(k_BT/H)), mid-points in flow units (1/k).
Paper Eq. 11 normalised by η_p ω = n_p k_BT λ_H ω:

    τ_p = (⟨Q F(Q)⟩ − δ)/De      (spring units: F = Q Hookean, Q/(1 − Q²/b) FENE);

for Hookean this is (3⟨QQ⟩/⟨Q²⟩_0 − δ)/De.  tr(τ_p) is the dimensionless distension.

Helical symmetry (paper II.3): the helix centreline is (α s, R cos s, R sin s), so rotating a
mid-point by θ = −x/α about the x axis maps its cross-section onto the plane x = 0 with the helix
at (y, z) = (R, 0).  The connector (a tensor quantity) is rotated by the same angle.  Bins of size
l (default 0.02) in (y, z); with N dumbbells simulated in the seeded volume V (number density
n_sim = N/V), a bin holding m dumbbells has density m/(l² L_x) normalised by n_sim, and its stress
Σ_bin (Q F − δ)/(l² L_x n_sim De) is normalised by η_p ω with the *average* n_p (as the paper).
τ_θθ − τ_rr uses polar components about the x axis at each dumbbell's own (rotated) position.
"""

from __future__ import annotations

import numpy as np

from fem_flag.kernels import dumbbells as KD

__all__ = ["kramers_kirkwood", "helical_frame", "helical_bins", "MeshStructure"]

# symmetric-tensor components written to the mesh (xx, yy, zz, xy, xz, yz)
_SYM = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def kramers_kirkwood(Q, De: float, b: float = np.inf, weights=None) -> np.ndarray:
    """Ensemble-averaged τ_p (3, 3) normalised by η_p ω (paper Eq. 11)."""
    Q = np.ascontiguousarray(Q, dtype=np.float64)
    F = np.empty_like(Q)
    KD.spring_forces(Q, float(b), F)
    w = np.ones(Q.shape[0]) if weights is None else np.asarray(weights, float)
    QF = np.einsum("n,ni,nj->ij", w, Q, F) / w.sum()
    return (QF - np.eye(3)) / De


def helical_frame(rc, Q, alpha: float):
    """Rotate mid-points and connectors by θ = −x/α about x. Returns ((n, 2) plane coordinates
    (y', z'), (n, 3) rotated connectors)."""
    rc = np.asarray(rc, float)
    Q = np.asarray(Q, float)
    th = -rc[:, 0] / alpha
    c, s = np.cos(th), np.sin(th)
    yz = np.column_stack([c * rc[:, 1] - s * rc[:, 2], s * rc[:, 1] + c * rc[:, 2]])
    Qr = np.column_stack([Q[:, 0], c * Q[:, 1] - s * Q[:, 2], s * Q[:, 1] + c * Q[:, 2]])
    return yz, Qr


def helical_bins(rc, Q, *, alpha: float, period: float, volume: float, De: float, b: float = np.inf,
                 bin_size: float = 0.02, extent: float = 2.4) -> dict:
    """Bin dumbbells onto the cross-section plane using the helical symmetry.

    Returns a dict of arrays on the (nb, nb) grid covering [−extent, extent]²: ``edges`` (nb+1,),
    ``count``, ``density`` (normalised by n_sim = N/volume), ``trace`` (tr τ_p), ``n1``
    (τ_θθ − τ_rr), ``tau`` (nb, nb, 3, 3) with components in the rotated (x, y', z') frame.
    Empty bins hold 0 (density) and NaN-free zeros for the stresses (their weight is zero).
    """
    rc = np.asarray(rc, float)
    Q = np.ascontiguousarray(Q, dtype=np.float64)
    n = Q.shape[0]
    yz, Qr = helical_frame(rc, Q, alpha)
    F = np.empty_like(Qr)
    KD.spring_forces(np.ascontiguousarray(Qr), float(b), F)
    nb = int(np.ceil(2 * extent / bin_size))
    edges = -extent + bin_size * np.arange(nb + 1)
    iy = np.floor((yz[:, 0] + extent) / bin_size).astype(np.int64)
    iz = np.floor((yz[:, 1] + extent) / bin_size).astype(np.int64)
    ok = (iy >= 0) & (iy < nb) & (iz >= 0) & (iz < nb)
    flat = iy[ok] * nb + iz[ok]
    count = np.bincount(flat, minlength=nb * nb).astype(float)
    n_sim = n / volume
    norm = 1.0 / (bin_size**2 * period * n_sim)
    QF = Qr[:, :, None] * F[:, None, :] - np.eye(3)[None]
    tau = np.zeros((nb * nb, 3, 3))
    for i in range(3):
        for j in range(3):
            tau[:, i, j] = np.bincount(flat, weights=QF[ok, i, j], minlength=nb * nb)
    tau *= norm / De
    # polar components about x at each dumbbell's own position
    r = np.hypot(yz[:, 0], yz[:, 1])
    r[r == 0] = 1.0
    er = yz / r[:, None]
    et = np.column_stack([-er[:, 1], er[:, 0]])
    qr = Qr[:, 1] * er[:, 0] + Qr[:, 2] * er[:, 1]
    qt = Qr[:, 1] * et[:, 0] + Qr[:, 2] * et[:, 1]
    fr = F[:, 1] * er[:, 0] + F[:, 2] * er[:, 1]
    ft = F[:, 1] * et[:, 0] + F[:, 2] * et[:, 1]
    n1 = np.bincount(flat, weights=(qt * ft - qr * fr)[ok], minlength=nb * nb) * norm / De
    return {
        "edges": edges,
        "count": count.reshape(nb, nb),
        "density": (count * norm).reshape(nb, nb),
        "trace": np.trace(tau, axis1=1, axis2=2).reshape(nb, nb),
        "n1": n1.reshape(nb, nb),
        "tau": tau.reshape(nb, nb, 3, 3),
    }


class MeshStructure:
    """Time-averaged number density and Kramers–Kirkwood stress projected onto the mesh vertices.

    Each snapshot spreads, for every dumbbell at its mid-point, the values 1, (Q F − δ) (six
    symmetric components) and Q_θ F_θ − Q_r F_r (polar about the x axis) with the P1 basis; the
    sums over snapshots are divided by the lumped P1 mass ∫φ_a and the snapshot count — the
    lumped-mass L2 projection of the dumbbell distribution, linear in the snapshots, exact for
    the integral (Σ_a value_a ∫φ_a = the ensemble total).  Periodic twin vertices are merged
    through the pressure space's periodic map ``problem.Pp`` so the x faces carry one value.
    Normalisation as :func:`helical_bins`: density by n_sim = N/V, stresses by η_p ω
    (τ_p = n (Q F − δ)/(n_sim De) in spring units).  Resolution is that of the mesh: dumbbells
    closer than a cell to the body are smeared over it.

    Vertices inside the body (touching no fluid cell) carry NaN: no dumbbell lives there, and the
    lumped mass would otherwise turn the smear of surface dumbbells into spurious values.

    Parameters
    ----------
    problem : StokesProblem (its P1 pressure basis and periodic map)
    evaluator : PointEvaluator of the same mesh
    volume : seeded volume V; n_dumbbells : N; De : Deborah number; b : FENE b (inf: Hookean)
    body_cells : cells of the body (default: the mesh's ``body`` subdomain, if any)
    """

    def __init__(self, problem, evaluator, *, volume: float, n_dumbbells: int, De: float, b: float = np.inf,
                 body_cells=None):
        from skfem import LinearForm, asm

        @LinearForm
        def one(v, w):
            return v

        self.problem, self.evaluator = problem, evaluator
        self.mass = asm(one, problem.pbasis)
        self.n_sim = n_dumbbells / volume
        self.De, self.b = float(De), float(b)
        self.sums = np.zeros((8, self.mass.size))
        mesh = problem.pbasis.mesh
        if body_cells is None:
            body_cells = (getattr(mesh, "subdomains", None) or {}).get("body", [])
        fluid = np.ones(mesh.t.shape[1], dtype=bool)
        fluid[np.asarray(body_cells, dtype=np.int64)] = False
        self.solid = np.ones(mesh.p.shape[1], dtype=bool)
        self.solid[np.unique(mesh.t[:, fluid])] = False
        self.snapshots = 0
        self.times: list = []
        self._cells = None

    def add(self, rc, Q, t: float) -> None:
        """Spread one snapshot (mid-points rc (N, 3) flow units, connectors Q (N, 3) spring units)."""
        Q = np.ascontiguousarray(Q, dtype=np.float64)
        F = np.empty_like(Q)
        KD.spring_forces(Q, self.b, F)
        QF = Q[:, :, None] * F[:, None, :] - np.eye(3)[None]
        r = np.hypot(rc[:, 1], rc[:, 2])
        r[r == 0] = 1.0
        er = np.column_stack([rc[:, 1] / r, rc[:, 2] / r])
        qr, qt = Q[:, 1] * er[:, 0] + Q[:, 2] * er[:, 1], -Q[:, 1] * er[:, 1] + Q[:, 2] * er[:, 0]
        fr, ft = F[:, 1] * er[:, 0] + F[:, 2] * er[:, 1], -F[:, 1] * er[:, 1] + F[:, 2] * er[:, 0]
        vals = np.empty((Q.shape[0], 8))
        vals[:, 0] = 1.0
        for k, (i, j) in enumerate(_SYM):
            vals[:, 1 + k] = QF[:, i, j]
        vals[:, 7] = qt * ft - qr * fr
        loc = self.evaluator.locate(np.ascontiguousarray(rc[:, : self.evaluator.dim], dtype=np.float64),
                                    cells_hint=self._cells)  # a planar (2-D) mesh sees (x, y)
        self._cells = loc.cells
        self.sums += self.evaluator.spread(vals, loc, basis_kind="P1", allow_outside=True)
        self.snapshots += 1
        self.times.append(float(t))

    def clear(self) -> None:
        """Forget every snapshot (the located-cell hints are kept: they only speed location)."""
        self.sums[:] = 0.0
        self.snapshots = 0
        self.times = []

    def state(self) -> dict:
        """The sums so far (numpy arrays and scalars), for a checkpoint."""
        out = {"sums": self.sums, "snapshots": self.snapshots, "times": np.asarray(self.times, dtype=float)}
        if self._cells is not None:
            out["cells"] = self._cells
        return out

    def restore(self, state: dict) -> None:
        """Continue from :meth:`state`: later snapshots add to the same sums."""
        self.sums = np.array(state["sums"], dtype=float)
        self.snapshots = int(state["snapshots"])
        self.times = [float(t) for t in np.atleast_1d(state["times"])]
        self._cells = np.array(state["cells"]) if "cells" in state else None

    def fields(self) -> dict:
        """Vertex fields: ``polymer_density`` (n/n_sim), ``tau_p`` (n_v, 6: xx yy zz xy xz yz),
        ``tau_p_trace``, ``tau_p_n1`` (τ_θθ − τ_rr), all normalised as the class doc."""
        if not self.snapshots:
            raise ValueError("MeshStructure.fields: no snapshot was added")
        P = self.problem.Pp
        red = (self.sums @ P) / (P.T @ self.mass)[None, :]
        full = (P @ red.T).T / self.snapshots
        full[:, self.solid[: full.shape[1]]] = np.nan
        tau = full[1:7] / (self.n_sim * self.De)
        return {"polymer_density": full[0] / self.n_sim, "tau_p": np.ascontiguousarray(tau.T),
                "tau_p_trace": tau[0] + tau[1] + tau[2], "tau_p_n1": full[7] / (self.n_sim * self.De)}
