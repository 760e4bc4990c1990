"""Accuracy presets from the measured speed–accuracy fronts, checked on scenes not used to build them.

For each family with a trade-off table in ``studies/results/tradeoff/`` (``studies/tradeoff_fronts.py``)
and each preset level (draft 2 %, standard 0.5 %, fine 0.1 % in the headline observable) this picks
the cheapest measured configuration whose headline error, plus the reference's own uncertainty, is
below the target (cheapest in unknowns
for the deterministic families, in wall time for dumbbells: see ``_cost``) and writes ``fem_flag/data/presets.json``.  Mesh sizes are stored relative to
the body thickness.  Then each Newtonian preset is run on a scene of the same family that was not
used to build it (the coarse helix r_f = 0.2 in a box of 6; a fatter spheroid, minor/major 0.5), whose
own reference is a Richardson extrapolation of three finer h_body levels, and the measured error is
set beside the expected one::

    python studies/presets.py [--skip-verify]

Checks: every preset's expected error is below its target (by construction, so it checks the
selection); on the verification scenes no preset misses its target (measured error minus the
reference's uncertainty above it); "inconclusive" (the reference's uncertainty straddles the
target) is reported as such.  
"""

# %% [markdown]
# ## Parameters

# %%
import argparse
import json
import math
from pathlib import Path

from fem_flag.presets import TARGETS, thickness_of
from fem_flag.scene import load_scene, scene_from_dict
from fem_flag.studies.convergence import observed_order

ROOT = Path(__file__).resolve().parent
tables = ROOT / "results" / "tradeoff"  # the trade-off studies' folders
out_root = None  # None: write fem_flag/data/presets.json and studies/results/presets_check.json; else into this folder
skip_verify = False  # choose only (no runs)
full = True  # the committed settings

PARAMETERS = ("tables", "out_root", "skip_verify", "full")
SMALL = {"skip_verify": True, "full": False}  # choose from the committed tables; write elsewhere


def settings(**overrides):
    from fem_flag.studies import literate

    return literate.settings(globals(), PARAMETERS, overrides)
verify_scenes = {  # family -> a scene of that family not used to build its presets; its trade-off table is the reference
    "newtonian-helix": ("studies/scenes/helix-coarse.toml", "helix-coarse"),
    "newtonian-spheroid-rotation": ("studies/scenes/spheroid-fat.toml", "spheroid-fat"),
}


def verify_names() -> set:
    return {"helix-coarse", "spheroid-fat"}


_MESH = ("mesh.h_body", "mesh.h_far", "mesh.growth", "flow.penalty")
PRESET_KEYS = {"oldroyd-b": _MESH + ("time.dt", "polymer.log_conformation"),  # per family; Newtonian: _MESH
               "dumbbells": _MESH + ("time.dt", "time.t_end", "polymer.dumbbells")}


# %% [markdown]
# ## Choose

# %%
def settings_of(row: dict, scene: dict, family: str) -> dict:
    """The preset settings of a trade-off row: the scene's own values of the preset keys with the
    row's change applied; h_body relative to the body thickness."""
    s = {}
    for dotted in PRESET_KEYS.get(family, _MESH):
        sec, key = dotted.split(".")
        v = row["settings"].get(dotted, (scene.get(sec) or {}).get(key))
        if v is None:
            continue
        if dotted == "mesh.h_body":
            s["mesh.h_body_over_thickness"] = round(v / thickness_of(scene["geometry"]), 4)
        else:
            s[dotted] = v
    return s


def _cost(row: dict, family: str) -> tuple:
    """The cost a preset minimises: the unknowns for the deterministic families (the wall times of
    the committed tables were measured on a shared machine and scatter up to 3× for equal work),
    the wall time for dumbbells (whose cost is the ensemble and the steps, not the mesh)."""
    if family == "dumbbells":
        return (row["wall_s"],)
    return (row["mesh"]["velocity_dofs"] + row["mesh"]["pressure_dofs"], row["wall_s"])


