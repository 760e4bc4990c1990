"""The cost of a run before it runs: cells, unknowns, factor memory and time, time per step, total.

``fem-flag plan SCENE`` prints it, and every ``fem-flag run`` prints it first; a run whose
estimated factorisation memory exceeds the machine's available memory is refused *before
meshing* (override ``--force``).

How each number is estimated:

- **cells** = c_kind · I^q_kind, where I = ∫ dV / h(x)³ (3-D; ∫ dA / h² for the sheet) is the element
  count the mesh size field h(x) = min(h_far, h_body + growth·d(x)) asks for, d the distance to
  the body surface (the builders' own field, :mod:`fem_flag.mesh`).  I is the body and a thin
  shell around it in closed form (a tube of radius r_f along the unit-speed helix centreline;
  Steiner's formula for the convex spheroid) plus a seeded Monte-Carlo estimate over the rest
  of the box; c_kind and q_kind (≈ 1) are a fit to the meshes gmsh built;
- **unknowns** = (velocity, pressure) dofs per cell, fitted per kind;
- **factor memory**: :func:`fem_flag.fem.resources.estimate_factor_memory` (a fit to PARDISO);
- **factor time** t = c n^p (and assembly, back-solve likewise), fitted to the runs of the
  speed–accuracy studies; the **time per step** of an unsteady model (Oldroyd-B: a cost per
  unknown for each form and, for the log form, each splitting; dumbbells: a cost per unknown for the back-solves and the load plus a
  cost per dumbbell) from short timed runs on the coarse helix.

The fitted constants live in ``fem_flag/data/plan_fits.json`` with the data they were fitted to
and their scatter; ``python benchmarks/plan_fit.py`` refits them from a mesh cache and the
trade-off studies' rows.  Expected errors come from :mod:`fem_flag.presets` (the same
measurements).
"""

from __future__ import annotations

import json
import logging
import math
from functools import lru_cache
from dataclasses import asdict, dataclass, field
from importlib import resources

import numpy as np

from .fem import resources as _resources
from .presets import expected_error
from .scene import Scene

logger = logging.getLogger(__name__)

__all__ = ["Plan", "plan", "size_integral", "format_plan", "fits"]

_SAMPLES = 200_000  # Monte-Carlo points beyond the shell: I to ~1 % (its scatter is printed by the fit)


@lru_cache(maxsize=1)
def fits() -> dict:
    """The fitted constants (``fem_flag/data/plan_fits.json``), read once per process."""
    return json.loads((resources.files("fem_flag.data") / "plan_fits.json").read_text())


def _h(d, h_body: float, h_far: float, growth: float):
    return np.minimum(h_far, h_body + growth * np.maximum(d, 0.0))


def _shell(volume_of, d1: float, m, n: int = 400) -> float:
    """∫ over body + shell 0 < d < d1 of dV/h³ by the midpoint rule in d (volume_of(d) exact)."""
    edges = np.linspace(0.0, d1, n + 1)
    dv = np.diff([volume_of(e) for e in edges])
    mid = 0.5 * (edges[1:] + edges[:-1])
    return volume_of(0.0) / m.h_body**3 + float(np.sum(dv / _h(mid, m.h_body, m.h_far, m.growth) ** 3))


def _helix_distance(g, pts):
    """Distance to the filament surface: the nearest of ~2900 points on the centreline (unit
    speed, 1/4° apart, a half-pitch past each x face for the periodic neighbours) minus r_f; the
    chord error is below 1e-4 at distances above 0.01."""
    from scipy.spatial import cKDTree

    alpha, rh, rf = math.cos(g.phi), g.helix_radius, g.filament_radius
    s = np.linspace(-math.pi, 3 * math.pi, 2881)
    tree = cKDTree(np.column_stack([alpha * s, rh * np.cos(s), rh * np.sin(s)]))
    return tree.query(pts)[0] - rf


def _spheroid_distance(g, pts):
    """The spheroid builder's Sampson-type distance (``fem_flag.mesh.spheroid._distance_field``)."""
    b, a = g.semi_axes
    x, r2 = pts[:, 0], pts[:, 1] ** 2 + pts[:, 2] ** 2
    q = x * x / b**2 + r2 / a**2
    grad = np.sqrt(x * x / b**4 + r2 / a**4 + 1e-30)
    return np.maximum((np.sqrt(q) - 1) * np.sqrt(q) / grad, np.sqrt(x * x + r2) - max(a, b))


