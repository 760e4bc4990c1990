"""Point location, P1/P2 evaluation, spreading and particle geometry kernels (fem_flag.fem.points).

References are skfem itself (``Basis.probes``, ``Basis.doflocs``) and closed-form geometry.
"""

import numba
import numpy as np
import pytest
import skfem
from scipy.optimize import minimize_scalar
from skfem import Basis, ElementTetP1, ElementTetP2, ElementTriP1, ElementTriP2, MeshTet, MeshTri

from fem_flag.fem.points import (
    Located,
    PointEvaluator,
    bounce_helix,
    bounce_spheroid,
    minimum_image,
    reflect_lateral,
    wrap_periodic,
)

# Round-off scale for O(1) quantities assembled from O(10) products of O(1) numbers: 1e-12 leaves
# ~3 orders of margin over float64 rounding (observed errors ~5e-15) and is far below any bug.
RTOL = 1e-12


def _perturbed(mesh_cls, n, lengths, seed, amp=0.25):
    """Tensor mesh with interior nodes moved randomly by up to amp x spacing (unstructured)."""
    rng = np.random.default_rng(seed)
    axes = [np.linspace(0.0, L, n) for L in lengths]
    m = mesh_cls.init_tensor(*axes)
    p = m.p.copy()
    h = np.array(lengths)[:, None] / (n - 1)
    L = np.array(lengths)[:, None]
    interior = np.all((p > 1e-12) & (p < L - 1e-12), axis=0)
    p[:, interior] += amp * h * rng.uniform(-1, 1, (len(lengths), interior.sum()))
    return mesh_cls(p, m.t)


@pytest.fixture(scope="module")
def tet():
    m = _perturbed(MeshTet, 7, (2.0, 1.0, 1.0), seed=1)
    return m, PointEvaluator(m)


@pytest.fixture(scope="module")
def tri():
    m = _perturbed(MeshTri, 9, (1.0, 1.0), seed=2)
    return m, PointEvaluator(m)


def _inside_points(rng, n, lengths):
    return rng.random((n, len(lengths))) * np.array(lengths)


# ----------------------------------------------------------------------------------------------
# location
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["tet", "tri"])
def test_locate_inside_outside(which, request):
    mesh, ev = request.getfixturevalue(which)
    lengths = (2.0, 1.0, 1.0) if which == "tet" else (1.0, 1.0)
    rng = np.random.default_rng(3)
    x = _inside_points(rng, 3000, lengths)
    loc = ev.locate(x)
    assert np.all(loc.cells >= 0)
    # barycentrics: inside tolerance of the locator, partition of unity, reproduce the point
    assert loc.bary.min() >= -1e-12
    np.testing.assert_allclose(loc.bary.sum(axis=1), 1.0, rtol=0, atol=1e-14)  # sum of 4 O(1) terms
    verts = mesh.p[:, mesh.t[:, loc.cells]]  # (dim, nv, n)
    xr = np.einsum("dvn,nv->nd", verts, loc.bary)
    np.testing.assert_allclose(xr, x, rtol=0, atol=1e-13)  # O(1) coordinates, ~10 flops
    # agrees with skfem's own finder (random points are never within 1e-12 of a facet)
    np.testing.assert_array_equal(loc.cells[:200], mesh.element_finder()(*x[:200].T))

    # outside: beyond each face of the box, and NaN
    out = np.array(lengths)[None, :] * rng.random((40, len(lengths)))
    for k in range(len(lengths)):
        out[k * 10: k * 10 + 5, k] = -1e-6 - rng.random(5)
        out[k * 10 + 5: k * 10 + 10, k] = lengths[k] + 1e-6 + rng.random(5)
    out[-1] = np.nan
    lo = ev.locate(out[: 10 * len(lengths)].tolist() + [out[-1].tolist()])
    assert np.all(lo.cells == -1)
    assert np.all(np.isnan(lo.bary))


def test_locate_boundary_points_found(tet):
    """Points exactly on the outer boundary (e.g. after a reflection) are inside within tol."""
    mesh, ev = tet
    rng = np.random.default_rng(4)
    x = _inside_points(rng, 500, (2.0, 1.0, 1.0))
    x[:100, 1] = 1.0
    x[100:200, 2] = 0.0
    x[200:300, 0] = 2.0
    x[300:310] = mesh.p[:, rng.integers(0, mesh.nvertices, 10)].T  # vertices
    loc = ev.locate(x)
    assert np.all(loc.cells >= 0)
    assert loc.bary.min() >= -1e-12


