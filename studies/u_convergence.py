"""Convergence of the force-free swimming speed U (and the torque N) of the default helix.

Under the refinements the package used to call "uniform" (h_body, or h_body and h_far, halved at
a fixed size-field growth) U's level changes did not shrink.  This study separates the candidate
causes with one experiment each, every run on the Newtonian default helix (helix-newtonian:
φ = 0.27π, r_f = 0.1, zero-gradient box 10):

* mesh noise: the same problem meshed differently (``geometry.shift`` moves the helix by
  shift·pitch; by helical symmetry the physics is unchanged), so the scatter over shifts at one
  mesh size is the mesh noise, set against the trend;
* h_body at fixed growth (the old ladders), at two growths;
* the size-field growth at fixed h_body (the resolution of the near and intermediate field,
  h = min(h_far, h_body + growth·d) at distance d from the filament);
* true uniform refinement: h_body, h_far and growth scaled together (h(x) scaled everywhere);
* the box (lateral_size) at fixed body mesh;
* the straight-sided filament's volume deficit: the same ladder with the CAD radius raised so that
  the tetrahedral body has the exact volume π r_f²·2π;
* the estimator: −(volume mean of u_x) outside the helix against the lateral-boundary mean;
* the rotlet far field on the lateral boundary (``flow.lateral_boundary = "rotlet"``), over the
  box, h_body, h_far, growth and a uniform ladder.

Result (README, "Convergence of the swimming speed"): growth and the zero-gradient box's
co-rotation are as large as h_body's error and were never refined; h_body converges at an observed
order 1.4–1.7 from 0.07 down after a pre-asymptotic step; U∞ = 0.1822 ± 0.0004.

    python studies/u_convergence.py --out results/u_convergence     # 72 runs, ~1.2 h on 2 shared cores (60 min of solves measured)

Every run's result is cached as ``runs/<name>.json`` under ``out``: a rerun skips finished runs
(delete a file to redo it).  The table goes to ``out/u_convergence.json`` and ``.csv``;
the committed copy is ``studies/results/u_convergence.csv``.
"""

# %% [markdown]
# ## Parameters

# %%
import csv
import gc
import hashlib
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from fem_flag import load_scene, run
from fem_flag.cases.helix import HelixCase
from fem_flag.io.results import write_json
from fem_flag.mesh import tet_volumes
from fem_flag.studies import literate

