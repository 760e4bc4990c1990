"""Verification of the Oldroyd-B solver (fem_flag.polymer.oldroyd).

1. Start-up of plane Couette flow (homogeneous shear, 2-D, periodic in x)
   against the analytic upper-convected Maxwell curves
       τ_xy = η_p γ̇ (1 − e^{−t/λ}),   N1 = τ_xx − τ_yy = 2 η_p λ γ̇² (1 − e^{−t/λ}(1 + t/λ)).
   (With (∇u)_xy = γ̇: dτ_xy/dt = γ̇ τ_yy + (η_p γ̇ − τ_xy)/λ with τ_yy ≡ 0, and
   dτ_xx/dt = 2 γ̇ τ_xy − τ_xx/λ; integrating gives the curves above.)  Without
   inertia the velocity stays linear, which P2 holds exactly, so the only error is
   the time stepping: observed order 1 (BDF1) and 2 (BDF2).
2. Limits: λ → 0 recovers Newtonian η_s + η_p; η_p → 0 recovers the solvent.
3. Manufactured steady solution on the unit square: observed rates in u and τ.
4. (slow) drag on the confined cylinder at Wi = 0 against the published value.
"""

import numpy as np
import pytest
from skfem import MeshTri

from fem_flag.polymer.oldroyd import OldroydBSolver, ViscoelasticBreakdown


