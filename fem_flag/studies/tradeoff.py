"""The measured speed–accuracy trade of a scene: error against wall time over the knobs that matter.

``fem-flag study tradeoff SCENE --out DIR [--budget SECONDS]`` runs a set of configurations of the
scene — each in a process of its own, so its wall time and peak memory (``ru_maxrss``) are its
own — and writes ``tradeoff.json``, ``tradeoff.csv`` and ``tradeoff.png`` (error against time,
log-log, the Pareto front marked and labelled).  Finished configurations are kept in
``DIR/rows/<hash>.json``: a rerun skips them, so a study that ran out of budget or was killed
continues where it stopped.

Knobs per family (:func:`configurations`), each changed alone from the scene's own settings:

- Newtonian: ``mesh.h_body`` (a ladder of ratio √2 down from twice the scene's), ``mesh.h_far``,
  ``mesh.growth``, ``flow.penalty`` ε and ``flow.solver``;
- Oldroyd-B: ``h_body``, ``time.dt`` (the scene's, 2× and 4×) and the stress or log form;
- dumbbells: ``h_body`` (2× and √2× the scene's), the number of dumbbells (¼, ½), ``time.dt`` (2×),
  the run length (½; and
  so the averaging window, the second half of the run), self-exclusion and the control variate.

The scene's own dt is the finest a study runs: give the scene the dt you would trust.

References (stated in ``tradeoff.json["reference"]``):

- deterministic families: Richardson extrapolation of the three finest ``h_body`` levels with
  their observed order (``fem_flag.studies.convergence``), plus the corrections of the mesh away
  from the body, each measured at the scene's h_body: ``growth`` → 0 by Richardson over growth
  2×, 1×, ½× (the mesh at distance d has h ≈ growth·d, which no h_body refinement improves:
  measured on the default helix, growth 1 → 0.5 → 0.25 moves the torque by −3.3 % then −0.37 %),
  and the change of a finer ``h_far``.  Where an order is undefined (the changes are not
  monotone) the finest value, with the largest change as its uncertainty.  The reference's
  uncertainty is the sum of the parts' uncertainties (|Richardson − finest| each, the h_far
  change itself).  For Oldroyd-B the ladder runs at the scene's own dt and form, so the
  error of a dt or form row is its distance from that best estimate (its mesh error included).
- dumbbells: no configuration is exact.  The error of a configuration is its standard error
  (statistical) combined with its bias where the setting has one: the difference from the
  scene's own settings (finest dt, self-exclusion on) when that difference exceeds twice its
  standard error, so a bias is only claimed when it is resolved.

Time is the wall time of the run with the mesh already cached (meshing is reported apart, as
``mesh_s``; a sweep builds each mesh once).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import resource
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from ..io.results import write_json
from ..presets import family_of
from ..scene import Scene, SceneError, scene_from_dict
from .convergence import flatten_observables, observed_order

logger = logging.getLogger(__name__)

__all__ = ["Config", "family", "configurations", "tradeoff_study", "pareto", "write_tradeoff"]

#: Headline observables per family (the first is the one presets target).
HEADLINE = {
    "newtonian-helix": ("torque", "U"),
    "newtonian-spheroid-rotation": ("torque",),
    "newtonian-spheroid-translation": ("drag",),
    "newtonian-sheet": ("U_N",),
    "oldroyd-b": ("N_over_N0", "U_over_U0"),
    "dumbbells": ("N_over_N0", "U_over_U0"),
}


@dataclass(frozen=True)
class Config:
    """One configuration: a label, the knob it varies, and the scene updates that make it."""

    knob: str
    label: str
    updates: tuple  # ((section, key, value), ...)

    def scene(self, base: Scene) -> Scene:
        sections: dict = {}
        for sec, key, value in self.updates:
            sections.setdefault(sec, {})[key] = value
        return base.with_updates(**sections)


def family(scene: Scene) -> str:
    """``newtonian-<shape>``, ``oldroyd-b`` or ``dumbbells``: the presets' families
    (:func:`fem_flag.presets.family_of`), so a study's table and the presets built from it agree."""
    return family_of(scene.to_dict())


def _ladder(h: float, n: int = 4) -> list[float]:
    """``n`` sizes of ratio √2 from 2h down to h/√2 (rounded to 4 significant digits)."""
    return [float(f"{2 * h / 2 ** (i / 2):.4g}") for i in range(n)]


def configurations(scene: Scene) -> list[Config]:
    """The valid configurations of the scene's family, cheapest knobs first (module docstring); a
    knob value the scene's rules refuse (e.g. an h_body above what the builder resolves) is left out."""
    return [c for c in _candidates(scene) if _valid(c, scene)]


