"""Each literate study script in studies/ runs its cells with its small settings and ends in its checks.

The scripts are imported from their files (studies/ is not a package) and ``main(**SMALL)`` is
called: coarse meshes, few steps, few dumbbells; the checks that hold only at the full settings
are replaced there by weaker ones (see each script's Checks cell).  Here we assert on what
``main`` returns.
"""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def load(name: str):
    spec = importlib.util.spec_from_file_location(f"study_{name}", STUDIES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def small_run(name: str, tmp_path, **extra) -> dict:
    mod = load(name)
    settings = dict(mod.SMALL, **extra)
    assert settings["full"] is False  # the small settings say so, and the scripts skip full-only checks
    if "cache_dir" in mod.PARAMETERS:
        settings["cache_dir"] = tmp_path / "meshes"
    if "out_root" in mod.PARAMETERS:  # the folder of the results a full run commits
        settings["out_root"] = tmp_path / "out"
    if name in ("bd_vs_oldroyd", "sheet_oldroyd", "pictures", "u_convergence", "fig3", "fig4", "fig5ab", "fig5cd",
                "fig6", "fig7", "fig8ab", "fig8c", "filament_radius", "advection_order",
                "grad_div"):  # out: a directory
        settings["out"] = tmp_path / "out"
    return mod.main(**settings)


def check_bacterium_speed(r, tmp_path):
    lam_c = r["Lambda_c"]
    assert lam_c[6] < 1 < lam_c[20]  # enhancement by polymer needs enough wavelengths
    assert all(np.all(c > 0) for c in r["curves"].values())  # the cell swims forward


def check_extremes(r, tmp_path):
    rows = r["rows"]
    assert [row["case"] for row in rows] == ["b=3", "Gd=3"]
    # b = 3 is refused before any work; Gd = 3 runs (each bead located at its own wrapped position,
    # engine.RUNAWAY_Q) and passes its check
    assert [row["outcome"] for row in rows] == ["refused", "check"] and all(row["ok"] for row in rows)
    assert "| b = 3 |" in r["table"]


def check_newtonian_reference(r, tmp_path):
    assert 0.9 < r["torque"] / r["torque_exact"] < 1.1
    assert r["drag"] > r["drag_exact"]  # the walls raise the drag
    assert r["helix_U"] > 0 and r["helix_torque"] > 0


def check_oldroyd_example(r, tmp_path):
    assert r["K"] < r["K_stokes"]  # Wi = 0.3 lowers the drag below the Stokes value (132.4)
    assert r["min_eig"] > 0


def check_oldroyd_cylinder(r, tmp_path):
    Ks = [row["K"] for row in r["rows"]]
    assert all(np.isfinite(Ks)) and all(np.diff(Ks) < 0)
    assert all(row["status"] == "steady" for row in r["rows"])


def check_oldroyd_timestep(r, tmp_path):
    for q in ("N_over_N0", "U_over_U0"):
        assert abs(r[q]["observed_order"] - 1) < 0.5  # the log form's first-order splitting
    assert r["N_over_N0"]["limit"] > 1  # polymer raises the torque


def check_self_exclusion(r, tmp_path):
    assert len(r["rows"]) == 4
    assert all(math.isfinite(g) for g in r["gap_self_exclusion"] + r["gap_without"])


def check_sheet_oldroyd(r, tmp_path):
    for row in r["rows"]:
        assert "breakdown" not in row and 0 < row["U_over_U_N"] < 1  # the polymer slows the sheet
    assert (tmp_path / "out" / "sheet_oldroyd.json").stat().st_size > 0


def check_sheet_series(r, tmp_path):
    import sympy as sp

    eps = sp.Symbol("eps")
    assert r["inextensible"].coeff(eps, 4) == -sp.Rational(19, 32)  # Taylor (1951)
    assert r["transverse"].coeff(eps, 2) == sp.Rational(1, 2)


def check_variance_reduction(r, tmp_path):
    row = r[0.5]
    assert row["U_corr"] > 0.3 and row["N_over_N0_factor"] > 1  # the twins reduce the torque's variance


def check_bd_vs_oldroyd(r, tmp_path):
    (row,) = r["rows"]
    assert "BD_blowup" not in row and row["OB"]["N_over_N0"] > 1
    assert (tmp_path / "out" / "bd_vs_oldroyd.json").stat().st_size > 0
    assert (tmp_path / "out" / "transients.png").stat().st_size > 0


def check_fig3(r, tmp_path):
    # the committed tables through the script's Table, Figure and Checks cells
    assert len(r["oldroyd"]) >= 3 and len(r["bd"]) == len(r["oldroyd"])
    assert (tmp_path / "out" / "fig3ab.png").stat().st_size > 0


def check_fig5ab(r, tmp_path):
    # the committed tables through the script's Table, Figure and Checks cells
    assert len(r["fig5a"]) >= 8 and r["oldroyd"]["N_over_N0"] > 1
    assert (tmp_path / "out" / "fig5a.png").stat().st_size > 0 and (tmp_path / "out" / "fig5b.png").stat().st_size > 0


def check_fig5cd(r, tmp_path):
    assert len(r["curves"]) == 3 and all("alpha" in lw for lw in r["laws"].values())
    assert (tmp_path / "out" / "fig5cd.png").stat().st_size > 0


def check_fig4(r, tmp_path):
    assert len(r["points"]) >= 5 and r["oldroyd_polymer_torque_over_gamma"]
    assert (tmp_path / "out" / "fig4.png").stat().st_size > 0


def check_fig6(r, tmp_path):
    assert {row["sweep"] for row in r["rows"]} >= {"de1", "mesh"} and "density_deficit" in r
    assert (tmp_path / "out" / "fig6.png").stat().st_size > 0


def check_fig7(r, tmp_path):
    assert len(r["points"]) == 3 and "fene_minus_hookean" in r
    assert (tmp_path / "out" / "fig7.png").stat().st_size > 0


def check_advection_order(r, tmp_path):
    assert {(q["grad_div"], q["iterations"]) for q in r["points"]} >= {(0.0, 1), (0.0, 2), (3.0, 1), (3.0, 2)}
    assert "layer_density" in r and "max_shell_divergence" in r
    assert (tmp_path / "out" / "advection_order.png").stat().st_size > 0


def check_grad_div(r, tmp_path):
    assert {"spheroid", "helix"} <= set(r) and r["change_coarse_fine"]
    assert (tmp_path / "out" / "grad_div.png").stat().st_size > 0


def check_filament_radius(r, tmp_path):
    assert {q["Gd"] for q in r["points"]} == {0.055, 0.55} and r["trend"]
    assert (tmp_path / "out" / "filament_radius.png").stat().st_size > 0


def check_fig8ab(r, tmp_path):
    assert len(r["rotation"]["points"]) >= 6 and len(r["translation"]["points"]) >= 6
    assert r["consistent"] and "rotation_smallest_Gd_consistent" in r
    assert (tmp_path / "out" / "fig8ab.png").stat().st_size > 0


def check_fig8c(r, tmp_path):
    # the committed FEM solves through the Table, Figure and Checks cells
    cases = r["cases"]
    for org, n_w in [("ecoli", n) for n in (6, 10, 14, 20)] + [("vcholerae", 3)]:
        for lab in ("rft", "fem"):
            c = cases[(org, n_w, lab)]
            assert math.isfinite(c["Lambda_c"]) and np.all(c["U"] > 0)
    assert cases[("ecoli", 6, "fem")]["Lambda_c"] < 1 < cases[("ecoli", 20, "fem")]["Lambda_c"]
    for name in ("fig8c.png", "coefficients.csv", "curves.csv", "fig8c.json"):
        assert (tmp_path / "out" / name).stat().st_size > 0


def check_tradeoff_fronts(r, tmp_path):
    (t,) = r.values()
    assert {row["knob"] for row in t["rows"]} >= {"h_body", "growth", "h_far", "penalty", "solver"}
    assert (tmp_path / "out" / "helix-tiny" / "tradeoff.png").stat().st_size > 0
    assert t["pareto"]["torque"]  # a front exists


def check_presets(r, tmp_path):
    fams = r["presets"]["families"]
    assert "draft" in fams["newtonian-helix"]  # the committed tables certify at least the draft helix
    assert json.loads((tmp_path / "out" / "presets.json").read_text())["families"] == fams


def check_pictures(r, tmp_path):
    assert len(r["sizes"]) == 9 and all(10_000 < s < 150_000 for s in r["sizes"].values())


def check_u_convergence(r, tmp_path):
    assert all(lv["U"] > 0 for lv in r["levels"]) and len(r["rows"]) == 4
    assert (tmp_path / "out" / "u_convergence.csv").stat().st_size > 0
    assert len(list((tmp_path / "out" / "runs").glob("*.json"))) == 4  # the per-run cache


CHECKS = {name[len("check_"):]: f for name, f in globals().items() if name.startswith("check_")}


def test_every_study_script_is_covered():
    assert {p.stem for p in STUDIES.glob("*.py")} == set(CHECKS)


# scripts whose physics check fails on the committed tables: a disagreement we report, not hide (README,
# Results); strict, so the test fails once the check passes and the mark must go
KNOWN_FAILURES = {
}


@pytest.mark.slow
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(strict=True, raises=AssertionError,
                                                                             reason=KNOWN_FAILURES[n]))
                                  if n in KNOWN_FAILURES else n for n in sorted(CHECKS)])