scene_name = "helix-newtonian"
out = Path("results/u_convergence")  # run cache and tables
cache_dir = None  # mesh cache; None: the package default
shifts = (0.0, 0.2, 0.4, 0.6, 0.8)  # mesh-noise sample: helix moved by shift·pitch [pitch]
# ladder name -> entries (h_body, h_far, growth, lateral_size, shifts, volume-matched radius?, lateral
# boundary) [length, length, -, length, pitch, -, -]
ZG, ROT = "zero-gradient", "rotlet"
ladders = {
    "body g=0.5": [(h, 1.5, 0.5, 10.0, shifts, False, ZG) for h in (0.1, 0.07, 0.05, 0.035)]
    + [(0.025, 1.5, 0.5, 10.0, (0.0, 0.4), False, ZG)],  # 0.4 M unknowns, 5 GB: two meshes only
    # every size scaled by 1/√2 per level
    "uniform L=5": [(h, hf, g, 5.0, (0.0, 0.4), False, ZG) for h, hf, g in ((0.1, 1.5, 0.5), (0.0707, 1.0607, 0.35355),
                                                                             (0.05, 0.75, 0.25))],
    "growth h=0.07": [(0.07, 1.5, g, 10.0, (0.0, 0.4), False, ZG) for g in (0.5, 0.35355, 0.25, 0.17678)],
    "uniform L=10": [(h, hf, g, 10.0, (0.0,), False, ZG) for h, hf, g in ((0.1, 1.5, 0.5), (0.0707, 1.0607, 0.35355),
                                                                           (0.05, 0.75, 0.25))],
    "box h=0.07": [(0.07, 1.5, 0.5, L, (0.0, 0.4), False, ZG) for L in (5.0, 10.0, 20.0)],
    "body g=0.25": [(0.1, 1.5, 0.25, 10.0, (0.0, 0.4), False, ZG), (0.07, 1.5, 0.25, 10.0, (0.0, 0.4), False, ZG),
                    (0.05, 1.5, 0.25, 10.0, (0.0,), False, ZG)],
    "volume-matched g=0.5": [(h, 1.5, 0.5, 10.0, (0.0, 0.4), True, ZG)
                             for h in (0.1, 0.07, 0.05, 0.035)],
    "default h=0.04": [(0.04, 1.5, 0.5, 10.0, (0.0, 0.4), False, ZG), (0.04, 1.5, 0.5, 10.0, (0.0,), False, "rotlet")],
    # the rotlet far field on the lateral boundary (fem_flag.fem.farfield)
    "rotlet box h=0.1": [(0.1, 1.5, 0.5, L, (0.0,), False, ROT) for L in (5.0, 7.0, 10.0, 20.0)],
    "rotlet body g=0.5": [(h, 1.5, 0.5, 10.0, (0.0, 0.4), False, ROT) for h in (0.1, 0.07, 0.05, 0.035)],
    "rotlet h_far h=0.07": [(0.07, hf, 0.5, 10.0, (0.0,), False, ROT) for hf in (1.5, 0.75)],
    "rotlet growth h=0.07": [(0.07, 1.5, g, 10.0, (0.0,), False, ROT) for g in (0.5, 0.35355, 0.25, 0.17678)],
    "rotlet uniform L=10": [(h, hf, g, 10.0, (0.0,), False, ROT) for h, hf, g in ((0.1, 1.5, 0.5),
                                                                                   (0.0707, 1.0607, 0.35355),
                                                                                   (0.05, 0.75, 0.25))],
}
full = True  # the ladders above; False: the small settings (tests), where the full-only checks are skipped
isolate = True  # each missing run in a fresh process (memory); False: in this process

PARAMETERS = ("scene_name", "out", "cache_dir", "shifts", "ladders", "full", "isolate")
# small settings for a quick run (tests, ~1 min): a coarse filament (r_f 0.2 in a box 6) is not
# available from the default scene's keys alone, so: three coarse levels of the two key ladders
SMALL = {
    "ladders": {
        "body g=0.5": [(h, 1.5, 0.5, 5.0, (0.0,), False, ZG) for h in (0.1, 0.07)],
        "rotlet box h=0.1": [(0.1, 1.5, 0.5, L, (0.0,), False, ROT) for L in (5.0, 7.0)],
    },
    "full": False,
}


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Problem
# One run = the default helix scene with the mesh sizes, box and shift of a ladder entry.  For a
# volume-matched entry the filament radius handed to the mesher is raised until the meshed body
# volume is π r_f²·2π (a fixed-point iteration on the mesh alone, best of four); the physics
# (rigid rotation, force-free U) does not depend on the radius otherwise.

# %%
def build_scene(p, h_body, h_far, growth, L, shift, radius, lateral=ZG):
    return load_scene(p.scene_name).with_updates(
        mesh={"h_body": h_body, "h_far": h_far, "growth": growth},
        geometry={"lateral_size": L, "shift": shift, "filament_radius": radius}, flow={"lateral_boundary": lateral})


def meshed_volume(p, scene) -> float:
    bm = HelixCase().build_mesh(scene, cache_dir=p.cache_dir)
    return float(tet_volumes(bm.mesh, bm.mesh.subdomains["body"]).sum())


