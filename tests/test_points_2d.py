"""Point location, P2 evaluation and spreading on the 2-D swimming-sheet mesh (x-periodic triangles),
and the bounce-back from the sheet: the 2-D counterpart of tests/test_points.py.

References are independent of the kernels: skfem's ``Basis.probes`` (its own element finder and
basis evaluation) for values and the explicitly assembled evaluation matrix E for spreading,
closed-form fields for gradients, and a brute-force closest point for the bounce.
"""

import math

import numpy as np
import pytest
from skfem import Basis, ElementTriP1, ElementTriP2

from fem_flag.fem.periodic import periodic_projection
from fem_flag.fem.points import PointEvaluator, bounce_sheet
from fem_flag.mesh.sheet import sheet_mesh

# Round-off scale for O(1) quantities from O(10) products of O(1) numbers (as tests/test_points.py):
# 1e-12 leaves ~3 orders over float64 rounding and is far below any indexing or basis bug (O(1)).
RTOL = 1e-12
B, D, H = 0.3, 0.0628319, 2.0  # amplitude, thickness, wall height of the test sheet (units 1/k)
L = 2 * math.pi


@pytest.fixture(scope="module")
def sheet():
    sm = sheet_mesh(amplitude=B, thickness=D, half_height=H, h_body=0.05, h_far=0.3, growth=0.5)
    return sm.mesh, PointEvaluator(sm.mesh, period=sm.period)


def _fluid_points(rng, n, xlo=0.0, xhi=L):
    """Points uniform in x ∈ [xlo, xhi) and |y| < H (some in the sheet: that is mesh too)."""
    return np.column_stack([rng.uniform(xlo, xhi, n), rng.uniform(-H, H, n)])


def _wrap(x):
    return np.column_stack([np.mod(x[:, 0], L), x[:, 1]])


# ----------------------------------------------------------------------------------------------
# location (x-periodic)
# ----------------------------------------------------------------------------------------------
def test_locate_on_sheet_mesh(sheet):
    mesh, ev = sheet
    rng = np.random.default_rng(1)
    x = _fluid_points(rng, 4000, -3 * L, 4 * L)  # several periods either side
    loc = ev.locate(x)
    assert np.all(loc.cells >= 0)
    assert loc.bary.min() >= -1e-12
    np.testing.assert_allclose(loc.bary.sum(axis=1), 1.0, rtol=0, atol=1e-14)  # 3 O(1) terms
    xr = np.einsum("dvn,nv->nd", mesh.p[:, mesh.t[:, loc.cells]], loc.bary)
    # the barycentrics reproduce the wrapped point; |x| ~ 25 before the wrap: ~1e-14 rounding
    np.testing.assert_allclose(xr, _wrap(x), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(loc.cells[:300], mesh.element_finder()(*_wrap(x[:300]).T))
    # beyond the walls, and NaN: outside
    out = _fluid_points(rng, 20)
    out[:10, 1] = H + 1e-6 + rng.random(10)
    out[10:19, 1] = -H - 1e-6 - rng.random(9)
    out[19] = np.nan
    lo = ev.locate(out)
    assert np.all(lo.cells == -1) and np.all(np.isnan(lo.bary))


def test_periodic_images_and_seam(sheet):
    mesh, ev = sheet
    rng = np.random.default_rng(2)
    x = _fluid_points(rng, 1000)
    shifted = x + np.column_stack([L * rng.integers(-3, 4, 1000), np.zeros(1000)])
    a, b = ev.locate(x), ev.locate(shifted)
    np.testing.assert_array_equal(a.cells, b.cells)
    np.testing.assert_allclose(a.bary, b.bary, rtol=0, atol=1e-13)  # x + 2πk − 2πk: ~1e-15 per flop
    # points on the seam x = 0 ≡ 2π and just either side are found (not lost between images)
    seam = np.column_stack([np.r_[0.0, L, -1e-14, L + 1e-14, 1e-14], rng.uniform(-H, H, 5)])
    assert np.all(ev.locate(seam).cells >= 0)
    # warm start across the seam equals a cold start (a walk from the cells of the old positions)
    x1 = x + 0.05 * rng.standard_normal(x.shape)
    x1[:, 1] = np.clip(x1[:, 1], -H + 1e-9, H - 1e-9)
    x1[:50, 0] = L - 1e-3 + 2e-3 * rng.random(50)  # cross the seam
    cold, warm = ev.locate(x1), ev.locate(x1, cells_hint=a)
    np.testing.assert_array_equal(warm.cells, cold.cells)


# ----------------------------------------------------------------------------------------------
# evaluation
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["P2", "P1"])
def test_evaluate_matches_probes(sheet, kind):
    """An arbitrary (random) field: the kernel equals skfem's probes to round-off."""
    mesh, ev = sheet
    basis = Basis(mesh, ElementTriP2() if kind == "P2" else ElementTriP1())
    np.testing.assert_array_equal(ev.element_dofs(kind), basis.element_dofs)
    rng = np.random.default_rng(3)
    x = _fluid_points(rng, 600, -L, 2 * L)
    P = basis.probes(_wrap(x).T)
    U = rng.standard_normal((2, basis.N))
    ref = np.stack([P @ U[0], P @ U[1]], axis=1)
    loc = ev.locate(x)
    np.testing.assert_allclose(ev.evaluate(U, loc, kind), ref, rtol=0, atol=RTOL)
    np.testing.assert_allclose(ev.evaluate(U[0], loc, kind), ref[:, 0], rtol=0, atol=RTOL)
    np.testing.assert_allclose(ev.interpolation_matrix(loc, kind) @ U[1], ref[:, 1], rtol=0, atol=RTOL)


