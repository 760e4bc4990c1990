"""Manufactured solution on an x-periodic box: Taylor–Hood convergence rates.

Exact solution u = curl(0, 0, g) + curl(0, h, 0) with
g = sin(kx) y²(1−y)² z(1−z) and h = cos(kx) y(1−y) z²(1−z)², so that u is
divergence free, periodic in x and vanishes on the y and z faces (no-slip);
p = cos(kx) (y − ½)(z − ½).  The body force is f = −Δu + ∇p.
"""

import numpy as np
import pytest
from numpy.polynomial import Polynomial as Poly
from skfem import Basis, ElementTetP1, ElementTetP2, Functional, LinearForm, MeshTet, asm

from fem_flag.fem.solvers import make_solver
from fem_flag.fem.stokes import assemble_stokes

LX = 1.5
K = 2 * np.pi / LX


class Sep:
    """A separable term c·X(x)·Y(y)·Z(z); X is trig ('sin'|'cos', scaled by K)."""

    def __init__(self, c, trig, Y, Z):
        self.c, self.trig, self.Y, self.Z = c, trig, Y, Z

    def X(self, x, d=0):
        f = [np.sin, np.cos, lambda t: -np.sin(t), lambda t: -np.cos(t)]
        k0 = 0 if self.trig == "sin" else 1
        return K**d * f[(k0 + d) % 4](K * x)

    def __call__(self, x, y, z, dx=0, dy=0, dz=0):
        return self.c * self.X(x, dx) * self.Y.deriv(dy)(y) * self.Z.deriv(dz)(z)

    def laplacian(self, x, y, z):
        return self(x, y, z, dx=2) + self(x, y, z, dy=2) + self(x, y, z, dz=2)


y = Poly([0, 1])
one = Poly([1])
Yg = y**2 * (1 - y) ** 2
Zg = y * (1 - y)
# u = (g_y − h_z, −g_x, h_x)
U_TERMS = [
    [Sep(1.0, "sin", Yg.deriv(), Zg), Sep(-1.0, "cos", Zg, Yg.deriv())],
    [Sep(-K, "cos", Yg, Zg)],
    [Sep(-K, "sin", Zg, Yg)],
]
P_TERM = Sep(1.0, "cos", y - 0.5, y - 0.5)


def u_exact(x):
    return np.array([sum(t(*x) for t in comp) for comp in U_TERMS])


def grad_u_exact(x):
    return np.array(
        [[sum(t(*x, **{d: 1}) for t in comp) for d in ("dx", "dy", "dz")] for comp in U_TERMS]
    )


def force(x):
    grad_p = [P_TERM(*x, dx=1), P_TERM(*x, dy=1), P_TERM(*x, dz=1)]
    return np.array([-sum(t.laplacian(*x) for t in comp) + grad_p[i] for i, comp in enumerate(U_TERMS)])


