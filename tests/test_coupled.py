"""Two-way coupled dumbbells ↔ Stokes: weight, Newtonian limit, spreading, restart, blow-up, threads."""

from __future__ import annotations

import math

# Bit-identical restarts rely on reproducible back-solves: fem_flag.fem.solvers runs PARDISO's
# solve phase on one MKL thread (its multi-threaded solve differs between calls in the last bits).
import numba
import numpy as np
import pytest

from fem_flag.cases import couette_setup, coupled_setup
from fem_flag.errors import PolymerBlowUp, RestartMismatch
from fem_flag.io.checkpoint import read_checkpoint, restore_generator
from fem_flag.models.dumbbells import mesh_meta, params_from_scene, simulate
from fem_flag.polymer.engine import BLOW_UP_REASONS, CoupledEngine
from fem_flag.polymer.params import PolymerParams
from fem_flag.polymer.stress import helical_bins, kramers_kirkwood
from fem_flag.runner import simulate_coupled
from fem_flag.scene import scene_from_dict

COARSE = {"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
          "mesh": {"h_body": 0.1, "h_far": 1.0}}


@pytest.fixture(scope="module")
def helix(tmp_path_factory):
    scene = scene_from_dict(COARSE)
    return coupled_setup(scene, cache_dir=tmp_path_factory.mktemp("meshes"), solver_kind="direct")


def _params(**kw):
    base = dict(model="hookean", De=1.0, Gd=0.55, gamma=0.05, dumbbells=2000, seed=7, dt=0.02, t_end=0.06)
    base.update(kw)
    return PolymerParams(**base)


# ------------------------------------------------------------------------------------------------
def test_params_validation_names_the_parameter():
    for kw, name in [({"De": 0}, "De"), ({"Gd": -1}, "Gd"), ({"gamma": -0.1}, "gamma"),
                     ({"dumbbells": 0}, "dumbbells"), ({"dt": 0}, "dt"), ({"model": "fene"}, "b"),
                     ({"b": 10.0}, "b"), ({"iterations": 0}, "iterations"), ({"model": "x"}, "model"),
                     ({"seed": -1}, "seed"), ({"checkpoint_every": 0}, "checkpoint_every"),
                     ({"dt": 0.1, "t_end": 0.04}, "t_end"), ({"region_radius": math.nan}, "region_radius")]:
        with pytest.raises(ValueError, match=rf"PolymerParams\.{name} "):
            _params(**kw)


def test_params_from_scene_follow_the_same_rules():
    # PolymerParams.from_scene copies [polymer] and [time] (TimeSpec defaults without [time]); the
    # scene and PolymerParams share one set of rules, so both reject the same values by name
    from fem_flag.scene import SceneError, TimeSpec

    poly = {"model": "fene", "De": 0.5, "Gd": 0.3, "gamma": 0.1, "b": 40.0, "dumbbells": 700, "seed": 3,
            "iterations": 2, "checkpoint_every": 5, "control_variate": True, "self_exclusion": False}
    p = params_from_scene(scene_from_dict({**COARSE, "polymer": poly, "time": {"dt": 0.05, "t_end": 0.5}}))
    assert p == PolymerParams(**poly, dt=0.05, t_end=0.5) and p.n_steps == 10
    q = params_from_scene(scene_from_dict({**COARSE, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.5}}))
    assert (q.dt, q.t_end, q.b, q.region_radius) == (TimeSpec().dt, TimeSpec().t_end, None, 2.4)
    for key, value, section in [("De", math.inf, "polymer"), ("b", 3.0, "polymer"), ("seed", -1, "polymer"),
                                ("dt", 0.0, "time"), ("t_end", 1e-4, "time")]:
        with pytest.raises(ValueError, match=rf"PolymerParams\.{key} "):
            PolymerParams(**{**poly, "dt": 0.05, "t_end": 0.5, key: value})
        tables = {"polymer": dict(poly), "time": {"dt": 0.05, "t_end": 0.5}}
        tables[section][key] = value
        # one line naming the key: the value rules say "key = value: must be …"; a non-finite
        # number is refused earlier, by the schema, as "key: input should be a finite number"
        with pytest.raises(SceneError, match=rf"^{section}\.{key}( = |: input should be a finite number)"):
            scene_from_dict({**COARSE, **tables})


