"""Taylor's swimming sheet (the reference study's Case B), 2-D, in the frame of the wave.

One wavelength 2π/k of a sheet of thickness d, shape y = b sin x (steady in the wave frame, wave
speed c = ω/k = 1), between walls y = ±H.  The sheet's material points move with (−1, −b cos x)
(transverse kinematics: each point moves only vertically in the sheet's own frame), imposed by
the body penalty on the sheet subdomain; the walls move with (W − 1, 0), W chosen at every solve
so that the sheet's x-force vanishes.  W is then the swimming speed: the sheet moves at −W x̂
relative to the far fluid (against the wave).  η_s = 1.

Newtonian scenes report U_N against Taylor's series for these kinematics
(:func:`fem_flag.analytic.sheet.taylor_speed`); Oldroyd-B scenes the time-marched U(t) from rest and
U/U_N against Lauga's small-amplitude law; dumbbell scenes (``hookean``, ``fene``) the two-way
coupled U(t) of :mod:`fem_flag.polymer.sheet_coupled` and its quasi-steady U/U_N with standard errors.  The force-free walls are a feature of the library
Oldroyd-B solver, so the Newtonian sheet is that solver with η_p = 0 (its momentum operator is the
one Stokes assembly of :mod:`fem_flag.fem.stokes`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from fem_flag.analytic.sheet import lauga_ratio, taylor_speed
from fem_flag.mesh.sheet import sheet_mesh
from fem_flag.polymer.oldroyd import OldroydBSolver

from .base import Case, NewtonianSolution, OldroydPlan

logger = logging.getLogger(__name__)

SOLVER_INFO = "direct (sparse LU of the 2-D saddle system)"


@dataclass
class SheetBodyMesh:
    """The sheet's mesh in the shape the writers expect (``mesh``, ``period``, ``stats``)."""

    mesh: object
    period: float
    stats: dict


def sheet_solver(scene, mesh, *, eta_p: float = 0.0, lam: float = 0.0, log_conformation: bool = False,
                 log_splitting: str | None = None):
    """The force-free swimming sheet on ``mesh`` (:func:`fem_flag.mesh.sheet.sheet_mesh`); module doc."""
    b = scene.geometry.amplitude
    return OldroydBSolver(
        mesh, eta_s=1.0, eta_p=eta_p, lam=lam, body_cells="body", penalty=scene.flow.penalty,
        body_velocity=lambda x: np.array([-1.0 + 0.0 * x[0], -b * np.cos(x[0])]),
        period=scene.geometry.period, dirichlet={"walls": [-1.0, 0.0]}, force_free_boundaries=["walls"],
        order=1 if log_conformation else 2, log_conformation=log_conformation, log_splitting=log_splitting,
    )


class SheetCase(Case):
    """The swimming sheet (module doc)."""

    kind = "sheet"

    def build_mesh(self, scene, cache_dir=None) -> SheetBodyMesh:
        g, m = scene.geometry, scene.mesh
        sm = sheet_mesh(amplitude=g.amplitude, thickness=g.thickness, half_height=g.half_height,
                        h_body=m.h_body, h_far=m.h_far, growth=m.growth)
        return SheetBodyMesh(sm.mesh, sm.period, dict(sm.stats))

    def _mesh_info(self, bm, sol) -> dict:
        return {"cells": int(bm.mesh.t.shape[1]), "body_cells": int(bm.mesh.subdomains["body"].size),
                "nodes": int(bm.mesh.p.shape[1]), "velocity_dofs": int(2 * sol.nu), "pressure_dofs": int(sol.np_),
                **{k: v for k, v in bm.stats.items() if k not in ("cells", "nodes", "body_cells")}}

    def _newtonian(self, scene, bm, timings: dict):
        t0 = time.perf_counter()
        newt = sheet_solver(scene, bm.mesh)
        timings["newtonian"] = time.perf_counter() - t0
        g = scene.geometry
        UN = float(newt.free_velocity)
        UT = taylor_speed(g.amplitude, order=6)
        obs = {"U_N": UN, "U_taylor": UT, "U_taylor_eps2": taylor_speed(g.amplitude),
               "U_N_over_taylor": UN / UT if g.amplitude > 0 else None}
        if g.amplitude <= 0:
            obs["U_N_over_taylor_reason"] = "a flat sheet does not swim: the ratio to Taylor's U = 0 is undefined"
        return newt, obs

    def solve_newtonian(self, scene, bm, timings: dict) -> NewtonianSolution:
        newt, obs = self._newtonian(scene, bm, timings)
        return NewtonianSolution(obs, {"u": newt.u, "p": newt.p}, None, None, self._mesh_info(bm, newt),
                                 {"kind": SOLVER_INFO, "penalty": scene.flow.penalty})

    def oldroyd(self, scene, bm, timings: dict) -> OldroydPlan:
        ps = scene.polymer
        _, obs = self._newtonian(scene, bm, timings)
        t0 = time.perf_counter()
        sol = sheet_solver(scene, bm.mesh, eta_p=ps.gamma, lam=ps.De, log_conformation=ps.log_conformation,
                           log_splitting=ps.log_splitting)
        timings["oldroyd_setup"] = time.perf_counter() - t0
        return OldroydPlan(newtonian=obs, solver=sol, observe=lambda s: {"U": float(s.free_velocity)},
                           ratios={"U": ("U_N", "U_over_U_N")}, report=("U", "U_over_U_N"),
                           extra={"lauga_ratio": lauga_ratio(ps.De, ps.gamma)},
                           mesh_info=self._mesh_info(bm, sol),
                           solver_info={"kind": SOLVER_INFO, "penalty": scene.flow.penalty})

    def dumbbells(self, scene, bm, timings: dict, params, maps: int = 20) -> dict:
        """The two-way coupled dumbbell sheet (:func:`fem_flag.polymer.sheet_coupled.run_sheet_dumbbells`
        with ``params``, a :class:`~fem_flag.polymer.params.PolymerParams`): the Newtonian
        references (``newtonian``), the run's record (``result``: series, quasi-steady means and
        standard errors, the time-averaged τ_xx + τ_yy (by η_p ω, as the Oldroyd-B
        ``tau_p_trace``) and density maps of ``maps`` snapshots), the vertex ``fields`` and the
        mesh and solver facts."""
        from fem_flag.polymer.sheet_coupled import run_sheet_dumbbells

        g = scene.geometry
        newt, obs = self._newtonian(scene, bm, timings)
        t0 = time.perf_counter()
        res = run_sheet_dumbbells(newt, g.amplitude, g.thickness, g.half_height, params, maps=maps)
        timings["time_loop"] = time.perf_counter() - t0
        fields = {"u": newt.u, "p": newt.p}
        if "maps" in res:
            fields.update(tau_p_trace=res["maps"]["tau_p_xy_trace"], polymer_density=res["maps"]["polymer_density"])
        return {"newtonian": obs, "result": res, "fields": fields, "mesh_info": self._mesh_info(bm, newt),
                "solver_info": {"kind": SOLVER_INFO, "penalty": scene.flow.penalty}}

    def view(self, scene, bm) -> dict:
        g = scene.geometry
        return {"kind": "plane", "window": 3 * (g.amplitude + g.thickness) + 1.0, "frame": "frame of the wave"}