def matched_radius(p, h_body, h_far, growth, L, shift, r_f) -> tuple[float, float]:
    """CAD radius whose mesh has the exact tube volume (best of four fixed-point steps), and its
    remaining relative volume error."""
    exact = 2 * math.pi**2 * r_f**2
    r, best = r_f, (r_f, math.inf)
    for _ in range(4):
        err = meshed_volume(p, build_scene(p, h_body, h_far, growth, L, shift, r)) / exact - 1
        if abs(err) < abs(best[1]):
            best = (r, err)
        if abs(err) < 1e-3:  # 0.1 % in volume = 0.05 % in radius: U moves < 1e-4 relative (measured dlnU/dlnr ~ -0.2)
            break
        r = round(r / math.sqrt(1 + err), 6)
    return best


def volume_mean_speed(res, r_in: float, r_out: float) -> float:
    """The other estimator of U: −(volume mean of u_x) over the cells whose centroid lies at
    r_in < ρ < r_out from the axis (outside the helix, R_h + r_f = 0.85; the x-averaged u_x is
    constant there in the continuum, so it must agree with the lateral-boundary mean)."""
    from skfem import Basis

    from fem_flag.fem.forms import one

    mesh, problem = res.body_mesh.mesh, res.problem
    c = mesh.p[:, mesh.t].mean(axis=1)
    rho = np.hypot(c[1], c[2])
    cells = np.flatnonzero((rho > r_in) & (rho < r_out))
    w = one.assemble(Basis(mesh, problem.ubasis.elem, elements=cells, intorder=4))
    return float(-(w @ res.fields["u"][0]) / w.sum())


# %% [markdown]
# ## Run
# Each entry is cached under ``out/runs`` by a name made of its settings.

# %%
def run_one(p, h_body, h_far, growth, L, shift, matched, lateral=ZG) -> dict:
    cfg = {"h_body": round(h_body, 6), "h_far": round(h_far, 6), "growth": round(growth, 6), "lateral_size": L,
           "shift": shift, "volume_matched": matched}
    if lateral != ZG:
        cfg["lateral_boundary"] = lateral
    name = hashlib.sha256(json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:12]
    path = Path(p.out) / "runs" / f"{name}.json"
    if path.exists():
        return json.loads(path.read_text())
    if p.isolate:
        return run_isolated(p, (h_body, h_far, growth, L, shift, matched, lateral), path)
    r_f = load_scene(p.scene_name).geometry.filament_radius
    radius, vol_err = (matched_radius(p, h_body, h_far, growth, L, shift, r_f) if matched else (r_f, None))
    sc = build_scene(p, cfg["h_body"], cfg["h_far"], cfg["growth"], L, shift, radius, lateral)
    t0 = time.perf_counter()
    res = run(sc, cache_dir=p.cache_dir)
    wall = time.perf_counter() - t0
    gc.collect()  # release the factorisation before the next run (several GB on the finest meshes)
    if vol_err is None:
        vol_err = meshed_volume(p, sc) / (2 * math.pi**2 * r_f**2) - 1
    row = {**cfg, "cad_radius": radius, "volume_error": vol_err, "U": res.observables["U"],
           "U_volume": volume_mean_speed(res, 1.5, L / 2),
           "torque": res.observables["torque"], "cells": res.mesh_info["cells"],
           "unknowns": res.mesh_info["velocity_dofs"] + res.mesh_info["pressure_dofs"], "wall_seconds": wall}
    write_json(row, path)
    print(f"  {cfg} U={row['U']:.6f} N={row['torque']:.5f} cells={row['cells']} ({wall:.0f} s)", flush=True)
    return row


def run_isolated(p, entry: tuple, path: Path) -> dict:
    """``run_one`` in a fresh Python process (this file with ``--one``), so that no factorisation
    outlives its run: one long process running this study's ladders grew to 8 GB."""
    import fem_flag

    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(fem_flag.__file__).resolve().parents[1]), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, str(Path(__file__).resolve()), "--one", json.dumps(entry), "--out", str(p.out)]
    if p.cache_dir is not None:
        cmd += ["--cache-dir", str(p.cache_dir)]
    subprocess.run(cmd, env=env, check=True)
    return json.loads(path.read_text())


