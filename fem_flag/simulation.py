"""Compose a run from a scene: mesh -> operator -> factor -> solves -> observables.

Only what the scene declares is built (DESIGN §7).  A Newtonian scene is one
factorisation and one or two solves, no time loop:

helix, zero-gradient lateral boundaries
    One solve of the held rotation (u_B = x̂ × x, ω = 1) at the instantaneous
    geometry.  The natural lateral boundary makes the net x-force on the fluid
    zero, so the helix is force-free by construction; the swimming speed is the
    uniform translation that brings the far field to rest,
    U = −⟨u_x⟩_lateral (mean over the lateral boundary).  Adding a uniform
    translation changes no force, so N is the force-free torque.
helix, no-slip lateral walls
    Two solves, held rotation and unit translation, give the resistance matrix
    of paper Eq. 17: F = a U − b ω, N = −b U + d ω; force-free U = b ω / a and
    N = (d − b²/a) ω.  Reciprocity (x-force of held rotation = torque of unit
    translation) is reported as a check.
spheroid, rotation
    Held rotation about x in an x-periodic box: torque.
spheroid, translation
    Unit translation along x, open (natural) x ends: drag.

Units: length 1/k, velocity ω/k, viscosity η_s = 1; forces in η_s ω/k², torques
in η_s ω/k³.  Sign convention: see :mod:`fem_flag.fem.observables`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .fem.observables import body_force_and_torque, boundary_mean
from .fem.solvers import make_solver
from .fem.stokes import StokesProblem, assemble_stokes
from .scene import HelixGeometry, Scene, load_scene

logger = logging.getLogger(__name__)

LATERAL_NAMES = ("ymin", "ymax", "zmin", "zmax", "wall")


@dataclass
class RunResult:
    """What a run produced.  ``observables`` holds plain floats (see module doc for units)."""

    scene: Scene
    observables: dict
    mesh_info: dict
    timings: dict
    solver_info: dict
    fields: dict = field(repr=False, default_factory=dict)
    series: dict | None = field(repr=False, default=None)
    polymer: dict | None = None
    structure: dict | None = field(repr=False, default=None)  # helical-symmetry bins (dumbbell scenes)
    problem: StokesProblem | None = field(repr=False, default=None)
    body_mesh: object = field(repr=False, default=None)
    solver: object = field(repr=False, default=None)  # the factored solver, reusable for more right-hand sides

    def to_dict(self) -> dict:
        from .io.results import provenance

        out = {
            "scene": self.scene.to_dict(),
            "observables": self.observables,
            "mesh": self.mesh_info,
            "solver": self.solver_info,
            "timings": self.timings,
            "provenance": provenance(self.scene),
        }
        if self.polymer is not None:
            out["polymer"] = self.polymer
        if self.series is not None:
            out["series"] = {k: np.asarray(v).tolist() for k, v in self.series.items()}
        return out


def build_mesh(scene: Scene, cache_dir: Path | None = None):
    """Mesh the scene's geometry (cached); returns a ``geometry.BodyMesh``."""
    from .mesh import helix_mesh, spheroid_mesh

    g, m = scene.geometry, scene.mesh
    if isinstance(g, HelixGeometry):
        return helix_mesh(
            pitch_angle=g.pitch_angle,
            filament_radius=g.filament_radius,
            lateral_size=g.lateral_size,
            h_body=m.h_body,
            h_far=m.h_far,
            growth=m.growth,
            cache_dir=cache_dir,
            shift=g.shift,
        )
    return spheroid_mesh(
        semi_axes=tuple(g.semi_axes),
        box=tuple(g.box),
        outer=g.outer,
        periodic=g.period is not None,
        h_body=m.h_body,
        h_far=m.h_far,
        growth=m.growth,
        cache_dir=cache_dir,
    )


def lateral_facets(body_mesh) -> np.ndarray:
    """Facets of the lateral (y, z or tube) boundaries."""
    b = body_mesh.mesh.boundaries
    return np.unique(np.concatenate([b[n] for n in LATERAL_NAMES if n in b]))


def operator(scene: Scene, body_mesh, penalty: float | None = None) -> StokesProblem:
    """Assemble the scene's Taylor–Hood operator on ``body_mesh``."""
    walls = lateral_facets(body_mesh) if scene.flow.lateral_boundary == "no-slip" else None
    return assemble_stokes(
        body_mesh.mesh,
        body_cells=body_mesh.mesh.subdomains["body"],
        penalty=scene.flow.penalty if penalty is None else penalty,
        period=body_mesh.period,
        no_slip_facets=walls,
    )