def test_periodic_field_is_continuous_across_the_seam(sheet):
    """A field on the merged (periodic) DOFs, u = P u_red, has the same value at x and x ± 2π, and
    at the two sides of the seam (what a bead crossing it sees)."""
    mesh, ev = sheet
    basis = Basis(mesh, ElementTriP2())
    P = periodic_projection(basis.doflocs, L)
    rng = np.random.default_rng(4)
    u = P @ rng.standard_normal(P.shape[1])
    y = rng.uniform(-H, H, 200)
    # the seam from both sides: x = 0 in the first column of cells, x = 2π (not wrapped: a
    # non-periodic locator) in the last; different cells sharing the merged seam DOFs
    cut = PointEvaluator(mesh)
    lcells, rloc = ev.locate(np.column_stack([np.zeros(200), y])), cut.locate(np.column_stack([np.full(200, L), y]))
    vx = mesh.p[0, mesh.t[:, rloc.cells]]
    assert np.all(vx.max(axis=0) > L - 1e-9) and np.all(vx.min(axis=0) < L - 1e-3)  # last column
    np.testing.assert_allclose(ev.evaluate(u, lcells), cut.evaluate(u, rloc), rtol=0, atol=RTOL)
    # a non-periodic field is not (the test can fail)
    v = rng.standard_normal(basis.N)
    vl, vr = ev.evaluate(v, lcells), cut.evaluate(v, rloc)
    assert np.abs(vl - vr).max() > 0.1


def test_p2_reproduces_quadratics_and_gradients(sheet):
    """P2 interpolation of a quadratic is exact, values and gradients; a linear field's gradient is
    exact in P1 and P2; P1 does not reproduce a quadratic (the test can fail)."""
    mesh, ev = sheet
    basis = Basis(mesh, ElementTriP2())

    def quad(p):
        X, Y = p[..., 0], p[..., 1]
        f = 1 + 0.3 * X - 2 * Y + 0.5 * X * Y - 0.2 * X**2 + 1.5 * Y**2
        g = np.stack([0.3 + 0.5 * Y - 0.4 * X, -2 + 0.5 * X + 3 * Y], axis=-1)
        return f, g

    fn, _ = quad(basis.doflocs.T)
    rng = np.random.default_rng(5)
    x = _fluid_points(rng, 3000)
    loc = ev.locate(x)
    f, g = quad(x)
    np.testing.assert_allclose(ev.evaluate(fn, loc), f, rtol=0, atol=10 * RTOL)  # |f| <= ~12
    # gradients carry the inverse Jacobian, 1/h up to ~1/(thickness/3) ~ 50 across the sheet:
    # 100x the value tolerance
    np.testing.assert_allclose(ev.evaluate_gradient(fn, loc), g, rtol=0, atol=1e-10)
    G = ev.evaluate_gradient(np.stack([fn, -3 * fn]), loc)
    assert G.shape == (3000, 2, 2)
    np.testing.assert_allclose(G[:, 1, :], -3 * g, rtol=0, atol=3e-10)
    lin = lambda p: 0.7 - 1.3 * p[0] + 0.4 * p[1]  # noqa: E731
    for kind, b in (("P1", Basis(mesh, ElementTriP1())), ("P2", basis)):
        np.testing.assert_allclose(ev.evaluate_gradient(lin(b.doflocs), loc, kind),
                                   np.broadcast_to([-1.3, 0.4], (3000, 2)), rtol=0, atol=1e-10)
    assert np.abs(ev.evaluate(quad(mesh.p.T)[0], loc, "P1") - f).max() > 1e-4


