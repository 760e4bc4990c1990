"""Point location, evaluation and spreading on skfem simplex meshes (particles <-> FE fields).

``PointEvaluator(mesh, period=None)`` wraps the numba kernels of :mod:`fem_flag.kernels.points`:

>>> ev = PointEvaluator(mesh, period=2 * np.pi * np.cos(0.27 * np.pi))
>>> loc = ev.locate(x)                         # Located(cells, bary); x wrapped in x if periodic
>>> u_at_x = ev.evaluate([ux, uy, uz], loc)   # (npoints, 3) from three scalar P2 DOF vectors
>>> load = ev.spread(F, loc)                  # (3, N): load[c, d] = sum_p phi_d(x_p) F[p, c]
>>> loc = ev.locate(x_new, cells_hint=loc)    # warm start from the previous step's cells

DOF numbering is skfem's ``Basis(mesh, ElementTetP2())`` (or P1, or the triangle elements for a
``MeshTri``): the local-to-global map is ``skfem.assembly.Dofs(mesh, element).element_dofs``, which
is what ``Basis.element_dofs`` is.  Fields are the *full* (unreduced) DOF vectors; a periodic
projection ``u_full = P u_reduced`` is the caller's business, and spreading onto the full DOFs
followed by ``P.T @ load`` is its transpose.

Memory
------
Per point: ``Located`` holds cells (8 B) + barycentrics (8 (dim+1) B) = 40 B in 3-D; ``evaluate``
returns 8 ncomp B; ``spread`` needs 64 B transient (3-D, 3 components; see
:func:`fem_flag.kernels.points.spread_gather`), nothing per thread and nothing proportional to
threads x DOFs.  Per cell (3-D): 96 B geometry (origin + inverse Jacobian), 32 B neighbours,
8 B x (buckets overlapped per cell) for the grid (~26 buckets, ~210 B per cell at the default
bucket_factor=1 on a quasi-uniform mesh; ~27 candidate cells per bucket), 80 B element DOFs per
element kind, and 16 B x nloc (160 B for P2) for the static DOF -> cell map used by ``spread``.

Tolerance
---------
A point is inside a cell when all barycentrics are >= -tol (default 1e-12; barycentrics are
dimensionless).  A point within tol of a shared facet may be reported in either cell (a warm start
can then differ from a cold start); values of the continuous P1/P2 fields agree to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import skfem
from skfem.assembly import Dofs

from fem_flag.kernels import points as K

__all__ = [
    "Located",
    "PointEvaluator",
    "wrap_periodic",
    "minimum_image",
    "reflect_lateral",
    "bounce_spheroid",
    "bounce_helix",
    "helix_boundary",
    "bounce_sheet",
]


@dataclass(frozen=True)
class Located:
    """Result of :meth:`PointEvaluator.locate`: ``cells`` (n,) int64 with -1 outside the mesh and
    ``bary`` (n, dim+1) float64 barycentrics in skfem's vertex order (NaN rows outside)."""

    cells: np.ndarray
    bary: np.ndarray

    def __len__(self) -> int:
        return self.cells.shape[0]

    @property
    def inside(self) -> np.ndarray:
        return self.cells >= 0


_ELEMENTS = {
    3: {"P1": (skfem.ElementTetP1, 1), "P2": (skfem.ElementTetP2, 2)},
    2: {"P1": (skfem.ElementTriP1, 1), "P2": (skfem.ElementTriP2, 2)},
}