def test_warm_start_matches_cold(tet):
    mesh, ev = tet
    rng = np.random.default_rng(5)
    x = _inside_points(rng, 4000, (2.0, 1.0, 1.0))
    loc0 = ev.locate(x)
    U = rng.standard_normal((3, ev.n_dofs()))
    for step in (0.0, 0.02, 0.1, 0.6):  # zero, sub-cell, ~cell, many cells (falls back to grid)
        # mirror at the box faces: generic positions (never exactly on a facet)
        x1 = reflect_lateral(x + step * rng.standard_normal(x.shape), 0.0, [2.0, 1.0, 1.0],
                             axes=(0, 1, 2))
        cold = ev.locate(x1)
        warm = ev.locate(x1, cells_hint=loc0)
        np.testing.assert_array_equal(warm.cells, cold.cells)
        np.testing.assert_array_equal(warm.bary, cold.bary)  # same cell -> same arithmetic
    # points on facets/edges/corners may land in either adjacent cell; the (continuous) field
    # values agree to round-off either way
    x2 = np.clip(x + 0.3 * rng.standard_normal(x.shape), 0.0, [2.0, 1.0, 1.0])
    cold, warm = ev.locate(x2), ev.locate(x2, cells_hint=loc0)
    assert min(cold.bary.min(), warm.bary.min()) >= -1e-12
    np.testing.assert_allclose(ev.evaluate(U, warm), ev.evaluate(U, cold), rtol=0, atol=RTOL)
    # hints for points that left the mesh give -1, not a stale cell
    xo = x.copy()
    xo[:, 1] += 5.0
    assert np.all(ev.locate(xo, cells_hint=loc0).cells == -1)


# ----------------------------------------------------------------------------------------------
# evaluation
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("which,kind", [("tet", "P2"), ("tet", "P1"), ("tri", "P2"), ("tri", "P1")])
def test_evaluate_matches_probes(which, kind, request):
    mesh, ev = request.getfixturevalue(which)
    elem = {("tet", "P2"): ElementTetP2, ("tet", "P1"): ElementTetP1,
            ("tri", "P2"): ElementTriP2, ("tri", "P1"): ElementTriP1}[(which, kind)]()
    basis = Basis(mesh, elem)
    np.testing.assert_array_equal(ev.element_dofs(kind), basis.element_dofs)
    rng = np.random.default_rng(6)
    lengths = (2.0, 1.0, 1.0) if which == "tet" else (1.0, 1.0)
    x = _inside_points(rng, 400, lengths)
    loc = ev.locate(x)
    P = basis.probes(x.T)
    u = rng.standard_normal(basis.N)
    np.testing.assert_allclose(ev.evaluate(u, loc, basis_kind=kind), P @ u, rtol=0, atol=RTOL)
    U = rng.standard_normal((3, basis.N))
    ref = np.stack([P @ U[k] for k in range(3)], axis=1)
    np.testing.assert_allclose(ev.evaluate(U, loc, kind), ref, rtol=0, atol=RTOL)
    np.testing.assert_allclose(ev.evaluate(list(U), loc, kind), ref, rtol=0, atol=RTOL)
    # the sparse P-matrix form is the same operator
    np.testing.assert_allclose(ev.interpolation_matrix(loc, kind) @ u, P @ u, rtol=0, atol=RTOL)


def _quadratic(x):
    X, Y, Z = x[..., 0], x[..., 1], x[..., 2]
    f = 1 + X - 2 * Y + 3 * Z + X * Y - Y * Z + 2 * X**2 - 0.5 * Z**2 + 0.7 * X * Z
    g = np.stack([1 + Y + 4 * X + 0.7 * Z, -2 + X - Z, 3 - Y - Z + 0.7 * X], axis=-1)
    return f, g


