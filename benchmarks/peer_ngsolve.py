"""Benchmark: time to accuracy of fem_flag's Newtonian core against NGSolve on this machine.

The problem (lengths 1/k, η = 1, ω = 1) is the scene ``spheroid-rotation``: a prolate spheroid
(x/b)² + (y² + z²)/a² ≤ 1, b = 1, a = 0.35, rotating about x (u = x̂ × x on its surface) in the
box [−2, 2] × [−5, 5]², periodic in x, lateral faces natural for the Laplacian form
∫∇u:∇v − ∫p div v (zero pseudo-traction, fem_flag's "zero-gradient"), Taylor–Hood P2/P1.  The
output is the torque about x that the body exerts on the fluid (T ≈ 2.3 > 0).

Methods, each a ladder of body mesh sizes h (every level in a fresh process):

* fem_flag through its public API (``load_scene`` / ``run``, a fresh mesh cache per level so
  "mesh" is real meshing): the default penalty body (``flow = {}``), the body removed with
  u = u_B on its surface (``flow.body = "surface"``) and the same with an isoparametric P2 body
  surface (``mesh.curved = true``).  A variant whose scene is refused (a fem_flag without the
  key) is skipped with a one-line note.
* NGSolve: netgen OCC geometry (box minus ellipsoid, x faces identified periodic, ``maxh`` on the
  body face, coarse far away), the body removed and u = u_B imposed, Taylor–Hood P2/P1 on curved
  elements of order 2 and 3, and P3/P2 (curved order 3) for the reference: at fixed grading the
  element size next to the body is about h + grading·a, so P2's body-h ladder converges slowly
  below h ≈ 0.1, which the higher order does not.  Symmetric storage, a direct solver (PARDISO
  with METIS ordering when MKL is found).  Its
  torque is the residual of the symmetric-stress form σ = −pI + ∇u + ∇uᵀ at the solution tested
  with w = x̂ × x on the body's boundary DOFs (zero elsewhere): since the discrete equations hold
  for every test function vanishing on the body, this depends on w's trace only (the surface
  integral of σn, printed in the JSON, is less accurate).

The converged value is not assumed: per method, Richardson extrapolation of its three finest
levels with the observed order (printed).  Every level's error is against one reference (the
extrapolation of the last NGSolve method, P3/P2, or ``--reference``).  With the mesh
grading (NGSolve) or growth (fem_flag) held fixed, a body-h ladder converges to a limit that
keeps the grading's error: its observed order is the ladder's, and a ladder whose own limit is
off the reference by more than a bound is marked when it merely passes through that bound.  Time to 0.2 % / 0.1 % is that of
the coarsest level from which on every finer level of the method is within the bound, with and
without meshing.  "total" is the in-process wall time of one level (meshing to torque, without
interpreter start and imports).

NGSolve is not a dependency of fem_flag and lives in its own environment, e.g.
``python3 -m venv ngs-venv && ngs-venv/bin/pip install ngsolve mkl`` (mkl: PARDISO).  Run with
fem_flag's interpreter::

    python benchmarks/peer_ngsolve.py --ngsolve-python PATH [--threads 2] [--reference X] [--quick]
                                      [--fem-root CHECKOUT] [--same-mesh] [--out FILE.json]

``--quick``: two coarse levels of each method but P3/P2 (a smoke test, under two minutes).  Markdown goes to
stdout; ``--out`` writes the same rows as JSON.  ``--same-mesh`` adds fem_flag's own penalty meshes
(spheroid h 0.08, ``helix-newtonian``) solved by NGSolve with the identical discretisation: the
torques agree to ~1e-11, so the phase times there compare the codes alone.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from checkout import run_worker  # noqa: E402

from fem_flag.studies.convergence import richardson_graded  # noqa: E402

FEM_CHILD = r"""
import json, sys, tempfile, time
import fem_flag
from fem_flag.scene import SceneError, load_scene
from fem_flag.runner import run
h, flow, mesh = float(sys.argv[1]), json.loads(sys.argv[2]), json.loads(sys.argv[3])
try:
    scene = load_scene("spheroid-rotation").with_updates(mesh={"h_body": h, **mesh}, flow=flow)