class PointEvaluator:
    """Locate points in an affine ``MeshTet``/``MeshTri`` and evaluate / spread P1, P2 fields.

    Parameters
    ----------
    mesh : skfem.MeshTet (3-D) or skfem.MeshTri (2-D), affine (not MeshTet2).
    period : x-period of the box; the mesh x-extent must equal it (relative 1e-6).  Points are
        wrapped into [xmin, xmin + period) before location.
    tol : barycentric inside tolerance.
    max_walk : neighbour-walk steps of a warm start before falling back to the grid.
    bucket_factor : background-grid bucket edge in units of (mean cell volume)^(1/dim).
    """

    def __init__(self, mesh, period: float | None = None, *, tol: float = 1e-12,
                 max_walk: int = 8, bucket_factor: float = 1.0):
        if not isinstance(mesh, (skfem.MeshTet1, skfem.MeshTri1)) or type(mesh.elem()) not in (
                skfem.ElementTetP1, skfem.ElementTriP1):
            raise TypeError(f"PointEvaluator needs an affine MeshTet or MeshTri, got {type(mesh).__name__}")
        self.mesh = mesh
        self.dim = mesh.p.shape[0]
        self.tol = float(tol)
        self.max_walk = int(max_walk)
        p = np.ascontiguousarray(mesh.p.T, dtype=np.float64)
        t = np.ascontiguousarray(mesh.t.T, dtype=np.int64)
        self.ncells = t.shape[0]
        self.lo = p.min(axis=0)
        self.hi = p.max(axis=0)
        self.period = None if period is None else float(period)
        if self.period is not None:
            ext = self.hi[0] - self.lo[0]
            if not self.period > 0 or abs(ext - self.period) > 1e-6 * self.period:
                raise ValueError(f"period={period} does not match the mesh x-extent {ext}")

        # geometry: origin and inverse Jacobian per cell (skfem's affine map)
        self._origin = np.ascontiguousarray(p[t[:, 0]])
        A = np.stack([p[t[:, j]] - self._origin for j in range(1, self.dim + 1)], axis=2)
        self._ainv = np.ascontiguousarray(np.linalg.inv(A))
        vol = np.abs(np.linalg.det(A))
        if np.any(vol <= 0):
            raise ValueError("mesh has degenerate cells")

        # face neighbours: neighbors[c, j] = cell across the facet opposite local vertex j
        t2f = mesh.t2f.T  # (ncells, nfacets per cell)
        f2t = mesh.f2t
        facets = mesh.facets.T
        nbr = np.full((self.ncells, self.dim + 1), -1, dtype=np.int64)
        cidx = np.arange(self.ncells)
        for k in range(t2f.shape[1]):
            f = t2f[:, k]
            fv = facets[f]  # (ncells, dim)
            # local vertex not on this facet
            on = (t[:, :, None] == fv[:, None, :]).any(axis=2)  # (ncells, dim+1)
            j = np.argmin(on, axis=1)
            other = np.where(f2t[0, f] == cidx, f2t[1, f], f2t[0, f])
            nbr[cidx, j] = other
        self._neighbors = nbr

        # background grid
        cell_lo = p[t].min(axis=1)
        cell_hi = p[t].max(axis=1)
        ext = self.hi - self.lo
        h = bucket_factor * (vol.mean() / (2.0 if self.dim == 2 else 6.0)) ** (1.0 / self.dim)
        nb = np.maximum(1, np.floor(ext / h)).astype(np.int64)
        while np.prod(nb) > 8 * self.ncells:  # cap the grid for very anisotropic boxes
            nb = np.maximum(1, nb // 2)
        pad = 1e-9 * ext.max()
        self._glo = self.lo - pad
        self._ghi = self.hi + pad
        self._inv_h = nb / (self._ghi - self._glo)
        self._nb = nb
        self._goff, self._gitems = K.build_grid(cell_lo - pad, cell_hi + pad, self._glo,
                                                self._inv_h, nb)
        self._dofs: dict[str, tuple] = {}

    # ---------------------------------------------------------------------------------------
    def _kind(self, basis_kind: str):
        if basis_kind not in ("P1", "P2"):
            raise ValueError(f"basis_kind must be 'P1' or 'P2', got {basis_kind!r}")
        if basis_kind not in self._dofs:
            elem, degree = _ELEMENTS[self.dim][basis_kind]
            dofs = Dofs(self.mesh, elem())
            edofs = np.ascontiguousarray(dofs.element_dofs.T, dtype=np.int64)
            self._dofs[basis_kind] = (edofs, int(dofs.N), degree)
        return self._dofs[basis_kind]

    def n_dofs(self, basis_kind: str = "P2") -> int:
        return self._kind(basis_kind)[1]

    def element_dofs(self, basis_kind: str = "P2") -> np.ndarray:
        """(n_local, ncells) local-to-global map, equal to skfem's ``Basis.element_dofs``."""
        return self._kind(basis_kind)[0].T.copy()

    def _dof_to_cells(self, basis_kind):
        key = "d2c_" + basis_kind
        if key not in self._dofs:
            edofs, N, _ = self._kind(basis_kind)
            self._dofs[key] = K.dof_to_cells(edofs, N)
        return self._dofs[key]

    def _points(self, points) -> np.ndarray:
        x = np.ascontiguousarray(points, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise ValueError(f"points must have shape (n, {self.dim}), got {x.shape}")
        return x

    # ---------------------------------------------------------------------------------------
    def wrap(self, points) -> np.ndarray:
        """Copy of points with x wrapped into [xmin, xmin + period) (a copy if not periodic)."""
        x = self._points(points)
        if self.period is None:
            return x.copy()
        out = np.empty_like(x)
        K.wrap_x(x, self.lo[0], self.period, out)
        return out

    def locate(self, points, cells_hint=None) -> Located:
        """Cells (-1 outside) and barycentrics of points; ``cells_hint`` (array or Located) is a
        warm start, e.g. the previous step's cells.  Wraps x first if the box is periodic."""
        x = self.wrap(points) if self.period is not None else self._points(points)
        n = x.shape[0]
        if cells_hint is None:
            hint = np.full(n, -1, dtype=np.int64)
        else:
            hint = cells_hint.cells if isinstance(cells_hint, Located) else cells_hint
            hint = np.ascontiguousarray(hint, dtype=np.int64)
            if hint.shape != (n,):
                raise ValueError(f"cells_hint must have shape ({n},), got {hint.shape}")
            if np.any(hint >= self.ncells):
                raise ValueError("cells_hint refers to cells that do not exist")
        cells = np.empty(n, dtype=np.int64)
        bary = np.empty((n, self.dim + 1), dtype=np.float64)
        K.locate(x, hint, self._ainv, self._origin, self._neighbors, self._glo, self._ghi,
                 self._inv_h, self._nb, self._goff, self._gitems, self.tol, self.max_walk,
                 cells, bary)
        return Located(cells, bary)

    # ---------------------------------------------------------------------------------------
    @staticmethod
    def _field(field_dofs, N):
        """Return (u (N, ncomp) contiguous, vector?) from an (N,), (ncomp, N) array or a list."""
        u = np.asarray(field_dofs, dtype=np.float64)
        if u.ndim == 1:
            u = u[None, :]
            vector = False
        elif u.ndim == 2:
            vector = True
        else:
            raise ValueError(f"field must be (N,) or (ncomp, N), got shape {u.shape}")
        if u.shape[1] != N:
            raise ValueError(f"field has {u.shape[1]} DOFs per component, basis has {N}")
        return np.ascontiguousarray(u.T), vector

    def evaluate(self, field_dofs, located: Located, basis_kind: str = "P2") -> np.ndarray:
        """Field values at located points: (n,) for an (N,) field, (n, ncomp) for an (ncomp, N)
        array or a list of component vectors.  NaN for points outside the mesh."""
        edofs, N, degree = self._kind(basis_kind)
        u, vector = self._field(field_dofs, N)
        out = np.empty((len(located), u.shape[1]))
        K.evaluate(located.cells, located.bary, edofs, u, degree, out)
        return out if vector else out[:, 0]

    def evaluate_gradient(self, field_dofs, located: Located, basis_kind: str = "P2") -> np.ndarray:
        """Gradients at located points: (n, dim) for a scalar field, (n, ncomp, dim) with
        out[i, k, a] = d u_k / d x_a for a vector field.  NaN outside."""
        edofs, N, degree = self._kind(basis_kind)
        u, vector = self._field(field_dofs, N)
        out = np.empty((len(located), u.shape[1], self.dim))
        K.evaluate_gradient(located.cells, located.bary, edofs, self._ainv, u, degree, out)
        return out if vector else out[:, 0, :]

    def spread(self, forces, located: Located, n_dofs: int | None = None,
               basis_kind: str = "P2", *, allow_outside: bool = False) -> np.ndarray:
        """Transpose of :meth:`evaluate`: load[k, d] = sum_p phi_d(x_p) forces[p, k].

        forces (n, ncomp) -> (ncomp, N); forces (n,) -> (N,).  Points outside the mesh raise
        ValueError unless allow_outside=True (then they contribute nothing).  Bit-identical for
        any numba thread count (deterministic gather, see kernels.points.spread_gather).
        """
        edofs, N, degree = self._kind(basis_kind)
        if n_dofs is not None and n_dofs != N:
            raise ValueError(f"n_dofs={n_dofs} but the {basis_kind} basis has {N} DOFs")
        f = np.asarray(forces, dtype=np.float64)
        vector = f.ndim == 2
        f = np.ascontiguousarray(f if vector else f[:, None])
        if f.shape[0] != len(located):
            raise ValueError(f"{f.shape[0]} forces for {len(located)} located points")
        if not allow_outside and np.any(located.cells < 0):
            raise ValueError(f"{np.count_nonzero(located.cells < 0)} points are outside the mesh")
        d_off, d_cell, d_loc = self._dof_to_cells(basis_kind)
        out = np.empty((f.shape[1], N))
        K.spread_gather(located.cells, located.bary, f, d_off, d_cell, d_loc, degree,
                        self.ncells, out)
        return out if vector else out[0]

    def spread_spring_loads(self, Q: np.ndarray, c: float, b: float, located: Located) -> np.ndarray:
        """P2 load (3, N) of dumbbell springs: +c F(Q_i) at point i and −c F(Q_i) at point m + i of
        ``located`` (2m points), F = Q/(1 − |Q|²/b) (b = inf: Hookean).  Equals :meth:`spread` of
        those forces bit for bit, without forming them (:func:`fem_flag.kernels.coupled.spread_spring_loads`)."""
        from fem_flag.kernels.coupled import spread_spring_loads

        Q = np.ascontiguousarray(Q, dtype=np.float64)
        if len(located) != 2 * Q.shape[0]:
            raise ValueError(f"{len(located)} located points for {Q.shape[0]} dumbbells")
        if np.any(located.cells < 0):
            raise ValueError(f"{np.count_nonzero(located.cells < 0)} points are outside the mesh")
        _, N, _ = self._kind("P2")
        d_off, d_cell, d_loc = self._dof_to_cells("P2")
        out = np.empty((3, N))
        spread_spring_loads(located.cells, located.bary, Q, float(c), float(b), d_off, d_cell, d_loc,
                            self.ncells, out)
        return out

    def interpolation_matrix(self, located: Located, basis_kind: str = "P2") -> sp.csr_matrix:
        """Sparse (n, N) matrix P with (P u)_i = u(x_i); rows of outside points are empty."""
        edofs, N, degree = self._kind(basis_kind)
        n = len(located)
        nloc = edofs.shape[1]
        cols = np.empty((n, nloc), dtype=np.int64)
        vals = np.empty((n, nloc))
        K.shape_weights(located.cells, located.bary, edofs, degree, cols, vals)
        inside = located.cells >= 0
        indptr = np.concatenate([[0], np.cumsum(np.where(inside, nloc, 0))])
        return sp.csr_matrix((vals[inside].ravel(), cols[inside].ravel(), indptr), shape=(n, N))


# ------------------------------------------------------------------------------------------------
# Particle geometry helpers (return new arrays; the kernels also accept out=input for in-place use)
# ------------------------------------------------------------------------------------------------
def _as_points(points, dim=None):
    x = np.ascontiguousarray(points, dtype=np.float64)
    if x.ndim != 2 or (dim is not None and x.shape[1] != dim):
        raise ValueError(f"points must have shape (n, {dim or 'dim'}), got {x.shape}")
    return x


def wrap_periodic(points, xmin: float, period: float) -> np.ndarray:
    """x wrapped into [xmin, xmin + period)."""
    x = _as_points(points)
    out = np.empty_like(x)
    K.wrap_x(x, float(xmin), float(period), out)
    return out


def minimum_image(q, period: float) -> np.ndarray:
    """Connector q = r2 - r1 with its x component wrapped into [-period/2, period/2)."""
    x = _as_points(q)
    out = np.empty_like(x)
    K.minimum_image_x(x, float(period), out)
    return out


def reflect_lateral(points, lo, hi, axes=(1, 2)) -> np.ndarray:
    """Mirror coordinates axes[m] back into [lo[m], hi[m]] (x > hi -> 2 hi - x, x < lo -> 2 lo - x)."""
    x = _as_points(points)
    axes = np.asarray(axes, dtype=np.int64)
    lo = np.broadcast_to(np.asarray(lo, dtype=np.float64), axes.shape).copy()
    hi = np.broadcast_to(np.asarray(hi, dtype=np.float64), axes.shape).copy()
    if np.any(hi <= lo):
        raise ValueError("reflect_lateral needs hi > lo")
    out = np.empty_like(x)
    K.reflect_box(x, axes, lo, hi, out)
    return out


def bounce_spheroid(points, a: float, b: float):
    """Bounce-back from the spheroid x^2/b^2 + (y^2 + z^2)/a^2 < 1: inside points move by 2 d n
    (d exact penetration depth, n outward normal at the closest surface point).
    Returns (new points, hit mask)."""
    x = _as_points(points, 3)
    out = np.empty_like(x)
    hit = np.empty(x.shape[0], dtype=np.bool_)
    K.bounce_spheroid(x, float(a), float(b), out, hit)
    return out, hit


def bounce_helix(points, r_f: float, alpha: float | None = None, R: float | None = None,
                 phi: float = 0.27 * np.pi):
    """Bounce-back from the helical tube of radius r_f around (alpha s, R cos s, R sin s), by
    default alpha = cos(phi), R = sin(phi).  Points at distance dist < r_f from the centreline
    move by 2 (r_f - dist) along the outward normal.  Returns (new points, hit mask)."""
    alpha = np.cos(phi) if alpha is None else float(alpha)
    R = np.sin(phi) if R is None else float(R)
    if not (0 < r_f < R and alpha > 0):
        raise ValueError(f"bounce_helix needs 0 < r_f < R and alpha > 0 (r_f={r_f}, R={R}, alpha={alpha})")
    x = _as_points(points, 3)
    out = np.empty_like(x)
    hit = np.empty(x.shape[0], dtype=np.bool_)
    K.bounce_helix(x, alpha, R, float(r_f), out, hit)
    return out, hit


def helix_boundary(points, r_f: float, alpha: float, R: float, lo, hi, out=None) -> np.ndarray:
    """Bounce-back from the helical tube (:func:`bounce_helix`), then the mirror at the lateral faces
    lo ≤ (y, z) ≤ hi (:func:`reflect_lateral`), in one numba pass; only points that can lie within
    r_f of the centreline go through the closest-point search (|ρ − R| < r_f and
    |θ − x/α| < r_f/α + φ_max mod 2π, with sin(φ_max/2) = r_f/(2 sqrt((R − r_f) R)): an exact
    superset, so the result equals bouncing every point).  ``out`` may be ``points`` (in place)."""
    if not (0 < r_f < R and alpha > 0):
        raise ValueError(f"helix_boundary needs 0 < r_f < R and alpha > 0 (r_f={r_f}, R={R}, alpha={alpha})")
    x = _as_points(points, 3)
    out = np.empty_like(x) if out is None else out
    phi_max = 2 * np.arcsin(min(1.0, r_f / (2 * np.sqrt(max(R - r_f, 1e-300) * R))))
    width = r_f / alpha + phi_max + 1e-9
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    if lo.shape != (2,) or hi.shape != (2,) or np.any(hi <= lo):
        raise ValueError("helix_boundary needs lo, hi of (y, z) with hi > lo")
    K.helix_boundary(x, float(alpha), float(R), float(r_f), float(width), lo, hi, out)
    return out


def bounce_sheet(points, amplitude: float, thickness: float):
    """Bounce-back from the swimming sheet |y − b sin x| < d/2 (b = ``amplitude``, d = ``thickness``,
    units 1/k): a point inside is mirrored in the tangent at the closest point of the nearer
    surface y = b sin x ± d/2, i.e. moved by 2 δ n (δ its depth, n the outward normal there).
    Acts on columns 0 (x) and 1 (y); further columns (a dumbbell's z) are copied.
    Returns (new points, hit mask)."""
    if not (thickness > 0 and amplitude >= 0 and amplitude * thickness < 1.0):
        raise ValueError(f"bounce_sheet needs thickness > 0, amplitude >= 0 and amplitude*thickness < 1 "
                         f"(amplitude={amplitude}, thickness={thickness})")
    x = _as_points(points)
    if x.shape[1] < 2:
        raise ValueError(f"bounce_sheet needs points with at least (x, y), got shape {x.shape}")
    out = np.empty_like(x)
    hit = np.empty(x.shape[0], dtype=np.bool_)
    K.bounce_sheet(x, float(amplitude), 0.5 * float(thickness), out, hit)
    return out, hit
