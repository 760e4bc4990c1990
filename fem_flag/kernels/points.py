"""Numba kernels for particles on a simplicial FE mesh.

(Over 600 lines because every particle kernel, 2-D and 3-D, lives here: they share the
barycentric and bucket helpers that numba inlines, and the numerical core keeps its numba code in
``fem_flag/kernels`` alone.)

Point location (uniform background grid of cell buckets + barycentric test, warm start by a
neighbour walk), P1/P2 evaluation of scalar/vector nodal fields and of their gradients at points,
spreading (the exact transpose of evaluation), periodic wrap, minimum-image connector, mirror
reflection at lateral box faces, and the paper's "2 d n" bounce-back from a spheroid, from a
helical tube and from the 2-D swimming sheet.

Conventions
-----------
* Everything is float64 (coordinates, barycentrics, fields) and int64 (cells, DOFs).
* A simplex ``c`` with vertices ``v0..vd`` (skfem ``mesh.t[:, c]`` order) is stored by its origin
  ``origin[c] = x(v0)`` and the inverse ``ainv[c]`` of ``A = [x(v1)-x(v0), ..., x(vd)-x(v0)]``:
  the reference coordinates are ``X = ainv[c] @ (x - origin[c])`` and the barycentrics are
  ``lam = (1 - sum(X), X[0], ..., X[d-1])``.  skfem's affine mapping uses the same ``A``, so ``X`` is
  exactly the reference point skfem's ``ElementTetP2.lbasis`` is evaluated at.
* P2 local DOFs (skfem ElementTetP2 / ElementTriP2 order): vertices 0..d, then edge midpoints in the
  order (0,1), (1,2), (0,2), (0,3), (1,3), (2,3) (the first three for triangles).  In barycentric
  form phi_vertex_i = lam_i (2 lam_i - 1) and phi_edge(a,b) = 4 lam_a lam_b.
* ``neighbors[c, j]`` is the cell across the facet opposite local vertex ``j`` (-1 on the boundary).
* No kernel mutates its inputs unless the argument is called ``out`` (``out`` may alias the input
  for in-place use inside a time loop).
* Determinism: every output entry is computed by one thread in a fixed order, so results are
  bit-identical for any numba thread count.  Spreading gathers per DOF from a cell-sorted point list
  (see :func:`spread_gather`) instead of scattering into per-thread buffers.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

# Edge tables of the reference simplex in skfem's P2 order.
_EDGE_A = np.array([0, 1, 0, 0, 1, 2], dtype=np.int64)
_EDGE_B = np.array([1, 2, 2, 3, 3, 3], dtype=np.int64)


# --------------------------------------------------------------------------------------------
# Background grid
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def _bucket_range(lo_c, hi_c, glo, inv_h, nb, k):
    """Bucket index range [i0, i1] along axis k overlapped by the interval [lo_c, hi_c]."""
    i0 = int(np.floor((lo_c - glo[k]) * inv_h[k]))
    i1 = int(np.floor((hi_c - glo[k]) * inv_h[k]))
    if i0 < 0:
        i0 = 0
    if i1 > nb[k] - 1:
        i1 = nb[k] - 1
    return i0, i1


@njit(cache=True)
def _grid_pass(cell_lo, cell_hi, glo, inv_h, nb, counts, items, fill, write):
    """One pass over the cells: count bucket overlaps (write=False) or fill the CSR items."""
    ncells, dim = cell_lo.shape
    nz = nb[2] if dim == 3 else 1
    for c in range(ncells):
        x0, x1 = _bucket_range(cell_lo[c, 0], cell_hi[c, 0], glo, inv_h, nb, 0)
        y0, y1 = _bucket_range(cell_lo[c, 1], cell_hi[c, 1], glo, inv_h, nb, 1)
        if dim == 3:
            z0, z1 = _bucket_range(cell_lo[c, 2], cell_hi[c, 2], glo, inv_h, nb, 2)
        else:
            z0, z1 = 0, 0
        for ix in range(x0, x1 + 1):
            for iy in range(y0, y1 + 1):
                for iz in range(z0, z1 + 1):
                    b = (ix * nb[1] + iy) * nz + iz
                    if write:
                        items[fill[b]] = c
                        fill[b] += 1
                    else:
                        counts[b] += 1


@njit(cache=True)
def build_grid(cell_lo, cell_hi, glo, inv_h, nb):
    """CSR map bucket -> cells whose (padded) bounding box overlaps the bucket.

    cell_lo, cell_hi : (ncells, dim) bounding boxes; glo (dim,), inv_h (dim,), nb (dim,) int64.
    Returns (offsets (nbuckets+1,), items) with cells in ascending order within each bucket.
    Serial two-pass build (count, fill): deterministic, O(sum of overlaps) memory.
    """
    dim = cell_lo.shape[1]
    nbuck = 1
    for k in range(dim):
        nbuck *= nb[k]
    counts = np.zeros(nbuck, dtype=np.int64)
    dummy = np.zeros(1, dtype=np.int64)
    _grid_pass(cell_lo, cell_hi, glo, inv_h, nb, counts, dummy, dummy, False)
    offsets = np.zeros(nbuck + 1, dtype=np.int64)
    for b in range(nbuck):
        offsets[b + 1] = offsets[b] + counts[b]
    items = np.empty(offsets[nbuck], dtype=np.int64)
    fill = offsets[:-1].copy()
    _grid_pass(cell_lo, cell_hi, glo, inv_h, nb, counts, items, fill, True)
    return offsets, items


@njit(cache=True, inline="always")
def _bucket_of(points, i, glo, ghi, inv_h, nb):
    """Linear bucket index of point i, or -1 if it is outside the (padded) grid box."""
    dim = points.shape[1]
    b = 0
    for k in range(dim):
        x = points[i, k]
        if not (x >= glo[k] and x <= ghi[k]):  # also rejects NaN
            return -1
        ik = int((x - glo[k]) * inv_h[k])
        if ik > nb[k] - 1:
            ik = nb[k] - 1
        b = b * nb[k] + ik
    return b


# --------------------------------------------------------------------------------------------
# Barycentrics and location
# --------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _bary(points, i, c, ainv, origin, lam):
    """Write the barycentrics of point i in cell c into lam; return (min lam, argmin)."""
    if points.shape[1] == 3:
        dx = points[i, 0] - origin[c, 0]
        dy = points[i, 1] - origin[c, 1]
        dz = points[i, 2] - origin[c, 2]
        l1 = ainv[c, 0, 0] * dx + ainv[c, 0, 1] * dy + ainv[c, 0, 2] * dz
        l2 = ainv[c, 1, 0] * dx + ainv[c, 1, 1] * dy + ainv[c, 1, 2] * dz
        l3 = ainv[c, 2, 0] * dx + ainv[c, 2, 1] * dy + ainv[c, 2, 2] * dz
        l0 = 1.0 - l1 - l2 - l3
        lam[0] = l0
        lam[1] = l1
        lam[2] = l2
        lam[3] = l3
        m = l0
        j = 0
        if l1 < m:
            m = l1
            j = 1
        if l2 < m:
            m = l2
            j = 2
        if l3 < m:
            m = l3
            j = 3
        return m, j
    else:
        dx = points[i, 0] - origin[c, 0]
        dy = points[i, 1] - origin[c, 1]
        l1 = ainv[c, 0, 0] * dx + ainv[c, 0, 1] * dy
        l2 = ainv[c, 1, 0] * dx + ainv[c, 1, 1] * dy
        l0 = 1.0 - l1 - l2
        lam[0] = l0
        lam[1] = l1
        lam[2] = l2
        m = l0
        j = 0
        if l1 < m:
            m = l1
            j = 1
        if l2 < m:
            m = l2
            j = 2
        return m, j


@njit(cache=True, parallel=True)
def locate(points, hint, ainv, origin, neighbors, glo, ghi, inv_h, nb, offsets, items, tol,
           max_walk, cells_out, bary_out):
    """Locate points; write cells_out (int64, -1 outside) and bary_out ((n, dim+1), NaN outside).

    Warm start: if hint[i] >= 0, test that cell and walk up to max_walk steps to the neighbour
    across the facet opposite the most negative barycentric.  Accept a cell if min(lam) >= -tol.
    Otherwise (no hint, walk left the mesh or ran out of steps) test the candidates of the point's
    grid bucket in ascending cell order: the first with min(lam) >= 0 wins, else the candidate with
    the largest min(lam) if that is >= -tol, else the point is outside (-1).
    """
    n = points.shape[0]
    for i in prange(n):
        lam = bary_out[i]
        found = -1
        c = hint[i]
        if c >= 0:
            for _ in range(max_walk + 1):
                m, j = _bary(points, i, c, ainv, origin, lam)
                if m >= -tol:
                    found = c
                    break
                c2 = neighbors[c, j]
                if c2 < 0:
                    break
                c = c2
        if found < 0:
            b = _bucket_of(points, i, glo, ghi, inv_h, nb)
            if b >= 0:
                best = -np.inf
                bestc = -1
                exact = False
                for k in range(offsets[b], offsets[b + 1]):
                    cc = items[k]
                    m, j = _bary(points, i, cc, ainv, origin, lam)
                    if m >= 0.0:
                        bestc = cc
                        exact = True
                        break
                    if m > best:
                        best = m
                        bestc = cc
                if exact:
                    found = bestc
                elif bestc >= 0 and best >= -tol:
                    found = bestc
                    _bary(points, i, bestc, ainv, origin, lam)
        cells_out[i] = found
        if found < 0:
            for k in range(lam.shape[0]):
                lam[k] = np.nan


# --------------------------------------------------------------------------------------------
# Shape functions (barycentric form, skfem local order)
# --------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _phi(j, bary, i, nv, degree):
    """Value of local basis function j at the point with barycentrics bary[i] (nv vertices)."""
    if j < nv:
        lj = bary[i, j]
        if degree == 2:
            return lj * (2.0 * lj - 1.0)
        return lj
    e = j - nv
    return 4.0 * bary[i, _EDGE_A[e]] * bary[i, _EDGE_B[e]]


@njit(cache=True, inline="always")
def _glam(ainv, c, v, ax):
    """Component ax of the gradient of barycentric v in cell c."""
    if v > 0:
        return ainv[c, v - 1, ax]
    s = 0.0
    for r in range(ainv.shape[1]):
        s -= ainv[c, r, ax]
    return s


@njit(cache=True, inline="always")
def _dphi(j, bary, i, nv, degree, ainv, c, ax):
    """Component ax of the physical gradient of local basis function j."""
    if j < nv:
        if degree == 2:
            return (4.0 * bary[i, j] - 1.0) * _glam(ainv, c, j, ax)
        return _glam(ainv, c, j, ax)
    e = j - nv
    a = _EDGE_A[e]
    b = _EDGE_B[e]
    return 4.0 * (bary[i, a] * _glam(ainv, c, b, ax) + bary[i, b] * _glam(ainv, c, a, ax))


# --------------------------------------------------------------------------------------------
# Evaluation, gradients, interpolation matrix
# --------------------------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def evaluate(cells, bary, edofs, u, degree, out):
    """out[i, k] = sum_j phi_j(x_i) u[edofs[c_i, j], k]; NaN for points with c_i < 0.

    edofs (ncells, nloc) int64; u (N, ncomp) float64 (components interleaved for locality).
    """
    n = cells.shape[0]
    nv = bary.shape[1]
    nloc = edofs.shape[1]
    ncomp = u.shape[1]
    for i in prange(n):
        c = cells[i]
        if c < 0:
            for k in range(ncomp):
                out[i, k] = np.nan
            continue
        for k in range(ncomp):
            out[i, k] = 0.0
        for j in range(nloc):
            p = _phi(j, bary, i, nv, degree)
            d = edofs[c, j]
            for k in range(ncomp):
                out[i, k] += p * u[d, k]


@njit(cache=True, parallel=True)
def evaluate_gradient(cells, bary, edofs, ainv, u, degree, out):
    """out[i, k, a] = d/dx_a of component k at point i; NaN outside.  out (n, ncomp, dim)."""
    n = cells.shape[0]
    nv = bary.shape[1]
    nloc = edofs.shape[1]
    ncomp = u.shape[1]
    dim = ainv.shape[1]
    for i in prange(n):
        c = cells[i]
        if c < 0:
            for k in range(ncomp):
                for a in range(dim):
                    out[i, k, a] = np.nan
            continue
        for k in range(ncomp):
            for a in range(dim):
                out[i, k, a] = 0.0
        for j in range(nloc):
            d = edofs[c, j]
            for a in range(dim):
                g = _dphi(j, bary, i, nv, degree, ainv, c, a)
                for k in range(ncomp):
                    out[i, k, a] += g * u[d, k]


@njit(cache=True, parallel=True)
def shape_weights(cells, bary, edofs, degree, cols, vals):
    """Rows of the interpolation matrix: cols/vals (n, nloc); zero weights (col 0) outside."""
    n = cells.shape[0]
    nv = bary.shape[1]
    nloc = edofs.shape[1]
    for i in prange(n):
        c = cells[i]
        for j in range(nloc):
            if c < 0:
                cols[i, j] = 0
                vals[i, j] = 0.0
            else:
                cols[i, j] = edofs[c, j]
                vals[i, j] = _phi(j, bary, i, nv, degree)


# --------------------------------------------------------------------------------------------
# Spreading: exact transpose of `evaluate`, deterministic gather
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def dof_to_cells(edofs, ndofs):
    """CSR map DOF -> (cell, local index), cells ascending.  Static per mesh and element."""
    ncells, nloc = edofs.shape
    off = np.zeros(ndofs + 1, dtype=np.int64)
    for c in range(ncells):
        for j in range(nloc):
            off[edofs[c, j] + 1] += 1
    for d in range(ndofs):
        off[d + 1] += off[d]
    cur = off[:-1].copy()
    cell = np.empty(off[ndofs], dtype=np.int64)
    loc = np.empty(off[ndofs], dtype=np.int64)
    for c in range(ncells):
        for j in range(nloc):
            d = edofs[c, j]
            cell[cur[d]] = c
            loc[cur[d]] = j
            cur[d] += 1
    return off, cell, loc


@njit(cache=True)
def sort_by_cell(cells, ncells):
    """Stable counting sort of point indices by cell (points with cell < 0 dropped).

    Returns (cell_off (ncells+1,), perm): the points of cell c are perm[cell_off[c]:cell_off[c+1]]
    in ascending index order.  Serial, O(n + ncells), 8 bytes per point.
    """
    n = cells.shape[0]
    off = np.zeros(ncells + 1, dtype=np.int64)
    for i in range(n):
        c = cells[i]
        if c >= 0:
            off[c + 1] += 1
    for c in range(ncells):
        off[c + 1] += off[c]
    cur = off[:-1].copy()
    perm = np.empty(off[ncells], dtype=np.int64)
    for i in range(n):
        c = cells[i]
        if c >= 0:
            perm[cur[c]] = i
            cur[c] += 1
    return off, perm


@njit(cache=True, parallel=True)
def _gather_rows(perm, a, out):
    for k in prange(perm.shape[0]):
        for m in range(a.shape[1]):
            out[k, m] = a[perm[k], m]


@njit(cache=True, parallel=True)
def _spread_sorted(cell_off, bary_s, f_s, d_off, d_cell, d_loc, degree, out):
    ndofs = out.shape[1]
    ncomp = out.shape[0]
    nv = bary_s.shape[1]
    for d in prange(ndofs):
        for k in range(ncomp):
            out[k, d] = 0.0
        for q in range(d_off[d], d_off[d + 1]):
            c = d_cell[q]
            j = d_loc[q]
            for p in range(cell_off[c], cell_off[c + 1]):
                w = _phi(j, bary_s, p, nv, degree)
                for k in range(ncomp):
                    out[k, d] += w * f_s[p, k]


def spread_gather(cells, bary, forces, d_off, d_cell, d_loc, degree, ncells, out):
    """out[k, d] = sum_i phi_d(x_i) forces[i, k]  (out (ncomp, N)); points with cell < 0 skipped.

    Determinism without per-thread buffers: points are counting-sorted by cell (stable), then each
    DOF is owned by one thread which sums over its cells (ascending) and, within a cell, over its
    points (ascending index).  The summation order is a function of the input only, never of the
    thread count.  Transient memory: perm (8 B) + sorted barycentrics (8 (dim+1) B) + sorted forces
    (8 ncomp B) per point, i.e. 64 B per point in 3-D with 3 components; nothing per thread.
    """
    cell_off, perm = sort_by_cell(cells, ncells)
    bary_s = np.empty((perm.shape[0], bary.shape[1]))
    f_s = np.empty((perm.shape[0], forces.shape[1]))
    _gather_rows(perm, bary, bary_s)
    _gather_rows(perm, forces, f_s)
    _spread_sorted(cell_off, bary_s, f_s, d_off, d_cell, d_loc, degree, out)


# --------------------------------------------------------------------------------------------
# Periodic wrap, minimum image, reflection
# --------------------------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def wrap_x(points, xmin, period, out):
    """out = points with x wrapped into [xmin, xmin + period); other coordinates copied."""
    n, dim = points.shape
    for i in prange(n):
        r = points[i, 0] - xmin
        r = r - period * np.floor(r / period)
        if r >= period:  # r/period rounded up to an integer
            r -= period
        if r < 0.0:
            r = 0.0
        out[i, 0] = xmin + r
        for k in range(1, dim):
            out[i, k] = points[i, k]


@njit(cache=True, parallel=True)
def minimum_image_x(q, period, out):
    """out = q with its x component wrapped into [-period/2, period/2) (minimum-image connector)."""
    n, dim = q.shape
    half = 0.5 * period
    for i in prange(n):
        x = q[i, 0]
        x = x - period * np.floor(x / period + 0.5)
        if x >= half:
            x -= period
        elif x < -half:
            x += period
        out[i, 0] = x
        for k in range(1, dim):
            out[i, k] = q[i, k]


@njit(cache=True, inline="always")
def _reflect_coord(x, lo, hi):
    """x mirrored back into [lo, hi] (see :func:`reflect_box`)."""
    width = hi - lo
    if x > hi + 2.0 * width or x < lo - 2.0 * width:
        # far outside: fold with period 2*width first (triangle wave), then mirror
        r = (x - lo) - 2.0 * width * np.floor((x - lo) / (2.0 * width))
        x = lo + r
    for _ in range(8):
        if x > hi:
            x = 2.0 * hi - x
        elif x < lo:
            x = 2.0 * lo - x
        else:
            break
    return x


@njit(cache=True, parallel=True)
def reflect_box(points, axes, lo, hi, out):
    """Mirror points back into lo[m] <= x[axes[m]] <= hi[m]:  x > hi -> 2 hi - x, x < lo -> 2 lo - x.

    Repeated mirrors handle steps longer than the box width (the fold is exact for one crossing).
    """
    n, dim = points.shape
    for i in prange(n):
        for k in range(dim):
            out[i, k] = points[i, k]
        for m in range(axes.shape[0]):
            a = axes[m]
            out[i, a] = _reflect_coord(out[i, a], lo[m], hi[m])


# --------------------------------------------------------------------------------------------
# Bounce-back from bodies: x -> x + 2 d n  (d penetration depth, n outward normal at the
# closest surface point) = mirror of x in the tangent plane at the closest point.
# --------------------------------------------------------------------------------------------
@njit(cache=True)
def _closest_ellipse_interior(y0, y1, e0, e1):
    """Closest point (x0, x1) on the ellipse (x0/e0)^2 + (x1/e1)^2 = 1 to the interior point
    (y0, y1) with y0, y1 >= 0 and e0 >= e1 (Eberly, "Distance from a point to an ellipse").

    Root of G(t) = (e0 y0/(t+e0^2))^2 + (e1 y1/(t+e1^2))^2 - 1 in [-e1^2 + e1 y1, 0] by Newton
    safeguarded with bisection (G is decreasing and convex there); x_i = e_i^2 y_i / (t + e_i^2).
    """
    e02 = e0 * e0
    e12 = e1 * e1
    if y1 > 0.0:
        if y0 > 0.0:
            lo = -e12 + e1 * y1  # G(lo) >= 0
            hi = 0.0  # G(0) <= 0 for interior points
            t = 0.5 * (lo + hi)
            for _ in range(100):
                a0 = e0 * y0 / (t + e02)
                a1 = e1 * y1 / (t + e12)
                g = a0 * a0 + a1 * a1 - 1.0
                if g > 0.0:
                    lo = t
                else:
                    hi = t
                dg = -2.0 * (a0 * a0 / (t + e02) + a1 * a1 / (t + e12))
                tn = t - g / dg if dg < 0.0 else 0.5 * (lo + hi)
                if not (tn > lo and tn < hi):
                    tn = 0.5 * (lo + hi)
                if abs(tn - t) <= 1e-16 * (abs(t) + e12) or hi - lo <= 1e-16 * e12:
                    t = tn
                    break
                t = tn
            return e02 * y0 / (t + e02), e12 * y1 / (t + e12)
        return 0.0, e1
    # y1 == 0: on the major axis
    if y0 < (e02 - e12) / e0:
        x0 = e02 * y0 / (e02 - e12)
        r = 1.0 - (x0 / e0) ** 2
        return x0, e1 * np.sqrt(r if r > 0.0 else 0.0)
    return e0, 0.0


@njit(cache=True, parallel=True)
def bounce_spheroid(points, a, b, out, hit):
    """Spheroid x^2/b^2 + (y^2+z^2)/a^2 < 1 centred at the origin (b along x, a in y and z).

    Points inside are moved to c + d n, c the exact closest surface point, d = |x - c|, n the
    outward normal at c (i.e. x + 2 d n).  hit[i] is set for points that were inside.
    """
    n = points.shape[0]
    for i in prange(n):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        rho = np.sqrt(y * y + z * z)
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = z
        hit[i] = False
        if (x / b) ** 2 + (rho / a) ** 2 >= 1.0:
            continue
        hit[i] = True
        ax = abs(x)
        if b >= a:
            cx, cr = _closest_ellipse_interior(ax, rho, b, a)
        else:
            cr, cx = _closest_ellipse_interior(rho, ax, a, b)
        # outward normal in the (|x|, rho) half plane
        nx = cx / (b * b)
        nr = cr / (a * a)
        nn = np.sqrt(nx * nx + nr * nr)
        nx /= nn
        nr /= nn
        d = np.sqrt((cx - ax) ** 2 + (cr - rho) ** 2)
        px = cx + d * nx
        pr = cr + d * nr
        sx = 1.0 if x >= 0.0 else -1.0
        if rho > 0.0:
            cy = y / rho
            cz = z / rho
        else:  # on the axis: azimuth arbitrary, choose +y (deterministic)
            cy = 1.0
            cz = 0.0
        out[i, 0] = sx * px
        out[i, 1] = pr * cy
        out[i, 2] = pr * cz


@njit(cache=True, inline="always")
def _helix_g(s, x, y, z, alpha, R):
    """g = (1/2) dD/ds and g' for D(s) = |p - C(s)|^2, C(s) = (alpha s, R cos s, R sin s)."""
    cs = np.cos(s)
    sn = np.sin(s)
    g = alpha * alpha * s - alpha * x + R * (y * sn - z * cs)
    dg = alpha * alpha + R * (y * cs + z * sn)
    return g, dg


