"""Fit the constants of ``fem_flag.plan`` (cells, unknowns, factor and step times) and write
``fem_flag/data/plan_fits.json``.

Data: every helix and spheroid mesh in the mesh cache and every mesh of the speed–accuracy studies'
rows (cells against the size-field integral I; the rows record their cells), and timed runs made here, one after the other in this process: a Newtonian ladder (the default
helix and the rotating spheroid over h_body, the coarse helix; unknowns, assembly, factor and
solve times; its meshes join the cache) and short runs on the coarse helix (Oldroyd-B steps in
both forms, the log form in both splittings, dumbbell steps at two ensemble sizes).  ``--rows`` fits the times to the studies'
rows instead (more sizes, but timed while the studies ran, on whatever else the machine was doing)::

    python benchmarks/plan_fit.py [--cache meshes] [--studies studies/results/tradeoff] [--rows]
    python benchmarks/plan_fit.py --steps-only     # only the Oldroyd-B step times (a few minutes)

Run it on an otherwise idle machine (``uptime``'s load average is recorded with the fit).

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


def cells_of_rows(root: Path) -> list[tuple]:
    """(scene, cells, mesh file) of every meshed row of the trade-off studies under ``root``: their
    scenes with the row's settings applied (no meshing needed; the rows record the cells)."""
    out = []
    for f in sorted(root.glob("*/tradeoff.json")):
        t = json.loads(f.read_text())
        # geometry and mesh decide the cells (the full dump's polymer keys are not a valid input)
        base = scene_from_dict({k: t["scene"][k] for k in ("geometry", "mesh")})
        for r in t["rows"]:
            if "failed" in r or not r.get("mesh", {}).get("cells"):
                continue
            upd: dict = {}
            for key, v in r["settings"].items():
                sec, k = key.split(".", 1)
                upd.setdefault(sec, {})[k] = v
            upd = {k: v for k, v in upd.items() if k in ("geometry", "mesh")}
            sc = base.with_updates(**upd)
            if sc.geometry.kind in ("helix", "spheroid"):
                out.append((sc, r["mesh"]["cells"], r["mesh"].get("mesh_file")))
    return out


def fit_cells(cache: Path, rows_root: Path) -> dict:
    """cells = c I^q per geometry kind, over the cached meshes and the trade-off rows' meshes."""
    data: dict = {}
    seen = set()
    for f in sorted(cache.glob("*.json")):
        side = json.loads(f.read_text())
        sc = scene_of_mesh(side)
        if sc is None or "cells" not in side.get("stats", {}):
            continue
        seen.add(f.with_suffix(".msh").name)
        data.setdefault(sc.geometry.kind, []).append((size_integral(sc), side["stats"]["cells"]))
    for sc, cells, name in cells_of_rows(rows_root):
        if name not in seen:
            seen.add(name)
            data.setdefault(sc.geometry.kind, []).append((size_integral(sc), cells))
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
    for kind in kinds:  # the spheroid's box fills more than the helix at equal unknowns: one fit per kind
        sel = [r for r in direct if r["mesh"]["mesh_file"].startswith(kind)]
        if len(sel) >= 3:
            ck, pk, sk = power_fit([r["mesh"]["velocity_dofs"] + r["mesh"]["pressure_dofs"] for r in sel],
                                   [r["timings"]["factor"] for r in sel])
            kinds[kind]["factor_time"] = {"c": ck, "p": pk, "scatter_percent": sk, "runs": len(sel)}
            print(f"factor time {kind} = {ck:.3g} n^{pk:.3f} (scatter {sk:.0f} %, {len(sel)} runs)")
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


#: The Newtonian ladder timed by :func:`time_ladder` (scene, h_body values).
LADDER = (("helix-newtonian", (0.1, 0.07, 0.05, 0.04)), ("spheroid-rotation", (0.14, 0.1, 0.08, 0.06)),
          (None, (0.2, 0.14, 0.1)))


def time_ladder() -> list[dict]:
    """Run the Newtonian ladder here; rows in the shape :func:`fit_dofs_and_times` reads."""
    from fem_flag.runner import run
    from fem_flag.scene import load_scene

    rows = []
    for name, hs in LADDER:
        for h in hs:
            if name is None:
                sc = scene_from_dict({**COARSE, "mesh": {**COARSE["mesh"], "h_body": h}})
            else:
                sc = load_scene(name).with_updates(mesh={"h_body": h})
            t0 = time.perf_counter()
            res = run(sc)
            wall = time.perf_counter() - t0 - res.timings.get("mesh", 0.0)
            rows.append({"label": f"{name or 'helix-coarse'} h_body={h}", "observables": dict(res.observables),
                         "mesh": {**res.mesh_info, "mesh_file": res.mesh_info.get("mesh_file") or sc.geometry.kind},
                         "timings": dict(res.timings), "wall_s": wall})
            t = res.timings
            print(f"{rows[-1]['label']}: {t['assemble']:.2f} + {t['factor']:.2f} + {t['solve']:.2f} s "
                  f"at {res.mesh_info['velocity_dofs'] + res.mesh_info['pressure_dofs']} unknowns", flush=True)
    return rows