def newtonian_observables(scene: Scene, problem: StokesProblem, solver, body_mesh) -> tuple[dict, dict]:
    """Solve the scene's Newtonian responses; return (observables, fields)."""
    g = scene.geometry
    obs: dict = {}
    fields: dict = {}

    def respond(U: float, omega: float):
        uB = problem.rigid_velocity(U=U, omega=omega)
        u, p = problem.expand(solver.solve(problem.rhs(body_velocity=uB)))
        F, N = body_force_and_torque(problem, u, uB)
        return u, p, F, N

    if isinstance(g, HelixGeometry):
        u, p, F, N = respond(0.0, 1.0)
        fields.update(u=u, p=p)
        obs["torque"] = float(N[0])
        obs["force_x_rotation"] = float(F[0])
        if scene.flow.lateral_boundary == "zero-gradient":
            u_far = boundary_mean(problem, lateral_facets(body_mesh), u[0])
            obs["U"] = -u_far
        else:
            _, _, Ft, Nt = respond(1.0, 0.0)
            a, b, d = float(Ft[0]), -float(F[0]), float(N[0])
            obs["resistance"] = {"a": a, "b": b, "d": d}
            obs["torque_translation"] = float(Nt[0])
            obs["reciprocity_error"] = abs(Nt[0] - F[0]) / max(abs(F[0]), 1e-300)
            obs["U"] = b / a
            obs["torque_held"] = d
            obs["torque"] = d - b * b / a
        obs["frame_velocity"] = obs["U"] - math.cos(g.phi)  # V_f = U − α ω/k (DESIGN §2)
    elif g.motion == "rotation":
        u, p, F, N = respond(0.0, 1.0)
        fields.update(u=u, p=p)
        obs["torque"] = float(N[0])
    else:
        u, p, F, N = respond(1.0, 0.0)
        fields.update(u=u, p=p)
        obs["drag"] = float(F[0])
    return obs, fields