def solve_level(n, grad_div=0.0):
    m = MeshTet.init_tensor(np.linspace(0, LX, n + 1), np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    # jiggle interior nodes by 15 % of the spacing so the mesh is not
    # structured (structured meshes superconverge in pressure)
    interior = np.setdiff1d(np.arange(m.nvertices), m.boundary_nodes())
    h = np.array([LX, 1.0, 1.0])[:, None] / n
    rng = np.random.default_rng(1)
    p = m.p.copy()
    p[:, interior] += 0.15 * h * rng.uniform(-1, 1, (3, interior.size))
    m = MeshTet(p, m.t)
    walls = m.facets_satisfying(
        lambda x: np.isclose(x[1], 0) | np.isclose(x[1], 1) | np.isclose(x[2], 0) | np.isclose(x[2], 1)
    )
    prob = assemble_stokes(m, body_cells=[], penalty=1.0, period=LX, no_slip_facets=walls, grad_div=grad_div)
    load = np.array(
        [asm(LinearForm(lambda v, w, i=i: force(w.x)[i] * v), prob.ubasis) for i in range(3)]
    )
    u, p = prob.expand(make_solver(prob, "direct").solve(prob.rhs(load=load)))
    eb = Basis(m, ElementTetP2(), intorder=6)
    pb = eb.with_element(ElementTetP1())

    @Functional
    def err_u(w):
        e = np.array([w[f"u{i}"] for i in range(3)]) - u_exact(w.x)
        return (e**2).sum(axis=0)

    @Functional
    def err_gu(w):
        g = np.array([w[f"u{i}"].grad for i in range(3)])
        return ((g - grad_u_exact(w.x)) ** 2).sum(axis=(0, 1))

    @Functional
    def err_p(w):
        return (w["p"] - P_TERM(*w.x) - w["c"]) ** 2

    @Functional
    def mean_diff(w):
        return w["p"] - P_TERM(*w.x)

    fields = {f"u{i}": eb.interpolate(u[i]) for i in range(3)}
    c = mean_diff.assemble(pb, p=pb.interpolate(p)) / LX  # box volume LX·1·1
    return (
        np.sqrt(err_u.assemble(eb, **fields)),
        np.sqrt(err_gu.assemble(eb, **fields)),
        np.sqrt(err_p.assemble(pb, p=pb.interpolate(p), c=c)),
    )


def rates(levels, grad_div=0.0):
    errs = np.array([solve_level(n, grad_div) for n in levels])
    return np.log(errs[:-1] / errs[1:]) / np.log(np.array(levels[1:]) / np.array(levels[:-1])), errs


def test_taylor_hood_rates_coarse():
    # 4 -> 8 cells per side (measured: 3.01, 1.79, 2.50).  Velocity orders are
    # within ±0.3 of the asymptotic 3 (L2) and 2 (H1) already.  The P1 pressure
    # approaches its order 2 from above on these coarse levels (2.50, then 2.27
    # for 8 -> 12): its check is one-sided, ≥ 2 − 0.2, with a cap that catches a
    # wrong sign or a broken pressure space.
    r, errs = rates([4, 8])
    assert abs(r[0, 0] - 3) < 0.3, (r, errs)
    assert abs(r[0, 1] - 2) < 0.3, (r, errs)
    assert 1.8 < r[0, 2] < 2.8, (r, errs)


@pytest.mark.slow
def test_taylor_hood_rates_fine():
    # 8 -> 16 cells per side is nearly asymptotic: ±0.2 on the velocity orders,
    # pressure within [1.8, 2.4] (still approaching 2 from above).
    r, errs = rates([8, 16])
    assert abs(r[0, 0] - 3) < 0.2, (r, errs)
    assert abs(r[0, 1] - 2) < 0.2, (r, errs)
    assert 1.8 < r[0, 2] < 2.4, (r, errs)


def test_plane_couette_with_moving_wall():
    # u = (y, 0, 0) between a wall at rest (y = 0) and one moving at x̂ (y = 1),
    # periodic in x, z faces natural (zero gradient, consistent with u(y)).
    # P2 reproduces the linear profile exactly, so the error is round-off
    # (1e-10 allows for the conditioning of the solve); the wall shear stress
    # (force per area on the top wall) is then exactly η_s = 1.
    m = MeshTet.init_tensor(np.linspace(0, LX, 5), np.linspace(0, 1, 5), np.linspace(0, 1, 4))
    walls = m.facets_satisfying(lambda x: np.isclose(x[1], 0) | np.isclose(x[1], 1))
    prob = assemble_stokes(m, body_cells=[], penalty=1.0, period=LX, no_slip_facets=walls)

    def wall(x):
        return np.vstack([x[1], 0 * x[1], 0 * x[1]])

    solver = make_solver(prob, "direct")
    u, p = prob.expand(solver.solve(prob.rhs(wall_velocity=wall)), wall_velocity=wall)
    x = prob.ubasis.doflocs
    assert np.abs(u[0] - x[1]).max() < 1e-10 and np.abs(u[1:]).max() < 1e-10
    assert np.abs(p).max() < 1e-10


def _mms_problem(n=4):
    m = MeshTet.init_tensor(np.linspace(0, LX, n + 1), np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    walls = m.facets_satisfying(
        lambda x: np.isclose(x[1], 0) | np.isclose(x[1], 1) | np.isclose(x[2], 0) | np.isclose(x[2], 1)
    )
    prob = assemble_stokes(m, body_cells=[], penalty=1.0, period=LX, no_slip_facets=walls)
    load = np.array([asm(LinearForm(lambda v, w, i=i: force(w.x)[i] * v), prob.ubasis) for i in range(3)])
    return prob, prob.rhs(load=load)


@pytest.mark.parametrize("kind", ["schur-cg", "minres"])
def test_iterative_solvers_match_direct(kind):
    # Same discrete system: the iterative solution must match the direct one to
    # the iteration tolerance (rtol 1e-10 on the residual; the velocity error is
    # bounded by that times the condition number of this small system, ~1e3).
    prob, rhs = _mms_problem()
    x_direct = make_solver(prob, "direct").solve(rhs)
    s = make_solver(prob, kind)
    x = s.solve(rhs)
    nu = 3 * prob.n_free
    assert np.linalg.norm(x[:nu] - x_direct[:nu]) < 1e-6 * np.linalg.norm(x_direct[:nu])
    cold = s.info["iterations"]
    assert cold > 0
    # pressure is pinned (all walls no-slip): compare after removing the mean
    p, pd = x[nu:] - x[nu:].mean(), x_direct[nu:] - x_direct[nu:].mean()
    assert np.linalg.norm(p - pd) < 1e-5 * np.linalg.norm(pd)
    # a warm start from the solution needs a small fraction of the iterations
    # (MINRES measures its residual in the preconditioned norm: a few, not zero)
    s.solve(rhs, x0=x)
    assert s.info["iterations"] <= max(2, cold // 4), (s.info["iterations"], cold)


def test_auto_solver_reports_its_choice():
    from fem_flag.fem.solvers import DIRECT_LIMIT, choose_solver

    prob, _ = _mms_problem()
    s = make_solver(prob, "auto")
    assert s.info["solver"] == choose_solver(prob.n_unknowns) == "direct"
    assert choose_solver(DIRECT_LIMIT + 1) == "schur-cg"
    with pytest.raises(ValueError, match="unknown solver"):
        make_solver(prob, "lu")


def test_direct_back_solves_are_bit_reproducible():
    # Restarts must continue bit-identically, so repeated back-solves of the
    # same right-hand side must agree exactly (not merely to round-off).
    prob, rhs = _mms_problem(6)
    s = make_solver(prob, "direct")
    x1, x2 = s.solve(rhs), s.solve(rhs)
    assert np.array_equal(x1, x2)


def test_grad_div_is_consistent():
    # The grad-div term g∫(∇·u)(∇·v) vanishes for the exact (divergence-free) solution, so the
    # velocity keeps its orders 3 (L2) and 2 (H1) on the coarse levels, within the same ±0.3 as
    # without it (an inconsistent term, e.g. a wrong sign of a coupling block, stalls the orders).
    r, errs = rates([4, 8], grad_div=1.0)
    assert abs(r[0, 0] - 3) < 0.3, (r, errs)
    assert abs(r[0, 1] - 2) < 0.3, (r, errs)


def test_plane_couette_with_moving_wall_and_grad_div():
    # The wall lifting carries the grad-div columns: u = (y, 0, 0) is divergence-free and in the
    # P2 space, so it stays exact to round-off with g = 10.
    m = MeshTet.init_tensor(np.linspace(0, LX, 5), np.linspace(0, 1, 5), np.linspace(0, 1, 4))
    walls = m.facets_satisfying(lambda x: np.isclose(x[1], 0) | np.isclose(x[1], 1))
    prob = assemble_stokes(m, body_cells=[], penalty=1.0, period=LX, no_slip_facets=walls, grad_div=10.0)

    def wall(x):
        return np.vstack([x[1], 0 * x[1], 0 * x[1]])

    u, _ = prob.expand(make_solver(prob, "direct").solve(prob.rhs(wall_velocity=wall)), wall_velocity=wall)
    x = prob.ubasis.doflocs
    assert np.abs(u[0] - x[1]).max() < 1e-10 and np.abs(u[1:]).max() < 1e-10


def _point_pair_divergence(g):
    """‖∇·u_h‖/‖∇u_h‖ of the flow of a contracting point-force pair (a dumbbell's spread loads)."""
    from fem_flag.fem.points import PointEvaluator

    n = 6
    m = MeshTet.init_tensor(np.linspace(0, LX, n + 1), np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    walls = m.facets_satisfying(
        lambda x: np.isclose(x[1], 0) | np.isclose(x[1], 1) | np.isclose(x[2], 0) | np.isclose(x[2], 1))
    prob = assemble_stokes(m, body_cells=[], penalty=1.0, period=LX, no_slip_facets=walls, grad_div=g)
    ev = PointEvaluator(m, period=LX)
    beads = np.array([[0.70, 0.45, 0.52], [0.78, 0.55, 0.47]])
    F = np.array([[1.0, 1.25, -0.6], [-1.0, -1.25, 0.6]])  # on the fluid: +F at bead 1, −F at bead 2
    load = ev.spread(F, located=ev.locate(beads), n_dofs=prob.n_u, basis_kind="P2")
    u, _ = prob.expand(make_solver(prob, "direct").solve(prob.rhs(load=load)))
    b = prob.ubasis

    grads = [b.interpolate(u[i]).grad for i in range(3)]
    div = sum(grads[i][i] for i in range(3))
    dx = b.dx
    return float(np.sqrt(np.sum(div**2 * dx)) / np.sqrt(sum(np.sum(gr**2 * dx) for gr in grads)))


def test_grad_div_reduces_the_divergence_of_point_forced_flow():
    # Taylor–Hood velocities are only weakly divergence-free; a point-forced flow has an element-scale
    # divergence (fem_flag.fem.stokes).  The grad-div term penalises ‖∇·u_h‖²: the relative
    # divergence must fall monotonically with g and by at least 2× at g = 10 (measured on the
    # spheroid's dumbbell flow: 8× in the shells next to the body; a term that is not assembled or
    # not coupled leaves it unchanged).
    r = [_point_pair_divergence(g) for g in (0.0, 1.0, 10.0)]
    assert r[0] > r[1] > r[2], r
    assert r[2] < 0.5 * r[0], r


def test_schur_cg_refuses_grad_div():
    m = MeshTet.init_tensor(np.linspace(0, LX, 3), np.linspace(0, 1, 3), np.linspace(0, 1, 3))
    prob = assemble_stokes(m, body_cells=[], penalty=1.0, period=LX, grad_div=1.0)
    with pytest.raises(ValueError, match="schur-cg cannot take grad_div"):
        make_solver(prob, "schur-cg")
