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
    ratio: float = 2.0,
) -> dict:
    """Run ``scene`` at h_body, h_body/ratio, … (``levels`` runs) and tabulate.

    ``refine = "body"`` divides h_body only (h_far and the growth stay); ``"all"`` divides
    h_body, h_far **and** the size-field growth by ``ratio``, a uniform refinement: the size at
    distance d from the body, min(h_far, h_body + growth·d), then shrinks by ``ratio``
    everywhere.  Dividing h_body and h_far at a fixed growth (what ``"all"`` did before) leaves the
    near and intermediate field (d ≳ h_body/growth) at the same relative resolution growth·d, so
    its error never goes away: on the default helix halving the growth at h_body = 0.07 moves U by
    −0.33 % and N by −0.6 %, more than the h_body steps move them, and those ladders' U changes
    did not shrink (README, "Convergence of the swimming speed").  A body-only study therefore
    converges to the value of its growth and h_far, not to the continuum.  A uniform level costs
    about ratio³ × the cells of the previous one: ratio = √2 (``--ratio 1.4142``) is the
    affordable ladder.

    Returns a dict with ``rows`` (one per level: h, cells, dofs, observables,
    wall time), per-observable ``change`` (relative change from the previous
    level), observed ``order`` and ``richardson`` estimates, ``note`` (why the last order or
    Richardson entry is undefined, written as null), and ``summary``.
    With ``out`` the table is rewritten after every level, so a level that
    fails (e.g. out of memory) loses nothing already computed.
    """

    if refine not in ("body", "all"):
        raise ValueError(f"refine must be 'body' or 'all', got {refine!r}")
    if not ratio > 1:
        raise ValueError(f"ratio must be > 1, got {ratio}")
    rows = []
    h0, hf0, g0 = scene.mesh.h_body, scene.mesh.h_far, scene.mesh.growth
    for i in range(levels):
        f = float(ratio) ** -i
        h = h0 * f
        sizes = {"h_body": h, "h_far": hf0 * f, "growth": g0 * f} if refine == "all" else {"h_body": h}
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
                "growth": level_scene.mesh.growth,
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
        table = _tabulate(scene, rows, ratio)
        if out is not None:
            write_refinement(table, out)
    return table


def _tabulate(scene: Scene, rows: list[dict], ratio: float = 2.0) -> dict:
    rows = [{k: v for k, v in r.items() if not k.endswith((".change", ".order", ".richardson"))} for r in rows]
    names = [
        k for k in rows[0]
        if k not in ("level", "h_body", "h_far", "growth", "cells", "velocity_dofs", "pressure_dofs", "wall_seconds")
    ]
    analysis = {}
    for name in names:
        v = np.array([r[name] for r in rows])
        change = np.r_[np.nan, np.abs(np.diff(v)) / np.abs(v[1:])]
        analysis[name] = {
            "values": v.tolist(),
            "change": change.tolist(),
            "order": observed_order(v, ratio).tolist(),
            "richardson": richardson(v, ratio).tolist(),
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
    return {"scene": scene.to_dict(), "ratio": ratio, "rows": rows, "analysis": analysis, "summary": summary}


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
