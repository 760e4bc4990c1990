"""Fit the constants of ``fem_flag.plan`` (cells, unknowns, factor and step times) and write
``fem_flag/data/plan_fits.json``.

Data: every helix and spheroid mesh in the mesh cache (cells against the size-field integral I),
the rows of the speed–accuracy studies in ``studies/results/tradeoff/*/rows`` (unknowns, factor
and solve times), and a few short timed runs made here on the coarse helix (Oldroyd-B steps in
both forms, dumbbell steps at two ensemble sizes)::

    python benchmarks/plan_fit.py [--cache meshes] [--rows studies/results/tradeoff]

It prints each fit's scatter (max |log(predicted/measured)| as a percentage), the number the
plan's stated uncertainty rests on.  Times depend on the machine and on what else runs on it.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from fem_flag.plan import size_integral
from fem_flag.provenance import git_revision
from fem_flag.scene import scene_from_dict

ROOT = Path(__file__).resolve().parents[1]
COARSE = {"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
          "mesh": {"h_body": 0.1, "h_far": 1.0}}


def scene_of_mesh(sidecar: dict):
    pr = sidecar["params"]
    if sidecar["builder"] not in ("helix", "spheroid"):
        return None
    m = {k: pr[k] for k in ("h_body", "h_far", "growth")}
    if sidecar["builder"] == "helix":
        if pr.get("shift"):
            return None
        g = {"kind": "helix", **{k: pr[k] for k in ("pitch_angle", "filament_radius", "lateral_size")}}
        return scene_from_dict({"geometry": g, "mesh": m})
    if sidecar["builder"] == "spheroid":
        g = {"kind": "spheroid", "semi_axes": pr["semi_axes"], "box": pr["box"], "outer": pr["outer"],
             "motion": "rotation" if pr["periodic"] else "translation"}
        flow = {} if pr["periodic"] else {"flow": {"lateral_boundary": "no-slip"}}
        return scene_from_dict({"geometry": g, "mesh": m, **flow})
    return None


def power_fit(x, y) -> tuple[float, float, float]:
    """y = c x^p by least squares in logs; returns c, p and the max |log error| in percent."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    p, lc = np.polyfit(lx, ly, 1)
    scatter = float(np.max(np.abs(ly - (lc + p * lx)))) * 100
    return float(math.exp(lc)), float(p), scatter


def fit_cells(cache: Path) -> dict:
    data: dict = {}
    for f in sorted(cache.glob("*.json")):
        side = json.loads(f.read_text())
        sc = scene_of_mesh(side)
        if sc is None or "cells" not in side.get("stats", {}):
            continue
        data.setdefault(sc.geometry.kind, []).append((size_integral(sc), side["stats"]["cells"]))
    out = {}
    for kind, pts in data.items():
        c, q, scatter = power_fit(*zip(*pts))
        out[kind] = {"c": c, "q": q, "scatter_percent": scatter, "meshes": len(pts)}
        print(f"cells {kind}: c = {c:.4g}, q = {q:.4f}, scatter {scatter:.1f} % over {len(pts)} meshes")
    return out


def read_rows(root: Path) -> list[dict]:
    rows = []
    for f in sorted(root.glob("*/rows/*.json")):
        r = json.loads(f.read_text())
        if "failed" not in r:
            rows.append(r)
    return rows


