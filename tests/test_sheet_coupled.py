"""Two-way coupled dumbbells on the 2-D swimming sheet (fem_flag.polymer.sheet_coupled).

Exact checks (round-off): the load responses of the sheet solver against its own body-force
path, their linearity, zero net spread force, γ = 0 giving the Newtonian sheet.  Statistical check
(slow): at small Gd and De the coupled sheet's quasi-steady U/U_N against the Oldroyd-B sheet of
the same mesh.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from skfem import LinearForm, asm

from fem_flag.cases.sheet import sheet_solver
from fem_flag.mesh.sheet import sheet_mesh
from fem_flag.polymer.oldroyd import OldroydBSolver
from fem_flag.polymer.params import PolymerParams
from fem_flag.polymer.sheet_coupled import SheetDumbbells, run_sheet_dumbbells

B, D, H = 0.4 * math.pi, 0.02 * math.pi, 2 * math.pi  # the reference study's sheet (units 1/k)


def _scene(b=B):
    return SimpleNamespace(geometry=SimpleNamespace(amplitude=b, period=2 * math.pi),
                           flow=SimpleNamespace(penalty=1e-7))


@pytest.fixture(scope="module")
def coarse():
    """A coarse mesh of the paper's sheet (h_body 0.06 < thickness 0.063) and its Newtonian solver."""
    sm = sheet_mesh(amplitude=B, thickness=D, half_height=H, h_body=0.06, h_far=0.6, growth=0.5)
    return sm.mesh, sheet_solver(_scene(), sm.mesh)


def _params(**kw):
    base = dict(model="hookean", De=1.0, Gd=0.089, gamma=1.0, dumbbells=2000, seed=3, dt=0.01, t_end=0.05,
                region_radius=2.5)
    base.update(kw)
    return PolymerParams(**base)


def test_load_responses_equal_the_body_force_path(coarse):
    """A smooth force density f solved by the solver's own body-force path (η_p = 0) against
    load_responses of its assembled load ∫ f·φ: the same linear problem, two code paths."""
    mesh, newt = coarse

    def f(x):
        return np.array([np.cos(x[0]) * np.exp(-x[1] ** 2), 0.5 * np.sin(2 * x[0]) * np.exp(-(x[1] - 1) ** 2)])

    forced_sol = OldroydBSolver(mesh, eta_s=1.0, eta_p=0.0, lam=0.0, body_cells="body", penalty=1e-7,
                              body_velocity=lambda x: np.array([-1.0 + 0.0 * x[0], -B * np.cos(x[0])]),
                              period=2 * math.pi, dirichlet={"walls": [-1.0, 0.0]},
                              force_free_boundaries=["walls"], body_force=f, order=2)

    ub = newt.ub
    loads = np.stack([asm(LinearForm(lambda v, w, i=i: f(w.x)[i] * v), ub) for i in range(2)])
    (du, dW), = newt.load_responses([loads])
    scale = np.abs(forced_sol.u - newt.u).max()
    assert scale > 1e-3  # the force does move the fluid (the test can fail)
    # two direct solves of the same system with the penalty 1/ε = 1e7 in it: round-off ~1e-16/ε ~ 1e-9
    # of the O(1) velocity (measured up to 3e-10, depending on the solver's state); bound 1e-8 |u|
    np.testing.assert_allclose(newt.u + du, forced_sol.u, rtol=0, atol=1e-8 * np.abs(newt.u).max())
    # W comes from the penalty force (1/ε)∫_B (u − u_B) with ε = 1e-7: O(1) differences divided by
    # 1e-7 carry ~1e-16/1e-7 ~ 1e-9 relative round-off of U (measured 1.3e-10 U_N); 1e-8 U_N bound
    assert abs(newt.free_velocity + dW - forced_sol.free_velocity) <= 1e-8 * abs(newt.free_velocity)
    assert abs(dW) > 1e-4  # and changes the swimming speed


def test_load_responses_are_linear(coarse):
    _, newt = coarse
    rng = np.random.default_rng(1)
    n = newt.Pu.shape[0]
    L1, L2 = rng.standard_normal((2, n)), rng.standard_normal((2, n))
    r1, r2, r12 = newt.load_responses([L1, L2, 2 * L1 - 3 * L2])
    s = np.abs(r12[0]).max()
    np.testing.assert_allclose(2 * r1[0] - 3 * r2[0], r12[0], rtol=0, atol=1e-10 * s)  # round-off of one LU
    assert abs(2 * r1[1] - 3 * r2[1] - r12[1]) <= 1e-10 * max(abs(r12[1]), 1e-12)
    with pytest.raises(ValueError, match="shape"):
        newt.load_responses([np.zeros((3, n))])


