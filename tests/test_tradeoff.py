"""The speed–accuracy machinery: the trade-off study's table, accuracy presets, model = "auto" and
the plan before a run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fem_flag.auto import choose
from fem_flag.cli import main
from fem_flag.plan import format_plan, plan, size_integral
from fem_flag.presets import TARGETS, presets
from fem_flag.scene import SceneError, load_scene, scene_from_dict
from fem_flag.studies.tradeoff import configurations, family, pareto, tabulate

ROOT = Path(__file__).resolve().parents[1]
COARSE = ROOT / "studies" / "scenes" / "helix-coarse.toml"
ROWS = ROOT / "studies" / "results" / "tradeoff" / "helix-coarse" / "rows"


# ---------------------------------------------------------------- trade-off table

def test_pareto_front_is_the_non_dominated_points():
    pts = [(1.0, 0.1), (2.0, 0.05), (3.0, 0.2), (4.0, 0.01), (0.5, None), (5.0, 0.02)]
    assert pareto(pts) == [0, 1, 3]


@pytest.mark.parametrize("over, fam, knobs", [
    ({}, "newtonian-helix", {"h_body", "h_far", "growth", "penalty", "solver"}),
    ({"polymer": {"model": "oldroyd-b", "De": 1.0}, "time": {"dt": 0.05, "t_end": 1.0}}, "oldroyd-b",
     {"h_body", "dt (stress)", "dt (log)"}),
    ({"polymer": {"model": "hookean", "De": 1.0, "Gd": 0.55}, "time": {"dt": 0.02, "t_end": 1.0}}, "dumbbells",
     {"h_body", "dumbbells", "dt", "t_end", "self_exclusion", "control_variate"}),
])
def test_every_family_varies_its_knobs_and_every_configuration_is_a_valid_scene(over, fam, knobs):
    base = load_scene(COARSE)
    scene = base.with_updates(**over) if over else base
    assert family(scene) == fam
    cfgs = configurations(scene)
    assert {c.knob for c in cfgs} == knobs
    for c in cfgs:
        c.scene(scene)  # raises on an invalid configuration


def test_committed_coarse_helix_table_converges_and_its_front_is_non_dominated():
    # measured rows (studies/results/tradeoff/helix-coarse): along the h_body ladder the torque's
    # changes must shrink with the order of P2/P1 with straight-sided body faces (≈ 2); the error
    # against the reference need not fall monotonically, because the reference also refines the
    # mesh away from the body (growth → 0), whose error has the opposite sign
    rows = [json.loads(f.read_text()) for f in sorted(ROWS.glob("*.json"))]
    table = tabulate(load_scene(COARSE), rows)
    ref = table["reference"]["torque"]
    assert 1.5 < ref["order"] < 3.5, ref
    ladder = sorted((r for r in table["rows"] if r["knob"] == "h_body"), key=lambda r: -r["settings"]["mesh.h_body"])
    values = [r["observables"]["torque"] for r in ladder]
    changes = [abs(b - a) for a, b in zip(values, values[1:])]
    assert all(a > b for a, b in zip(changes, changes[1:])), values
    # a finer mid-field lowers the torque (the coarse graded mesh over-estimates the dissipation)
    assert table["reference"]["torque"]["corrections"]["growth"]["correction"] < 0
    front = [r for r in table["rows"] if "torque" in r.get("pareto", [])]
    for f in front:
        assert not any(r["wall_s"] < f["wall_s"] and r["errors"]["torque"] < f["errors"]["torque"]
                       for r in table["rows"] if "errors" in r)


def test_an_oldroyd_front_with_the_splitting_set_still_varies_both_forms():
    # a log-form base that writes its splitting out: its stress-form configurations take none
    base = load_scene(COARSE).with_updates(polymer={"model": "oldroyd-b", "De": 1.0, "log_conformation": True,
                                                    "log_splitting": "strang"}, time={"dt": 0.05, "t_end": 1.0})
    knobs = [c.knob for c in configurations(base)]
    assert knobs.count("dt (log)") == 3 and knobs.count("dt (stress)") == 3, knobs
    for c in configurations(base):
        sc = c.scene(base)
        assert sc.polymer.log_splitting == ("strang" if sc.polymer.log_conformation else "lie")


@pytest.mark.parametrize("front", ["helix-coarse-oldroyd", "helix-coarse-hookean-t40"])
def test_a_rerun_of_a_committed_front_finds_every_row(front):
    # rows are files named by Scene.hash (keys added later are left out at their pre-key values):
    # these fronts (the Oldroyd-B one rerun in full after the log form's default changed) are found
    # row for row by the current configurations, so a rerun runs nothing (a key added to the scene
    # without an entry in LATER_KEYS would make it rerun them all, as output.fields_every did to the
    # fronts whose rows predate it)
    from fem_flag.studies.tradeoff import _key

    base = load_scene(ROOT / "studies" / "scenes" / f"{front}.toml")
    rows = ROOT / "studies" / "results" / "tradeoff" / front / "rows"
    missing = [c.label for c in configurations(base) if not (rows / f"{_key(c.scene(base))}.json").exists()]
    assert not missing, missing


# ---------------------------------------------------------------- presets

def test_preset_fills_unset_keys_relative_to_the_body_and_explicit_keys_win():
    entry = presets()["newtonian-helix"]["draft"]
    ratio = entry["settings"]["mesh.h_body_over_thickness"]
    d = {"geometry": {"kind": "helix", "filament_radius": 0.15}, "mesh": {"h_far": 2.0}, "run": {"accuracy": "draft"}}
    s = scene_from_dict(d)
    assert s.mesh.h_body == pytest.approx(ratio * 0.3, rel=1e-3)
    assert s.mesh.h_far == 2.0  # the scene's own key
    rec = s.accuracy_record()
    assert "mesh.h_body" in rec["filled"] and "mesh.h_far" in rec["overridden"]
    assert rec["expected_error"][entry["headline"]] <= TARGETS["draft"]


def test_preset_of_a_family_without_measurements_is_one_line():
    assert "newtonian-sheet" not in presets()  # the sheet's trade was not measured
    with pytest.raises(SceneError, match="no measured preset for newtonian-sheet scenes"):
        scene_from_dict({"geometry": {"kind": "sheet"}, "mesh": {"h_body": 0.04, "h_far": 0.4},
                         "run": {"accuracy": "fine"}})


def test_command_line_accuracy_overrides_the_file_and_set_overrides_both(tmp_path, capsys):
    entry = presets()["newtonian-helix"]["draft"]
    assert main(["plan", str(COARSE), "--accuracy", "draft", "--set", "mesh.growth=0.7"]) == 0
    # the plan of the file with the preset's h_body: compare with the plan of that scene written out
    d = load_scene(COARSE).model_dump(mode="json", exclude_unset=True)
    h = float(f"{entry['settings']['mesh.h_body_over_thickness'] * 0.4:.4g}")
    d["mesh"].update(h_body=h, growth=0.7, h_far=entry["settings"]["mesh.h_far"])
    expected = format_plan(plan(scene_from_dict(d))).splitlines()[0]
    assert expected in capsys.readouterr().out


# ---------------------------------------------------------------- auto

def _auto(**polymer):
    s = load_scene(COARSE)
    return s.with_updates(polymer={"model": "auto", **polymer}, time={"dt": 0.02, "t_end": 2.0})


def test_auto_gamma_zero_is_newtonian_and_builds_no_polymer(tmp_path):
    scene, why = choose(_auto(De=1.0, gamma=0.0))
    assert why["model"] == "none" and scene.polymer.model == "none" and scene.time is None
    from fem_flag.runner import run

    res = run(scene.with_updates(output={"png": False, "vtu": False}), out=tmp_path)
    assert res.series is None and res.polymer is None
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["scene"]["polymer"]["model"] == "none"
    # built only what a Newtonian scene needs: no time loop, no particles, no files it was not asked for
    assert saved["built"]["phases"] == ["mesh (generated or read from the cache)", "Stokes operator", "factorisation",
                                        "Newtonian solve(s)"], saved["built"]
    assert saved["built"]["files"] == ["results.json"] and not saved["built"]["structure_maps"]


def test_auto_small_gd_is_oldroyd_b_and_log_form_above_the_stress_limit():
    low, why = choose(_auto(De=0.4, Gd=0.0055, gamma=0.05))
    assert low.polymer.model == "oldroyd-b" and not low.polymer.log_conformation, why
    high, _ = choose(_auto(De=0.9, Gd=0.0055, gamma=0.05))
    assert high.polymer.model == "oldroyd-b" and high.polymer.log_conformation


def test_auto_fine_target_or_large_gd_needs_dumbbells_sized_by_the_variance():
    s = _auto(De=1.0, Gd=0.0055, gamma=0.05).with_updates(run={"accuracy": "fine"})
    scene, why = choose(s)
    assert scene.polymer.model == "hookean", why  # the continuum agrees to 0.3 % only
    # a short run (window T_w = 0.25) needs many dumbbells, and N ∝ 1/target²
    short = {"time": {"dt": 0.02, "t_end": 0.5}}
    std, _ = choose(_auto(De=1.0, Gd=0.55, gamma=0.05).with_updates(run={"accuracy": "standard"}, **short))
    fine, _ = choose(_auto(De=1.0, Gd=0.55, gamma=0.05).with_updates(run={"accuracy": "fine"}, **short))
    assert std.polymer.model == fine.polymer.model == "hookean"
    assert std.polymer.dumbbells > 1000  # above the floor, so the ratio is the formula's
    assert fine.polymer.dumbbells / std.polymer.dumbbells == pytest.approx((0.005 / 0.001) ** 2, rel=0.01)


def test_auto_keeps_fene_only_where_its_extensibility_matters():
    hook, why = choose(_auto(De=1.0, Gd=0.55, gamma=0.05, b=1e4, dumbbells=2000))
    assert hook.polymer.model == "hookean" and hook.polymer.b is None, why
    fene, why = choose(_auto(De=5.0, Gd=0.55, gamma=1.0, b=5.0, dumbbells=2000))
    assert fene.polymer.model == "fene" and fene.polymer.b == 5.0, why


# ---------------------------------------------------------------- plan

@pytest.mark.parametrize("source", [COARSE, "spheroid-rotation"])
def test_plan_cells_within_the_fit_scatter_of_the_mesh(source, tmp_path):
    # the cell-count fit's scatter over the cached meshes is ~10 % (benchmarks/plan_fit.py);
    # 30 % allows for gmsh's run-to-run variation and a mesh outside the fitted set
    from fem_flag.cases import CASES

    scene = load_scene(source)
    p = plan(scene)
    bm = CASES[scene.geometry.kind].build_mesh(scene)
    assert p.cells == pytest.approx(bm.stats["cells"], rel=0.3)


def test_size_integral_is_deterministic_and_grows_as_the_mesh_refines():
    s = load_scene(COARSE)
    assert size_integral(s) == size_integral(s)
    finer = s.with_updates(mesh={"h_body": 0.07})
    ratio = size_integral(finer) / size_integral(s)
    # near the body the cells go as 1/(growth h_body²): (0.1/0.07)² ≈ 2.04, less the far field
    assert 1.5 < ratio < 2.2, ratio


def test_plan_command_prints_the_estimates(capsys):
    assert main(["plan", str(COARSE)]) == 0
    out = capsys.readouterr().out
    for word in ("cells", "unknowns", "GB", "total"):
        assert word in out
    assert main(["plan", str(COARSE), "--set", "polymer.model=hookean", "--set", "polymer.De=1",
                 "--set", "polymer.Gd=0.5", "--set", "time.dt=0.02", "--set", "time.t_end=1"]) == 0
    assert "50 steps" in capsys.readouterr().out


def test_plan_times_the_log_step_of_its_splitting():
    # the step time per unknown is fitted per form and, for the log form, per splitting
    # (benchmarks/plan_fit.py --steps-only): the plan of a log-form scene takes its own splitting's
    from fem_flag.plan import fits

    fo = fits()["oldroyd_step"]
    base = scene_from_dict({"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
                            "mesh": {"h_body": 0.1, "h_far": 1.0},
                            "polymer": {"model": "oldroyd-b", "De": 1.0, "log_conformation": True},
                            "time": {"dt": 0.05, "t_end": 1.0}})
    for splitting, key in (("strang", "per_dof_log_strang"), ("lie", "per_dof_log")):
        p = plan(base.with_updates(polymer={"log_splitting": splitting}))
        assert p.step_s == pytest.approx(fo[key] * p.unknowns)
    assert plan(base).step_s == plan(base.with_updates(polymer={"log_splitting": "strang"})).step_s  # the default