except SceneError as e:
    print("@@" + json.dumps({"fem_flag": fem_flag.__file__, "refused": str(e)})); sys.exit()
t0 = time.perf_counter()
with tempfile.TemporaryDirectory() as d:
    res = run(scene, cache_dir=d)
wall = time.perf_counter() - t0
print("@@" + json.dumps({
    "fem_flag": fem_flag.__file__, "torque": res.observables["torque"], "unknowns": res.problem.n_unknowns,
    "cells": res.mesh_info["cells"], "timings": {**res.timings, "wall": wall},
    "solver": res.solver_info.get("backend", res.solver_info.get("solver")),
}))
"""

NGS_CHILD = r"""
import json, sys, time
h, order, curve, threads, far, grading = (float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]),
                                          int(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6]))
inverse = sys.argv[7]
import ngsolve
from netgen.occ import Axes, Box, Ellipsoid, IdentificationType, OCCGeometry, Pnt, X, Y
from ngsolve import (CF, BilinearForm, BoundaryFromVolumeCF, Grad, GridFunction, H1, Id, InnerProduct, Integrate,
                     Mesh, Periodic, SetNumThreads, TaskManager, VectorH1, div, ds, dx, specialcf, y, z)
from ngsolve.la import GetAvailableSolvers
from pyngcore import Flags
SetNumThreads(threads)
if inverse == "auto":
    inverse = next(s for s in ("pardiso", "umfpack", "sparsecholesky") if s in GetAvailableSolvers())
t, T = {}, time.perf_counter()
def lap(name):
    global T
    now = time.perf_counter(); t[name] = now - T; T = now
with TaskManager():
    box = Box(Pnt(-2, -5, -5), Pnt(2, 5, 5))
    body = Ellipsoid(Axes(Pnt(0, 0, 0), n=X, h=Y), 1.0, 0.35)
    body.faces.name = "body"
    body.faces.maxh = h
    box.faces.Min(X).Identify(box.faces.Max(X), "periodic", IdentificationType.PERIODIC)
    mesh = Mesh(OCCGeometry(box - body).GenerateMesh(maxh=far, grading=grading))
    lap("mesh")
    mesh.Curve(curve)
    lap("curve")
    Xs = Periodic(VectorH1(mesh, order=order, dirichlet="body")) * Periodic(H1(mesh, order=order - 1))
    (u, p), (v, q) = Xs.TnT()
    a = BilinearForm(Xs, symmetric=True)
    a += (InnerProduct(Grad(u), Grad(v)) - div(u) * q - div(v) * p) * dx
    a.Assemble()
    uB = CF((0, -z, y))
    gf = GridFunction(Xs)
    gf.components[0].Set(uB, definedon=mesh.Boundaries("body"))
    res = (-a.mat * gf.vec).Evaluate()
    lap("assemble")
    if inverse == "pardiso":
        a.mat.inverse_flags = Flags({"ordering": "metis"})
    inv = a.mat.Inverse(Xs.FreeDofs(), inverse=inverse)
    lap("factor")
    gf.vec.data += inv * res
    lap("solve")
    uh, ph = gf.components
    w = GridFunction(Xs.components[0])
    w.Set(uB, definedon=mesh.Boundaries("body"))
    torque = Integrate(InnerProduct(Grad(uh) + Grad(uh).trans, Grad(w)) - ph * div(w), mesh)
    lap("torque")
G = BoundaryFromVolumeCF(Grad(uh))
tr = (-ph * Id(3) + G + G.trans) * specialcf.normal(3)
surface = Integrate((y * tr[2] - z * tr[1]) * ds("body"), mesh)
t["total"] = sum(t.values())
print("@@" + json.dumps({"torque": torque, "torque_surface": surface, "unknowns": Xs.FreeDofs().NumSet(), "cells": mesh.ne,
                         "timings": t, "solver": inverse, "ngsolve": ngsolve.__version__}))