def _valid(cfg: Config, scene: Scene) -> bool:
    try:
        cfg.scene(scene)
    except SceneError as err:
        logger.info("%s left out: %s", cfg.label, err)
        return False
    return True


def _candidates(scene: Scene) -> list[Config]:
    m, fam = scene.mesh, family(scene)
    # dumbbells: the mesh bias against the scene's own h_body needs only coarser levels (no Richardson)
    levels = _ladder(m.h_body, 3 if fam == "dumbbells" else 4)
    cfgs = [Config("h_body", f"h_body={h:g}", (("mesh", "h_body", h),)) for h in levels]
    if fam.startswith("newtonian"):
        cfgs += [Config("h_far", f"h_far={m.h_far * f:g}", (("mesh", "h_far", m.h_far * f),)) for f in (2.0, 0.5)
                 if m.h_far * f >= m.h_body]
        cfgs += [Config("growth", f"growth={m.growth * f:g}", (("mesh", "growth", m.growth * f),)) for f in (2.0, 0.5)]
        cfgs += [Config("penalty", f"eps={e:g}", (("flow", "penalty", e),)) for e in (1e-5, 1e-6, 1e-8)]
        if fam != "newtonian-sheet":
            cfgs += [Config("solver", f"solver={s}", (("flow", "solver", s),)) for s in ("direct", "schur-cg")]
        return cfgs
    dt = scene.time.dt
    if fam == "oldroyd-b":
        log = scene.polymer.log_conformation
        for form in (log, not log):
            for f in (4.0, 2.0, 1.0):  # the scene's dt is the finest: choose it small
                upd = (("time", "dt", dt * f), ("polymer", "log_conformation", form))
                if not form:  # a base that sets the log form's splitting: the stress form takes none
                    upd += (("polymer", "log_splitting", "lie"),)
                cfgs.append(Config(f"dt ({'log' if form else 'stress'})",
                                   f"{'log' if form else 'stress'} dt={dt * f:g}", upd))
        return cfgs
    p, t_end = scene.polymer, scene.time.t_end
    cfgs += [Config("dumbbells", f"dumbbells={int(p.dumbbells * f)}", (("polymer", "dumbbells", int(p.dumbbells * f)),))
             for f in (0.25, 0.5)]
    cfgs += [Config("dt", f"dt={dt * f:g}", (("time", "dt", dt * f),)) for f in (2.0,)]  # bias against the scene's dt
    cfgs += [Config("t_end", f"t_end={t_end * f:g}", (("time", "t_end", t_end * f),)) for f in (0.5,)]
    cfgs += [Config("self_exclusion", "self_exclusion=off", (("polymer", "self_exclusion", False),)),
             Config("control_variate", f"control_variate={'off' if p.control_variate else 'on'}",
                    (("polymer", "control_variate", not p.control_variate),))]
    return cfgs