def test_p2_reproduces_quadratics(tet):
    """Nodal P2 interpolation of a quadratic is exact: values and gradients to round-off."""
    mesh, ev = tet
    basis = Basis(mesh, ElementTetP2())
    f_nodes, g_nodes = _quadratic(basis.doflocs.T)
    rng = np.random.default_rng(7)
    x = _inside_points(rng, 2000, (2.0, 1.0, 1.0))
    loc = ev.locate(x)
    f, g = _quadratic(x)
    np.testing.assert_allclose(ev.evaluate(f_nodes, loc), f, rtol=0, atol=RTOL * 10)  # |f| <= ~10
    # gradients carry 1/h ~ 6 from the inverse Jacobian: allow 10x more than values
    np.testing.assert_allclose(ev.evaluate_gradient(f_nodes, loc), g, rtol=0, atol=1e-11)
    # vector form: components (f, 2f, -f)
    G = ev.evaluate_gradient(np.stack([f_nodes, 2 * f_nodes, -f_nodes]), loc)
    assert G.shape == (2000, 3, 3)
    np.testing.assert_allclose(G[:, 1, :], 2 * g, rtol=0, atol=2e-11)
    # P1 gradient of a linear field is exact; a quadratic is not reproduced by P1 (test can fail)
    lin = 1 + mesh.p[0] - 2 * mesh.p[1] + 0.5 * mesh.p[2]
    np.testing.assert_allclose(ev.evaluate_gradient(lin, loc, "P1"),
                               np.broadcast_to([1.0, -2.0, 0.5], (2000, 3)), rtol=0, atol=1e-11)
    fq = _quadratic(mesh.p.T)[0]
    assert np.abs(ev.evaluate(fq, loc, "P1") - f).max() > 1e-3


def test_outside_points_are_nan_and_spread_refuses(tet):
    mesh, ev = tet
    loc = ev.locate(np.array([[0.5, 0.5, 0.5], [3.0, 0.5, 0.5]]))
    v = ev.evaluate(np.ones((3, ev.n_dofs())), loc)
    np.testing.assert_allclose(v[0], 1.0, rtol=0, atol=RTOL)  # partition of unity
    assert np.all(np.isnan(v[1]))
    F = np.ones((2, 3))
    with pytest.raises(ValueError, match="outside"):
        ev.spread(F, loc)
    only_inside = ev.spread(F, loc, allow_outside=True)
    np.testing.assert_allclose(only_inside.sum(axis=1), 1.0, rtol=0, atol=RTOL)


# ----------------------------------------------------------------------------------------------
# spreading = transpose of evaluation
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("which,kind", [("tet", "P2"), ("tet", "P1"), ("tri", "P2")])
def test_spread_is_transpose(which, kind, request):
    mesh, ev = request.getfixturevalue(which)
    rng = np.random.default_rng(8)
    lengths = (2.0, 1.0, 1.0) if which == "tet" else (1.0, 1.0)
    x = _inside_points(rng, 5000, lengths)
    loc = ev.locate(x)
    N = ev.n_dofs(kind)
    U = rng.standard_normal((3, N))
    F = rng.standard_normal((5000, 3))
    load = ev.spread(F, loc, N, kind)
    assert load.shape == (3, N)
    # <P u, F> = <u, P^T F>: both sides are sums of ~1e5 O(1) terms of random sign; 1e-12 relative
    # to the sum of absolute values is ~100x float64 accumulation error.
    lhs = np.sum(ev.evaluate(U, loc, kind) * F)
    rhs = np.sum(U * load)
    scale = np.sum(np.abs(ev.evaluate(np.abs(U), loc, kind) * F))
    assert abs(lhs - rhs) <= 1e-12 * scale
    P = ev.interpolation_matrix(loc, kind)
    assert P.shape == (5000, N)
    np.testing.assert_allclose(load, (P.T @ F).T, rtol=0, atol=1e-12 * np.abs(F).max() * 100)
    # scalar form; total force is conserved (partition of unity)
    f = F[:, 0]
    np.testing.assert_allclose(ev.spread(f, loc, basis_kind=kind), P.T @ f, rtol=0, atol=1e-10)
    np.testing.assert_allclose(load.sum(axis=1), F.sum(axis=0), rtol=1e-12)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_bitwise_independent_of_thread_count(tet):
    mesh, ev = tet
    rng = np.random.default_rng(9)
    x = _inside_points(rng, 30000, (2.0, 1.0, 1.0))
    U = rng.standard_normal((3, ev.n_dofs()))
    F = rng.standard_normal((30000, 3))
    hint = ev.locate(x).cells
    x1 = np.clip(x + 0.05 * rng.standard_normal(x.shape), 0.0, [2.0, 1.0, 1.0])
    results = []
    old = numba.get_num_threads()
    try:
        for nt in (1, 2):
            numba.set_num_threads(nt)
            loc = ev.locate(x1, cells_hint=hint)
            results.append((loc.cells, loc.bary, ev.evaluate(U, loc),
                            ev.evaluate_gradient(U, loc), ev.spread(F, loc)))
    finally:
        numba.set_num_threads(old)
    for a, b in zip(*results):
        assert a.tobytes() == b.tobytes()