"""

SAME_FEM_CHILD = r"""
import json, sys, tempfile
from pathlib import Path
import meshio, numpy as np
import fem_flag
from fem_flag.fem.observables import body_force_and_torque
from fem_flag.scene import load_scene
from fem_flag.runner import run
name, h, out = sys.argv[1], sys.argv[2], sys.argv[3]
scene = load_scene(name) if h == "scene" else load_scene(name).with_updates(mesh={"h_body": float(h)})
with tempfile.TemporaryDirectory() as d:
    res = run(scene, cache_dir=d)
    m = meshio.read(Path(d) / res.mesh_info["mesh_file"])
prob = res.problem  # the held rotation's torque, to check that both solved the same discrete problem
uB = prob.rigid_velocity(0.0, 1.0)
u, _ = prob.expand(res.solver.solve(prob.rhs(body_velocity=uB)), body_velocity=uB)
names = {(int(t), int(dim)): k for k, (t, dim) in m.field_data.items()}
arrays = {"points": m.points}
for block, tags in zip(m.cells, m.cell_data["gmsh:physical"]):
    if block.type in ("tetra", "triangle"):
        for t in np.unique(tags):
            key = f"{block.type}:{names[int(t), 3 if block.type == 'tetra' else 2]}"
            arrays[key] = np.concatenate([arrays.get(key, np.zeros((0, block.data.shape[1]), int)), block.data[tags == t]])
np.savez(out, **arrays)
print("@@" + json.dumps({"fem_flag": fem_flag.__file__, "torque": float(body_force_and_torque(prob, u, uB)[1][0]),
                         "unknowns": prob.n_unknowns, "cells": res.mesh_info["cells"], "timings": res.timings,
                         "penalty": scene.flow.penalty, "solver": res.solver_info.get("backend")}))
"""

SAME_NGS_CHILD = r"""
import json, sys, time
import numpy as np
from netgen.meshing import FaceDescriptor, Mesh as NGMesh, PointId
from ngsolve import (CF, BilinearForm, GridFunction, H1, InnerProduct, Integrate, LinearForm, Mesh, Periodic,
                     SetNumThreads, TaskManager, VectorH1, Grad, div, dx, y, z)
from ngsolve.la import GetAvailableSolvers
from pyngcore import Flags
path, threads, eps = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
SetNumThreads(threads)
t, T = {}, time.perf_counter()
def lap(name):
    global T
    now = time.perf_counter(); t[name] = now - T; T = now
d = np.load(path)
P, m = d["points"], NGMesh(dim=3)
m.AddPoints(np.ascontiguousarray(P, dtype=float))
vols = [k for k in d.files if k.startswith("tetra:")]
for i, k in enumerate(vols, 1):
    m.SetMaterial(i, k[6:])
    m.AddElements(dim=3, index=i, data=np.ascontiguousarray(d[k], dtype=np.int32), base=0)
for j, k in enumerate([k for k in d.files if k.startswith("triangle:")], 1):
    m.Add(FaceDescriptor(surfnr=j, domin=vols.index("tetra:fluid") + 1, domout=0, bc=j))
    m.SetBCName(j - 1, k[9:])
    m.AddElements(dim=2, index=j, data=np.ascontiguousarray(d[k], dtype=np.int32), base=0)
lo, hi = np.unique(d["triangle:xmin"]), np.unique(d["triangle:xmax"])  # periodic pairs: same (y, z)
lo, hi = lo[np.lexsort(np.round(P[lo, 1:], 7).T)], hi[np.lexsort(np.round(P[hi, 1:], 7).T)]
assert len(lo) == len(hi) and np.abs(P[lo, 1:] - P[hi, 1:]).max() < 1e-7, "periodic faces do not match"
for i, j in zip(lo, hi):
    m.AddPointIdentification(PointId(int(i) + 1), PointId(int(j) + 1), identnr=1, type=2)