@njit(cache=True)
def helix_closest(x, y, z, alpha, R, halfwidth):
    """Parameter s of the closest centreline point within [s0 - halfwidth, s0 + halfwidth],
    s0 = x/alpha, and the squared distance.  Safeguarded Newton from three starts (the bracket
    ends and the polar-angle guess unwrapped next to s0); the best local minimum wins.
    """
    s0 = x / alpha
    lo0 = s0 - halfwidth
    hi0 = s0 + halfwidth
    th = np.arctan2(z, y)
    th = th + 2.0 * np.pi * np.floor((s0 - th) / (2.0 * np.pi) + 0.5)
    best_s = s0
    best_d = np.inf
    for start in range(4):
        if start == 0:
            s = s0
        elif start == 1:
            s = th if (th > lo0 and th < hi0) else s0
        elif start == 2:
            s = lo0
        else:
            s = hi0
        lo = lo0
        hi = hi0
        for _ in range(50):
            g, dg = _helix_g(s, x, y, z, alpha, R)
            if g > 0.0:
                hi = min(hi, s)
            elif g < 0.0:
                lo = max(lo, s)
            else:
                break
            if dg > 0.0:
                sn = s - g / dg
            else:
                sn = 0.5 * (lo + hi)
            if not (sn >= lo and sn <= hi):
                sn = 0.5 * (lo + hi)
            if abs(sn - s) <= 1e-15 * (1.0 + abs(s)):
                s = sn
                break
            s = sn
        d2 = (x - alpha * s) ** 2 + (y - R * np.cos(s)) ** 2 + (z - R * np.sin(s)) ** 2
        if d2 < best_d:
            best_d = d2
            best_s = s
    return best_s, best_d