def run_study(p) -> dict:
    rows = []
    for ladder, entries in p.ladders.items():
        for h_body, h_far, growth, L, shifts_, matched, lateral in entries:
            for s in shifts_:
                rows.append({"ladder": ladder, **run_one(p, h_body, h_far, growth, L, s, matched, lateral)})
    return {"rows": rows, "levels": tabulate(p, rows)}


# %% [markdown]
# ## Table
# Per ladder and level: the mean of U and N over the shifts, their scatter (sample standard
# deviation: the mesh noise), the change from the previous level and the observed order from three
# successive levels (refinement ratio from h_body, or from growth on the growth ladder).

# %%
def tabulate(p, rows: list[dict]) -> list[dict]:
    levels = []
    for ladder, entries in p.ladders.items():
        prev = []
        for h_body, h_far, growth, L, shifts_, matched, lateral in entries:
            sel = [r for r in rows if r["ladder"] == ladder and math.isclose(r["h_body"], round(h_body, 6))
                   and math.isclose(r["growth"], round(growth, 6)) and math.isclose(r["h_far"], round(h_far, 6))
                   and r["lateral_size"] == L and r["volume_matched"] == matched
                   and r.get("lateral_boundary", ZG) == lateral]
            U = np.array([r["U"] for r in sel])
            N = np.array([r["torque"] for r in sel])
            lv = {"ladder": ladder, "h_body": h_body, "h_far": h_far, "growth": growth, "lateral_size": L,
                  "volume_matched": matched, "lateral_boundary": lateral, "n": len(sel), "cells": int(np.mean([r["cells"] for r in sel])),
                  "volume_error": float(np.mean([r["volume_error"] for r in sel])),
                  "U": float(U.mean()), "U_sd": float(U.std(ddof=1)) if U.size > 1 else None,
                  "torque": float(N.mean()), "torque_sd": float(N.std(ddof=1)) if N.size > 1 else None,
                  "wall_seconds": float(np.mean([r["wall_seconds"] for r in sel]))}
            gaps = [r["U_volume"] - r["U"] for r in sel if r.get("U_volume") is not None]
            lv["U_volume_minus_U"] = float(np.mean(gaps)) if gaps else None  # estimator (a)
            for q in ("U", "torque"):
                lv[f"{q}_change"] = (lv[q] / prev[-1][q] - 1) if prev else None
                lv[f"{q}_order"] = None
                if len(prev) >= 2:
                    d1, d2 = prev[-1][q] - prev[-2][q], lv[q] - prev[-1][q]
                    key = ("growth" if "growth" in ladder else "lateral_size" if "box" in ladder
                           else "h_far" if "h_far" in ladder else "h_body")
                    ratio = prev[-1][key] / lv[key]
                    if d1 * d2 > 0 and abs(d2) < abs(d1) and ratio != 1:
                        lv[f"{q}_order"] = math.log(abs(d1 / d2)) / math.log(abs(ratio))
            prev.append(lv)
            levels.append(lv)
    return levels