# ----------------------------------------------------------------------------------------------
# periodic box, wrap, minimum image, reflection
# ----------------------------------------------------------------------------------------------
def test_wrap_and_minimum_image():
    period, xmin = 2.5, -1.0
    rng = np.random.default_rng(10)
    x = rng.uniform(-20, 20, (1000, 3))
    x[:4, 0] = [xmin, xmin + period, xmin - 1e-17, xmin + 7 * period]  # edge cases
    w = wrap_periodic(x, xmin, period)
    assert np.all(w[:, 0] >= xmin) and np.all(w[:, 0] < xmin + period)
    np.testing.assert_array_equal(w[:, 1:], x[:, 1:])
    k = (x[:, 0] - w[:, 0]) / period
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-12)  # |x|/period ~ 10: 1e-14 rounding
    np.testing.assert_allclose(w[:4, 0], [xmin, xmin, xmin, xmin], rtol=0, atol=1e-15)

    r1 = wrap_periodic(rng.uniform(-1, 1.5, (1000, 3)), xmin, period)
    r2 = wrap_periodic(rng.uniform(-1, 1.5, (1000, 3)), xmin, period)
    q = minimum_image(r2 - r1, period)
    assert np.all(q[:, 0] >= -period / 2) and np.all(q[:, 0] < period / 2)
    d = (r2 - r1)[:, 0] - q[:, 0]
    np.testing.assert_allclose(d / period, np.round(d / period), rtol=0, atol=1e-14)
    np.testing.assert_array_equal(q[:, 1:], (r2 - r1)[:, 1:])
    # explicit: separation 0.9 period across the seam is -0.1 period; +-period/2 -> -period/2
    q2 = minimum_image(np.array([[0.9 * period, 0, 0], [-0.9 * period, 0, 0],
                                 [0.5 * period, 0, 0], [-0.5 * period, 0, 0]]), period)
    np.testing.assert_allclose(q2[:, 0], [-0.1 * period, 0.1 * period, -0.5 * period,
                                          -0.5 * period], rtol=0, atol=1e-15)


def test_periodic_evaluator_locates_wrapped_points(tet):
    mesh, _ = tet
    ev = PointEvaluator(mesh, period=2.0)
    rng = np.random.default_rng(11)
    x = _inside_points(rng, 500, (2.0, 1.0, 1.0))
    shifted = x + np.array([2.0, 0, 0]) * rng.integers(-3, 4, (500, 1))
    a, b = ev.locate(x), ev.locate(shifted)
    np.testing.assert_array_equal(a.cells, b.cells)
    np.testing.assert_allclose(a.bary, b.bary, rtol=0, atol=1e-13)  # x ~ 8 shifted by 2 k exactly-ish
    with pytest.raises(ValueError, match="period"):
        PointEvaluator(mesh, period=1.0)


def test_reflect_lateral():
    x = np.array([[0.3, 1.2, 0.5], [0.3, -0.25, 1.1], [9.0, 0.5, 0.5], [0.0, 3.7, -2.2]])
    y = reflect_lateral(x, lo=0.0, hi=1.0, axes=(1, 2))
    np.testing.assert_allclose(y, [[0.3, 0.8, 0.5], [0.3, 0.25, 0.9], [9.0, 0.5, 0.5],
                                   [0.0, 0.3, 0.2]], rtol=0, atol=1e-14)
    assert np.all((y[:, 1:] >= 0) & (y[:, 1:] <= 1))
    np.testing.assert_array_equal(x[0], [0.3, 1.2, 0.5])  # input not mutated