@njit(cache=True, parallel=True)
def bounce_helix(points, alpha, R, r_f, out, hit):
    """Helical tube of radius r_f around C(s) = (alpha s, R cos s, R sin s) (periodic in x with
    period 2 pi alpha).  A point at distance dist < r_f from the centreline is moved by
    2 (r_f - dist) along n = (p - C(s*))/dist, s* the closest centreline parameter; it ends at
    distance 2 r_f - dist.  A point exactly on the centreline uses the radial direction of s*.
    """
    n = points.shape[0]
    # |alpha s - x| <= dist < r_f for any centreline point closer than r_f: search that window
    halfwidth = 1.05 * r_f / alpha
    for i in prange(n):
        x, y, z, h = _bounce_helix_point(points[i, 0], points[i, 1], points[i, 2], alpha, R, r_f, halfwidth)
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = z
        hit[i] = h


@njit(cache=True, inline="always")
def _bounce_helix_point(x, y, z, alpha, R, r_f, halfwidth):
    """One point of :func:`bounce_helix`: the bounced point and whether it was inside the tube."""
    s, d2 = helix_closest(x, y, z, alpha, R, halfwidth)
    if d2 >= r_f * r_f:
        return x, y, z, False
    dist = np.sqrt(d2)
    cx = alpha * s
    cy = R * np.cos(s)
    cz = R * np.sin(s)
    if dist > 0.0:
        nx = (x - cx) / dist
        ny = (y - cy) / dist
        nz = (z - cz) / dist
    else:
        nx = 0.0
        ny = np.cos(s)
        nz = np.sin(s)
    step = 2.0 * (r_f - dist)
    return x + step * nx, y + step * ny, z + step * nz, True


