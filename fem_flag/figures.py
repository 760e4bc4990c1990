"""The pictures of a run, composed from its result: what to sample, where, and how to label it.

This module sits with :mod:`fem_flag.runner` at the top of the package: it samples the
finite-element fields on a fine regular grid (:func:`fem_flag.fem.sampling.sample_plane`: the P2
velocity with its own shape functions, so far-field cells do not facet the picture) and hands
plain arrays to one :mod:`fem_flag.viz` module per picture kind:

- ``cross_section.png`` (:mod:`fem_flag.viz.section`): the speed |u| on the case's section
  (x = mid-box for the 3-D cases, the whole 2-D plane for the sheet) with streamlines of the
  in-plane flow and the body outlined;
- ``tau_p_trace.png``, ``tau_p_n1.png``, ``polymer_density.png`` (:mod:`fem_flag.viz.section`,
  filled contours): tr τ_p, N1 = τ_θθ − τ_rr (polar about the x axis) and n/n_p on the same
  section, where the model provides them;
- ``tau_p_surface.png`` (:mod:`fem_flag.viz.surface`): helix scenes with a polymer stress, the
  body's surface over one pitch coloured by tr τ_p;
- ``structure_{trace,n1,density}.png`` (:mod:`fem_flag.viz.structure`): the helical-symmetry
  bins of a dumbbell helix run, the body outlined from the mesh's own section at x = 0 (where
  the helical frame is the lab frame);
- ``series.png`` (:mod:`fem_flag.viz.series`): every unsteady run's U/U0, N/N0 or D/D0 (and the
  minimum conformation eigenvalue of Oldroyd-B) against t, the averaging window shaded and the
  quasi-steady mean ± se drawn as a band.

Units in every label: lengths 1/k, velocities ω/k, time 1/ω, stresses η_p ω, densities n_p.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from skfem import MeshTet

from .fem.points import PointEvaluator
from .fem.sampling import sample_plane
from .viz.section import section_png
from .viz.structure import structure_png

logger = logging.getLogger(__name__)

__all__ = ["GRID", "SERIES_LABELS", "pictures", "series_picture"]

#: Grid nodes per direction of a sampled section (200: a node every 0.5-1 % of the view, finer
#: than the body's cells, so neither the far-field nor the body mesh shows).
GRID = 200

#: Series plotted in series.png: key -> axis label (ratios to the Newtonian value of the same mesh).
SERIES_LABELS = {"U_over_U0": "U / U₀", "U_over_U_N": "U / U_N", "N_over_N0": "N / N₀", "D_over_D0": "D / D₀",
                 "min_eigenvalue": "min eigenvalue of c"}

#: Vertex fields drawn as filled contours on the section: key -> (file, colour-bar label, signed?).
CONTOURS = {"tau_p_trace": ("tau_p_trace.png", "tr τ_p  (η_p ω)", False),
            "tau_p_n1": ("tau_p_n1.png", "N₁ = τ_θθ − τ_rr  (η_p ω)", True),
            "polymer_density": ("polymer_density.png", "number density n  (n_p)", False)}

#: Structure-map PNGs of a dumbbell helix run: binned key -> (colour-bar label, signed?).
STRUCTURE_LABELS = {"trace": ("tr τ_p  (η_p ω)", False), "n1": ("N₁ = τ_θθ − τ_rr  (η_p ω)", True),
                    "density": ("number density n  (n_p)", False)}


def _body_cells(mesh) -> np.ndarray:
    """The body's cells; none on a fluid-only mesh (``flow.body = 'surface'``: the body is a hole)."""
    return (mesh.subdomains or {}).get("body", np.zeros(0, np.int64))


def _section(result, point_data: dict, evaluator) -> tuple[dict, dict]:
    """The fields sampled on the case's picture plane, and how to label it."""
    m, view = result.body_mesh.mesh, result.view
    p1 = {k: point_data[k] for k in CONTOURS if k in point_data}
    common = {"period": result.body_mesh.period, "p2": {"u": result.fields["u"]}, "p1": p1,
              "body_cells": _body_cells(m), "evaluator": evaluator, "n": GRID}
    if view["kind"] == "plane":  # a 2-D mesh: the whole period in x, |y| <= window
        x0, x1 = float(m.p[0].min()), float(m.p[0].max())
        w = min(view["window"], float(np.abs(m.p[1]).max()))
        s = sample_plane(m, origin=(0.0, 0.0), extent=((x0, x1), (-w, w)), **common)
        return s, {"axes": ("x (1/k)", "y (1/k)"), "where": "", "frame": view["frame"]}
    w = view["window"]
    s = sample_plane(m, origin=view["origin"], normal=view["normal"], extent=((-w, w), (-w, w)), **common)
    return s, {"axes": ("y (1/k)", "z (1/k)"), "where": f" on x = {view['origin'][0]:.3g}", "frame": view["frame"]}