# --------------------------------------------------------------------------- shear start-up
def couette_mesh(n=4):
    m = MeshTri.init_tensor(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    return m.with_boundaries({"bottom": lambda x: np.isclose(x[1], 0), "top": lambda x: np.isclose(x[1], 1)})


def startup_errors(dt, order, t_end=2.0, lam=1.0, eta_p=1.0, gdot=1.0):
    s = OldroydBSolver(
        couette_mesh(), eta_s=1.0, eta_p=eta_p, lam=lam, period=1.0, order=order,
        dirichlet={"bottom": [0.0, 0.0], "top": [gdot, 0.0]},
    )
    err_xy, err_n1 = [], []
    while s.time < t_end - 1e-12:
        s.step(dt)
        t = s.time
        T = s.tau
        err_xy.append(np.abs(T[0, 1] - eta_p * gdot * (1 - np.exp(-t / lam))).max())
        n1 = 2 * eta_p * lam * gdot**2 * (1 - np.exp(-t / lam) * (1 + t / lam))
        err_n1.append(np.abs(T[0, 0] - T[1, 1] - n1).max())
    # the stress is homogeneous: spread across nodes at round-off
    assert np.ptp(s.tau[0, 1]) < 1e-10
    return max(err_xy), max(err_n1), s


@pytest.mark.parametrize("order", [1, 2])
def test_shear_startup_against_analytic(order):
    e1 = startup_errors(0.04, order)
    e2 = startup_errors(0.02, order)
    rate_xy = np.log2(e1[0] / e2[0])
    rate_n1 = np.log2(e1[1] / e2[1])
    # observed order within 0.25 of the scheme's order: BDF2 starts with one BDF1 step and
    # at dt/λ = 0.02–0.04 shows 1.8–1.9 (BDF1: 0.99–1.0)
    assert abs(rate_xy - order) < 0.25 and abs(rate_n1 - order) < 0.25, (rate_xy, rate_n1)
    # absolute size: BDF1 max error ≈ (dt/2λ)·max(t e^{-t/λ})/λ·η_pγ̇ = dt/(2e) ≈ 0.0037 on τ_xy at
    # dt = 0.02; BDF2 is dominated by its BDF1 first step, local error η_pγ̇dt²/(2λ²) = 2e-4
    # (measured 2.7e-4)
    bound = 0.01 if order == 1 else 5e-4
    assert e2[0] < bound and e2[1] < 2 * bound
    # the Stokes block is constant and the velocity steady: at most one stress factorization
    # per distinct operator (BDF2: its BDF1 start step, then the BDF2 operator, which the
    # default GMRES path solves with the first LU as preconditioner)
    assert 1 <= e2[2].stress_factorizations <= order


def test_conformation_monitor_and_breakdown():
    # homogeneous shear: c = I + λτ/η_p has det(c) = 1 + (λτ_xx/η_p) − (λτ_xy/η_p)²·… > 0, and
    # at steady state eig_min = 1 + Wi² − Wi sqrt(Wi² + 1)·… : check the monitored value
    # against the eigenvalues of the exact steady c = [[1 + 2Wi², Wi], [Wi, 1]]
    _, _, s = startup_errors(0.05, 2, t_end=12.0)
    wi = 1.0
    exact = np.linalg.eigvalsh(np.array([[1 + 2 * wi**2, wi], [wi, 1.0]]))[0]
    # e^{-12} transient + BDF2 error at dt = 0.05: 1e-4
    assert s.check() == pytest.approx(exact, abs=1e-4)
    # a threshold above the actual minimum must raise the named error, not return NaNs
    s.breakdown_eigenvalue = exact + 0.01
    with pytest.raises(ViscoelasticBreakdown, match="positive definiteness") as info:
        s.check()
    assert info.value.time == pytest.approx(s.time)


def _log_startup_errors(dt, gdot):
    # the first-order Lie step, whose measured errors the test below quotes
    s = OldroydBSolver(couette_mesh(), eta_s=1.0, eta_p=1.0, lam=1.0, period=1.0, log_conformation=True,
                       log_splitting="lie", dirichlet={"bottom": [0.0, 0.0], "top": [gdot, 0.0]})
    err = []
    while s.time < 4.0 - 1e-12:
        s.step(dt)
        t, T = s.time, s.tau
        n1 = 2 * gdot**2 * (1 - np.exp(-t) * (1 + t))
        err.append(max(np.abs(T[0, 1] - gdot * (1 - np.exp(-t))).max(), np.abs(T[0, 0] - T[1, 1] - n1).max()))
    assert np.ptp(s.tau[0, 1]) < 1e-10  # homogeneous to round-off
    return max(err)


def test_log_conformation_shear_startup_against_analytic():
    # In homogeneous shear u·∇ψ = 0, so only the local step acts: its Padé propagator is exact for the
    # nilpotent shear gradient and the midpoint rule for the relaxation integral is second order, so
    # the scheme is second order here although the splitting is first order in general.
    # Measured (Wi = 3): 3.9e-4, 9.8e-5, 2.5e-5 on τ_xy-or-N1 at dt = 0.04, 0.02, 0.01.
    e = [_log_startup_errors(dt, 3.0) for dt in (0.04, 0.02)]
    assert abs(np.log2(e[0] / e[1]) - 2) < 0.2, e
    assert e[1] < 1e-3


def test_log_conformation_poiseuille_converges():
    # Fully developed Poiseuille flow (periodic channel, body force): τ_xy = η_p γ̇, τ_xx = 2λη_p γ̇²,
    # τ_yy = 0 exactly.  The τ formulation holds the linear τ_xy exactly in P1; the log formulation
    # carries log c, which is not polynomial, so its error is O(h²) (measured 0.0296 → 0.0077 on
    # τ_xx for 8 → 16 cells across, Lie step).  Observed order ≥ 1.7.
    errs = []
    for n in (8, 16):
        m = MeshTri.init_tensor(np.linspace(0, 1, n // 2 + 1), np.linspace(-1, 1, n + 1))
        m = m.with_boundaries({"bottom": lambda x: np.isclose(x[1], -1), "top": lambda x: np.isclose(x[1], 1)})
        s = OldroydBSolver(m, eta_s=0.5, eta_p=0.5, lam=1.0, period=1.0, log_conformation=True,
                           log_splitting="lie", dirichlet={"bottom": [0, 0], "top": [0, 0]},
                           body_force=lambda x: np.array([2.0 + 0 * x[0], 0 * x[0]]))
        s.run(15.0, 0.05, monitor_every=50)
        gd = -2.0 * s.sb.doflocs[1]
        errs.append(np.abs(s.tau[0, 0] - gd**2).max())
    assert np.log2(errs[0] / errs[1]) > 1.7, errs
    assert errs[1] < 0.01


def test_log_conformation_arguments():
    with pytest.raises(ValueError, match="lam > 0"):
        OldroydBSolver(couette_mesh(2), eta_s=1, eta_p=1, lam=0, log_conformation=True)
    with pytest.raises(ValueError, match="order=1"):
        OldroydBSolver(couette_mesh(2), eta_s=1, eta_p=1, lam=1, order=2, log_conformation=True)
    with pytest.raises(ValueError, match="log_splitting must be one of"):
        OldroydBSolver(couette_mesh(2), eta_s=1, eta_p=1, lam=1, log_conformation=True, log_splitting="marchuk")
    with pytest.raises(ValueError, match="needs log_conformation=True"):
        OldroydBSolver(couette_mesh(2), eta_s=1, eta_p=1, lam=1, log_splitting="strang")
    # unset, the splitting is the log form's default, Strang, and "lie" (none) for the stress form
    assert OldroydBSolver(couette_mesh(2), eta_s=1, eta_p=1, lam=1, log_conformation=True).log_splitting == "strang"
    assert OldroydBSolver(couette_mesh(2), eta_s=1, eta_p=1, lam=1).log_splitting == "lie"


def _cavity_log(dt, splitting, n=8, t_end=1.0):
    """Log form in the unit square (no-slip walls) driven from rest by the body force
    20 (sin²πx sin 2πy, −sin 2πx sin²πy): a vortex that carries the stress around, so that
    advection and the local step do not commute and the splitting error is seen (max |ψ| ≈ 2.1,
    min eig c ≈ 0.30 at t = 1)."""
    m = MeshTri.init_tensor(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    m = m.with_boundaries({"walls": lambda x: np.isclose(x[0] * (1 - x[0]) * x[1] * (1 - x[1]), 0)})
    force = lambda x: 20.0 * np.array([np.sin(np.pi * x[0]) ** 2 * np.sin(2 * np.pi * x[1]),
                                       -np.sin(2 * np.pi * x[0]) * np.sin(np.pi * x[1]) ** 2])
    s = OldroydBSolver(m, eta_s=0.5, eta_p=0.5, lam=1.0, log_conformation=True, dirichlet={"walls": [0, 0]},
                       body_force=force, log_splitting=splitting)
    s.run(t_end, dt, monitor_every=1000)
    return s.psi_r


def test_log_conformation_strang_is_second_order_in_time():
    # Both splittings converge to the same semi-discrete limit (the Strang step projects its
    # local steps with the SUPG weight the Lie step's advection solve uses), so one Strang run
    # at dt = 1/400 is the reference for both.  Measured (max |ψ − ψ_ref| at t = 1):
    #   Lie    dt 0.05, 0.025, 0.0125: 0.151, 0.0761, 0.0388 (orders 0.99, 0.97)
    #   Strang                          6.5e-3, 1.6e-3, 4.1e-4 (orders 2.06, 1.94)
    # The reference's own error (≈ 4.1e-4·(0.0025/0.0125)² = 1.6e-5) is 1 % of Strang's error at
    # dt = 0.025, so it shifts the observed order by < 0.02; the bounds (≥ 1.8 for Strang, 1 ± 0.2
    # for Lie) leave room for the pre-asymptotic 0.06 seen between these step pairs.
    ref = _cavity_log(1 / 400, "strang")
    err = {sp: [np.abs(_cavity_log(dt, sp) - ref).max() for dt in (0.05, 0.025)] for sp in ("lie", "strang")}
    order = {sp: np.log2(e[0] / e[1]) for sp, e in err.items()}
    assert order["strang"] >= 1.8 and abs(order["lie"] - 1) < 0.2, (order, err)
    # and it wins at equal dt: measured 0.0016 against 0.076 at dt = 0.025 (a factor 48)
    assert err["strang"][1] < err["lie"][1] / 10, err


# --------------------------------------------------------------------------- limits
@pytest.fixture(scope="module")
def channel():
    from fem_flag.mesh.channel import cylinder_channel_mesh

    # coarse (2 k triangles): the limits compare two solutions on the same mesh
    return cylinder_channel_mesh(h_cyl=0.1, h_far=0.5, growth=0.3, upstream=15, downstream=25).mesh


def _inflow(x):
    return np.array([1.5 * (1 - x[1] ** 2 / 4), 0 * x[1]])


BC = {"inlet": _inflow, "walls": [0.0, 0.0], "cylinder": [0.0, 0.0]}


def test_limits_newtonian(channel):
    newt = OldroydBSolver(channel, eta_s=1.0, eta_p=0.0, lam=0.0, dirichlet=BC)
    Kn = newt.force("cylinder")[0]
    dev = []
    for lam in (1e-2, 1e-3):
        s = OldroydBSolver(channel, eta_s=0.59, eta_p=0.41, lam=lam, dirichlet=BC)
        s.steady(dt=0.05, tol=1e-9)
        dev.append(abs(s.force("cylinder")[0] - Kn) / Kn)
        du = np.abs(s.u - newt.u).max() / np.abs(newt.u).max()
    # λ → 0: the deviation falls at least linearly in λ (ratio >= 5 for a factor 10) ...
    assert dev[1] < dev[0] / 5, dev
    # ... and at Wi = 1e-3 the drag is Newtonian to 1e-4 and the velocity to 3e-3 (max norm):
    # at λ = 0 the discrete DEVSS-G and Newtonian forms differ by η_p∫Gᵀ:∇v, a discrete
    # grad-div-like O(h²) term: measured 2.2e-5 (drag) and 1.1e-3 (velocity) on this mesh
    assert dev[1] < 1e-4 and du < 3e-3
    # η_p → 0 with λ = 0.3 (Wi = 0.3, where this coarse mesh keeps c positive definite;
    # at Wi = 1 it does not and the solver stops with ViscoelasticBreakdown): the solvent, to O(η_p)
    s = OldroydBSolver(channel, eta_s=1.0, eta_p=1e-6, lam=0.3, dirichlet=BC)
    s.run(3.0, 0.1)
    assert s.force("cylinder")[0] == pytest.approx(Kn, rel=1e-5)


@pytest.mark.parametrize("splitting", ["lie", "strang"])
def test_log_conformation_holds_where_the_stress_form_breaks(channel, splitting):
    # Wi = 1 on this coarse mesh: the τ form loses positive definiteness (measured at t = 1.5 with
    # dt = 0.1) and stops with the named reason; the log form keeps c = e^ψ SPD by construction, in
    # either splitting, and reaches t = 3 with a finite drag (measured 133.4 with Lie; this 2 k-triangle
    # mesh is far too coarse for the stress layers at Wi = 1, which is why the τ form breaks: the
    # number is not a benchmark value).
    kw = dict(eta_s=0.59, eta_p=0.41, lam=1.0, dirichlet=BC)
    with pytest.raises(ViscoelasticBreakdown, match="positive definiteness"):
        OldroydBSolver(channel, **kw).run(3.0, 0.1, monitor_every=5)
    s = OldroydBSolver(channel, log_conformation=True, log_splitting=splitting, **kw)
    s.run(3.0, 0.1, monitor_every=5)
    assert 0 < s.monitor.min_eig[-1] < 1 and np.isfinite(s.force("cylinder")[0])


# --------------------------------------------------------------------------- manufactured solution
ETA_S, ETA_P, LAM = 1.0, 0.5, 0.2
#: velocity amplitude: λ·max|∇u| ≈ λ·A·π² ≈ 0.4 keeps the local Weissenberg number below the
#: extensional blow-up λε̇ = 1/2 of Oldroyd-B (with A = 1 the steady problem has no bounded solution)
AMP = 0.2
PI = np.pi


def u_ex(x):
    """u = curl ψ, ψ = sin²(πx) sin²(πy): divergence free, u = ∇u·n… = 0 on ∂Ω (no inflow boundary)."""
    X, Y = x[0], x[1]
    ux = AMP * 2 * PI * np.sin(PI * X) ** 2 * np.sin(PI * Y) * np.cos(PI * Y)
    uy = -AMP * 2 * PI * np.sin(PI * X) * np.cos(PI * X) * np.sin(PI * Y) ** 2
    return np.array([ux, uy])


def p_ex(x):
    return np.cos(PI * x[0]) * np.cos(PI * x[1])


def tau_ex(x):
    """An arbitrary smooth symmetric stress (xx, xy, yy); not tied to u (sources absorb the rest)."""
    X, Y = x[0], x[1]
    return np.array([1 + X * Y + np.sin(PI * X), np.sin(PI * X) * Y, np.cos(PI * Y) * X])


def _d(f, x, k, h=1e-5):
    """Central difference ∂f/∂x_k: error ~h² f''' ≈ 1e-9, far below the FE errors measured."""
    e = np.zeros((x.shape[0],) + (1,) * (x.ndim - 1))
    e[k] = h
    return (f(x + e) - f(x - e)) / (2 * h)


def _sym(t):
    return np.array([[t[0], t[1]], [t[1], t[2]]])


def body_force(x):
    lap = sum((_d(lambda y: _d(u_ex, y, k, 1e-4), x, k, 1e-4)) for k in range(2))
    gp = np.array([_d(p_ex, x, 0), _d(p_ex, x, 1)])
    div_tau = np.array(
        [_d(lambda y: _sym(tau_ex(y))[i, 0], x, 0) + _d(lambda y: _sym(tau_ex(y))[i, 1], x, 1) for i in range(2)]
    )
    return -ETA_S * lap + gp - div_tau


def stress_source(x):
    u = u_ex(x)
    L = np.array([[_d(lambda y: u_ex(y)[i], x, j) for j in range(2)] for i in range(2)])  # L_ij = ∂_j u_i
    T = _sym(tau_ex(x))
    adv = sum(u[k] * _d(lambda y: _sym(tau_ex(y)), x, k) for k in range(2))
    LT = np.einsum("ik...,kj...->ij...", L, T)
    r = T + LAM * (adv - LT - np.swapaxes(LT, 0, 1)) - ETA_P * (L + np.swapaxes(L, 0, 1))
    return np.array([r[0, 0], r[0, 1], r[1, 1]])


def mms_errors(n):
    m = MeshTri.init_tensor(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    # jiggle interior nodes (structured meshes superconverge)
    rng = np.random.default_rng(3)
    interior = np.setdiff1d(np.arange(m.nvertices), m.boundary_nodes())
    p = m.p.copy()
    p[:, interior] += 0.15 / n * rng.uniform(-1, 1, (2, interior.size))
    m = MeshTri(p, m.t).with_boundaries({"all": lambda x: np.ones(x.shape[1], bool)})
    s = OldroydBSolver(
        m, eta_s=ETA_S, eta_p=ETA_P, lam=LAM, dirichlet={"all": [0.0, 0.0]},
        body_force=body_force, stress_source=stress_source,
        # the manufactured τ is not a polymer stress (c = I + λτ/η_p is not positive
        # definite everywhere): switch the breakdown check off
        breakdown_eigenvalue=-np.inf,
    )
    s.steady(dt=1.0, tol=1e-11)
    ub, sb = s.ub, s.sb
    xq = np.asarray(ub.global_coordinates())
    u, tau = s.u, s.tau
    eu = sum((np.asarray(ub.interpolate(u[i])) - u_ex(xq)[i]) ** 2 for i in range(2))
    L = np.array([[_d(lambda y: u_ex(y)[i], xq, j) for j in range(2)] for i in range(2)])
    egu = sum((ub.interpolate(u[i]).grad[j] - L[i, j]) ** 2 for i in range(2) for j in range(2))
    te = tau_ex(xq)
    et = sum((np.asarray(sb.interpolate(tau[i, j])) - te[c]) ** 2 * (2 if i != j else 1)
             for c, (i, j) in enumerate([(0, 0), (0, 1), (1, 1)]))
    dx = ub.dx
    return np.sqrt((eu * dx).sum()), np.sqrt((egu * dx).sum()), np.sqrt((et * dx).sum())


def test_manufactured_solution_rates():
    errs = np.array([mms_errors(n) for n in (8, 16, 32)])
    rates = np.log2(errs[:-1] / errs[1:])
    # expected with P2/P1/P1: u O(h³) in L2, ∇u O(h²), τ O(h²) in L2 on smooth data (SUPG
    # costs at most h^½ in theory).  Observed on jiggled meshes 8→16→32: 3.05/2.99, 1.94/1.99,
    # 2.53/2.19.  Asserted 0.3 below the expected rate (pre-asymptotic meshes).
    assert rates[-1][0] > 3.0 - 0.3, rates  # u, L2
    assert rates[-1][1] > 2.0 - 0.3, rates  # ∇u, L2
    assert rates[-1][2] > 2.0 - 0.3, rates  # τ, L2
    # and the errors are small in absolute terms (catches a consistent but wrong source term):
    # measured 3.4e-5 (u) and 6.9e-4 (τ) at n = 32
    assert errs[-1][2] < 2e-3 and errs[-1][0] < 1e-4


# --------------------------------------------------------------------------- benchmark (slow)
@pytest.mark.slow
def test_cylinder_newtonian_drag_converges():
    from fem_flag.mesh.channel import cylinder_channel_mesh

    K = []
    for h in (0.1, 0.05, 0.025):
        m = cylinder_channel_mesh(h_cyl=h, h_far=min(0.5, 8 * h), growth=0.3, upstream=15, downstream=25).mesh
        K.append(OldroydBSolver(m, eta_s=1.0, eta_p=0.0, lam=0.0, dirichlet=BC).force("cylinder")[0])
    # published K(Wi = 0) = 132.358 (Alves, Pinho & Oliveira 2001, JNNFM 97, 207; Hulsen,
    # Fattal & Kupferman 2005, JNNFM 127, 27): the polygonal cylinder gives an O(h²) error,
    # measured 0.32, 0.083, 0.023
    assert abs(K[-1] - 132.358) < 0.05
    assert abs(K[-2] - 132.358) / abs(K[-1] - 132.358) > 3  # second order in h


def test_advection_drift_carries_the_stress():
    # With u ≈ 0 (η_p and the stress ~1e-9 drive no flow) and a drift d, the constitutive equation
    # is λ(∂τ/∂t + d·∇τ) + τ = 0: a stress bump moves at d and decays as e^{−t/λ}.  Checked on a
    # periodic strip: the circular centroid of τ_xx after t = 1 sits at x0 + d t to 1 % of the period
    # (SUPG and BDF2 diffuse the bump but keep its centre; the grid spacing is 1/48), the peak
    # decayed by about e^{−1} (within 25 %: the same diffusion flattens it).
    m = MeshTri.init_tensor(np.linspace(0, 1, 49), np.linspace(0, 0.25, 4))
    m = m.with_boundaries({"bottom": lambda x: np.isclose(x[1], 0), "top": lambda x: np.isclose(x[1], 0.25)})
    d = 0.2
    s = OldroydBSolver(m, eta_s=1.0, eta_p=1e-9, lam=1.0, period=1.0, order=2,
                       dirichlet={"bottom": [0.0, 0.0], "top": [0.0, 0.0]}, advection_drift=[d, 0.0])
    x = s.sb.doflocs[0]
    bump = 1e-9 * np.exp(-0.5 * ((x - 0.3) / 0.06) ** 2)
    w = np.asarray(s.Ps.sum(axis=0)).ravel()
    s.tau_r[0] = (s.Ps.T @ bump) / w
    s.run(1.0, 0.01, monitor_every=50)
    txx = s.tau[0, 0]
    ang = np.angle(np.sum(txx * np.exp(2j * np.pi * x)))
    centre = (ang / (2 * np.pi)) % 1.0
    assert abs(centre - (0.3 + d)) < 0.01, centre
    assert np.exp(-1) * 0.75 < txx.max() / 1e-9 < np.exp(-1) * 1.25, txx.max()
    assert np.abs(s.u).max() < 1e-7


# --------------------------------------------------------------------------- scenes
OB_HELIX = {"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
            "mesh": {"h_body": 0.1, "h_far": 1.0}}


@pytest.fixture(scope="module")
def ob_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("meshes")


def _ob_scene(gamma, De, dt, t_end):
    from fem_flag.scene import scene_from_dict

    return scene_from_dict({**OB_HELIX, "polymer": {"model": "oldroyd-b", "De": De, "gamma": gamma},
                            "time": {"dt": dt, "t_end": t_end}})


def test_oldroyd_scene_without_polymer_is_the_newtonian_core(ob_cache):
    # γ = 0: the Oldroyd-B solver's momentum operator is the core's Stokes operator (same P2/P1,
    # penalty, periodic merging), so N/N0 and U/U0 are 1 to the round-off of two factorizations
    from fem_flag import run

    o = run(_ob_scene(0.0, 0.5, 0.05, 0.1), cache_dir=ob_cache).observables
    assert abs(o["N_over_N0"] - 1) < 1e-9 and abs(o["U_over_U0"] - 1) < 1e-9, o
    assert o["min_conformation_eigenvalue"] == 1.0


def test_oldroyd_scene_small_de_is_newtonian_with_total_viscosity(ob_cache):
    # De = 0.01, averaged over t = 5–10 λ: a Newtonian fluid of viscosity 1 + γ everywhere, so the
    # held torque scales by 1 + γ and the force-free speed is unchanged.  Measured deviations 2e-5
    # (N) and 8e-5 (U): the DEVSS-G/P1 stress differs from η_p(∇u + ∇uᵀ) at O(h²) and the start-up
    # transient has decayed to e^{−5} at the window's start; bound 1e-3.
    from fem_flag import run

    o = run(_ob_scene(0.05, 0.01, 0.01, 0.1), cache_dir=ob_cache).observables
    assert abs(o["N_over_N0"] - 1.05) < 1e-3 and abs(o["U_over_U0"] - 1) < 1e-3, o


def test_oldroyd_scene_breakdown_stops_with_a_named_reason(ob_cache, tmp_path):
    # De = 20, γ = 1 with dt = 0.25 on the coarse helix loses the positive-definite conformation
    # within a few steps (measured: step 5, min eig −0.2): the run stops with that reason as a
    # PolymerBlowUp (CLI exit 3), not with NaNs
    from fem_flag import run
    from fem_flag.errors import PolymerBlowUp
    from fem_flag.scene import scene_from_dict

    scene = scene_from_dict({**OB_HELIX, "polymer": {"model": "oldroyd-b", "De": 20.0, "gamma": 1.0},
                             "time": {"dt": 0.25, "t_end": 5.0}})
    with pytest.raises(PolymerBlowUp) as e:
        run(scene, out=tmp_path, cache_dir=ob_cache)
    assert "positive definiteness" in e.value.reason and e.value.step >= 1
    # nothing computed is lost: the series up to the last good step, the reason and provenance
    import json

    b = json.loads((tmp_path / "breakdown.json").read_text())
    assert b["reason"] == "conformation lost positive definiteness" and b["min_eigenvalue"] < 0
    # failed_step (1-based) is the step whose state broke down; the series holds the steps before it
    assert len(b["series"]["t"]) == b["failed_step"] - 1 >= 1
    assert b["provenance"]["scene_hash"] == scene.hash() and b["newtonian"]["N0"] > 0


def test_log_conformation_kernel_matches_the_dense_formula():
    # fem_flag.kernels.conformation.local_step against the same formula written with numpy
    # (eigh, solve): random SPD conformations with eigenvalues over e^{±3} and gradients of size ~1,
    # 2-D and 3-D; agreement to round-off (1e-10 relative to |ψ|, Jacobi vs LAPACK).
    from fem_flag.kernels.conformation import exp_sym, local_step

    rng = np.random.default_rng(3)
    for d in (2, 3):
        n, dt, lam = 200, 0.05, 0.7
        A = rng.normal(size=(n, d, d))
        psi = 1.5 * (A + A.transpose(0, 2, 1))
        G = rng.normal(size=(n, d, d))
        w, V = np.linalg.eigh(psi)
        C = np.einsum("nij,nj,nkj->nik", V, np.exp(w), V)
        I = np.eye(d)
        F = np.linalg.solve(I - 0.5 * dt * G, I + 0.5 * dt * G)
        Fh = np.linalg.solve(I - 0.25 * dt * G, I + 0.25 * dt * G)
        e = np.exp(-dt / lam)
        Cs = e * np.einsum("nij,njk,nlk->nil", F, C, F) + (1 - e) * np.einsum("nij,nkj->nik", Fh, Fh)
        w2, V2 = np.linalg.eigh(0.5 * (Cs + Cs.transpose(0, 2, 1)))
        ref = np.einsum("nij,nj,nkj->nik", V2, np.log(w2), V2)
        out, wmm = np.empty_like(psi), np.empty((n, 2))
        local_step(psi, G, dt, lam, out, wmm)
        assert np.abs(out - ref).max() < 1e-10 * np.abs(ref).max()
        assert np.allclose(wmm[:, 0], w2[:, 0], rtol=1e-10) and np.allclose(wmm[:, 1], w2[:, -1], rtol=1e-10)
        E, wmax = np.empty_like(psi), np.empty(n)
        exp_sym(psi, E, wmax)
        assert np.abs(E - C).max() < 1e-10 * np.abs(C).max() and np.allclose(wmax, w[:, -1], rtol=1e-12)
    # c = I (ψ = 0, all eigenvalues equal) at rest stays I
    z = np.zeros((4, 3, 3))
    out, wmm = np.empty_like(z), np.empty((4, 2))
    local_step(z, np.zeros((4, 3, 3)), 0.1, 1.0, out, wmm)
    assert np.abs(out).max() < 1e-15


def test_log_conformation_strang_restores_exactly():
    # the Strang step reads uⁿ⁻¹, Gⁿ⁻¹ and the last step size: a solver restored from state()
    # continues bit-identically (the last step shortened, so that the step ratio enters)
    m = MeshTri.init_tensor(np.linspace(0, 1, 5), np.linspace(0, 1, 5))
    m = m.with_boundaries({"walls": lambda x: np.isclose(x[0] * (1 - x[0]) * x[1] * (1 - x[1]), 0)})
    kw = dict(eta_s=0.5, eta_p=0.5, lam=1.0, log_conformation=True, log_splitting="strang",
              dirichlet={"walls": [0, 0]}, body_force=lambda x: np.array([5 * np.sin(np.pi * x[1]), 0 * x[0]]))
    a = OldroydBSolver(m, **kw)
    a.run(0.3, 0.1)
    b = OldroydBSolver(m, **kw)
    b.restore(a.state())
    for s in (a, b):
        s.run(0.55, 0.1)
    assert np.array_equal(a.psi_r, b.psi_r) and np.array_equal(a.u, b.u) and a.time == b.time