@njit(cache=True, parallel=True)
def helix_boundary(points, alpha, R, r_f, width, lo, hi, out):
    """Bounce-back from the helical tube (:func:`bounce_helix`) of the points that can be within r_f
    of the centreline — |ρ − R| < r_f and |θ − x/α| < ``width`` (mod 2π), the exact prefilter of
    ``fem_flag.cases.helix.helix_candidates`` — then the mirror into lo ≤ (y, z) ≤ hi
    (:func:`reflect_box`), in one pass.  Equal to those three steps done one after the other."""
    halfwidth = 1.05 * r_f / alpha
    two_pi = 2.0 * np.pi
    for i in prange(points.shape[0]):
        x = points[i, 0]
        y = points[i, 1]
        z = points[i, 2]
        if abs(np.hypot(y, z) - R) < r_f:
            th = np.arctan2(z, y) - x / alpha
            d = abs((th + np.pi) % two_pi - np.pi)
            if d < width:
                x, y, z, _ = _bounce_helix_point(x, y, z, alpha, R, r_f, halfwidth)
        out[i, 0] = x
        out[i, 1] = _reflect_coord(y, lo[0], hi[0])
        out[i, 2] = _reflect_coord(z, lo[1], hi[1])


# --------------------------------------------------------------------------------------------
# Bounce-back from the swimming sheet |y − b sin x| < h (2-D scene; acts on x, y of each point)
# --------------------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _sheet_closest(x, y, b, yoff):
    """Parameter t of the closest point (t, b sin t + yoff) of the curve to (x, y): the root of
    φ(t) = (t − x) + (b sin t + yoff − y) b cos t next to t = x by Newton from t = x (|b| < 1 and
    points within the sheet's half-thickness of it: φ' = 1 + b² cos² t − (b sin t + yoff − y) b sin t
    > 0 near the root), safeguarded to the bracket [x − |b|·r, x + |b|·r], r = |y − b sin x − yoff|."""
    r = abs(y - b * np.sin(x) - yoff)
    lo = x - abs(b) * r - 1e-300
    hi = x + abs(b) * r + 1e-300
    t = x
    for _ in range(50):
        st = np.sin(t)
        ct = np.cos(t)
        e = b * st + yoff - y
        g = (t - x) + e * b * ct
        dg = 1.0 + b * b * ct * ct - e * b * st
        if g > 0.0:
            hi = min(hi, t)
        elif g < 0.0:
            lo = max(lo, t)
        else:
            break
        tn = t - g / dg if dg > 0.0 else 0.5 * (lo + hi)
        if not (tn >= lo and tn <= hi):
            tn = 0.5 * (lo + hi)
        if abs(tn - t) <= 1e-15 * (1.0 + abs(t)):
            t = tn
            break
        t = tn
    return t