# ----------------------------------------------------------------------------------------------
# spreading = exact transpose of evaluation
# ----------------------------------------------------------------------------------------------
def test_spread_is_transpose_of_assembled_evaluation(sheet):
    mesh, ev = sheet
    basis = Basis(mesh, ElementTriP2())
    rng = np.random.default_rng(6)
    n = 6000
    x = _fluid_points(rng, n, -2 * L, 3 * L)
    E = basis.probes(_wrap(x).T).tocsr()  # (n, N), assembled by skfem, not by the kernels
    F = rng.standard_normal((n, 2))
    loc = ev.locate(x)
    load = ev.spread(F, loc)
    assert load.shape == (2, basis.N)
    # load = Eᵀ F entry by entry: each entry a sum of O(10) products of O(1): 1e-12 absolute
    np.testing.assert_allclose(load, (E.T @ F).T, rtol=0, atol=RTOL)
    # adjoint identity with the periodic merge: (E P)ᵀ F = Pᵀ (Eᵀ F), i.e. spreading on the full
    # DOFs then Pᵀ is the transpose of evaluating P u_red
    P = periodic_projection(basis.doflocs, L)
    ured = rng.standard_normal((2, P.shape[1]))
    lhs = np.sum(ev.evaluate((P @ ured.T).T, loc) * F)
    rhs = np.sum(ured * (P.T @ load.T).T)
    scale = np.sum(np.abs(F)) * np.abs(ured).max()
    assert abs(lhs - rhs) <= 1e-13 * scale  # ~1e4 terms of random sign: ~1e-16 sqrt(n) relative
    # total force is conserved (partition of unity), componentwise
    np.testing.assert_allclose(load.sum(axis=1), F.sum(axis=0), rtol=0, atol=1e-11)
    # scalar form
    np.testing.assert_allclose(ev.spread(F[:, 1], loc), load[1], rtol=0, atol=RTOL)


def test_spread_outside_points(sheet):
    mesh, ev = sheet
    x = np.array([[1.0, 0.5], [1.0, H + 0.5], [7.0, -0.5]])  # the last one is a periodic image
    loc = ev.locate(x)
    assert list(loc.cells >= 0) == [True, False, True]
    F = np.array([[1.0, 2.0], [5.0, 5.0], [-0.5, 1.0]])
    with pytest.raises(ValueError, match="outside"):
        ev.spread(F, loc)
    load = ev.spread(F, loc, allow_outside=True)
    np.testing.assert_allclose(load.sum(axis=1), [0.5, 3.0], rtol=0, atol=RTOL)
    v = ev.evaluate(np.ones((2, ev.n_dofs())), loc)
    assert np.all(np.isnan(v[1])) and np.allclose(v[[0, 2]], 1.0, rtol=0, atol=RTOL)


# ----------------------------------------------------------------------------------------------
# bounce-back from the sheet
# ----------------------------------------------------------------------------------------------
def _surface_distance(p, sgn, b=B, h=D / 2):
    """Brute-force distance of p to the curve (t, b sin t + sgn h): dense t, then refined."""
    t = p[0] + np.linspace(-0.2, 0.2, 40001)
    d = np.hypot(t - p[0], b * np.sin(t) + sgn * h - p[1])
    k = np.argmin(d)
    t2 = t[k] + np.linspace(-2e-5, 2e-5, 4001)
    return np.hypot(t2 - p[0], b * np.sin(t2) + sgn * h - p[1]).min()


def test_bounce_sheet():
    rng = np.random.default_rng(7)
    n = 20000
    x = np.column_stack([rng.uniform(-L, 2 * L, n), np.zeros(n), rng.standard_normal(n)])
    x[:, 1] = B * np.sin(x[:, 0]) + rng.uniform(-0.6 * D, 0.6 * D, n)
    y, hit = bounce_sheet(x, B, D)
    e0 = x[:, 1] - B * np.sin(x[:, 0])
    np.testing.assert_array_equal(hit, np.abs(e0) < D / 2)
    assert 0.7 * n < hit.sum() < 0.9 * n  # 5/6 of them start inside
    np.testing.assert_array_equal(y[~hit], x[~hit])  # outside: untouched
    np.testing.assert_array_equal(y[:, 2], x[:, 2])  # the z column is copied
    e1 = y[:, 1] - B * np.sin(y[:, 0])
    assert np.all(np.abs(e1[hit]) >= D / 2)  # all end outside, on the side they were nearer
    assert np.all(np.sign(e1[hit]) == np.sign(e0[hit]))
    # the midpoint c is on that surface and the move is along its normal (mirror in the tangent)
    c = 0.5 * (x[hit, :2] + y[hit, :2])
    sgn = np.sign(e0[hit])
    np.testing.assert_allclose(c[:, 1] - B * np.sin(c[:, 0]), sgn * D / 2, rtol=0, atol=1e-13)
    nrm = np.column_stack([-B * np.cos(c[:, 0]), np.ones(len(c))]) * sgn[:, None]
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    disp = y[hit, :2] - x[hit, :2]
    dist = np.linalg.norm(disp, axis=1)
    # parallel and outward: Newton converged to ~1e-16 in t, so 1e-12 is slack; an unconverged or
    # vertical mirror is off by b cos x · depth ~ 1e-3
    np.testing.assert_allclose(disp, dist[:, None] * nrm, rtol=0, atol=1e-12)
    # c is the closest surface point: half the move is the brute-force distance (grid 1e-8)
    for j, i in enumerate(np.flatnonzero(hit)[:40]):
        assert abs(dist[j] / 2 - _surface_distance(x[i], sgn[j])) < 1e-9


def test_bounce_sheet_rejects_bad_input():
    with pytest.raises(ValueError, match="thickness"):
        bounce_sheet(np.zeros((2, 2)), 0.1, 0.0)
    with pytest.raises(ValueError, match="at least"):
        bounce_sheet(np.zeros((2, 1)), 0.1, 0.1)