def fit_dofs_and_times(rows: list[dict], kinds: dict) -> dict:
    newt = [r for r in rows if r["timings"].get("factor") and "time_loop" not in r["timings"]]
    for kind in kinds:
        sel = [r for r in newt if r["mesh"]["mesh_file"].startswith(kind)]
        if sel:
            kinds[kind]["velocity_dofs_per_cell"] = float(np.mean([r["mesh"]["velocity_dofs"] / r["mesh"]["cells"] for r in sel]))
            kinds[kind]["pressure_dofs_per_cell"] = float(np.mean([r["mesh"]["pressure_dofs"] / r["mesh"]["cells"] for r in sel]))
    direct = [r for r in newt if r["observables"] and r["label"] != "solver=schur-cg"]
    n = [r["mesh"]["velocity_dofs"] + r["mesh"]["pressure_dofs"] for r in direct]
    c, p, s = power_fit(n, [r["timings"]["factor"] for r in direct])
    cs, ps, ss = power_fit(n, [r["timings"]["solve"] for r in direct])
    ca, pa, sa = power_fit(n, [r["timings"]["assemble"] for r in direct])
    rest = [r["wall_s"] - sum(r["timings"][k] for k in ("assemble", "factor", "solve")) for r in direct]
    print(f"factor time = {c:.3g} n^{p:.3f} (scatter {s:.0f} %), solve = {cs:.3g} n^{ps:.3f} (scatter {ss:.0f} %), "
          f"assembly = {ca:.3g} n^{pa:.3f} (scatter {sa:.0f} %), rest median {np.median(rest):.2f} s, {len(direct)} runs")
    return {"factor_time": {"c": c, "p": p, "scatter_percent": s, "runs": len(direct)},
            "solve_time": {"c": cs, "p": ps, "scatter_percent": ss, "runs": len(direct)},
            "assembly_time": {"c": ca, "p": pa, "scatter_percent": sa, "runs": len(direct)},
            "overhead_s": float(np.median(rest))}


def timed_steps(over: dict, steps: int = 20) -> tuple[float, dict]:
    from fem_flag.runner import run

    d = {**COARSE, **over}
    res = run(scene_from_dict(d))
    return res.timings["time_loop"] / steps, res.mesh_info


def fit_steps() -> dict:
    """Seconds per step: Oldroyd-B per unknown for each form; dumbbells a per-unknown part (the
    back-solves, the load assembly) plus a part per dumbbell, from two ensemble sizes."""
    out = {}
    for log in (False, True):
        dt = 0.05
        s, mi = timed_steps({"polymer": {"model": "oldroyd-b", "De": 1.0, "gamma": 0.05, "log_conformation": log},
                             "time": {"dt": dt, "t_end": 20 * dt}})
        n = mi["velocity_dofs"] + mi["pressure_dofs"]
        out["log" if log else "stress"] = s / n
        print(f"Oldroyd-B {'log' if log else 'stress'} form: {s:.3f} s per step at {n} unknowns")
    sizes, steps = (5000, 20000), []
    for nd in sizes:
        s, mi = timed_steps({"polymer": {"model": "hookean", "De": 1.0, "Gd": 0.55, "gamma": 0.05, "dumbbells": nd},
                             "time": {"dt": 0.02, "t_end": 0.4}})
        n = mi["velocity_dofs"] + mi["pressure_dofs"]
        steps.append(s)
        print(f"dumbbells {nd}: {s:.3f} s per step at {n} unknowns")
    slope = max((steps[1] - steps[0]) / (sizes[1] - sizes[0]), 0.0)
    fixed = steps[0] - slope * sizes[0]
    return {"oldroyd_step": {"per_dof_stress": out["stress"], "per_dof_log": out["log"]},
            "dumbbell_step": {"per_dumbbell": slope, "per_dof": fixed / n,
                              "note": "two back-solves (self-exclusion) and one load assembly per step at the measured size"}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default=str(ROOT / "meshes"))
    ap.add_argument("--rows", default=str(ROOT / "studies" / "results" / "tradeoff"))
    a = ap.parse_args()
    t0 = time.perf_counter()
    kinds = fit_cells(Path(a.cache))
    times = fit_dofs_and_times(read_rows(Path(a.rows)), kinds)
    steps = fit_steps()
    out = {"kinds": kinds, **times, **steps,
           "fitted_with": {"script": "benchmarks/plan_fit.py", "git_revision": git_revision(),
                           "date": time.strftime("%Y-%m-%d"), "seconds": round(time.perf_counter() - t0, 1)}}
    path = ROOT / "fem_flag" / "data" / "plan_fits.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"written {path}")


if __name__ == "__main__":
    main()