def test_study_script_small_run(name, tmp_path):
    if name == "sheet_series":
        pytest.importorskip("sympy")
    r = small_run(name, tmp_path)
    CHECKS[name](r, tmp_path)


def test_fig8c_report_from_committed_solves(tmp_path):
    # fast: Fig. 8c's tables, figure and checks from the committed FEM solves (seconds)
    check_fig8c(small_run("fig8c", tmp_path), tmp_path)


@pytest.mark.slow
def test_fig8c_recomputes_committed_solves(tmp_path):
    # one helix resistance solve and one body drag solve of the committed table, redone: equal within
    # 1 %, five times the measured discretization error of those meshes (0.2 %), since gmsh's meshes of
    # the same settings differ between machines at that level (~10 s)
    mod = load("fig8c")
    p = mod.settings(cache_dir=tmp_path / "meshes")
    rows = mod.read_rows(p.tables / "solves.csv")
    ref = next(r for r in rows if r["kind"] == "helix" and r["organism"] == "ecoli" and r["r_f"] == p.radii[0]
           and r["h_body"] == p.h_ratio * p.radii[0] and r["box"] == min(p.boxes))
    new = mod.solve_helix("ecoli", ref["r_f"], ref["h_body"], ref["box"], p)
    for k in "abd":
        assert abs(new[k] / ref[k] - 1) < 0.01, (k, new[k], ref[k])
    box = p.translation_boxes[0]
    h = p.body_h_ratio * p.bodies["ecoli"][1]
    ref = next(r for r in rows if r["kind"] == "body-translation" and r["organism"] == "ecoli"
           and r["box"] == "x".join(f"{v:g}" for v in box))
    new = mod.solve_body("ecoli", "translation", box, h, p)
    assert abs(new["drag"] / ref["drag"] - 1) < 0.01, (new["drag"], ref["drag"])