def bound(row: dict, table: dict, name: str) -> float | None:
    """The error a row can be trusted to have at most: its error against the reference plus the
    reference's own relative uncertainty (the dumbbells' error is its own statistical bound)."""
    e = row["errors"].get(name)
    ref = table["reference"].get(name, {})
    if e is None or ref.get("value") is None:
        return e
    return e + ref["uncertainty"] / abs(ref["value"])


def reliable(row: dict, family: str, name: str) -> bool:
    """A dumbbell row's error is usable only when its standard error rests on ≥ 30 independent
    samples (``unreliable`` lists the observables that do not; rows without the record are not
    known to be reliable)."""
    return family != "dumbbells" or ("unreliable" in row and name not in row["unreliable"])


def choose(table: dict) -> dict:
    head = table["headline"][0]
    ok = [r for r in table["rows"] if "failed" not in r and r["errors"].get(head) is not None
          and reliable(r, table["family"], head)]
    out = {}
    for level, target in TARGETS.items():
        fits = [r for r in ok if bound(r, table, head) <= target]
        if not fits:
            continue
        r = min(fits, key=lambda r: _cost(r, table["family"]))
        out[level] = {"settings": settings_of(r, table["scene"], table["family"]), "configuration": r["label"],
                      "expected_error": {k: bound(r, table, k) for k in r["errors"]},
                      "error_against_reference": dict(r["errors"]), "wall_s": r["wall_s"],
                      "measured_on": table["scene"]["name"], "headline": head}
    return out


def ladder(table: dict) -> dict:
    """The h_body rows of a deterministic family's table as error bounds against h_body/thickness,
    for the plan's expected error (fem_flag.plan)."""
    rows = sorted((r for r in table["rows"] if r["knob"] == "h_body" and "failed" not in r),
                  key=lambda r: -r["settings"]["mesh.h_body"])
    thick = thickness_of(table["scene"]["geometry"])
    m, f = table["scene"]["mesh"], table["scene"]["flow"]
    return {"h_body_over_thickness": [round(r["settings"]["mesh.h_body"] / thick, 4) for r in rows],
            "bound": {n: [bound(r, table, n) for r in rows] for n in table["headline"]},
            "at": {"mesh.h_far": m["h_far"], "mesh.growth": m["growth"], "flow.penalty": f["penalty"]},
            "measured_on": table["scene"]["name"]}


def dumbbell_variance(table: dict) -> dict:
    """C of se(N/N0)² ≈ C/(N_d T_w) from the rows that differ in dumbbells or run length only."""
    cs = []
    for r in table["rows"]:
        if "failed" in r or r["knob"] not in ("dumbbells", "t_end", "h_body") or r["observables"].get("N_over_N0_se") is None:
            continue
        if r["knob"] == "h_body" and not math.isclose(r["settings"]["mesh.h_body"], table["scene"]["mesh"]["h_body"]):
            continue
        n = r["settings"].get("polymer.dumbbells", table["scene"]["polymer"]["dumbbells"])
        t_w = 0.5 * r["settings"].get("time.t_end", table["scene"]["time"]["t_end"])
        cs.append(r["observables"]["N_over_N0_se"] ** 2 * n * t_w)
    unreliable = [r["label"] for r in table["rows"] if "failed" not in r and not reliable(r, "dumbbells", "N_over_N0")]
    return {"C": max(cs), "values": cs, "measured_on": table["scene"]["name"],
            "note": "the largest of the rows' C (a conservative ensemble size)"
                    + (f"; rows with fewer than 30 independent samples (their se, and so C, may be low): "
                       f"{', '.join(unreliable)}" if unreliable else "")}


# %% [markdown]
# ## Verify

# %%
def _base(source):
    return load_scene(ROOT.parent / source) if isinstance(source, str) else scene_from_dict(source)


def reference(table_name: str, head: str) -> dict | None:
    """The verification scene's reference value of ``head``, from its own trade-off table (None
    if that table has not been run)."""
    path = tables / table_name / "tradeoff.json"
    if not path.exists():
        return None
    r = json.loads(path.read_text())["reference"][head]
    return {"value": r["value"], "uncertainty": r["uncertainty"] / abs(r["value"]), "method": r["method"]}