mesh = Mesh(m)
lap("mesh")
with TaskManager():
    Xs = Periodic(VectorH1(mesh, order=2)) * Periodic(H1(mesh, order=1))
    (u, p), (v, q) = Xs.TnT()
    a = BilinearForm(Xs, symmetric=True)
    a += (InnerProduct(Grad(u), Grad(v)) - div(u) * q - div(v) * p) * dx + (1 / eps) * u * v * dx("body")
    a.Assemble()
    uB = CF((0, -z, y))
    f = LinearForm((1 / eps) * uB * v * dx("body")).Assemble()
    lap("assemble")
    inverse = sys.argv[4]
    if inverse == "auto":
        inverse = next(s for s in ("pardiso", "umfpack", "sparsecholesky") if s in GetAvailableSolvers())
    if inverse == "pardiso":
        a.mat.inverse_flags = Flags({"ordering": "metis"})
    inv = a.mat.Inverse(Xs.FreeDofs(), inverse=inverse)
    lap("factor")
    gf = GridFunction(Xs)
    gf.vec.data = inv * f.vec
    lap("solve")
    dv = uB - gf.components[0]
    torque = Integrate((1 / eps) * (y * dv[2] - z * dv[1]) * dx("body"), mesh)
t["total"] = sum(t.values())
print("@@" + json.dumps({"torque": torque, "unknowns": Xs.FreeDofs().NumSet(), "cells": mesh.ne, "timings": t,
                         "matrix_entries": a.mat.nze, "solver": inverse}))