def _spheroid_steiner(b: float, a: float):
    """V(d) of the outer parallel body of the prolate spheroid (Steiner: V + S d + M d² + 4π d³/3)."""
    t = np.linspace(0, math.pi, 2001)
    tm = 0.5 * (t[1:] + t[:-1])
    # meridian (b cos t, a sin t); surface element 2π a sin t |r'(t)| dt; principal curvatures
    speed = np.sqrt((b * np.sin(tm)) ** 2 + (a * np.cos(tm)) ** 2)
    k1 = a * b / speed**3  # meridional curvature
    k2 = b / (a * speed)  # parallel curvature: (radial part of the unit normal) / (distance from the axis)
    dA = 2 * math.pi * a * np.sin(tm) * speed * np.diff(t)
    S = float(dA.sum())
    M = float(np.sum(0.5 * (k1 + k2) * dA))
    V = 4 * math.pi / 3 * b * a * a
    return lambda d: V + S * d + M * d * d + 4 * math.pi * d**3 / 3


def size_integral(scene: Scene, samples: int = _SAMPLES, seed: int = 0) -> float:
    """I = ∫ dV/h³ (∫ dA/h² for the sheet) of the scene's mesh size field (dimensionless)."""
    g, m = scene.geometry, scene.mesh
    rng = np.random.default_rng(seed)
    if g.kind == "sheet":
        lo, hi = np.array([0.0, -g.half_height]), np.array([g.period, g.half_height])
        p = lo + (hi - lo) * rng.random((samples, 2))
        d = np.abs(p[:, 1] - g.amplitude * np.cos(p[:, 0])) - g.thickness / 2
        return float(np.prod(hi - lo) * np.mean(1.0 / _h(d, m.h_body, m.h_far, m.growth) ** 2))
    if g.kind == "helix":
        L = g.lateral_size
        lo, hi = np.array([0.0, -L / 2, -L / 2]), np.array([g.period, L / 2, L / 2])
        rf = g.filament_radius
        d1 = 0.5 * (g.helix_radius - rf)  # the tube of radius r_f + d1 neither meets itself nor the axis
        inner = _shell(lambda d: math.pi * (rf + d) ** 2 * 2 * math.pi, d1, m)
        dist = _helix_distance
    else:
        b, a = g.semi_axes
        Lx, Ly, Lz = g.box
        lo, hi = -np.array([Lx, Ly, Lz]) / 2, np.array([Lx, Ly, Lz]) / 2
        d1 = 0.25 * a
        inner = _shell(_spheroid_steiner(b, a), d1, m)
        dist = _spheroid_distance
    p = lo + (hi - lo) * rng.random((samples, 3))
    d = dist(g, p)
    if g.kind == "spheroid" and g.outer == "tube":
        keep = p[:, 1] ** 2 + p[:, 2] ** 2 < (g.box[1] / 2) ** 2
        d = np.where(keep, d, -1.0)
        w_out = np.where(keep & (d > d1), 1.0, 0.0)
    else:
        w_out = (d > d1).astype(float)
    outer = float(np.prod(hi - lo) * np.mean(w_out / _h(d, m.h_body, m.h_far, m.growth) ** 3))
    return inner + outer


@dataclass
class Plan:
    """What a run will cost (estimates; see the module docstring for how each is made)."""

    cells: int
    velocity_dofs: int
    pressure_dofs: int
    unknowns: int
    factor_memory_bytes: int
    available_memory_bytes: int
    factor_s: float
    steps: int
    step_s: float
    total_s: float
    expected_error: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)

    @property
    def fits_memory(self) -> bool:
        return self.factor_memory_bytes <= self.available_memory_bytes

    def to_dict(self) -> dict:
        return asdict(self)


def _steps(scene: Scene) -> int:
    return 0 if scene.time is None else max(1, round(scene.time.t_end / scene.time.dt))