def test_weight_gives_polymer_viscosity_in_shear():
    # Plane Couette, wall shear rate 1 (Wi = De = 1), Hookean dumbbells seeded in the layer
    # 0.2 < y < 0.8 (fraction f = 0.6) so that over the run (diffusion length sqrt(2 D_tr t) ≈ 0.04)
    # none reaches a wall: reflecting walls would deplete the stress in a layer ~|Q| thick (measured
    # 4 % low at Gd = 0.05 when the whole gap is filled).  The layer edges sit on element faces, so
    # the piecewise-linear Oldroyd-B profile is exact in P2.  With the weight wH = 3γV/(De Gd² N) the
    # layer has η_p = γ and (solvent layers in series, τ' = (γ γ̇_m − τ)/λ, σ = 1 + f τ,
    # γ̇_m = 1 − (1 − f) τ):  τ(t) = τ∞ (1 − e^{−(1+(1−f)γ)t/λ}), τ∞ = γ/(1 + (1 − f)γ);
    # for f = 1 this is σ = 1 + γ.  Measured: the top-wall reaction of the lifted system (weak
    # residual tested with v = y x̂), which must equal solvent + Kramers–Kirkwood sum to rounding.
    f, G = 0.6, 20
    st = couette_setup(Lx=1.0, Lz=1.0, n=(2, 4, 2), y_nodes=[0, 0.2, 0.5, 0.8, 1.0], seed_y=(0.2, 0.8),
                       groups=G)
    assert abs(st.newtonian["wall_shear"] - 1.0) < 1e-10  # P2 is exact for Couette flow
    g = 0.05  # small: the self-interaction of a bead with its own spread force is ∝ γ/N (6 % at γ=1)
    p = PolymerParams(model="hookean", De=1.0, Gd=0.05, gamma=g, dumbbells=20_000, seed=2, dt=0.02,
                      t_end=8.0)
    r = simulate_coupled(params=p, progress=False, setup=st)
    t = r.series["t"]
    m = t >= 3.0
    groups = np.array([r.series[f"wall_shear_g{j}"][m].mean() for j in range(G)])
    # reaction == solvent + KK sum (exact identity; 1e-12 is rounding of sums of ~1e4 terms)
    assert abs(groups.mean() - r.series["wall_shear"][m].mean()) < 1e-12
    tinf = g / (1 + (1 - f) * g)
    expected = (1 + f * tinf * (1 - np.exp(-(1 + (1 - f) * g) * t / p.De)))[m].mean()
    # dumbbell groups are independent samples: honest standard error (time batches underestimate it)
    se = groups.std(ddof=1) / math.sqrt(G)
    eta_rel = (groups.mean() - 1) / (expected - 1)  # measured η_p / γ
    print(f"shear: wall stress {groups.mean():.6f} ± {se:.6f}, expected {expected:.6f}; "
          f"η_p/γ = {eta_rel:.4f} ± {se / (expected - 1):.4f}")
    # 3σ statistical; dt bias of EM at dτ = 0.02 on ⟨QxQy⟩ is < 1e-4 (discrete Lyapunov) and the
    # self-interaction bias ~0.3 % of the polymer part, both far below se (~0.7 % of it)
    assert abs(groups.mean() - expected) < 3 * se


def test_gamma_zero_is_newtonian_exactly(helix):
    r = simulate_coupled(params=_params(gamma=0.0), progress=False, setup=helix)
    # zero weight: the load is exactly zero and the right-hand side is the Newtonian one bit for bit;
    # 1e-12 relative only allows for multi-threaded PARDISO back-solve noise (1e-11 absolute on x)
    assert np.allclose(r.series["U_over_U0"], 1.0, rtol=0, atol=1e-12)
    assert np.allclose(r.series["N_over_N0"], 1.0, rtol=0, atol=1e-12)


def test_load_spreading_is_transpose_and_force_free(helix):
    p = _params(dumbbells=3000)
    eng = CoupledEngine(helix, p)
    rng = np.random.Generator(np.random.PCG64(1))
    st = eng.initial_state(rng)
    loc = eng.locate(st.rc, st.Q, st.cells)
    load = eng.load(st.Q, loc)
    forces = eng.point_forces(st.Q)
    # the P2 basis is a partition of unity: Σ_d load = Σ point forces = 0 per dumbbell (±F);
    # tolerance: rounding of ~6e3 terms of size |c F| ~ 1e-3
    scale = np.abs(forces).sum()
    assert np.all(np.abs(load.sum(axis=1)) < 1e-13 * scale)
    # ⟨load, u⟩ = Σ_p F_p · u(x_p) for a random field u (exact transpose, to rounding)
    u = rng.standard_normal((3, helix.problem.n_u))
    lhs = np.sum(load * u)
    rhs = np.sum(forces * helix.evaluator.evaluate(u, located=loc, basis_kind="P2"))
    assert abs(lhs - rhs) < 1e-12 * scale * np.abs(u).max()
    # net x-force on the fluid zero ⇒ force-free helix; weight as derived
    assert math.isclose(eng.wH, 3 * p.gamma * helix.volume / (p.De * p.Gd**2 * p.dumbbells), rel_tol=1e-15)


