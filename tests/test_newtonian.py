"""Newtonian physics of the scenes against exact, slender-body and RFT results.

Coarse meshes keep the default selection fast (each run meshes, assembles and
factors in ~5 s); the slow selection refines them.  Measured values quoted in
comments come from the runs these tests make (see the README for the commands).
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from fem_flag.analytic import rft, spheroid
from fem_flag.scene import load_scene, scene_from_dict
from fem_flag.runner import run

PHI = 0.27 * math.pi
PITCH = 2 * math.pi * math.cos(PHI)


def helix_scene(r_f=0.2, h_body=0.1, lateral=10.0, walls=False, **geometry):
    return scene_from_dict(
        {
            "geometry": {"kind": "helix", "filament_radius": r_f, "lateral_size": lateral, **geometry},
            "mesh": {"h_body": h_body, "h_far": 1.5},
            "flow": {"lateral_boundary": "no-slip" if walls else "zero-gradient"},
        }
    )


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("meshes")


@pytest.fixture(scope="module")
def coarse(cache):
    return run(helix_scene(), cache_dir=cache)


def rft_errors(U, N, r_f, theory):
    c = rft.resistance_coefficients(PHI, r_f, theory=theory)
    return c["b"] / c["a"] / U - 1, (c["d"] - c["b"] ** 2 / c["a"]) / N - 1


# --- helix ----------------------------------------------------------------------------


def test_zero_gradient_helix_is_force_free(coarse):
    # Natural lateral boundaries make the net x-force on the fluid zero by
    # construction (test function v = x̂); what remains is round-off (1e-16)
    # amplified by the 1/ε = 1e7 penalty scale: 1e-8 of the torque scale.
    o = coarse.observables
    assert abs(o["force_x_rotation"]) < 1e-8 * abs(o["torque"])
    assert o["U"] > 0 and o["torque"] > 0  # a right-handed helix rotating at +ω swims to +x


def test_helix_against_resistive_force_theory(coarse):
    # RFT is an expansion in 1/ln(λ/r_f) (= 0.33 at r_f = 0.2): its own error is
    # of that order.  Measured on this mesh: Lighthill U −2.8 %, N −14 %;
    # Gray–Hancock U −6 %, N −54 %.  Checked: Lighthill within its formal error
    # and closer than Gray–Hancock (whose torque is known to be far too low).
    o = coarse.observables
    bound = 1 / math.log(PITCH / 0.2)
    eU_l, eN_l = rft_errors(o["U"], o["torque"], 0.2, "lighthill")
    eU_g, eN_g = rft_errors(o["U"], o["torque"], 0.2, "gray-hancock")
    assert abs(eU_l) < bound and abs(eN_l) < bound, (eU_l, eN_l)
    assert abs(eU_l) < abs(eU_g) and abs(eN_l) < abs(eN_g)
    assert eN_g < 0  # Gray–Hancock underestimates the torque


def test_helix_shift_by_fraction_of_pitch_changes_nothing(coarse, cache):
    # A helix moved by 0.3 pitch is the same periodic geometry on a different
    # triangulation: U and N may differ only by discretization error, which at
    # this h is < 0.41 % (the measured change from h_body = 0.1 to 0.05).
    shifted = run(helix_scene(shift=0.3), cache_dir=cache).observables
    o = coarse.observables
    assert abs(shifted["torque"] / o["torque"] - 1) < 4.1e-3
    assert abs(shifted["U"] / o["U"] - 1) < 4.1e-3


def test_reciprocity_and_resistance_matrix(cache):
    # Held rotation and unit translation between no-slip walls.  The x-force of
    # held rotation equals the torque of unit translation (symmetric resistance
    # matrix) to solver tolerance: the direct solve leaves ~1e-15 relative
    # residuals, amplified by the 1e7 penalty scale: 1e-8.
    o = run(helix_scene(walls=True), cache_dir=cache).observables
    a, b, d = (o["resistance"][k] for k in "abd")
    assert abs(o["torque_translation"] - o["force_x_rotation"]) <= 1e-8 * abs(o["force_x_rotation"])
    # dissipation is positive: the resistance matrix is positive definite
    assert a > 0 and d > 0 and a * d - b * b > 0
    assert b > 0  # thrust: held rotation pushes the fluid to −x, the helix swims to +x
    assert o["U"] == pytest.approx(b / a)


def test_schur_cg_matches_direct_on_penalised_helix(coarse, cache):
    # The Schur-CG path (scalar velocity factor, CG on the pressure) solves the
    # same discrete system with ε = 1e-7: torque and U agree with the direct
    # solve to the CG tolerance (rtol 1e-10 on the pressure residual, amplified
    # by the conditioning of the penalised velocity block: 1e-6 relative).
    scene = helix_scene().with_updates(flow={"solver": "schur-cg"})
    r = run(scene, cache_dir=cache)
    o = coarse.observables
    assert r.solver_info["solver"] == "schur-cg" and r.solver_info["iterations"] < 200
    assert abs(r.observables["torque"] / o["torque"] - 1) < 1e-6
    assert abs(r.observables["U"] / o["U"] - 1) < 1e-6


def test_penalty_convergence_rate(cache):
    # ε = 1e-3, 1e-4, 1e-5 on one mesh: torque and U converge monotonically; the
    # observed rate of O(ε) = O* + cε^p lies between the O(√ε) slip of a
    # penalised interface and first order (measured 0.57, 0.84 for the torque).
    from fem_flag.studies.penalty import penalty_study

    table = penalty_study(helix_scene(), [1e-3, 1e-4, 1e-5], cache_dir=cache)
    p = table["analysis"]["torque"]["rate"][-1]
    assert 0.4 < p < 1.2, p
    v = table["analysis"]["torque"]["values"]
    assert v[0] < v[1] < v[2]  # the penalty's slip lowers the torque


@pytest.mark.slow
def test_rft_error_shrinks_with_filament_radius(cache):
    # Lighthill's error must fall as r_f → 0 (slender-body limit); at r_f = 0.05
    # it is below 1/ln²(λ/r_f) = 5 % (measured: N −13.9, −6.0, −2.3 %).
    errs = []
    for r_f in (0.2, 0.1, 0.05):
        o = run(helix_scene(r_f=r_f, h_body=r_f / 2), cache_dir=cache).observables
        errs.append(rft_errors(o["U"], o["torque"], r_f, "lighthill"))
    eN = [abs(e[1]) for e in errs]
    assert eN[0] > eN[1] > eN[2], errs
    assert eN[2] < 1 / math.log(PITCH / 0.05) ** 2, errs
    assert all(abs(e[0]) < 0.05 for e in errs), errs


@pytest.mark.slow
def test_default_scene_converged_under_refinement(cache):
    # The criterion: two refinement levels of the default scene differ
    # by less than 1 % in U and N.
    s = load_scene("helix-newtonian")
    a = run(s, cache_dir=cache).observables
    b = run(s.with_updates(mesh={"h_body": s.mesh.h_body / 2}), cache_dir=cache).observables
    assert abs(b["torque"] / a["torque"] - 1) < 0.01
    assert abs(b["U"] / a["U"] - 1) < 0.01


@pytest.mark.slow
def test_box_size_effect_with_walls_and_zero_gradient(cache):
    # Zero-gradient sides make the helix force-free by construction, so U and the force-free
    # torque depend weakly on the box: they change < 1 % between box sizes 10
    # and 20 with zero-gradient sides; with walls the drag coefficient a grows
    # with the box (Stokes paradox of a periodic filament).
    z10 = run(helix_scene(lateral=10.0), cache_dir=cache).observables
    z20 = run(helix_scene(lateral=20.0), cache_dir=cache).observables
    assert abs(z20["U"] / z10["U"] - 1) < 0.01
    assert abs(z20["torque"] / z10["torque"] - 1) < 0.01
    w10 = run(helix_scene(lateral=10.0, walls=True), cache_dir=cache).observables
    w20 = run(helix_scene(lateral=20.0, walls=True), cache_dir=cache).observables
    assert w20["resistance"]["a"] < w10["resistance"]["a"]


# --- spheroid -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rotation(cache):
    return run("spheroid-rotation", cache_dir=cache)


def test_spheroid_axial_torque_exact(rotation):
    # Exact (Jeffery / Chwang–Wu) torque of a prolate spheroid b = 1, a = 0.35
    # rotating about its axis in unbounded fluid: 2.3202.  The scene differs by
    # (i) its periodic images 4 apart along the axis — each image's rotlet
    # co-rotates the fluid at ~N/(8π·4³) per unit Ω, ×2·ζ(3) for all images:
    # −0.5 % — (ii) the zero-gradient sides at 5 (smaller), (iii) the penalty
    # (0.01 % at ε = 1e-7, measured) and (iv) discretization at h_body = 0.08
    # (0.6 % below the Richardson estimate of h = 0.16/0.08/0.04, measured).
    # Bound: 2.5 %.
    N = rotation.observables["torque"]
    exact = spheroid.torque_axial_exact(0.35, 1.0)
    assert abs(N / exact - 1) < 0.025, (N, exact)


@pytest.mark.slow
def test_spheroid_box_effect_is_bounded(rotation, cache):
    # Doubling the box (period 4 -> 8, sides 10 -> 20) removes most of the image
    # and side effects estimated in test_spheroid_axial_torque_exact (−0.5 %):
    # the torque may change by at most 1 %, and must move toward the exact value.
    big = run(
        load_scene("spheroid-rotation").with_updates(geometry={"box": [8.0, 20.0, 20.0]}), cache_dir=cache
    ).observables["torque"]
    small = rotation.observables["torque"]
    exact = spheroid.torque_axial_exact(0.35, 1.0)
    assert abs(big / small - 1) < 0.01, (small, big)
    assert abs(big - exact) < abs(small - exact), (small, big, exact)


def test_spheroid_torque_against_slender_formula(rotation):
    # The slender formula (paper Eq. 25, 16π/3 a²b) is itself 11.5 % below the
    # exact torque at a/b = 0.35; the FE torque must sit at that offset, within
    # the 2.5 % scene error of the exact test above.
    N = rotation.observables["torque"]
    slender = spheroid.torque_axial_slender(0.35, 1.0)
    offset = spheroid.torque_axial_exact(0.35, 1.0) / slender - 1
    assert abs((N / slender - 1) - offset) < 0.025 * (1 + offset)


def test_spheroid_translation_drag_exceeds_unbounded(cache):
    # No-slip walls 2.5 from the axis raise the drag above the unbounded exact
    # value (Oberbeck 9.08); by less than a closed tube of the same radius, for
    # which the sphere-in-tube (Haberman–Sayre) factor at radius ratio 0.35/2.5
    # is 1.41 and a slender body is corrected more: bound 1.6.
    D = run("spheroid-translation", cache_dir=cache).observables["drag"]
    exact = spheroid.drag_axial_exact(0.35, 1.0)
    assert exact < D < 1.6 * exact, (D, exact)


# --- outputs --------------------------------------------------------------------------


def test_run_writes_results_vtu_png(tmp_path, cache):
    scene = tmp_path / "coarse.toml"
    scene.write_text(
        'name = "coarse"\n[geometry]\nkind = "helix"\nfilament_radius = 0.2\nlateral_size = 6.0\n'
        "[mesh]\nh_body = 0.1\nh_far = 1.0\n"
    )
    out = tmp_path / "out"
    env = {"FEM_FLAG_MESH_DIR": str(cache), "PATH": "", "HOME": str(tmp_path)}
    r = subprocess.run(
        [sys.executable, "-m", "fem_flag.cli", "run", str(scene), "--out", str(out)],
        capture_output=True, text=True, env=env,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((out / "results.json").read_text())
    assert {"U", "torque"} <= set(res["observables"])
    assert {"cells", "velocity_dofs", "pressure_dofs"} <= set(res["mesh"])
    assert {"mesh", "assemble", "factor", "solve", "total"} <= set(res["timings"])
    assert res["provenance"]["scene_hash"] and res["provenance"]["versions"]["scikit-fem"]
    assert res["timings"]["total"] >= res["timings"]["factor"]
    assert (out / "fields.vtu").stat().st_size > 0
    assert (out / "cross_section.png").stat().st_size > 0
    import meshio

    m = meshio.read(out / "fields.vtu")
    assert m.point_data["velocity"].shape == (len(m.points), 3)
    assert np.isfinite(m.point_data["velocity"]).all()