"""
#: (scene, h_body or "scene") of the same-mesh comparison
SAME_MESH = [("spheroid-rotation", "0.08"), ("helix-newtonian", "scene")]

#: (label, flow, mesh keys, h ladder, quick ladder)
FEM_METHODS = [
    ("fem_flag penalty", {}, {}, [0.1, 0.07, 0.05, 0.035, 0.025], [0.14, 0.1]),
    ("fem_flag surface", {"body": "surface"}, {}, [0.1, 0.07, 0.05, 0.035], [0.14, 0.1]),
    ("fem_flag surface curved", {"body": "surface"}, {"curved": True}, [0.1, 0.07, 0.05, 0.035], [0.14, 0.1]),
    # the scene's growth 0.5 leaves the curved body-h ladder a limit ~0.16 % high (measured: growth
    # 0.5 → 0.3 → 0.2 at h 0.05 moves the torque by −0.20 %, −0.04 %); a finer growth for comparison
    ("fem_flag surface curved growth 0.3", {"body": "surface"}, {"curved": True, "growth": 0.3},
     [0.07, 0.05, 0.035], []),
]
#: (label, velocity order, curving order, h ladder, quick ladder); the last one gives the reference
NGS_METHODS = [
    ("NGSolve P2/P1 curve 2", 2, 2, [0.2, 0.14, 0.1, 0.07, 0.05], [0.3, 0.2]),
    ("NGSolve P2/P1 curve 3", 2, 3, [0.2, 0.14, 0.1, 0.07, 0.05], [0.3, 0.2]),
    ("NGSolve P3/P2 curve 3", 3, 3, [0.3, 0.2, 0.14], []),  # not in --quick: ~150k unknowns
]
PHASES = ("mesh", "curve", "assemble", "factor", "solve", "torque")


def run_ngsolve(python: str, source: str, *args: str) -> dict:
    """``python -c source *args`` in a fresh process of ``python`` (NGSolve's environment), parsed."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run([python, "-c", source, *args], capture_output=True, text=True, env=env)
    if done.returncode:
        raise RuntimeError(f"NGSolve worker failed:\n{done.stderr[-3000:]}")
    return json.loads([ln for ln in done.stdout.splitlines() if ln.startswith("@@")][-1][2:])


def time_to(rows: list[dict], bound: float) -> dict | None:
    """The coarsest level from which on every finer level has |error| < bound."""
    ok = None
    for r in reversed(rows):
        if abs(r["error"]) >= bound:
            break
        ok = r
    if ok is None:
        return None
    t = ok["timings"]
    meshing = t["mesh"] + t.get("curve", 0.0)
    return {"h": ok["h"], "total": t["total"], "without_meshing": t["total"] - meshing}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ngsolve-python", required=True, help="interpreter of NGSolve's own environment")
    ap.add_argument("--fem-root", type=Path, default=Path(__file__).resolve().parents[1],
                    help="checkout whose fem_flag is timed (default: this one)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reference", type=float, help="converged torque (default: NGSolve's extrapolation)")
    ap.add_argument("--quick", action="store_true", help="two coarse levels of each method")
    ap.add_argument("--far", type=float, default=1.5, help="NGSolve maxh away from the body")
    ap.add_argument("--grading", type=float, default=0.3, help="netgen's mesh grading")
    ap.add_argument("--inverse", default="auto", help="NGSolve direct solver (auto: pardiso, umfpack, ...)")
    ap.add_argument("--same-mesh", action="store_true", help="also: fem_flag's own meshes solved by NGSolve")
    ap.add_argument("--out", type=Path, help="write the results as JSON here")
    args = ap.parse_args()
    for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[k] = str(args.threads)
    notes, methods = [], []
    for label, flow, mesh, ladder, quick in FEM_METHODS:
        rows = []
        for h in quick if args.quick else ladder:
            r = run_worker(args.fem_root.resolve(), FEM_CHILD, str(h), json.dumps(flow), json.dumps(mesh))
            if "refused" in r:
                notes.append(f"{label}: skipped, scene refused: {r['refused']}")
                break
            rows.append({"h": h, **r})
            print(f"<!-- {label} h={h}: T={r['torque']:.6f} in {r['timings']['total']:.1f} s -->", flush=True)
        if rows:
            methods.append({"method": label, "levels": rows})
    for label, order, curve, ladder, quick in NGS_METHODS:
        rows = []
        for h in quick if args.quick else ladder:
            r = run_ngsolve(args.ngsolve_python, NGS_CHILD, str(h), str(order), str(curve), str(args.threads), str(args.far),
                            str(args.grading), args.inverse)
            rows.append({"h": h, **r})
            print(f"<!-- {label} h={h}: T={r['torque']:.6f} in {r['timings']['total']:.1f} s -->", flush=True)
        if rows:
            methods.append({"method": label, "levels": rows})
    for m in methods:
        m["richardson"] = richardson_graded([r["h"] for r in m["levels"]], [r["torque"] for r in m["levels"]])
    ngs = [m for m in methods if m["method"].startswith("NGSolve")]
    if args.reference is not None:
        ref, ref_from = args.reference, "--reference"
    elif ngs[-1]["richardson"]:
        ref, ref_from = ngs[-1]["richardson"]["value"], f"{ngs[-1]['method']} extrapolation"
    else:
        ref, ref_from = ngs[-1]["levels"][-1]["torque"], f"{ngs[-1]['method']} finest level (no extrapolation)"
    for m in methods:
        for r in m["levels"]:
            r["error"] = r["torque"] / ref - 1
        m["time_to"] = {f"{b:g}": time_to(m["levels"], b / 100) for b in (0.2, 0.1)}
    same = same_mesh(args) if args.same_mesh else []
    report(methods, ref, ref_from, notes, same, args)
    if args.out:
        args.out.write_text(json.dumps({"reference": ref, "reference_from": ref_from, "threads": args.threads,
                                        "notes": notes, "methods": methods, "same_mesh": same},
                                       indent=1, allow_nan=False))
    return 0


def same_mesh(args) -> list[dict]:
    """fem_flag's penalty scenes (P2/P1, body cells penalised) and NGSolve on the very same mesh and
    discretisation (mesh read from fem_flag's file, x faces identified), one fresh process each."""
    import tempfile

    rows = []
    for scene, h in SAME_MESH:
        with tempfile.TemporaryDirectory() as d:
            npz = str(Path(d) / "mesh.npz")
            fem = run_worker(args.fem_root.resolve(), SAME_FEM_CHILD, scene, h, npz)
            ngs = run_ngsolve(args.ngsolve_python, SAME_NGS_CHILD, npz, str(args.threads), str(fem["penalty"]),
                              args.inverse)
        rows.append({"scene": scene, "h_body": h, "fem_flag": fem, "ngsolve": ngs})
        print(f"<!-- same mesh {scene}: fem_flag T={fem['torque']:.9f}, NGSolve T={ngs['torque']:.9f} -->", flush=True)
    return rows


def report(methods: list[dict], ref: float, ref_from: str, notes: list[str], same: list[dict], args) -> None:
    """Print the Markdown tables: levels, extrapolations, time to 0.2 % / 0.1 %, same mesh."""
    print(f"\n## Torque of the rotating spheroid, {args.threads} threads\n")
    ngs = next((r for m in methods for r in m["levels"] if "ngsolve" in r), None)
    if ngs:
        print(f"NGSolve {ngs['ngsolve']}, direct solver {ngs['solver']}; far maxh {args.far}, grading {args.grading}.")
    fem = next((r for m in methods for r in m["levels"] if "solver" in r and "ngsolve" not in r), None)
    if fem:
        print(f"fem_flag direct solver {fem['solver']}.")
    print(f"Reference torque {ref:.7f} ({ref_from}).\n")
    print("| method | h_body | cells | unknowns | torque | error | mesh s | curve s | assemble s | factor s "
          "| solve s | torque s | total s |")
    print("|" + "---|" * 13)
    for m in methods:
        for r in m["levels"]:
            t = r["timings"]
            cells = " | ".join(f"{t[k]:.2f}" if k in t else "–" for k in PHASES)
            print(f"| {m['method']} | {r['h']:g} | {r['cells']} | {r['unknowns']} | {r['torque']:.6f} "
                  f"| {r['error']:+.3%} | {cells} | {t['total']:.2f} |")
    print("\n| method | extrapolated torque | observed order | from h | error vs reference |")
    print("|---|---|---|---|---|")
    for m in methods:
        x = m["richardson"]
        if x:
            print(f"| {m['method']} | {x['value']:.7f} | {x['order']:.2f} | {', '.join(f'{h:g}' for h in x['h'])} "
                  f"| {x['value'] / ref - 1:+.3%} |")
        else:
            print(f"| {m['method']} | – (fewer than 3 levels or not monotone) | – | – | – |")
    print("\n| method | time to 0.2 % (h; total / without meshing) | time to 0.1 % |")
    print("|---|---|---|")
    for m in methods:
        cells = []
        for b in ("0.2", "0.1"):
            x = m["time_to"][b]
            cell = f"h {x['h']:g}: {x['total']:.1f} s / {x['without_meshing']:.1f} s" if x else "not reached"
            lim = m["richardson"]["value"] / ref - 1 if m["richardson"] else None
            if x and lim is not None and abs(lim) >= float(b) / 100:
                cell += f" (own limit {lim:+.2%}: passing through, not converged)"
            cells.append(cell)
        print(f"| {m['method']} | {cells[0]} | {cells[1]} |")
    if same:
        print("\nSame mesh (fem_flag's penalty mesh and discretisation in both; held rotation's torque):\n")
        print("| scene | code | cells | unknowns | torque | mesh s | assemble s | factor s | solve s |")
        print("|---|---|---|---|---|---|---|---|---|")
        for r in same:
            for code in ("fem_flag", "ngsolve"):
                x, t = r[code], r[code]["timings"]
                print(f"| {r['scene']} | {code} | {x['cells']} | {x['unknowns']} | {x['torque']:.9f} | "
                      + " | ".join(f"{t[k]:.2f}" for k in ("mesh", "assemble", "factor", "solve")) + " |")
    for n in notes:
        print(f"\n{n}")


if __name__ == "__main__":
    sys.exit(main())