def verify(family: str, level: str, entry: dict, source, ref: dict) -> dict:
    """Run the preset on a scene it was not built from; its error against that scene's reference."""
    from fem_flag.runner import run

    d = _base(source).model_dump(mode="json", exclude_unset=True)
    for sec in ("mesh", "flow"):
        d.pop(sec, None)
    d["run"] = {"accuracy": level}
    scene = scene_from_dict(d)
    head = entry["headline"]
    out = {"family": family, "level": level, "scene": scene.name, "h_body": scene.mesh.h_body,
           "expected_error": entry["expected_error"][head], "target": TARGETS[level],
           "reference": ref["value"], "reference_uncertainty": ref["uncertainty"], "reference_method": ref["method"]}
    res = run(scene)
    err = abs(res.observables[head] - ref["value"]) / abs(ref["value"])
    unc, target = ref["uncertainty"], TARGETS[level]
    verdict = "meets" if err + unc <= target else ("misses" if err - unc > target else "inconclusive")
    out.update(measured_error=err, verdict=verdict, wall_s=res.timings["total"])
    return out


def main(**overrides) -> dict:
    p = settings(**overrides)
    out_file = (ROOT.parent / "fem_flag" / "data" if p.out_root is None else Path(p.out_root)) / "presets.json"
    results_file = (ROOT / "results" if p.out_root is None else Path(p.out_root)) / "presets_check.json"
    out_file.parent.mkdir(parents=True, exist_ok=True)
    families, ladders = {}, {}
    var = None
    for f in sorted(Path(p.tables).glob("*/tradeoff.json")):
        t = json.loads(f.read_text())
        if t["family"] == "dumbbells":
            var = dumbbell_variance(t)
        chosen = choose(t)
        if t["scene"]["name"] in verify_names():
            continue  # a verification scene is not used to build the presets
        if t["family"].startswith("newtonian") and t["family"] not in ladders:
            ladders[t["family"]] = ladder(t)
        old = families.get(t["family"], {})
        # of two tables of one family, the one that certifies more levels, then the cheaper draft
        if chosen and (len(chosen) > len(old) or (len(chosen) == len(old)
                                                   and min(e["wall_s"] for e in chosen.values())
                                                   < min(e["wall_s"] for e in old.values()))):
            families[t["family"]] = chosen
    data = {"families": families, "dumbbell_variance": var, "ladders": ladders,
            "source": "studies/presets.py from studies/results/tradeoff/*/tradeoff.json"}
    out_file.write_text(json.dumps(data, indent=2) + "\n")
    print(f"written {out_file}")
    for fam, levels in families.items():
        for level, e in levels.items():
            print(f"{fam:30s} {level:9s} {e['configuration']:18s} expected {e['headline']} error "
                  f"{e['expected_error'][e['headline']]:.2e} ({e['wall_s']:.1f} s on {e['measured_on']})")
    checks = []
    if not p.skip_verify:
        from fem_flag import presets as P
        P._data.cache_clear()
        for fam, (source, ref_spec) in verify_scenes.items():
            levels = families.get(fam, {})
            if not levels:
                continue
            ref = reference(ref_spec, next(iter(levels.values()))["headline"])
            if ref is None:
                print(f"verify {fam}: no trade-off table {ref_spec} yet (fem-flag study tradeoff {source})")
                continue
            for level, e in levels.items():
                v = verify(fam, level, e, source, ref)
                checks.append(v)
                print(f"verify {fam} {level} on {v['scene']}: expected ≤ {v['expected_error']:.2e}, measured "
                      f"{v['measured_error']:.2e} ± {v['reference_uncertainty']:.1e} (the reference's), target "
                      f"{v['target']}: {v['verdict']}")
        results_file.write_text(json.dumps({"presets": data, "verification": checks}, indent=2) + "\n")
    # %% Checks
    for fam, levels in families.items():
        for level, e in levels.items():
            assert e["expected_error"][e["headline"]] <= TARGETS[level], (fam, level)
    assert not [v for v in checks if v["verdict"] == "misses"], checks
    return {"presets": data, "verification": checks}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-verify", action="store_true")
    main(skip_verify=ap.parse_args().skip_verify)