def _measure(scene_dict: dict, cache_dir) -> dict:
    """Run one scene in this (fresh) process: observables, sizes, wall time, peak memory."""
    from ..runner import run

    scene = scene_from_dict(scene_dict)
    t0 = time.perf_counter()
    res = run(scene, cache_dir=cache_dir)
    wall = time.perf_counter() - t0
    obs = flatten_observables(res.observables)
    return {"observables": obs, "unreliable": list(res.observables.get("unreliable_errors") or []),
            "mesh": res.mesh_info, "timings": res.timings,
            "wall_s": wall - res.timings.get("mesh", 0.0), "mesh_s": res.timings.get("mesh", 0.0),
            "peak_memory_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}


def _key(scene: Scene) -> str:
    """A row's file name: :meth:`Scene.hash`, which leaves out keys added later while they keep the
    value scenes had before them, so rows written before such a key are still found by a rerun."""
    return scene.hash()


def tradeoff_study(scene: Scene, out: Path, budget: float | None = None, cache_dir=None,
                   progress: bool = True) -> dict:
    """Run the configurations of ``scene`` (resumable in ``out/rows``) and tabulate the trade.

    Parameters
    ----------
    budget : seconds of new runs after which no further configuration is started (finished rows
        from an earlier call cost nothing; failed ones are tried again); ``None`` runs them all.

    Returns the table of :func:`tabulate` (also written by :func:`write_tradeoff`).
    """
    out = Path(out)
    (out / "rows").mkdir(parents=True, exist_ok=True)
    cfgs = configurations(scene)
    rows, skipped, spent, seen = [], [], 0.0, set()
    ctx = get_context("spawn")
    for i, cfg in enumerate(cfgs):
        sc = cfg.scene(scene)
        key = _key(sc)
        if key in seen:  # two knobs that land on the same scene (e.g. the scene's own dt and form)
            continue
        seen.add(key)
        path = out / "rows" / f"{key}.json"
        if path.exists():
            row = json.loads(path.read_text())
            if "failed" not in row:  # a failed configuration is tried again
                rows.append(row)
                continue
        if budget is not None and spent >= budget:
            skipped.append(cfg.label)
            continue
        if progress:
            print(f"[{i + 1}/{len(cfgs)}] {cfg.label} ...", flush=True)
        t0 = time.perf_counter()
        try:
            with ProcessPoolExecutor(1, mp_context=ctx) as pool:  # its own process: its own peak memory
                row = pool.submit(_measure, sc.model_dump(mode="json", exclude_unset=True), cache_dir).result()
        except Exception as err:  # a configuration that fails is a row with its reason, not a lost study
            row = {"failed": f"{type(err).__name__}: {err}".splitlines()[0]}
        spent += time.perf_counter() - t0
        row.update(knob=cfg.knob, label=cfg.label, settings={f"{s}.{k}": v for s, k, v in cfg.updates})
        write_json(row, path)
        rows.append(row)
        if progress and "failed" not in row:
            print(f"    {row['wall_s']:.1f} s, {row['peak_memory_bytes'] / 1e9:.2f} GB", flush=True)
    table = tabulate(scene, rows)
    table["skipped"] = skipped
    return table


def _richardson3(v, ratio: float) -> tuple[float, float, float | None]:
    """(estimate, uncertainty, observed order) from three values coarse to fine, ratio ``ratio``;
    without an observed order (not monotone) the finest value and the largest change."""
    p = observed_order(np.asarray(v, float), ratio)[-1]
    if np.isfinite(p) and p > 0.5:
        est = v[-1] + (v[-1] - v[-2]) / (ratio**p - 1)
        return float(est), float(abs(est - v[-1])), float(p)
    return float(v[-1]), float(np.max(np.abs(np.diff(v)))), None


def _knob_correction(rows: list[dict], knob: str, key: str, base: dict, name: str, value: float) -> tuple:
    """The change the scene's ``key`` still leaves: Richardson over (2×, 1×, ½×) where all three ran
    (``growth``), else the change of the finer setting alone; (correction, uncertainty, note)."""
    runs = {r["settings"][key]: r["observables"][name] for r in rows
            if r["knob"] == knob and r["observables"].get(name) is not None}
    runs[value] = base["observables"][name]
    finer = sorted(k for k in runs if k < value)
    coarser = sorted(k for k in runs if k > value)
    if not finer:
        return 0.0, 0.0, ""
    if coarser and math.isclose(coarser[0] / value, value / finer[-1]):
        vals = [runs[coarser[0]], runs[value], runs[finer[-1]]]
        est, unc, p = _richardson3(vals, coarser[0] / value)
        if p is not None:
            return est - runs[value], unc, f"{key} → 0 by Richardson (order {p:.2f})"
    corr = runs[finer[-1]] - runs[value]
    return corr, abs(corr), f"the change of {key} = {finer[-1]:g}"


def _reference_deterministic(rows: list[dict], names, mesh) -> dict:
    """The best estimate of each observable and its uncertainty (module docstring).

    The body refinement (Richardson over the three finest h_body levels, ratio √2) and the
    refinement away from the body (``growth``: the mesh at distance d from the body has
    h ≈ growth·d, which no h_body refinement improves; ``h_far``) are taken as additive
    corrections, each estimated at the scene's own h_body, and their uncertainties added."""
    ladder = sorted((r for r in rows if r["knob"] == "h_body" and "failed" not in r),
                    key=lambda r: -r["settings"]["mesh.h_body"])
    if len(ladder) < 3:
        raise ValueError(f"the reference needs three h_body levels; {len(ladder)} finished (raise --budget)")
    base = next((r for r in ladder if math.isclose(r["settings"]["mesh.h_body"], mesh.h_body)), None)
    ref = {}
    for name in names:
        v = [r["observables"][name] for r in ladder[-3:]]
        value, unc, p = _richardson3(v, math.sqrt(2))
        method = (f"Richardson in h_body (order {p:.2f}, h_body {ladder[-3]['settings']['mesh.h_body']:g}…"
                  f"{ladder[-1]['settings']['mesh.h_body']:g})" if p is not None
                  else "finest h_body level (the changes are not monotone: no observed order)")
        parts = {}
        if base is not None:
            for knob, key, current in (("growth", "mesh.growth", mesh.growth), ("h_far", "mesh.h_far", mesh.h_far)):
                corr, u, note = _knob_correction([r for r in rows if "failed" not in r], knob, key, base, name,
                                                 current)
                if note:
                    parts[knob] = {"correction": corr, "uncertainty": u, "method": note}
                    value, unc = value + corr, unc + u
        ref[name] = {"value": float(value), "uncertainty": float(unc),
                     "method": method + "".join(f"; plus {k}: {d['method']}" for k, d in parts.items()),
                     "order": p, "corrections": parts}
    return ref


def tabulate(scene: Scene, rows: list[dict]) -> dict:
    """Errors of each row against the family's reference, and the Pareto front per observable."""
    fam = family(scene)
    names = HEADLINE.get(fam, HEADLINE["dumbbells"])
    order = {c.label: i for i, c in enumerate(configurations(scene))}
    rows = sorted(rows, key=lambda r: order.get(r["label"], len(order)))
    ok = [r for r in rows if "failed" not in r]
    if fam == "dumbbells":
        ref = {n: {"value": None, "method": "standard error (+ resolved bias against the scene's own settings)"}
               for n in names}
        base = next((r for r in ok if r["knob"] == "h_body"
                     and math.isclose(r["settings"]["mesh.h_body"], scene.mesh.h_body)), None)
        for r in ok:
            r["errors"] = {n: _stat_error(r, base, n) for n in names}
    else:
        ref = _reference_deterministic(ok, names, scene.mesh)
        for r in ok:
            r["errors"] = {n: abs(r["observables"][n] - ref[n]["value"]) / abs(ref[n]["value"]) for n in names
                           if r["observables"].get(n) is not None}
    fronts = {n: pareto([(r["wall_s"], r["errors"].get(n)) for r in ok]) for n in names}
    for n, idx in fronts.items():
        for i in idx:
            ok[i].setdefault("pareto", []).append(n)
    return {"scene": scene.to_dict(), "family": fam, "headline": list(names), "reference": ref, "rows": rows,
            "pareto": {n: [ok[i]["label"] for i in idx] for n, idx in fronts.items()}}


def _stat_error(row: dict, base: dict | None, name: str) -> float | None:
    """sqrt(se² + bias²) of a dumbbell observable; the bias against ``base`` counts when resolved."""
    obs = row["observables"]
    se = obs.get(f"{name}_se")
    if se is None or obs.get(name) is None:
        return None
    bias = 0.0
    if base is not None and base is not row and row["knob"] in ("dt", "self_exclusion", "h_body"):
        d = obs[name] - base["observables"][name]
        joint = math.hypot(se, base["observables"].get(f"{name}_se") or 0.0)
        bias = abs(d) if abs(d) > 2 * joint else 0.0
    return math.hypot(se, bias) / abs(obs[name])


def pareto(points) -> list[int]:
    """Indices of the points (time, error) not dominated by another (less time and less error)."""
    pts = [(i, t, e) for i, (t, e) in enumerate(points) if e is not None and e > 0 and t is not None]
    pts.sort(key=lambda x: (x[1], x[2]))
    front, best = [], math.inf
    for i, t, e in pts:
        if e < best:
            front.append(i)
            best = e
    return front


def write_tradeoff(table: dict, out: Path) -> dict:
    """tradeoff.json (everything), tradeoff.csv (one row per configuration) and tradeoff.png."""
    from ..viz.plots import tradeoff_png

    out = Path(out)
    files = {"json": write_json(table, out / "tradeoff.json")}
    names = table["headline"]
    with open(out / "tradeoff.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["knob", "label", "wall_s", "mesh_s", "peak_memory_GB", "cells", "velocity_dofs"]
                   + names + [f"error_{n}" for n in names] + ["pareto", "failed"])
        for r in table["rows"]:
            if "failed" in r:
                w.writerow([r["knob"], r["label"]] + [""] * (5 + 2 * len(names)) + ["", r["failed"]])
                continue
            w.writerow([r["knob"], r["label"], f"{r['wall_s']:.2f}", f"{r['mesh_s']:.2f}",
                        f"{r['peak_memory_bytes'] / 1e9:.3f}", r["mesh"].get("cells"), r["mesh"].get("velocity_dofs")]
                       + [r["observables"].get(n) for n in names]
                       + [r["errors"].get(n) for n in names] + [" ".join(r.get("pareto", [])), ""])
    files["csv"] = out / "tradeoff.csv"
    ok = [r for r in table["rows"] if "failed" not in r]
    panels = {n: [(r["label"], r["knob"], r["wall_s"], r["errors"].get(n), n in r.get("pareto", [])) for r in ok]
              for n in names}
    ref = table["reference"]
    floors = {n: ref[n]["uncertainty"] / abs(ref[n]["value"]) for n in names if ref.get(n, {}).get("value")}
    files["png"] = tradeoff_png(panels, out / "tradeoff.png", floors=floors,
                                title=f"{table['scene'].get('name', 'scene')} ({table['family']}): error against wall time")
    return files