def write_tables(p, table: dict) -> None:
    outdir = Path(p.out)
    write_json(table, outdir / "u_convergence.json")
    cols = ["ladder", "h_body", "h_far", "growth", "lateral_size", "volume_matched", "lateral_boundary", "n", "cells", "volume_error",
            "U", "U_sd", "U_change", "U_order", "U_volume_minus_U", "torque", "torque_sd", "torque_change", "torque_order",
            "wall_seconds"]
    with open(outdir / "u_convergence.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for lv in table["levels"]:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in lv.items()})
    for lv in table["levels"]:
        sd = f"{lv['U_sd']:.1e}" if lv["U_sd"] is not None else "  -   "
        ch = f"{lv['U_change']:+.3%}" if lv["U_change"] is not None else "   -   "
        print(f"{lv['ladder']:22s} h={lv['h_body']:.4f} g={lv['growth']:.4f} L={lv['lateral_size']:4.1f} "
              f"cells={lv['cells']:6d} dV={lv['volume_error']:+.4f} U={lv['U']:.6f} sd={sd} {ch} "
              f"N={lv['torque']:.4f} ({lv['n']} meshes)")


# %% [markdown]
# ## Checks

# %%
def level(table, ladder, i):
    return [lv for lv in table["levels"] if lv["ladder"] == ladder][i]


def checks(table: dict, p) -> None:
    lv = table["levels"]
    assert all(math.isfinite(x["U"]) and x["U"] > 0 for x in lv)
    if not p.full:
        rot = [level(table, "rotlet box h=0.1", i)["U"] for i in range(2)]
        zg = level(table, "body g=0.5", 0)["U"]
        assert rot[0] > zg  # the box's co-rotation lowers the zero-gradient U (same mesh size, box 5)
        print("checks passed (small settings)")
        return
    body = [level(table, "body g=0.5", i) for i in range(5)]
    # (a) the estimator: the volume mean of u_x outside the helix and the lateral-boundary mean
    # differ, averaged over a level's meshes, by < 2e-4 relative (measured ≤ 1.4e-4, either sign) —
    # under a quarter of the smallest h_body change (8.7e-4), so U's trend is not the estimator's
    for x in body:
        assert abs(x["U_volume_minus_U"]) < 2e-4 * x["U"], x
    # (d) mesh noise below the trend from h_body 0.07 on: |change| > 2 × the larger scatter
    for a, b in ((body[1], body[2]), (body[2], body[3])):
        assert abs(b["U"] - a["U"]) > 2 * max(a["U_sd"], b["U_sd"]), (a, b)
    # (f) growth: at h_body 0.07 the growth ladder converges (changes shrink, order > 1.5; measured
    # 2.6) and its first step is larger than the last h_body step at growth 0.5
    g = [level(table, "growth h=0.07", i) for i in range(3)]
    assert g[2]["U_order"] is not None and g[2]["U_order"] > 1.5, g
    assert abs(g[1]["U"] - g[0]["U"]) > abs(body[3]["U"] - body[2]["U"])
    # (c) the box: zero-gradient U rises by > 0.3 % from L 10 to 20 (the co-rotation, ≈ 1.2/L²),
    # the rotlet far field by < 0.1 % (helical-mode tail and mesh noise at h_body 0.1, sd 9e-4)
    box = [level(table, "box h=0.07", i)["U"] for i in range(3)]
    assert box[2] / box[1] - 1 > 0.003, box
    rot = [level(table, "rotlet box h=0.1", i)["U"] for i in range(4)]
    assert abs(rot[3] / rot[2] - 1) < 1e-3, rot
    # (e) the volume deficit is not the cause: matching the volume leaves U's ladder non-monotone
    vm = [level(table, "volume-matched g=0.5", i)["U"] for i in range(4)]
    assert (vm[1] - vm[0]) * (vm[3] - vm[2]) < 0, vm
    print("checks passed")


def main(**overrides) -> dict:
    """Run the study with the Parameters overridden; returns the table after the checks."""
    p = settings(**overrides)
    table = run_study(p)
    write_tables(p, table)
    checks(table, p)
    return table


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(out))
    ap.add_argument("--cache-dir", default=None, help="mesh cache directory")
    ap.add_argument("--one", help="(internal) run one entry, given as JSON, into the run cache")
    args = ap.parse_args()
    cache = Path(args.cache_dir) if args.cache_dir else None
    if args.one:
        run_one(settings(out=Path(args.out), cache_dir=cache, isolate=False), *json.loads(args.one))
    else:
        main(out=Path(args.out), cache_dir=cache)