@pytest.mark.parametrize("model", ["hookean", "fene"])
def test_restart_is_bit_identical(helix, tmp_path, model):
    kw = dict(model=model, b=40.0 if model == "fene" else None, control_variate=True, dumbbells=1500)
    full = simulate_coupled(params=_params(t_end=0.12, **kw), progress=False, setup=helix)
    ck = tmp_path / "ck.h5"
    first = simulate_coupled(params=_params(t_end=0.06, **kw), progress=False, setup=helix, checkpoint=ck)
    assert read_checkpoint(ck)["step"] == 3 and first.state["step"] == 3
    rest = simulate_coupled(params=_params(t_end=0.12, **kw), progress=False, setup=helix, restart=ck)
    for k in ("rc", "Q", "Q_eq", "cells"):
        assert np.array_equal(full.state[k], rest.state[k]), k
    for k, v in full.series.items():
        assert np.array_equal(v, rest.series[k]), k
    if model == "fene":  # the corrector keeps |Q| < Q_m
        assert np.all(np.einsum("ij,ij->i", full.state["Q"], full.state["Q"]) < 40.0)


def test_restart_on_another_mesh_is_refused_in_one_line(helix, tmp_path):
    # a checkpoint's cell indices refer to its mesh: a rebuilt mesh (gmsh can differ between builds
    # of one cache key) must be refused before any step, naming both meshes
    ck = tmp_path / "ck.h5"
    simulate_coupled(params=_params(t_end=0.04, dumbbells=300), progress=False, setup=helix, checkpoint=ck)
    c = read_checkpoint(ck)
    assert c["meta"]["mesh"] == mesh_meta(helix.evaluator.mesh)
    c["rng"], c["path"] = restore_generator(c["rng_state"]), ck
    c["meta"]["mesh"] = {**c["meta"]["mesh"], "cells": c["meta"]["mesh"]["cells"] + 1, "sha256": "0" * 16}
    with pytest.raises(RestartMismatch, match="written on another mesh") as err:
        simulate(helix, _params(t_end=0.08, dumbbells=300), restart=c, progress=False)
    assert "\n" not in str(err.value)
    c["meta"].pop("mesh")  # a checkpoint of an earlier layout (no mesh record) still resumes
    assert simulate(helix, _params(t_end=0.08, dumbbells=300), restart=c, progress=False).state["step"] == 4
    c = read_checkpoint(ck)  # ... unless its cell indices do not exist in this mesh
    c["rng"], c["path"] = restore_generator(c["rng_state"]), ck
    c["meta"].pop("mesh")
    c["state"]["cells"] = c["state"]["cells"] + helix.evaluator.mesh.t.shape[1]
    with pytest.raises(RestartMismatch, match="written on another mesh"):
        simulate(helix, _params(t_end=0.08, dumbbells=300), restart=c, progress=False)


def test_control_variate_is_uncoupled_and_starts_as_the_polymer_part(helix):
    # Its loads never reach the flow: the main trajectory is bit-identical with and without it.
    # At t = 0 the twins are equal (Q_eq = Q) and the observables are linear in the load, so
    # N_eq(0) = N(0) − N0 and U_eq(0) = U(0) − U0 (to round-off of the two solves).
    off, on = (simulate_coupled(params=_params(control_variate=cv, dumbbells=1500), progress=False, setup=helix)
               for cv in (False, True))
    for k in ("rc", "Q", "cells"):
        assert np.array_equal(off.state[k], on.state[k]), k
    assert np.array_equal(off.series["torque"], on.series["torque"])
    n0, u0 = helix.newtonian["N0"], helix.newtonian["U0"]
    assert math.isclose(on.series["torque_eq"][0], on.series["torque"][0] - n0, rel_tol=1e-9, abs_tol=1e-12 * n0)
    assert math.isclose(on.series["U_eq"][0], on.series["U"][0] - u0, rel_tol=1e-9, abs_tol=1e-12 * u0)
    assert not np.array_equal(on.state["Q_eq"], on.state["Q"])