def _run_dumbbells(scene: Scene, bm, out: Path | None, timings: dict):
    """Two-way coupled Brownian-dynamics dumbbells (see fem_flag.polymer.coupled) on a helix
    scene (force-free U and torque), a rotating-spheroid scene (torque) or a translating-spheroid
    scene (drag).

    Observables: the Newtonian U0 (helix), N0 of the same mesh, and the quasi-steady means
    and standard errors (autocorrelation-time based) of U, N, U/U0, N/N0 over the second half of
    the run (the window is recorded; ``unreliable_errors`` lists those with < 30 effective samples).
    """
    from .polymer.coupled import prepare_helix, prepare_spheroid, run_coupled
    from .polymer.params import PolymerParams
    from .scene import TimeSpec

    ps, ts = scene.polymer, scene.time or TimeSpec()
    params = PolymerParams(
        model=ps.model, De=ps.De, Gd=ps.Gd, gamma=ps.gamma, b=ps.b, dumbbells=ps.dumbbells, seed=ps.seed,
        dt=ts.dt, t_end=ts.t_end, region_radius=ps.region_radius, iterations=ps.iterations,
        checkpoint_every=ps.checkpoint_every, control_variate=ps.control_variate,
        self_exclusion=ps.self_exclusion,
    )
    prepare = prepare_helix if isinstance(scene.geometry, HelixGeometry) else prepare_spheroid
    setup = prepare(scene, body_mesh=bm, solver_kind=scene.flow.solver, region_radius=ps.region_radius)
    timings.update({k: v for k, v in setup.info["timings"].items() if k != "mesh"})
    checkpoint = None
    if out is not None and ps.checkpoint_every:
        Path(out).mkdir(parents=True, exist_ok=True)
        checkpoint = Path(out) / "checkpoint.h5"
    # structure maps (paper II.3, Fig. 6): helical-symmetry bins averaged over snapshots of the
    # averaging window (second half of the run), about 50 snapshots
    from .polymer.stress import helical_bins

    g = scene.geometry
    n_steps = params.n_steps
    every = max(1, (n_steps - n_steps // 2) // 50)
    acc: dict = {}

    from .polymer.stress import MeshStructure

    on_mesh = MeshStructure(setup.problem, setup.evaluator, volume=setup.volume, n_dumbbells=params.dumbbells,
                            De=ps.De, b=ps.b if ps.b is not None else math.inf)

    def accumulate(state, t):
        if state.step <= n_steps // 2 or (state.step - n_steps // 2) % every:
            return
        on_mesh.add(state.rc, state.Q, t)
        if not isinstance(g, HelixGeometry):  # helical-symmetry maps: helix only
            return
        bins = helical_bins(
            state.rc, state.Q, alpha=math.cos(g.phi), period=g.period, volume=setup.volume, De=ps.De,
            b=ps.b if ps.b is not None else math.inf, bin_size=scene.output.bin_size, extent=ps.region_radius,
        )
        for k, v in bins.items():
            acc[k] = v if k == "edges" else acc.get(k, 0.0) + v
        acc.setdefault("times", []).append(t)

    t0 = time.perf_counter()
    res = run_coupled(scene, params, progress=True, checkpoint=checkpoint, setup=setup, on_step=accumulate)
    timings["time_loop"] = time.perf_counter() - t0
    qs = res.quasi_steady
    obs = dict(res.newtonian)
    for key, name in (("U", "U"), ("torque", "torque"), ("drag", "drag"), ("U_over_U0", "U_over_U0"),
                      ("N_over_N0", "N_over_N0"), ("D_over_D0", "D_over_D0"), ("U_cv_over_U0", "U_over_U0_cv"),
                      ("N_cv_over_N0", "N_over_N0_cv"), ("D_cv_over_D0", "D_over_D0_cv")):
        if key in qs:
            obs[name] = qs[key]["mean"]
            obs[name + "_se"] = qs[key]["se"]
            if not qs[key]["reliable"]:
                obs.setdefault("unreliable_errors", []).append(name)
    obs["averaging_window"] = qs["window"]
    if obs.get("unreliable_errors"):
        logger.warning("fewer than 30 independent samples in the averaging window for %s (n_eff from the "
                       "autocorrelation time): the standard errors are underestimates, run longer",
                       ", ".join(obs["unreliable_errors"]))
    # the fields written to VTU are the Newtonian held-rotation solution of this mesh
    problem, solver = setup.problem, setup.solver
    u, p = problem.expand(solver.solve(problem.rhs(body_velocity=setup.body_velocity)))
    polymer = {"params": res.params, "weight": res.weight, "diagnostics": res.diagnostics,
               "quasi_steady": qs, "timings": res.timings}
    fields = {"u": u, "p": p}
    if on_mesh.snapshots:
        fields.update(on_mesh.fields())
        polymer["mesh_structure"] = {"snapshots": on_mesh.snapshots, "window": [on_mesh.times[0], on_mesh.times[-1]],
                                     "projection": "lumped-mass P1 (vertex fields in fields.vtu)"}
    structure = None
    if acc:
        n = len(acc["times"])
        structure = {k: (v if k in ("edges", "times") else v / n) for k, v in acc.items()}
        structure["snapshots"] = n
        structure["window"] = [acc["times"][0], acc["times"][-1]]
    return problem, solver, obs, fields, res.series, polymer, structure


def _write_breakdown(out, scene: Scene, e, newtonian: dict, series: dict) -> None:
    """Keep what an Oldroyd-B run computed before it broke down: ``out/breakdown.json`` with the
    reason, the failing step (1-based), the Newtonian reference and the series before that step."""
    if out is None:
        return
    from .io.results import provenance, write_json

    write_json({"scene": scene.to_dict(), "provenance": provenance(scene), "reason": e.reason, "time": e.time,
                "min_eigenvalue": e.min_eigenvalue, "failed_step": int(round(e.time / scene.time.dt)),
                "newtonian": newtonian, "series": series}, Path(out) / "breakdown.json")


def _march(sol, scene: Scene, out, newtonian: dict, series: dict, record, desc: str, timings: dict) -> None:
    """Step an OldroydBSolver to ``scene.time.t_end`` with a progress bar, ``record(sol)`` after every
    step; a breakdown writes ``breakdown.json`` and stops the run (:class:`PolymerBlowUp`)."""
    from tqdm import tqdm

    from .errors import PolymerBlowUp
    from .polymer.oldroyd import ViscoelasticBreakdown

    ts = scene.time
    t0 = time.perf_counter()
    try:
        with tqdm(total=int(round(ts.t_end / ts.dt)), desc=desc, unit="step", mininterval=1.0) as bar:
            sol.run(ts.t_end, ts.dt, monitor_every=1, callback=lambda s: (record(s), bar.update(1)))
    except ViscoelasticBreakdown as e:
        _write_breakdown(out, scene, e, newtonian, series)
        raise PolymerBlowUp(sol.steps, f"Oldroyd-B: {e}") from None
    timings["time_loop"] = time.perf_counter() - t0


def _run_oldroyd(scene: Scene, bm, out: Path | None, timings: dict):
    """Oldroyd-B continuum (fem_flag.polymer.oldroyd, DEVSS-G/SUPG; BDF2, or first-order
    log-conformation with ``polymer.log_conformation``) on a helix scene (torque,
    force-free U) or a rotating-spheroid scene (torque), from rest at t = 0.

    η_s = 1, η_p = γ, λ = De (time unit 1/ω).  The held rotation ω = 1 about x with zero-gradient
    sides, as the Newtonian core; for the helix the stress is advected in the helix frame, with
    u + α x̂ (α = cos φ, DESIGN §2; the dumbbells use the same drift).  N0, U0 come from the core's
    Newtonian solve of the same mesh (equal to the Oldroyd-B solver's at γ = 0: tested).  Every
    step records t, U, N and the minimum conformation eigenvalue; loss of positive definiteness stops
    the run with a named reason (:class:`~fem_flag.errors.PolymerBlowUp`), after writing the series
    up to that step to ``out/breakdown.json`` (with the reason and provenance).
    """
    from .fem.observables import boundary_weights
    from .stats import quasi_steady
    from .polymer.oldroyd import OldroydBSolver

    g, ps = scene.geometry, scene.polymer
    helix = isinstance(g, HelixGeometry)
    t0 = time.perf_counter()
    problem = operator(scene, bm)
    solver = make_solver(problem, scene.flow.solver)
    uB = problem.rigid_velocity(U=0.0, omega=1.0)
    u0, _ = problem.expand(solver.solve(problem.rhs(body_velocity=uB)))
    newt = {"N0": float(body_force_and_torque(problem, u0, uB)[1][0])}
    a_lat = boundary_weights(problem, lateral_facets(bm)) if helix else None
    if helix:
        newt["U0"] = float(-(a_lat @ u0[0]))
    timings["newtonian"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    ob = OldroydBSolver(
        bm.mesh, eta_s=1.0, eta_p=ps.gamma, lam=ps.De, body_cells=bm.mesh.subdomains["body"],
        body_velocity=lambda x: np.array([0.0 * x[0], -x[2], x[1]]), penalty=scene.flow.penalty,
        period=bm.period, order=1 if ps.log_conformation else 2, log_conformation=ps.log_conformation,
        advection_drift=[math.cos(g.phi), 0.0, 0.0] if helix else None,
    )
    timings["oldroyd_setup"] = time.perf_counter() - t0
    series: dict = {"t": [], "torque": [], "min_eigenvalue": []}
    if helix:
        series["U"] = []

    def record(sol):
        series["t"].append(sol.time)
        series["torque"].append(float(-sol.torque("body")[0]))  # the body on the fluid, as the core
        series["min_eigenvalue"].append(sol.monitor.min_eig[-1])
        if helix:
            series["U"].append(float(-(a_lat @ sol.u[0])))

    _march(ob, scene, out, newt, series, record, "Oldroyd-B", timings)
    series = {k: np.asarray(v, dtype=float) for k, v in series.items()}
    series["N_over_N0"] = series["torque"] / newt["N0"]
    if helix:
        series["U_over_U0"] = series["U"] / newt["U0"]
    qs = quasi_steady({k: v for k, v in series.items() if k != "min_eigenvalue"})
    obs = dict(newt)
    for k in ("U", "torque", "U_over_U0", "N_over_N0"):
        if k in qs:
            obs[k] = qs[k]["mean"]
            obs[k + "_se"] = qs[k]["se"]  # time fluctuation of a deterministic run: ~0 once steady
    obs["averaging_window"] = qs["window"]
    obs["min_conformation_eigenvalue"] = float(series["min_eigenvalue"].min())
    nv = bm.mesh.p.shape[1]
    tau = ob.tau[:, :, :nv] / (ps.gamma if ps.gamma > 0 else 1.0)  # P1 stress: vertex dofs; by η_p ω
    fields = {"u": ob.u, "p": ob.p,
              "tau_p": np.stack([tau[0, 0], tau[1, 1], tau[2, 2], tau[0, 1], tau[0, 2], tau[1, 2]], axis=1),
              "tau_p_trace": tau[0, 0] + tau[1, 1] + tau[2, 2]}
    polymer = {"model": "oldroyd-b", "De": ps.De, "gamma": ps.gamma, "log_conformation": ps.log_conformation,
               "quasi_steady": qs,
               "solver": {"steps": ob.steps, "stress_factorizations": ob.stress_factorizations,
                          "gmres_iterations": ob.gmres_iterations, "timings": dict(ob.timings)}}
    return problem, solver, obs, fields, series, polymer, None


@dataclass
class SheetBodyMesh:
    """The sheet's mesh in the shape the writers expect (``mesh``, ``period``, ``stats``)."""

    mesh: object
    period: float
    stats: dict


def sheet_solver(scene: Scene, mesh, *, eta_p: float = 0.0, lam: float = 0.0, log_conformation: bool = False):
    """The force-free swimming sheet on ``mesh`` (:func:`fem_flag.mesh.sheet.sheet_mesh`).

    Frame of the wave (wave speed c = ω/k = 1): the sheet's material points move with
    (−1, −b cos x) (transverse kinematics: each point only moves vertically in the
    sheet's own frame), imposed by the body penalty on the sheet subdomain; the walls
    y = ±H move with (W − 1, 0), W chosen at every solve so that the sheet's x-force
    vanishes.  W is then the swimming speed: the sheet moves at −W x̂ relative to
    the far fluid (against the wave).  η_s = 1.
    """
    from .polymer.oldroyd import OldroydBSolver

    b = scene.geometry.amplitude
    return OldroydBSolver(
        mesh, eta_s=1.0, eta_p=eta_p, lam=lam, body_cells="body", penalty=scene.flow.penalty,
        body_velocity=lambda x: np.array([-1.0 + 0.0 * x[0], -b * np.cos(x[0])]),
        period=scene.geometry.period, dirichlet={"walls": [-1.0, 0.0]}, force_free_boundaries=["walls"],
        order=1 if log_conformation else 2, log_conformation=log_conformation,
    )


def _run_sheet(scene: Scene, out: Path | None, timings: dict):
    """Swimming sheet (paper Case B): Newtonian speed U_N against Taylor, and with
    ``polymer.model = 'oldroyd-b'`` the time-marched speed U(t) from rest, U/U_N against
    Lauga's small-amplitude law."""
    from .analytic.sheet import lauga_ratio, taylor_speed
    from .mesh.sheet import sheet_mesh
    from .stats import quasi_steady

    g, m, ps = scene.geometry, scene.mesh, scene.polymer
    t0 = time.perf_counter()
    sm = sheet_mesh(amplitude=g.amplitude, thickness=g.thickness, half_height=g.half_height,
                    h_body=m.h_body, h_far=m.h_far, growth=m.growth)
    bm = SheetBodyMesh(sm.mesh, sm.period, dict(sm.stats))
    timings["mesh"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    newt = sheet_solver(scene, sm.mesh)
    timings["newtonian"] = time.perf_counter() - t0
    UN = float(newt.free_velocity)
    # Taylor's series for the transverse kinematics imposed here (fem_flag.analytic.sheet)
    UT = taylor_speed(g.amplitude, order=6)
    obs = {"U_N": UN, "U_taylor": UT, "U_taylor_eps2": taylor_speed(g.amplitude),
           "U_N_over_taylor": UN / UT if g.amplitude > 0 else float("nan")}
    fields = {"u": newt.u, "p": newt.p}
    series = polymer = None
    sol = newt
    if ps.model == "oldroyd-b":
        t0 = time.perf_counter()
        sol = sheet_solver(scene, sm.mesh, eta_p=ps.gamma, lam=ps.De, log_conformation=ps.log_conformation)
        timings["oldroyd_setup"] = time.perf_counter() - t0
        series = {"t": [], "U": [], "min_eigenvalue": []}

        def record(s):
            series["t"].append(s.time)
            series["U"].append(float(s.free_velocity))
            series["min_eigenvalue"].append(s.monitor.min_eig[-1])

        _march(sol, scene, out, obs, series, record, "Oldroyd-B sheet", timings)
        series = {k: np.asarray(v, dtype=float) for k, v in series.items()}
        series["U_over_U_N"] = series["U"] / UN
        qs = quasi_steady({k: v for k, v in series.items() if k != "min_eigenvalue"})
        obs.update({"U": qs["U"]["mean"], "U_se": qs["U"]["se"], "U_over_U_N": qs["U_over_U_N"]["mean"],
                    "U_over_U_N_se": qs["U_over_U_N"]["se"], "lauga_ratio": lauga_ratio(ps.De, ps.gamma),
                    "averaging_window": qs["window"],
                    "min_conformation_eigenvalue": float(series["min_eigenvalue"].min())})
        nv = sm.mesh.p.shape[1]
        tau = sol.tau[:, :, :nv] / (ps.gamma if ps.gamma > 0 else 1.0)
        fields = {"u": sol.u, "p": sol.p, "tau_p": np.stack([tau[0, 0], tau[1, 1], tau[0, 1]], axis=1),
                  "tau_p_trace": tau[0, 0] + tau[1, 1]}
        polymer = {"model": "oldroyd-b", "De": ps.De, "gamma": ps.gamma, "log_conformation": ps.log_conformation,
                   "quasi_steady": qs, "solver": {"steps": sol.steps, "stress_factorizations": sol.stress_factorizations,
                                                  "gmres_iterations": sol.gmres_iterations,
                                                  "timings": dict(sol.timings)}}
    mesh_info = {"cells": int(sm.mesh.t.shape[1]), "body_cells": int(sm.mesh.subdomains["body"].size),
                 "nodes": int(sm.mesh.p.shape[1]), "velocity_dofs": int(2 * sol.nu), "pressure_dofs": int(sol.np_),
                 **{k: v for k, v in sm.stats.items() if k not in ("cells", "nodes", "body_cells")}}
    solver_info = {"kind": "direct (sparse LU of the 2-D saddle system)", "penalty": scene.flow.penalty}
    return bm, obs, fields, series, polymer, mesh_info, solver_info


def run(scene: Scene | str | Path, out: Path | str | None = None, cache_dir: Path | None = None) -> RunResult:
    """Run a scene and, when ``out`` is given, write results.json, VTU and PNG there.

    Parameters
    ----------
    scene : Scene, path or embedded scene name
    out : directory for outputs (created); ``None`` writes nothing.
    cache_dir : mesh cache directory (default: the repository's ``meshes/``).
    """
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    timings: dict = {}
    t_start = time.perf_counter()
    if scene.geometry.kind == "sheet":
        bm, obs, fields, series, polymer, mesh_info, solver_info = _run_sheet(scene, out, timings)
        return _finish(RunResult(scene=scene, observables=obs, mesh_info=mesh_info, timings=timings,
                                 solver_info=solver_info, fields=fields, series=series, polymer=polymer,
                                 body_mesh=bm), out, timings, t_start)

    t0 = time.perf_counter()
    bm = build_mesh(scene, cache_dir=cache_dir)
    timings["mesh"] = time.perf_counter() - t0
    logger.info("mesh: %d cells (%s)", bm.stats["cells"], "cached" if bm.stats.get("cached") else "generated")

    series = polymer = structure = None
    if scene.polymer.model in ("hookean", "fene"):
        problem, solver, obs, fields, series, polymer, structure = _run_dumbbells(scene, bm, out, timings)
    elif scene.polymer.model == "oldroyd-b":
        problem, solver, obs, fields, series, polymer, structure = _run_oldroyd(scene, bm, out, timings)
    else:
        t0 = time.perf_counter()
        problem = operator(scene, bm)
        timings["assemble"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        solver = make_solver(problem, scene.flow.solver)
        timings["factor"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        obs, fields = newtonian_observables(scene, problem, solver, bm)
        timings["solve"] = time.perf_counter() - t0

    mesh_info = {
        "cells": int(bm.mesh.t.shape[1]),
        "body_cells": int(bm.mesh.subdomains["body"].size),
        "nodes": int(bm.mesh.p.shape[1]),
        "velocity_dofs": int(3 * problem.n_free),
        "pressure_dofs": int(problem.n_pressure),
        "min_sicn": bm.stats.get("min_sicn"),
        "mesh_file": bm.path.name,
        "cached": bool(bm.stats.get("cached", False)),
    }
    result = RunResult(
        scene=scene,
        observables=obs,
        mesh_info=mesh_info,
        timings=timings,
        solver_info=dict(solver.info),
        fields=fields,
        problem=problem,
        body_mesh=bm,
        solver=solver,
        series=series,
        polymer=polymer,
        structure=structure,
    )
    return _finish(result, out, timings, t_start)


def _finish(result: RunResult, out, timings: dict, t_start: float) -> RunResult:
    """Write the outputs (when ``out`` is given) and the total time."""
    if out is not None:
        from .io.results import write_outputs

        t0 = time.perf_counter()
        write_outputs(result, Path(out))
        timings["output"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    if out is not None:
        from .io.results import write_json

        write_json(result.to_dict(), Path(out) / "results.json")
    return result