# ----------------------------------------------------------------------------------------------
# bounce-back
# ----------------------------------------------------------------------------------------------
def test_bounce_spheroid_analytic():
    # sphere a = b = 1: a point at radius 0.4 ends at radius 1.6 along the same ray
    d = np.array([[0.3, -0.5, 0.2]]) / np.linalg.norm([0.3, -0.5, 0.2])
    y, hit = bounce_spheroid(0.4 * d, a=1.0, b=1.0)
    assert hit.all()
    np.testing.assert_allclose(y, 1.6 * d, rtol=0, atol=1e-14)
    # prolate b = 2, a = 1: equator and tip (tip curvature radius a^2/b = 0.5 > 0.1 from the tip)
    x = np.array([[0.0, 0.5, 0.0], [1.9, 0.0, 0.0], [-1.9, 0.0, 0.0], [0.0, 0.0, -0.7],
                  [3.0, 0.0, 0.0]])
    y, hit = bounce_spheroid(x, a=1.0, b=2.0)
    np.testing.assert_array_equal(hit, [True, True, True, True, False])
    np.testing.assert_allclose(y, [[0, 1.5, 0], [2.1, 0, 0], [-2.1, 0, 0], [0, 0, -1.3], [3, 0, 0]],
                               rtol=0, atol=1e-12)
    # oblate b = 0.5, a = 1: on the axis the closest point is the pole
    y, _ = bounce_spheroid(np.array([[0.3, 0, 0], [-0.2, 0, 0]]), a=1.0, b=0.5)
    np.testing.assert_allclose(y, [[0.7, 0, 0], [-0.8, 0, 0]], rtol=0, atol=1e-12)


@pytest.mark.parametrize("a,b", [(1.0, 2.0), (1.0, 0.4), (0.7, 0.7)])
def test_bounce_spheroid_general(a, b):
    """For random interior points: the midpoint c of old and new positions is on the surface, the
    displacement is 2 d along the outward normal at c, and c is the closest surface point."""
    rng = np.random.default_rng(12)
    x = rng.uniform(-1, 1, (3000, 3)) * [b, a, a]
    x = x[(x[:, 0] / b) ** 2 + (x[:, 1] ** 2 + x[:, 2] ** 2) / a**2 < 1]
    y, hit = bounce_spheroid(x, a, b)
    assert hit.all()
    assert np.all((y[:, 0] / b) ** 2 + (y[:, 1] ** 2 + y[:, 2] ** 2) / a**2 > 1)
    c = 0.5 * (x + y)
    np.testing.assert_allclose((c[:, 0] / b) ** 2 + (c[:, 1] ** 2 + c[:, 2] ** 2) / a**2, 1.0,
                               rtol=0, atol=1e-12)  # Newton converged to ~1e-16
    n = c / np.array([b * b, a * a, a * a])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    disp = y - x
    dist = np.linalg.norm(disp, axis=1)
    np.testing.assert_allclose(disp, dist[:, None] * n, rtol=0, atol=1e-10)  # parallel, outward
    # closest point: brute force in the meridian plane (dense sampling, then bounded Brent)
    th = np.linspace(0, np.pi, 2001)
    for i in range(0, len(x), 97):
        rho_x = np.hypot(x[i, 1], x[i, 2])

        def dd(t):
            return np.hypot(b * np.cos(t) - x[i, 0], a * np.sin(t) - rho_x)

        t0 = th[np.argmin(dd(th))]
        dmin = minimize_scalar(dd, bounds=(t0 - 2e-3, t0 + 2e-3), method="bounded",
                               options={"xatol": 1e-12}).fun
        # Brent with xatol 1e-12 on the angle gives the distance to ~1e-12 (it is stationary
        # there); a wrong closest point would be off by >> 1e-9
        assert abs(dist[i] / 2 - dmin) <= 1e-9


def _helix(s, alpha, R):
    return np.stack([alpha * s, R * np.cos(s), R * np.sin(s)], axis=-1)