@pytest.mark.parametrize("iterations", [1, 2, 3])
@pytest.mark.parametrize("model", ["hookean", "fene"])
def test_step_does_not_depend_on_the_block_size(helix, monkeypatch, model, iterations):
    # The step works in blocks of BLOCK dumbbells for any number of fixed-point iterations.  With
    # blocks of 400 (4 blocks, the self-exclusion halves split inside a block) and with one block of
    # all 1500 the noise stream is the same (consecutive block draws = one draw), the kernels are
    # element-wise and the iterates of every block are corrected from the same re-solve; only the
    # load's summation order differs (block partial sums), so states and observables agree to
    # round-off amplified over 4 steps (measured < 1e-12; bound 1e-9) and the cells exactly.
    import fem_flag.polymer.engine as E

    p = _params(model=model, b=40.0 if model == "fene" else None, control_variate=True, dumbbells=1500,
                iterations=iterations)
    out = []
    for block in (400, E.BLOCK):
        monkeypatch.setattr(E, "BLOCK", block)
        eng = CoupledEngine(helix, p)
        rng = np.random.Generator(np.random.PCG64(5))
        st = eng.initial_state(rng)
        series = [eng.step(st, rng) for _ in range(4)]
        out.append((st, series, eng.diagnostics))
    (a, sa, da), (b, sb, db) = out
    for k in ("rc", "Q", "rc_eq", "Q_eq"):
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=0, atol=1e-9)
    assert np.array_equal(a.cells, b.cells) and np.array_equal(a.cells_eq, b.cells_eq)
    assert da == db
    for oa, ob in zip(sa, sb):
        assert oa.keys() == ob.keys()
        for k in oa:
            assert math.isclose(oa[k], ob[k], rel_tol=1e-9, abs_tol=1e-12), k


def test_blow_up_has_a_named_reason_and_keeps_the_checkpoint(helix, tmp_path):
    # Hookean Euler–Maruyama with dt/De = 6 (unstable beyond 4): Q → −2Q + 2.45ξ per step, so the
    # x-extent of some connector exceeds the runaway limit (max(period, 40) sqrt(k_BT/H)) by step 3 or 4
    ck = tmp_path / "ck.h5"
    p = _params(dt=6.0, t_end=600.0, checkpoint_every=1)
    with pytest.raises(PolymerBlowUp) as e:
        simulate_coupled(params=p, progress=False, setup=helix, checkpoint=ck)
    assert e.value.step >= 1
    assert e.value.reason.split(" (")[0] in (BLOW_UP_REASONS[2], BLOW_UP_REASONS[1]) \
        or "outside the mesh" in e.value.reason
    assert e.value.checkpoint == ck
    assert read_checkpoint(ck)["step"] == e.value.step  # last good state, written before the failure


@pytest.mark.parametrize("kw", [dict(model="fene", b=40.0, iterations=2),
                                dict(model="hookean", control_variate=True, dumbbells=2001)])
def test_independent_of_numba_thread_count(helix, kw):
    # the step noise is drawn inside the kernels from per-dumbbell counters: 1 and 2 threads (and
    # an odd ensemble, so the threads' chunks differ in size) must give the same bits
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 numba threads")
    out = []
    old = numba.get_num_threads()
    try:
        for th in (1, 2):
            numba.set_num_threads(th)
            out.append(simulate_coupled(params=_params(**kw), progress=False, setup=helix))
    finally:
        numba.set_num_threads(old)
    for k in ("rc", "Q", "cells") + (("rc_eq", "Q_eq") if kw.get("control_variate") else ()):
        assert np.array_equal(out[0].state[k], out[1].state[k]), k
    for k in ("torque",) + (("torque_eq",) if kw.get("control_variate") else ()):
        assert np.array_equal(out[0].series[k], out[1].series[k]), k


