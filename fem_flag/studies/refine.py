"""Mesh-refinement study: a scene at successively halved h_body."""

from __future__ import annotations

import csv
import logging
import time
from pathlib import Path

import numpy as np

from ..io.results import write_json
from ..runner import run
from ..scene import Scene
from ..viz.plots import convergence_png
from .convergence import flatten_observables, observed_order, order_note, richardson

logger = logging.getLogger(__name__)

#: Observables that are checks or bookkeeping, not converging quantities.
SKIP = ("reciprocity_error", "force_x_rotation", "frame_velocity")


def refinement_study(
    scene: Scene,
    levels: int = 3,
    progress: bool = False,
    cache_dir=None,
    out: Path | None = None,
    refine: str = "body",
) -> dict:
    """Run ``scene`` at h_body, h_body/2, … (``levels`` runs) and tabulate.

    ``refine = "body"`` halves h_body only (the far-field size h_far stays);
    ``"all"`` halves h_far too, a uniform refinement (measured on the default
    helix: halving h_far alone moves U by 0.18 % and the torque by 0.09 %, so
    a body-only study does not converge U below that level).

    Returns a dict with ``rows`` (one per level: h, cells, dofs, observables,
    wall time), per-observable ``change`` (relative change from the previous
    level), observed ``order`` and ``richardson`` estimates, ``note`` (why the last order or
    Richardson entry is undefined, written as null), and ``summary``.
    With ``out`` the table is rewritten after every level, so a level that
    fails (e.g. out of memory) loses nothing already computed.
    """

    if refine not in ("body", "all"):
        raise ValueError(f"refine must be 'body' or 'all', got {refine!r}")
    rows = []
    h0, hf0 = scene.mesh.h_body, scene.mesh.h_far
    for i in range(levels):
        h = h0 / 2**i
        sizes = {"h_body": h, "h_far": hf0 / 2**i} if refine == "all" else {"h_body": h}
        level_scene = scene.with_updates(mesh=sizes)
        t0 = time.perf_counter()
        res = run(level_scene, cache_dir=cache_dir)
        wall = time.perf_counter() - t0
        obs = {k: v for k, v in flatten_observables(res.observables).items() if k not in SKIP}
        rows.append(
            {
                "level": i,
                "h_body": h,
                "h_far": level_scene.mesh.h_far,
                "cells": res.mesh_info["cells"],
                "velocity_dofs": res.mesh_info["velocity_dofs"],
                "pressure_dofs": res.mesh_info["pressure_dofs"],
                "wall_seconds": wall,
                **obs,
            }
        )
        if progress:
            logger.info(
                "level %d/%d: h_body=%.4g, %d cells, %.1f s, %s",
                i + 1, levels, h, rows[-1]["cells"], wall,
                ", ".join(f"{k}={v:.6g}" for k, v in obs.items()),
            )
        table = _tabulate(scene, rows)
        if out is not None:
            write_refinement(table, out)
    return table


def _tabulate(scene: Scene, rows: list[dict]) -> dict:
    rows = [{k: v for k, v in r.items() if not k.endswith((".change", ".order", ".richardson"))} for r in rows]
    names = [
        k for k in rows[0]
        if k not in ("level", "h_body", "h_far", "cells", "velocity_dofs", "pressure_dofs", "wall_seconds")
    ]
    analysis = {}
    for name in names:
        v = np.array([r[name] for r in rows])
        change = np.r_[np.nan, np.abs(np.diff(v)) / np.abs(v[1:])]
        analysis[name] = {
            "values": v.tolist(),
            "change": change.tolist(),
            "order": observed_order(v, 2.0).tolist(),
            "richardson": richardson(v, 2.0).tolist(),
            "note": order_note(v),  # the reason when the last order / Richardson estimate is null
        }
        for r, c, p, e in zip(rows, change, analysis[name]["order"], analysis[name]["richardson"]):
            r[f"{name}.change"], r[f"{name}.order"], r[f"{name}.richardson"] = c, p, e
    summary = {
        name: {
            "finest": a["values"][-1],
            "last_change": a["change"][-1],
            "order": a["order"][-1],
            "richardson": a["richardson"][-1],
            "note": a["note"],
        }
        for name, a in analysis.items()
    }
    return {"scene": scene.to_dict(), "rows": rows, "analysis": analysis, "summary": summary}


def write_refinement(table: dict, out: Path) -> dict:
    """CSV, JSON and a PNG (observable and relative change vs h) into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {"json": write_json(table, out / "refinement.json")}
    rows = table["rows"]
    with open(out / "refinement.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    files["csv"] = out / "refinement.csv"
    try:
        h = [r["h_body"] for r in rows]
        series = {name: (a["values"], a["change"]) for name, a in table["analysis"].items()}
        files["png"] = convergence_png(h, series, out / "refinement.png")
    except Exception as err:  # a plot must never cost the numbers
        logger.warning("refinement plot not written: %s", err)
    return files
