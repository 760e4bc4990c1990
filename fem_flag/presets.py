"""Accuracy presets: ``[run] accuracy = "draft" | "standard" | "fine"`` (and ``--accuracy``).

A preset is, per family (``newtonian-helix``, ``newtonian-spheroid-rotation``, …, ``oldroyd-b``,
``dumbbells``), the cheapest configuration measured by the speed–accuracy study
(``fem-flag study tradeoff``; ``studies/tradeoff_fronts.py``) whose error in the family's headline
observable is below the preset's target:

======== ===========================
draft    2 % in the headline observable
standard 0.5 %
fine     0.1 %
======== ===========================

The headline observable is the torque for rotating bodies, the drag for a translating one, and
N/N0 for polymer scenes (U's error is reported beside it).  The measured choices are in
``fem_flag/data/presets.json``, written by ``python studies/presets.py`` from the committed trade-off
tables, each with the configuration it came from, the error measured there and the scene it was
measured on.  Mesh sizes are stored relative to the body thickness (2 r_f for the helix, the minor
diameter for the spheroid, the sheet thickness), so a preset carries over to another body of the
same family; how well it does is checked on a scene not used to build it (``studies/presets.py``).

A preset fills only the keys a scene does not set: explicit keys win.
"""

from __future__ import annotations

import json
import math
from functools import lru_cache
from importlib import resources

__all__ = ["LEVELS", "TARGETS", "expected_error", "family_of", "fill", "presets", "variance"]

LEVELS = ("draft", "standard", "fine")
#: Relative error targets in the headline observable.
TARGETS = {"draft": 0.02, "standard": 0.005, "fine": 0.001}


@lru_cache(maxsize=1)
def _data() -> dict:
    return json.loads((resources.files("fem_flag.data") / "presets.json").read_text())


def presets() -> dict:
    """The measured presets (``fem_flag/data/presets.json``): family -> level -> entry."""
    return _data()["families"]


def expected_error(scene_dict: dict) -> dict:
    """The headline errors a Newtonian scene can expect, interpolated (log-log) in h_body/thickness
    along the measured ladder of its family; ``{}`` outside the measured range or with other
    far-field settings than were measured."""
    fam = family_of(scene_dict)
    lad = _data().get("ladders", {}).get(fam)
    if not lad:
        return {}
    mesh, flow = scene_dict.get("mesh", {}), scene_dict.get("flow", {})
    here = {"mesh.h_far": mesh.get("h_far"), "mesh.growth": mesh.get("growth"), "flow.penalty": flow.get("penalty")}
    if any(here[k] != v for k, v in lad["at"].items()):
        return {"note": f"measured at {', '.join(f'{k} = {v:g}' for k, v in lad['at'].items())} only"}
    x = mesh["h_body"] / thickness_of(scene_dict["geometry"])
    xs = lad["h_body_over_thickness"]
    if not min(xs) <= x <= max(xs):
        return {"note": f"h_body/thickness = {x:.3g} outside the measured {min(xs):.3g}…{max(xs):.3g}"}
    out = {}
    for name, ys in lad["bound"].items():
        pts = sorted(zip(xs, ys))
        for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
            if x0 <= x <= x1:
                w = 0.0 if x1 == x0 else (math.log(x) - math.log(x0)) / (math.log(x1) - math.log(x0))
                out[name] = math.exp((1 - w) * math.log(y0) + w * math.log(y1))
                break
    out["measured_on"] = lad["measured_on"]
    return out


def variance() -> dict:
    """The measured variance per dumbbell: se(N/N0)² ≈ C / (N_d T_w) (``C``, with its source)."""
    return _data()["dumbbell_variance"]


def family_of(data: dict) -> str:
    """The preset family of a raw scene dict (before validation)."""
    model = (data.get("polymer") or {}).get("model", "none")
    if model == "auto":
        return "auto"
    if model == "oldroyd-b":
        return "oldroyd-b"
    if model in ("hookean", "fene"):
        return "dumbbells"
    g = data.get("geometry") or {}
    kind = g.get("kind", "?")
    return f"newtonian-{kind}" + (f"-{g.get('motion', 'rotation')}" if kind == "spheroid" else "")


def thickness_of(geometry: dict) -> float | None:
    """Body thickness (1/k) of a raw geometry table, with the schema's defaults."""
    kind = geometry.get("kind")
    if kind == "helix":
        return 2 * float(geometry.get("filament_radius", 0.1))
    if kind == "spheroid":
        axes = geometry.get("semi_axes", (1.0, 0.35))
        return 2 * float(axes[1])
    if kind == "sheet":
        return float(geometry.get("thickness", 0.0628318530717959))
    return None


def fill(data: dict, level: str) -> tuple[dict, dict]:
    """``data`` with the preset's settings filled in where it sets nothing, and the record of it.

    Returns
    -------
    (dict, dict)
        The completed scene dict, and ``{"preset", "family", "target", "settings" (what the preset
        asks), "filled" (keys it set), "overridden" (keys the scene set itself), "expected_error",
        "measured_on", "configuration"}``.

    Raises
    ------
    KeyError
        No measured preset for the scene's family (the message names the families that have one).
    """
    fam = family_of(data)
    if fam == "auto":
        raise KeyError("run.accuracy with polymer.model = 'auto' is applied to the model auto chooses")
    table = presets()
    if fam not in table or level not in table[fam]:
        raise KeyError(f"run.accuracy = {level!r}: no measured preset for {fam} scenes "
                       f"(measured: {', '.join(sorted(table))})")
    entry = table[fam][level]
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    filled, overridden = [], []
    thick = thickness_of(out.get("geometry") or {})
    for dotted, value in entry["settings"].items():
        section, key = dotted.split(".", 1)
        if key == "h_body_over_thickness":
            key, value = "h_body", float(f"{value * thick:.4g}")
        sec = out.setdefault(section, {})
        if not isinstance(sec, dict):
            continue
        if key in sec:
            overridden.append(f"{section}.{key}")
        else:
            sec[key] = value
            filled.append(f"{section}.{key}")
    record = {"preset": level, "family": fam, "target": TARGETS[level], "settings": entry["settings"],
              "filled": filled, "overridden": overridden, "expected_error": entry["expected_error"],
              "measured_on": entry["measured_on"], "configuration": entry["configuration"]}
    return out, record