def test_spread_loads_sum_to_zero_and_beads_stay_out_of_the_sheet(coarse):
    _, newt = coarse
    eng = SheetDumbbells(newt, B, D, H, _params())
    rng = np.random.default_rng(0)
    rc, Q = eng.initial_state(rng)
    cells = [None, None]
    for k in range(5):
        eng.step(rc, Q, cells, rng, k)
    beads = eng._beads(rc, Q)
    e = beads[:, 1] - B * np.sin(beads[:, 0])
    assert np.all(np.abs(e) >= D / 2) and np.all(np.abs(beads[:, 1]) <= H)
    n = rc.shape[0]
    assert np.all(np.sign(e[:n]) == np.sign(e[n:]))  # no connector through the sheet
    locs = [eng.locate(eng._beads(rc[a:b], Q[a:b])) for a, b in ((0, n // 2), (n // 2, n))]
    loads = eng.loads(Q, locs)
    scale = eng.c * np.abs(Q).max() * n
    for L in loads:  # ±c F̂ per dumbbell and a partition of unity: zero net force to round-off
        assert np.abs(L.sum(axis=1)).max() <= 1e-13 * scale
        assert np.abs(L).max() > 1e-6 * scale / n


def test_gamma_zero_is_the_newtonian_sheet(coarse):
    """γ = 0: the dumbbells exert no force, U = U_N at every step (bit for bit up to the sum of
    zero responses); γ = 1e-6: within 1e-5 of U_N (the departure is linear in γ and below 0.5 U_N
    at γ = 1 with these 2000 dumbbells, noise included)."""
    _, newt = coarse
    r0 = run_sheet_dumbbells(newt, B, D, H, _params(gamma=0.0))
    np.testing.assert_allclose(r0["series"]["U_over_U_N"], 1.0, rtol=0, atol=1e-14)
    r1 = run_sheet_dumbbells(newt, B, D, H, _params(gamma=1e-6))
    dev = np.abs(r1["series"]["U_over_U_N"] - 1.0)
    assert dev.max() < 1e-5 and dev.max() > 0  # the dumbbells do act (the test can fail)
    big = run_sheet_dumbbells(newt, B, D, H, _params(gamma=1.0))
    assert np.abs(big["series"]["U_over_U_N"] - 1.0).max() < 0.5


def test_rejects_unsupported_settings(coarse):
    _, newt = coarse
    with pytest.raises(ValueError, match="iterations"):
        SheetDumbbells(newt, B, D, H, _params(iterations=2))
    with pytest.raises(ValueError, match="control_variate"):
        SheetDumbbells(newt, B, D, H, _params(control_variate=True))
    with pytest.raises(ValueError, match="region_radius"):
        SheetDumbbells(newt, B, D, H, _params(region_radius=1.0))


def _sheet_scene(**polymer):
    from fem_flag.scene import scene_from_dict

    p = {"model": "hookean", "De": 1.0, "Gd": 0.089, "gamma": 1.0, "dumbbells": 1000, "region_radius": 2.5}
    p.update(polymer)
    return scene_from_dict({"geometry": {"kind": "sheet", "amplitude": B}, "mesh": {"h_body": 0.06, "h_far": 0.6},
                            "polymer": p, "time": {"dt": 0.01, "t_end": 0.1}})


def test_sheet_dumbbell_scene_runs_and_validates():
    from fem_flag import run

    r = run(_sheet_scene())
    o = r.observables
    assert {"U_N", "U", "U_se", "U_over_U_N", "U_over_U_N_se"} <= set(o)
    assert o["U_over_U_N"] == pytest.approx(o["U"] / o["U_N"], rel=1e-12)
    assert r.series["t"].size == 10 and r.fields["tau_p_trace"].shape == (r.body_mesh.mesh.p.shape[1],)
    for bad, needle in (({"iterations": 2}, "iterations"), ({"control_variate": True}, "control_variate"),
                        ({"region_radius": 1.0}, "region_radius"), ({"region_radius": 7.0}, "region_radius")):
        with pytest.raises(ValueError, match=needle):
            _sheet_scene(**bad)


@pytest.mark.slow
def test_one_way_dumbbell_stress_matches_oldroyd_b_away_from_the_sheet():
    """Dumbbells in the Newtonian sheet flow (one-way: independent dumbbells) against the Oldroyd-B
    stress at γ = 0.01 (its feedback on the flow is 1 % of the stress change), both from rest to
    t = 1 at De = 1, compared at the dumbbells' mid-points in bands 0.2 < ±(y − b sin x) < 1.5.

    Tolerance per band: 4 standard errors of the band mean (the dumbbells are independent) plus
    0.03 |τ| (model error: the Euler–Maruyama bias O(dτ) = 1 % of the stress, the Oldroyd-B
    feedback 1 %, its P1 stress evaluated at points ~0.5 %).  Measured (N = 10⁵): tr τ 0.4865 /
    0.4496, 0.3468 / 0.3467, 0.2353 / 0.2275 (BD / OB) on the upper side.  Closer to the sheet,
    within one dumbbell size (|Q| ≈ Gd = 0.089), the wall confines the connectors and the two
    differ by O(1) (measured in 0.03–0.1: −0.32 against +0.54): asserted too, so that a change
    of that finite-size layer is seen."""
    sm = sheet_mesh(amplitude=B, thickness=D, half_height=H, h_body=0.05, h_far=0.4, growth=0.3)
    newt = sheet_solver(_scene(), sm.mesh)
    p = _params(dumbbells=60000, t_end=1.0, seed=5)
    eng = SheetDumbbells(newt, B, D, H, p, feedback=False)
    rng = np.random.default_rng(5)
    rc, Q = eng.initial_state(rng)
    cells = [None, None]
    for k in range(p.n_steps):
        eng.step(rc, Q, cells, rng, k)
    ob = sheet_solver(_scene(), sm.mesh, eta_p=0.01, lam=1.0)
    while (h := ob.next_step(1.0, 0.05)) is not None:
        ob.step(h)
    loc = eng.evaluator.locate(np.ascontiguousarray(rc[:, :2]))
    tau = ob.tau / 0.01  # per unit γ: units η_p ω, as the dumbbells' (Q F − δ)/De
    ob_tr = eng.evaluator.evaluate(tau[0, 0] + tau[1, 1], loc, "P1")
    bd_tr = (Q[:, 0] ** 2 + Q[:, 1] ** 2 - 2.0) / p.De
    off = rc[:, 1] - B * np.sin(rc[:, 0])
    for side in (1.0, -1.0):
        for lo, hi in ((0.2, 0.4), (0.4, 0.8), (0.8, 1.5)):
            sel = (side * off > lo) & (side * off < hi)
            se = bd_tr[sel].std(ddof=1) / math.sqrt(sel.sum())
            ref = ob_tr[sel].mean()
            assert abs(bd_tr[sel].mean() - ref) <= 4 * se + 0.03 * abs(ref), (side, lo, hi)
        near = (side * off > 0.03) & (side * off < 0.1)
        assert ob_tr[near].mean() - bd_tr[near].mean() > 0.3  # the confined layer


def test_fene_sheet_keeps_connectors_in_the_ball(coarse):
    """FENE (b = 10, close to the paper start |Q|² = 3): Öttinger's corrector keeps |Q̂|² < b for
    every dumbbell at every step, the run is finite, and γ = 0 is the Newtonian sheet exactly."""
    _, newt = coarse
    p = _params(model="fene", b=10.0, De=1.0, t_end=0.1)
    eng = SheetDumbbells(newt, B, D, H, p)
    rng = np.random.default_rng(2)
    rc, Q = eng.initial_state(rng)
    cells = [None, None]
    U = []
    for k in range(p.n_steps):
        U.append(eng.step(rc, Q, cells, rng, k))
        assert (Q ** 2).sum(axis=1).max() < 10.0
    assert np.all(np.isfinite(U)) and np.abs(np.array(U) / eng.U_N - 1).max() < 0.5
    r0 = run_sheet_dumbbells(newt, B, D, H, _params(model="fene", b=10.0, gamma=0.0, t_end=0.03))
    np.testing.assert_allclose(r0["series"]["U_over_U_N"], 1.0, rtol=0, atol=1e-14)