def load_average() -> float | None:
    try:
        return float(Path("/proc/loadavg").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


#: Step counts of the two timed runs whose difference gives the time of a step, free of the
#: one-off work of a run's first steps (kernels loaded from numba's cache, first allocations).
#: Measured on the coarse helix with 5000 dumbbells: 0.143 s per step this way against 0.140 s
#: from a 20-step average, so that work is small there; the difference costs 50 steps more.
STEPS = (10, 60)


def timed_step(over: dict) -> tuple[float, dict]:
    """Seconds per step of the coarse helix with ``over``: (T(60) − T(10)) / 50 of two runs."""
    from fem_flag.runner import run

    loops = []
    for n in STEPS:
        d = {**COARSE, **over, "time": {"dt": over["time"]["dt"], "t_end": n * over["time"]["dt"]}}
        res = run(scene_from_dict(d))
        loops.append(res.timings["time_loop"])
    return (loops[1] - loops[0]) / (STEPS[1] - STEPS[0]), res.mesh_info


def fit_steps() -> dict:
    """Seconds per step: Oldroyd-B per unknown for each form (:func:`fit_oldroyd_steps`); dumbbells
    a per-unknown part (the back-solves, the load assembly) plus a part per dumbbell, from two
    ensemble sizes."""
    return {**fit_oldroyd_steps(), **fit_dumbbell_steps()}


def fit_oldroyd_steps() -> dict:
    """Seconds per Oldroyd-B step per unknown: the stress form and the log form in both splittings."""
    out = {}
    forms = {"stress": {"log_conformation": False}, "log": {"log_conformation": True, "log_splitting": "lie"},
             "log_strang": {"log_conformation": True, "log_splitting": "strang"}}
    for form, keys in forms.items():
        s, mi = timed_step({"polymer": {"model": "oldroyd-b", "De": 1.0, "gamma": 0.05, **keys},
                            "time": {"dt": 0.05}})
        n = mi["velocity_dofs"] + mi["pressure_dofs"]
        out[form] = s / n
        print(f"Oldroyd-B {form} form: {s:.3f} s per step at {n} unknowns")
    return {"oldroyd_step": {"per_dof_stress": out["stress"], "per_dof_log": out["log"],
                             "per_dof_log_strang": out["log_strang"]}}


def fit_dumbbell_steps() -> dict:
    """Seconds per dumbbell step: a per-unknown part and a part per dumbbell (two ensemble sizes)."""
    sizes, steps = (5000, 20000), []
    for nd in sizes:
        s, mi = timed_step({"polymer": {"model": "hookean", "De": 1.0, "Gd": 0.55, "gamma": 0.05, "dumbbells": nd},
                            "time": {"dt": 0.02}})
        n = mi["velocity_dofs"] + mi["pressure_dofs"]
        steps.append(s)
        print(f"dumbbells {nd}: {s:.3f} s per step at {n} unknowns")
    slope = max((steps[1] - steps[0]) / (sizes[1] - sizes[0]), 0.0)
    fixed = steps[0] - slope * sizes[0]
    return {"dumbbell_step": {"per_dumbbell": slope, "per_dof": fixed / n,
                              "note": "two back-solves (self-exclusion) and one load assembly per step at the measured size"}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache", default=str(ROOT / "meshes"))
    ap.add_argument("--studies", default=str(ROOT / "studies" / "results" / "tradeoff"),
                    help="trade-off studies whose rows' meshes join the cells fit")
    ap.add_argument("--rows", action="store_true", help="fit the times to the studies' rows instead of timing here")
    ap.add_argument("--steps-only", action="store_true",
                    help="time only the coarse-helix Oldroyd-B steps and replace those entries of the fit file")
    a = ap.parse_args()
    t0, load0 = time.perf_counter(), load_average()
    path = ROOT / "fem_flag" / "data" / "plan_fits.json"
    if a.steps_only:
        out = json.loads(path.read_text())
        out.update(fit_oldroyd_steps())
        out["steps_fitted_with"] = {"script": "benchmarks/plan_fit.py --steps-only", "git_revision": git_revision(),
                                    "load_average": [load0, load_average()], "date": time.strftime("%Y-%m-%d"),
                                    "seconds": round(time.perf_counter() - t0, 1)}
        path.write_text(json.dumps(out, indent=2) + "\n")
        print(f"written {path} (step entries)")
        return
    rows = read_rows(Path(a.studies)) if a.rows else time_ladder()
    kinds = fit_cells(Path(a.cache), Path(a.studies))
    times = fit_dofs_and_times(rows, kinds)
    steps = fit_steps()
    out = {"kinds": kinds, **times, **steps,
           "fitted_with": {"script": "benchmarks/plan_fit.py", "git_revision": git_revision(),
                           "times_from": a.rows and "trade-off rows" or "the Newtonian ladder timed here",
                           "load_average": [load0, load_average()],
                           "date": time.strftime("%Y-%m-%d"), "seconds": round(time.perf_counter() - t0, 1)}}
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"written {path}")


if __name__ == "__main__":
    main()