def plan(scene: Scene) -> Plan:
    """The cost estimate of ``scene`` (no meshing; a fraction of a second)."""
    f = fits()
    kind = scene.geometry.kind
    if kind not in f["kinds"]:
        raise ValueError(f"no plan for {kind} scenes: no cell-count fit (fitted: {', '.join(sorted(f['kinds']))})")
    k = f["kinds"][kind]
    cells = int(round(k["c"] * size_integral(scene) ** k["q"]))
    nv, npr = int(round(k["velocity_dofs_per_cell"] * cells)), int(round(k["pressure_dofs_per_cell"] * cells))
    n = nv + npr
    mem = _resources.estimate_factor_memory(n)
    ft = k.get("factor_time", f["factor_time"])  # per kind where fitted (fill differs by geometry)
    factor_s = ft["c"] * n ** ft["p"]
    solve_s = f["solve_time"]["c"] * n ** f["solve_time"]["p"]
    steps = _steps(scene)
    model, notes = scene.polymer.model, []
    if model == "oldroyd-b":
        ps, fo = scene.polymer, f["oldroyd_step"]
        key = ("per_dof_log_strang" if ps.log_splitting == "strang" else "per_dof_log") if ps.log_conformation \
            else "per_dof_stress"
        step_s = fo[key] * n
    elif model in ("hookean", "fene"):
        p = scene.polymer
        loads = 2 if p.self_exclusion else 1
        beads = p.dumbbells * (2 if p.control_variate else 1) * p.iterations
        step_s = f["dumbbell_step"]["per_dof"] * n * (loads / 2) + f["dumbbell_step"]["per_dumbbell"] * beads
        notes.append(f"{loads} back-solve(s) per step, {beads} dumbbell updates per step")
    else:
        step_s = 0.0
    assemble_s = f["assembly_time"]["c"] * n ** f["assembly_time"]["p"]
    total = assemble_s + factor_s + solve_s + steps * step_s + f["overhead_s"]
    rec = scene.accuracy_record()
    expected = (rec["expected_error"] if rec else expected_error(scene.to_dict()))
    return Plan(cells=cells, velocity_dofs=nv, pressure_dofs=npr, unknowns=n, factor_memory_bytes=mem,
                available_memory_bytes=_resources.available_memory(), factor_s=factor_s, steps=steps, step_s=step_s,
                total_s=total, expected_error=expected, notes=notes)


def _t(s: float) -> str:
    return f"{s:.3g} s" if s < 120 else (f"{s / 60:.3g} min" if s < 7200 else f"{s / 3600:.3g} h")


def format_plan(p: Plan) -> str:
    """The plan as a few lines for the console."""
    lines = [f"plan: ~{p.cells:,} cells, ~{p.unknowns:,} unknowns ({p.velocity_dofs:,} velocity, "
             f"{p.pressure_dofs:,} pressure)",
             f"plan: factorisation ~{p.factor_memory_bytes / 1e9:.2g} GB of {p.available_memory_bytes / 1e9:.3g} GB "
             f"available, ~{_t(p.factor_s)}"]
    if p.steps:
        lines.append(f"plan: {p.steps} steps at ~{_t(p.step_s)} each")
    f = fits()
    cells = max(k["scatter_percent"] for k in f["kinds"].values())
    times = max([f[k]["scatter_percent"] for k in ("solve_time", "assembly_time")]
                + [k.get("factor_time", f["factor_time"])["scatter_percent"] for k in f["kinds"].values()])
    lines.append(f"plan: total ~{_t(p.total_s)} (fits' largest scatter: cells {cells:.0f} %, times {times:.0f} %; "
                 "times scale with the machine's load)")
    errs = {k: v for k, v in p.expected_error.items() if isinstance(v, float)}
    if errs:
        src = p.expected_error.get("measured_on")
        lines.append("plan: expected error " + ", ".join(f"{k} ≤ {v:.2%}" for k, v in errs.items())
                     + (f" (measured on {src}: studies/results/tradeoff)" if src else ""))
    elif p.expected_error.get("note"):
        lines.append(f"plan: expected error not known: {p.expected_error['note']}")
    lines += [f"plan: {n}" for n in p.notes]
    return "\n".join(lines)