def test_kramers_kirkwood_and_helical_bins():
    rng = np.random.Generator(np.random.PCG64(3))
    n = 200_000
    Q = rng.standard_normal((n, 3))
    tau = kramers_kirkwood(Q, De=0.5)
    # equilibrium: τ = 0; per-component se of ⟨Q_iQ_j⟩ is ≤ sqrt(2/n), /De; 4σ bound
    assert np.abs(tau).max() < 4 * math.sqrt(2 / n) / 0.5
    # uniform mid-points in a cylinder of radius 2: helically binned density ≈ 1 inside (mean over
    # bins well inside; each bin holds ~n l² Lx/V ≈ 40 → mean of ~3e4 bins good to ~0.1 %, 1 % bound)
    Lx, R0 = 4.0, 2.0
    r = R0 * np.sqrt(rng.random(n))
    th = 2 * np.pi * rng.random(n)
    rc = np.column_stack([Lx * rng.random(n), r * np.cos(th), r * np.sin(th)])
    out = helical_bins(rc, Q, alpha=math.cos(0.27 * math.pi), period=Lx, volume=math.pi * R0**2 * Lx,
                       De=1.0, bin_size=0.05, extent=2.4)
    c = 0.5 * (out["edges"][1:] + out["edges"][:-1])
    inside = np.hypot(c[:, None], c[None, :]) < R0 - 0.1
    assert abs(out["density"][inside].mean() - 1) < 0.01
    # trace of τ at equilibrium is 0 on average over the occupied bins (same statistical reasoning)
    assert abs(out["trace"][inside].sum() / out["density"][inside].sum()) < 0.05


def test_dumbbell_scene_runs_through_the_runner(tmp_path):
    # A [polymer] model = "hookean" scene goes through fem_flag.run: results carry the
    # series, quasi-steady means with error bars and the Newtonian U0, N0 of the same mesh,
    # which must equal the Newtonian scene's own values (same operator, same solve: 1e-10).
    from fem_flag import run

    base = {**COARSE, "name": "coupled-runner"}
    newt = run(scene_from_dict(base), cache_dir=tmp_path).observables
    scene = scene_from_dict({**base, "polymer": {"model": "hookean", "De": 1.0, "Gd": 0.55, "gamma": 0.05,
                                                 "dumbbells": 500, "seed": 1},
                             "time": {"dt": 0.02, "t_end": 0.2}})
    res = run(scene, out=tmp_path / "out", cache_dir=tmp_path)
    o = res.observables
    assert abs(o["U0"] / newt["U"] - 1) < 1e-10 and abs(o["N0"] / newt["torque"] - 1) < 1e-10
    assert len(res.series["t"]) == 10
    assert o["N_over_N0_se"] > 0 and np.isfinite(o["U_over_U0"])
    import json

    d = json.loads((tmp_path / "out" / "results.json").read_text())
    assert {"series", "polymer"} <= set(d) and d["polymer"]["params"]["dumbbells"] == 500
    # structure maps averaged over the snapshots of the second half: every mid-point within the
    # binned square is counted once per snapshot (t = 0.2 is too short for more than a few to
    # diffuse beyond the seeded radius)
    import h5py

    with h5py.File(tmp_path / "out" / "structure.h5") as f:
        count = f["count"][()]
        assert f["snapshots"][()] == 5  # steps 6..10 of 10
        assert 0.95 * 500 <= count.sum() <= 500
        assert np.isfinite(f["trace"][()]).all()
    assert (tmp_path / "out" / "structure_trace.png").stat().st_size > 0
    # the same snapshots projected onto the mesh: vertex fields in fields.vtu and a contour PNG
    import meshio

    vtu = meshio.read(tmp_path / "out" / "fields.vtu")
    assert {"polymer_density", "tau_p", "tau_p_trace", "tau_p_n1"} <= set(vtu.point_data)
    assert vtu.point_data["tau_p"].shape == (vtu.points.shape[0], 6)
    assert d["polymer"]["mesh_structure"]["snapshots"] == 5
    assert (tmp_path / "out" / "tau_p_trace.png").stat().st_size > 0


