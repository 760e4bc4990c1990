"""Penalty (ε) study: observables as ε → 0 on one mesh, measured rate, extrapolation."""

from __future__ import annotations

import csv
import logging
import time
from pathlib import Path

import numpy as np

from ..cases import case_for
from ..fem.solvers import make_solver
from ..scene import Scene
from .convergence import flatten_observables, observed_order, richardson
from .refine import SKIP

logger = logging.getLogger(__name__)


def penalty_study(scene: Scene, eps: list[float], progress: bool = False, cache_dir=None) -> dict:
    """Re-factor and solve the scene for each ε (same mesh), largest ε first.

    The rate p of O(ε) = O* + c ε^p is measured from consecutive triples
    (requires a constant ratio between successive ε); the extrapolated O* is
    the Richardson estimate with that rate.
    """
    eps = sorted(eps, reverse=True)
    ratios = np.array(eps[:-1]) / np.array(eps[1:])
    ratio = float(ratios[0])
    uniform = bool(np.allclose(ratios, ratio, rtol=1e-6))
    case = case_for(scene)
    bm = case.build_mesh(scene, cache_dir=cache_dir)
    rows = []
    for i, e in enumerate(eps):
        t0 = time.perf_counter()
        prob = case.operator(scene, bm, penalty=e)
        solver = make_solver(prob, scene.flow.solver)
        obs, _ = case.newtonian(scene, prob, solver, bm)
        obs = {k: v for k, v in flatten_observables(obs).items() if k not in SKIP}
        rows.append({"penalty": e, "wall_seconds": time.perf_counter() - t0, **obs})
        if progress:
            logger.info("ε %d/%d = %.1e: %s", i + 1, len(eps), e, ", ".join(f"{k}={v:.6g}" for k, v in obs.items()))
    analysis = {}
    for name in [k for k in rows[0] if k not in ("penalty", "wall_seconds")]:
        v = np.array([r[name] for r in rows])
        a = {"values": v.tolist(), "change": np.r_[np.nan, np.abs(np.diff(v) / v[1:])].tolist()}
        if uniform:
            a["rate"] = observed_order(v, ratio).tolist()
            a["extrapolated"] = richardson(v, ratio).tolist()
        analysis[name] = a
    summary = {
        name: {
            "smallest_eps": a["values"][-1],
            "rate": a.get("rate", [np.nan])[-1],
            "extrapolated": a.get("extrapolated", [np.nan])[-1],
            "error_at_smallest": (
                abs(a["values"][-1] - a["extrapolated"][-1]) / abs(a["extrapolated"][-1])
                if uniform and np.isfinite(a["extrapolated"][-1]) else np.nan
            ),
        }
        for name, a in analysis.items()
    }
    return {"scene": scene.to_dict(), "mesh_cells": int(bm.mesh.t.shape[1]), "rows": rows,
            "analysis": analysis, "summary": summary}


def write_penalty(table: dict, out: Path) -> dict:
    from ..io.results import write_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {"json": write_json(table, out / "penalty.json")}
    with open(out / "penalty.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table["rows"][0]))
        w.writeheader()
        w.writerows(table["rows"])
    files["csv"] = out / "penalty.csv"
    return files