def _section_pictures(result, point_data: dict, out: Path, evaluator) -> dict:
    s, how = _section(result, point_data, evaluator)
    name, files = result.scene.name, {}
    u = s["u"]
    ua, ub = u @ s["e1"], u @ s["e2"]  # in-plane components along the picture's axes
    speed = np.linalg.norm(u, axis=-1)
    fluid = ~s["body"]
    files["png"] = section_png(
        s["a"], s["b"], np.where(fluid, speed, np.nan), out / "cross_section.png", label="speed |u|  (ω/k)",
        title=f"{name}: speed{how['where']}, streamlines of the in-plane flow ({how['frame']})",
        axis_labels=how["axes"], body=s["body"], contours=24, lines=False, flow=(np.where(fluid, ua, 0.0), np.where(fluid, ub, 0.0)))
    continuum = (result.polymer or {}).get("model") == "oldroyd-b"
    when = "at t_end" if continuum else "time-averaged"
    for key, (fname, label, signed) in CONTOURS.items():
        if key in s:
            files[f"png_{key}"] = section_png(
                s["a"], s["b"], np.where(fluid, s[key], np.nan), out / fname, label=label, contours=14,
                symmetric=signed, title=f"{name}: {label.split('  ')[0]}{how['where']}, {when}",
                axis_labels=how["axes"], body=s["body"])
    return files


def _structure_pictures(result, out: Path, evaluator) -> dict:
    st, m, name = result.structure, result.body_mesh.mesh, result.scene.name
    e = np.asarray(st["edges"], float)
    mask = sample_plane(m, origin=(0.0, 0.0, 0.0), normal=(1.0, 0.0, 0.0), extent=((e[0], e[-1]), (e[0], e[-1])),
                        n=GRID, period=result.body_mesh.period, body_cells=_body_cells(m), evaluator=evaluator)
    body = (mask["a"], mask["b"], mask["body"])
    files = {}
    for key, (label, signed) in STRUCTURE_LABELS.items():
        files[f"png_{key}"] = structure_png(
            e, st[key], out / f"structure_{key}.png", label=label, body=body, symmetric=signed,
            title=(f"{name}: {label.split('  ')[0]} by helical symmetry, mean of {st['snapshots']} "
                   f"snapshots, t = {st['window'][0]:.3g}-{st['window'][1]:.3g}"))
    return files


def series_picture(series: dict, quasi_steady: dict | None, path: Path, title: str = "") -> Path | None:
    """series.png of an unsteady run's ``series`` (lists or arrays per key, with ``t``) and its
    ``quasi_steady`` table (:func:`fem_flag.stats.quasi_steady`); None when there is nothing to
    plot.  Sweeps call this per point."""
    from .viz.series import series_png

    qs = quasi_steady or {}
    panels = []
    for key, label in SERIES_LABELS.items():
        if key in series and len(series[key]):
            q = qs.get(key) or {}
            panels.append({"y": series[key], "label": label, "mean": q.get("mean"), "se": q.get("se")})
    if not panels or not len(series.get("t", [])):
        return None
    window = qs.get("window")
    return series_png(series["t"], panels, path, window=tuple(window) if window else None, title=title)


def pictures(result, point_data: dict, out: Path) -> dict:
    """Every PNG the result calls for (module doc), into ``out``; file kind -> path."""
    out = Path(out)
    m = result.body_mesh.mesh
    if hasattr(m, "nvertices") and m.p.shape[1] > m.nvertices:  # curved (MeshTet2): drawn on straight cells,
        m = MeshTet(m.p[:, : m.nvertices], m.t)  # same P2 dof numbering (vertices, then edges)
    evaluator = PointEvaluator(m, period=result.body_mesh.period)
    files = _section_pictures(result, point_data, out, evaluator)
    if result.scene.geometry.kind == "helix" and "tau_p_trace" in point_data:
        from .viz.surface import body_surface_png

        continuum = (result.polymer or {}).get("model") == "oldroyd-b"
        files["png_surface"] = body_surface_png(
            m.p.T, m.t.T, _body_cells(m), point_data["tau_p_trace"], out / "tau_p_surface.png",
            label="tr(tau_p) / (eta_p omega)",
            title=f"{result.scene.name}: tr(tau_p) on the helix, one pitch, "
                  + ("at t_end" if continuum else "time-averaged"))
    if result.structure is not None:
        files.update(_structure_pictures(result, out, evaluator))
    if result.series is not None:
        png = series_picture(result.series, (result.polymer or {}).get("quasi_steady"), out / "series.png",
                             title=f"{result.scene.name}: series per step, ratios to the Newtonian value")
        if png is not None:
            files["png_series"] = png
    return files