def test_mesh_projection_conserves_the_ensemble_totals(helix):
    # lumped-mass projection: Σ_a ∫φ_a · value_a reproduces the ensemble sums exactly (partition of
    # unity, periodic twins merged): ∫ n/n_sim = N/n_sim = V and ∫ τ_p n_sim De = Σ (Q F − δ);
    # round-off bound 1e-10 relative (sums of ~1e4 terms)
    from fem_flag.polymer.stress import MeshStructure

    rng = np.random.default_rng(4)
    n = 8000
    eng = CoupledEngine(helix, _params(dumbbells=n))
    st = eng.initial_state(rng)
    ms = MeshStructure(helix.problem, helix.evaluator, volume=helix.volume, n_dumbbells=n, De=1.0)
    ms.add(st.rc, st.Q, 0.0)
    ms.add(st.rc, st.Q, 0.1)
    f = ms.fields()
    mass = ms.mass
    # body-interior vertices are reported NaN, but mid-points of dumbbells straddling the thin
    # filament do fall in body cells: their share is put back from the raw sums for the totals
    solid = ms.solid
    assert solid.any() and np.all(np.isnan(f["polymer_density"][solid]))
    dens = np.where(solid, ms.sums[0] / np.where(mass > 0, mass, 1.0) / ms.snapshots / ms.n_sim, f["polymer_density"])
    assert math.isclose(mass @ dens, helix.volume, rel_tol=1e-10)
    QF = st.Q.T @ st.Q - n * np.eye(3)  # Hookean: F = Q
    tau_full = np.where(solid[:, None], (ms.sums[1:7] / np.where(mass > 0, mass, 1.0)).T / ms.snapshots
                        / (ms.n_sim * 1.0), f["tau_p"])
    total = (mass @ tau_full) * ms.n_sim * 1.0
    assert np.allclose(total[:3], np.diag(QF), rtol=1e-10, atol=1e-10 * n)
    assert np.allclose(total[3:], [QF[0, 1], QF[0, 2], QF[1, 2]], rtol=1e-10, atol=1e-10 * n)
    # periodic twins carry one value
    P = helix.problem.Pp
    twins = np.flatnonzero(np.asarray(P.sum(axis=0)).ravel() > 1)
    assert twins.size > 0
    for j in twins[:20]:
        rows = P[:, j].nonzero()[0]
        v = f["polymer_density"][rows]
        assert np.all(np.isnan(v)) or np.ptp(v) == 0.0


def test_helix_candidate_prefilter_is_exact():
    # The prefilter may only skip points that bounce_helix leaves untouched: on random points
    # around the tube (many inside it) both give bit-identical results, and it skips most points.
    from fem_flag.cases import helix_candidates
    from fem_flag.fem.points import bounce_helix

    phi = 0.27 * math.pi
    alpha, R, rf = math.cos(phi), math.sin(phi), 0.1
    rng = np.random.default_rng(5)
    n = 200_000
    s = rng.uniform(0, 2 * math.pi, n)
    centre = np.column_stack([alpha * s, R * np.cos(s), R * np.sin(s)])
    pts = np.concatenate([centre + rng.normal(scale=0.08, size=(n, 3)),
                          rng.uniform([0, -2.4, -2.4], [2 * math.pi * alpha, 2.4, 2.4], (n, 3))])
    full, hit = bounce_helix(pts, rf, alpha, R)
    cand = helix_candidates(pts, R, rf, alpha)
    part = pts.copy()
    part[cand], _ = bounce_helix(pts[cand], rf, alpha, R)
    assert hit.sum() > 1000 and np.isin(np.flatnonzero(hit), cand).all()
    assert np.array_equal(part, full)
    assert cand.size < 0.6 * pts.shape[0]


SPHEROID = {"geometry": {"kind": "spheroid", "semi_axes": [1.0, 0.35], "box": [4.0, 10.0, 10.0], "motion": "rotation"},
            "mesh": {"h_body": 0.12, "h_far": 2.0}}


def test_spheroid_gamma_zero_is_newtonian(tmp_path):
    # γ = 0: the dumbbells exert no force, so N/N0 = 1 to round-off (1e-12), and a spheroid
    # scene reports no swimming speed.
    from fem_flag import run

    scene = scene_from_dict({**SPHEROID, "polymer": {"model": "hookean", "De": 0.5, "Gd": 0.2, "gamma": 0.0,
                                                     "dumbbells": 2000, "seed": 4},
                             "time": {"dt": 0.02, "t_end": 0.2}})
    res = run(scene, cache_dir=tmp_path)
    assert np.allclose(res.series["N_over_N0"], 1.0, rtol=0, atol=1e-12)
    assert "U_over_U0" not in res.observables