def test_bounce_helix_analytic():
    phi = 0.27 * np.pi
    alpha, R, r_f = np.cos(phi), np.sin(phi), 0.1
    rng = np.random.default_rng(13)
    s = rng.uniform(-10, 10, 200)
    T = np.stack([alpha * np.ones_like(s), -R * np.sin(s), R * np.cos(s)], axis=-1)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    Nrm = np.stack([np.zeros_like(s), -np.cos(s), -np.sin(s)], axis=-1)  # principal normal
    B = np.cross(T, Nrm)
    th = rng.uniform(0, 2 * np.pi, 200)
    e = np.cos(th)[:, None] * Nrm + np.sin(th)[:, None] * B
    C = _helix(s, alpha, R)
    y, hit = bounce_helix(C + 0.5 * r_f * e, r_f, phi=phi)
    assert hit.all()
    # ends at 3 r_f / 2 along the same normal: Newton-converged s to ~1e-15, so 1e-12 is slack
    np.testing.assert_allclose(y, C + 1.5 * r_f * e, rtol=0, atol=1e-12)
    # periodic in x with period 2 pi alpha: the same point one pitch on bounces identically
    shift = np.array([2 * np.pi * alpha, 0, 0])
    y2, _ = bounce_helix(C + 0.5 * r_f * e + shift, r_f, phi=phi)
    np.testing.assert_allclose(y2, y + shift, rtol=0, atol=1e-12)
    # on the centreline: pushed radially to r_f; outside the tube: untouched
    y3, _ = bounce_helix(C[:5], r_f, phi=phi)
    np.testing.assert_allclose(np.linalg.norm(y3 - C[:5], axis=1), 2 * r_f, rtol=1e-12)
    far = C + 1.2 * r_f * e
    y4, hit4 = bounce_helix(far, r_f, phi=phi)
    assert not hit4.any()
    np.testing.assert_array_equal(y4, far)


def test_bounce_helix_random_points_end_outside():
    phi = 0.27 * np.pi
    alpha, R, r_f = np.cos(phi), np.sin(phi), 0.15
    rng = np.random.default_rng(14)
    x = np.column_stack([rng.uniform(0, 2 * np.pi * alpha, 20000),
                         rng.uniform(-1, 1, (20000, 2))])
    y, hit = bounce_helix(x, r_f, phi=phi)
    sd = np.linspace(-4 * np.pi, 6 * np.pi, 20001)  # dense centreline, then bounded Brent
    Cd = _helix(sd, alpha, R)

    def dist(p):
        out = np.empty(len(p))
        for i, q in enumerate(p):
            s0 = sd[np.argmin(np.linalg.norm(Cd - q, axis=1))]
            out[i] = minimize_scalar(lambda s: np.linalg.norm(_helix(s, alpha, R) - q),
                                     bounds=(s0 - 2e-3, s0 + 2e-3), method="bounded",
                                     options={"xatol": 1e-12}).fun
        return out

    idx = np.flatnonzero(hit)[:40]
    assert len(idx) > 20
    d_old, d_new = dist(x[idx]), dist(y[idx])
    # Brent distances are accurate to ~1e-10 (xatol 1e-12 on s); the bounce gives 2 r_f - d
    np.testing.assert_allclose(d_new, 2 * r_f - d_old, rtol=0, atol=1e-9)
    assert np.all(d_old < r_f) and np.all(d_new >= r_f)
    miss = np.flatnonzero(~hit)[:200]
    assert np.all(dist(x[miss]) >= r_f - 1e-9)
    np.testing.assert_array_equal(y[miss], x[miss])


def test_rejects_bad_input(tet):
    mesh, ev = tet
    with pytest.raises(TypeError):
        PointEvaluator(skfem.MeshHex())
    with pytest.raises(ValueError):
        ev.locate(np.zeros((3, 2)))
    with pytest.raises(ValueError):
        ev.evaluate(np.zeros(7), Located(np.zeros(1, dtype=np.int64), np.zeros((1, 4))))
    with pytest.raises(ValueError):
        bounce_helix(np.zeros((1, 3)), r_f=2.0)


def test_fused_helix_boundary_equals_prefilter_bounce_and_reflection():
    # the coupled step's one-pass boundary must give the bits of the three separate steps
    from fem_flag.cases.helix import helix_candidates
    from fem_flag.fem.points import helix_boundary

    phi = 0.27 * np.pi
    alpha, R, rf = np.cos(phi), np.sin(phi), 0.2
    rng = np.random.default_rng(1)
    x = rng.uniform([-1.0, -3.5, -3.5], [4.0, 3.5, 3.5], (200_000, 3))
    x[:100_000, 1:] *= 0.3  # half of them near the tube
    ref = x.copy()
    c = helix_candidates(ref, R, rf, alpha)
    ref[c], _ = bounce_helix(ref[c], rf, alpha, R)
    ref = reflect_lateral(ref, (-3.0, -3.0), (3.0, 3.0))
    new = helix_boundary(x, rf, alpha, R, (-3.0, -3.0), (3.0, 3.0))
    assert np.array_equal(ref, new)
    assert (ref != x).any(axis=1).sum() > 1000  # both bounces and reflections happened