@njit(cache=True, parallel=True)
def bounce_sheet(points, b, h, out, hit):
    """Bounce-back from the sheet |y − b sin x| < h (axes 0 and 1 of ``points``, other columns
    copied): a point inside is mirrored in the tangent at the closest point c of the nearer surface
    y = b sin x ± h (sign of y − b sin x), x → 2c − x = x + 2 d n (d its depth, n the outward
    normal at c), the rule of :func:`bounce_spheroid`.  ``hit[i]`` is set for points that were
    inside.  A mirrored point that is still inside (only for a depth beyond the surface's radius of
    curvature, never for h·b < 1/2) is mirrored vertically instead (y → 2(b sin x ± h) − y)."""
    n, dim = points.shape
    for i in prange(n):
        for k in range(dim):
            out[i, k] = points[i, k]
        x = points[i, 0]
        y = points[i, 1]
        e = y - b * np.sin(x)
        hit[i] = abs(e) < h
        if not hit[i]:
            continue
        sgn = 1.0 if e >= 0.0 else -1.0
        t = _sheet_closest(x, y, b, sgn * h)
        cx = t
        cy = b * np.sin(t) + sgn * h
        nx = 2.0 * cx - x
        ny = 2.0 * cy - y
        if abs(ny - b * np.sin(nx)) < h:
            nx = x
            ny = 2.0 * (b * np.sin(x) + sgn * h) - y
        out[i, 0] = nx
        out[i, 1] = ny