@pytest.mark.slow
def test_spheroid_small_polymers_recover_one_plus_gamma(tmp_path):
    # Short dumbbells (Gd = 0.05) at De = 0.1 behave as an Oldroyd-B fluid at steady rotation:
    # the torque of a body rotating about its axis is then that of viscosity η_s + η_p, i.e.
    # N/N0 = 1 + γ = 1.05, less: the solvent outside the seeded cylinder r < 2.4 (two-layer
    # Couette estimate −0.07 %) and the depletion layer of width ~ sqrt(<Q²>)/2 at the wall,
    # where the shear is highest (−0.2 to −0.5 %).  The twins' equilibrium loads give
    # +0.0045 ± 0.0013 on this mesh (README).  Tolerance: 3 standard errors + 0.01 (a fifth of
    # the polymer effect), for the raw and the control-variate estimates.
    from fem_flag import run

    scene = scene_from_dict({**SPHEROID, "mesh": {"h_body": 0.08, "h_far": 1.5},
                             "polymer": {"model": "hookean", "De": 0.1, "Gd": 0.05, "gamma": 0.05,
                                         "dumbbells": 50000, "seed": 3, "control_variate": True},
                             "time": {"dt": 0.005, "t_end": 2.0}})
    o = run(scene, cache_dir=tmp_path).observables
    assert abs(o["N_over_N0"] - 1.05) < 3 * o["N_over_N0_se"] + 0.01, o
    assert abs(o["N_over_N0_cv"] - 1.05) < 3 * o["N_over_N0_cv_se"] + 0.01, o
    # the polymer raises the torque: a real effect well outside the error bars
    assert o["N_over_N0_cv"] - 1.0 > 0.03, o


@pytest.mark.slow
def test_translating_spheroid_small_polymers_recover_one_plus_gamma(tmp_path):
    # Same limit for the drag (De = U λ_H / b = 0.1, Wi = λ_H U / a = 0.29): D/D0 ≈ 1 + γ; the
    # Oldroyd-B correction at this Wi is O(Wi²) γ ~ 0.004; depletion at the wall −0.2 to −0.5 %;
    # tolerance 3 standard errors + 0.01 as the rotating case.
    from fem_flag import run

    scene = scene_from_dict({**TRANSLATION, "mesh": {"h_body": 0.1, "h_far": 0.8},
                             "polymer": {"model": "hookean", "De": 0.1, "Gd": 0.05, "gamma": 0.05,
                                         "dumbbells": 60000, "seed": 3},
                             "time": {"dt": 0.005, "t_end": 2.0}})
    o = run(scene, cache_dir=tmp_path).observables
    assert abs(o["D_over_D0"] - 1.05) < 3 * o["D_over_D0_se"] + 0.01, o


def test_error_bars_account_for_autocorrelation():
    # AR(1) x_k = a x_{k-1} + e_k has τ_int = (1 + a)/(1 − a) = 19 for a = 0.9.  The reported se
    # must cover the spread of the means of independent series: over 200 series of 4000 samples the
    # ratio mean(se)/std(means) lies within ±15 % of 1 (the std of 200 samples is known to ~5 %, and
    # Sokal's window truncates τ at M ≈ 5τ: a few % low).  A series of 5 τ_int is flagged
    # unreliable (fixed seed; the estimated n_eff exceeds 30 in ~5 % of such series).
    from fem_flag.stats import autocorrelation_time, mean_and_error

    rng = np.random.default_rng(3)
    a, n, reps = 0.9, 4000, 200
    e = rng.standard_normal((reps, n))
    x = np.empty_like(e)
    x[:, 0] = e[:, 0] / math.sqrt(1 - a * a)
    for k in range(1, n):
        x[:, k] = a * x[:, k - 1] + e[:, k]
    res = [mean_and_error(xi) for xi in x]
    ratio = np.mean([r["se"] for r in res]) / np.std([r["mean"] for r in res], ddof=1)
    assert 0.85 < ratio < 1.15, ratio
    assert abs(np.median([r["tau_int"] for r in res]) - 19.0) < 3.0
    assert all(r["reliable"] for r in res)
    short = mean_and_error(x[0, :100])  # 5 τ_int: flagged
    assert not short["reliable"]
    assert autocorrelation_time(rng.standard_normal(5000)) < 1.2


TRANSLATION = {"geometry": {"kind": "spheroid", "semi_axes": [1.0, 0.35], "box": [6.0, 3.0, 3.0],
                            "motion": "translation"},
               "mesh": {"h_body": 0.15, "h_far": 1.0}, "flow": {"lateral_boundary": "no-slip"}}


def test_translating_spheroid_inflow_outflow(tmp_path):
    # γ = 0: D/D0 = 1 to round-off.  Dumbbells are advected at −x̂ through the body frame and
    # recycled from the outflow to the inflow layer, so all stay in the box and the count is kept.
    from fem_flag.cases import coupled_setup

    scene = scene_from_dict({**TRANSLATION, "polymer": {"model": "hookean", "De": 0.2, "Gd": 0.2, "gamma": 0.0,
                                                        "dumbbells": 3000, "seed": 1}})
    setup = coupled_setup(scene, cache_dir=tmp_path)
    assert setup.newtonian["D0"] > 0 and setup.period is None
    p = PolymerParams(model="hookean", De=0.2, Gd=0.2, gamma=0.0, dumbbells=3000, seed=1, dt=0.05, t_end=3.0)
    res = simulate_coupled(params=p, progress=False, setup=setup)
    assert np.allclose(res.series["D_over_D0"], 1.0, rtol=0, atol=1e-12)
    rc = res.state["rc"]
    (xlo, xhi), (ylo, yhi), (zlo, zhi) = (-3.0, 3.0), (-1.5, 1.5), (-1.5, 1.5)
    assert rc.shape == (3000, 3) and np.all((rc[:, 0] >= xlo) & (rc[:, 0] <= xhi))
    assert np.all((rc[:, 1] >= ylo) & (rc[:, 1] <= yhi) & (rc[:, 2] >= zlo) & (rc[:, 2] <= zhi))  # walls reflect
    # in 3 time units at speed ~1 about half of the dumbbells crossed the outflow (L_x = 6)
    assert 0.25 * 3000 < res.diagnostics["recycled"] < 0.75 * 3000, res.diagnostics
    # uniform density is kept, no hole at the inflow: unit slabs in x hold 3000 V_slab/V ± 5σ
    # (binomial); the two slabs |x| < 1 lose the spheroid's half volume π a² (2/3) each
    h, _ = np.histogram(rc[:, 0], bins=6, range=(xlo, xhi))
    half_body = math.pi * 0.35**2 * 2.0 / 3.0
    vol = np.array([9.0, 9.0, 9.0 - half_body, 9.0 - half_body, 9.0, 9.0])
    expect = 3000 * vol / vol.sum()
    assert np.all(np.abs(h - expect) < 5 * np.sqrt(expect * (1 - vol / vol.sum()))), (h, expect)


def test_translating_spheroid_scene_runs_through_the_runner(tmp_path):
    # the scene path: [polymer] on a translating spheroid reports D0 and D/D0 (γ = 0: exactly 1)
    from fem_flag import run

    scene = scene_from_dict({**TRANSLATION, "polymer": {"model": "hookean", "De": 0.2, "Gd": 0.2, "gamma": 0.0,
                                                        "dumbbells": 1000, "seed": 1},
                             "time": {"dt": 0.05, "t_end": 0.5}})
    o = run(scene, cache_dir=tmp_path).observables
    assert o["D0"] > 0 and abs(o["D_over_D0"] - 1.0) < 1e-12 and "N_over_N0" not in o


def test_runaway_observables_stop_the_run():
    # FENE connectors stay below Q_m while their spread forces explode (U/U0 = 1.5e9 was measured
    # with b = 1e4 at De = 1.5): the coupled run stops when an observable passes 10× its Newtonian
    # value, with the observable named; values within the factor, or without a reference, pass.
    from fem_flag.polymer.engine import runaway

    newt = {"U0": 0.18, "N0": 11.8}
    assert runaway({"U": 0.17, "torque": 12.4}, newt) is None
    assert runaway({"U": -1.7, "torque": 12.4}, newt) is None
    msg = runaway({"U": 2.7e8, "torque": 12.4}, newt)
    assert msg is not None and msg.startswith("runaway U")
    assert runaway({"drag": 1e9}, newt) is None  # no drag reference in a helix run


@pytest.mark.parametrize("model", ["hookean", "fene"])
def test_fused_spring_spread_equals_spreading_the_forces(helix, model):
    # the step's fused spread (forces computed while gathering) must give the bits of spread(point_forces)
    p = _params(model=model, b=40.0 if model == "fene" else None, dumbbells=3001)
    eng = CoupledEngine(helix, p)
    st = eng.initial_state(np.random.default_rng(0))
    loc = eng.locate(st.rc, st.Q)
    ref = helix.evaluator.spread(eng.point_forces(st.Q), located=loc, n_dofs=eng.n_u)
    assert np.array_equal(helix.evaluator.spread_spring_loads(st.Q, eng.c, eng.b, loc), ref)
    assert np.abs(ref).sum() > 0
