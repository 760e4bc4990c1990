"""What every case (one body shape in its box) provides, and the pieces the shapes share.

A *case* knows its geometry and nothing about the constitutive model:

- ``build_mesh(scene, cache_dir)``: the scene's mesh (a :class:`~fem_flag.mesh.BodyMesh`);
- ``body_mesh(scene, bm)``: that mesh as the flow sees it: unchanged for the penalty body,
  fluid-only for ``flow.body = "surface"`` and with a curved body surface for ``mesh.curved``
  (:mod:`fem_flag.mesh.surface`; the case supplies the exact surface, ``surface_projection``);
- ``operator(scene, bm)``: the Taylor–Hood operator with its walls and penalty (or surface) body;
- ``newtonian(scene, problem, solver, bm)``: the Newtonian observables and fields;
- ``coupled_setup(...)``: the hooks the dumbbell engine needs (seeding, bounce-back, per-step
  observables, frame drift), as a :class:`~fem_flag.polymer.engine.CoupledSetup`;
- ``oldroyd(...)``: the Oldroyd-B solver of this geometry and what it records each step;
- ``view(scene, bm)``: how its pictures are framed (plain numbers for :mod:`fem_flag.viz`).

Units: length 1/k, time 1/ω, velocity ω/k, viscosity η_s = 1; forces η_s ω/k², torques
η_s ω/k³.  Sign convention: force and torque are those the body exerts on the fluid
(:mod:`fem_flag.fem.observables`).  Adding a shape is one module in this package and one line in
:data:`fem_flag.cases.CASES`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fem_flag.fem.observables import body_force_and_torque
from fem_flag.fem.points import PointEvaluator
from fem_flag.fem.solvers import make_solver
from fem_flag.fem.stokes import StokesProblem, assemble_stokes
from fem_flag.mesh.surface import curve_interface, fluid_only

logger = logging.getLogger(__name__)

#: Boundary names that count as lateral (y, z faces or the tube wall) in every 3-D builder.
LATERAL_NAMES = ("ymin", "ymax", "zmin", "zmax", "wall")


def lateral_facets(body_mesh) -> np.ndarray:
    """Facets of the lateral (y, z or tube) boundaries."""
    b = body_mesh.mesh.boundaries
    return np.unique(np.concatenate([b[n] for n in LATERAL_NAMES if n in b]))


@dataclass
class OldroydPlan:
    """What a case hands the Oldroyd-B model.

    ``newtonian``: the Newtonian reference values of the same mesh (N0, U0, U_N …);
    ``solver``: the :class:`~fem_flag.polymer.oldroyd.OldroydBSolver`; ``observe(sol) -> dict``:
    the observables recorded after every step; ``ratios``: series name -> (reference key, ratio
    name); ``report``: which quasi-steady means become observables; ``extra``: more observables
    (e.g. an analytic law); ``problem``, ``solver_info``, ``mesh_info``: for the result.
    """

    newtonian: dict
    solver: object
    observe: Callable
    ratios: dict
    report: tuple
    extra: dict = field(default_factory=dict)
    problem: StokesProblem | None = None
    core_solver: object = None
    mesh_info: dict | None = None
    solver_info: dict | None = None


@dataclass
class NewtonianSolution:
    """A Newtonian solve: observables, fields (u, p at the P2/P1 dofs) and what produced them."""

    observables: dict
    fields: dict
    problem: StokesProblem | None
    solver: object
    mesh_info: dict
    solver_info: dict


class Case:
    """Base class of a geometry case (see the module doc); subclasses set ``kind``."""

    kind: str = ""

    # ---------------------------------------------------------------- mesh and operator
    def build_mesh(self, scene, cache_dir=None):  # pragma: no cover - every case defines it
        raise NotImplementedError

    def surface_projection(self, scene) -> Callable[[np.ndarray], np.ndarray]:
        """``project(x)``: points (3, n) near the body surface onto the exact surface (``mesh.curved``)."""
        raise ValueError(f"mesh.curved: no exact surface is known for geometry.kind = {self.kind!r}")

    def body_mesh(self, scene, bm):
        """The mesh the flow is solved on (module doc): fluid-only for ``flow.body = 'surface'``,
        curved at the body surface for ``mesh.curved``."""
        if scene.flow.body == "surface":
            bm = fluid_only(bm)
        if scene.mesh.curved:
            bm = curve_interface(bm, self.surface_projection(scene))
        return bm

    def walls(self, scene, bm) -> np.ndarray | None:
        """No-slip facets: the lateral boundary when ``flow.lateral_boundary = 'no-slip'``."""
        return lateral_facets(bm) if scene.flow.lateral_boundary == "no-slip" else None

    def operator(self, scene, bm, penalty: float | None = None) -> StokesProblem:
        """The scene's Taylor–Hood operator on ``bm`` (the mesh of :meth:`body_mesh`)."""
        surface = scene.flow.body == "surface"
        empty = np.zeros(0, np.int64)
        return assemble_stokes(bm.mesh, body_cells=empty if surface else bm.mesh.subdomains["body"],
                               penalty=scene.flow.penalty if penalty is None else penalty,
                               period=bm.period, no_slip_facets=self.walls(scene, bm),
                               grad_div=scene.flow.grad_div,
                               body_facets=bm.mesh.boundaries["interface"] if surface else None)

    def factored(self, scene, bm, solver_kind: str | None = None) -> tuple[StokesProblem, object, dict]:
        """Assemble and factor, timed."""
        timings = {}
        t0 = time.perf_counter()
        problem = self.operator(scene, bm)
        timings["assemble"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        solver = make_solver(problem, solver_kind or scene.flow.solver)
        timings["factor"] = time.perf_counter() - t0
        return problem, solver, timings

    def mesh_info(self, bm, problem: StokesProblem) -> dict:
        """results.json's ``mesh`` entry."""
        return {
            "cells": int(bm.mesh.t.shape[1]),
            "body_cells": int((bm.mesh.subdomains or {}).get("body", np.zeros(0)).size),
            "nodes": int(bm.mesh.p.shape[1]),
            "velocity_dofs": int(3 * problem.n_free),
            "pressure_dofs": int(problem.n_pressure),
            "min_sicn": bm.stats.get("min_sicn"),
            "mesh_file": bm.path.name,
            "cached": bool(bm.stats.get("cached", False)),
        }

    # ---------------------------------------------------------------- physics hooks
    def newtonian(self, scene, problem, solver, bm) -> tuple[dict, dict]:  # pragma: no cover
        raise NotImplementedError

    def solve_newtonian(self, scene, bm, timings: dict) -> NewtonianSolution:
        """Assemble, factor and solve the Newtonian responses, timed into ``timings``."""
        t0 = time.perf_counter()
        problem = self.operator(scene, bm)
        timings["assemble"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        solver = make_solver(problem, scene.flow.solver)
        timings["factor"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        obs, fields = self.newtonian(scene, problem, solver, bm)
        timings["solve"] = time.perf_counter() - t0
        return NewtonianSolution(obs, fields, problem, solver, self.mesh_info(bm, problem), dict(solver.info))

    def coupled_setup(self, scene, bm, solver_kind: str | None = None, region_radius: float | None = None):
        raise ValueError(f"geometry.kind = {self.kind!r}: no dumbbell coupling for this geometry")

    def oldroyd(self, scene, bm) -> OldroydPlan:
        raise ValueError(f"geometry.kind = {self.kind!r}: no Oldroyd-B set-up for this geometry")

    def view(self, scene, bm) -> dict:  # pragma: no cover
        raise NotImplementedError

    def helical_structure(self, scene) -> dict | None:
        """Parameters of the helical-symmetry structure bins, or None (helix only)."""
        return None


# -------------------------------------------------------------------- shared helpers
def respond(problem: StokesProblem, solver, U: float, omega: float):
    """Solve the rigid motion (U along x, ω about x); return u, p, F, N (body on fluid)."""
    uB = problem.rigid_velocity(U=U, omega=omega)
    u, p = problem.expand(solver.solve(problem.rhs(body_velocity=uB)), body_velocity=uB)
    F, N = body_force_and_torque(problem, u, uB, p)
    return u, p, F, N


def locator(bm, timings: dict) -> PointEvaluator:
    """The point locator of ``bm``, timed into ``timings['locator']``."""
    t0 = time.perf_counter()
    ev = PointEvaluator(bm.mesh, period=bm.period)
    timings["locator"] = time.perf_counter() - t0
    return ev


def cylinder_sampler(xlo: float, Lx: float, radius: float, inside: Callable, oversample: float) -> Callable:
    """``sample(n, rng)``: n points uniform in the periodic cylinder r < radius, rejecting those
    ``inside(points)`` flags (the body); draws in batches of ``oversample`` × the shortfall."""

    def sample(n, rng):
        out = np.empty((0, 3))
        while out.shape[0] < n:
            m = int(oversample * (n - out.shape[0])) + 16
            r = radius * np.sqrt(rng.random(m))
            th = 2 * np.pi * rng.random(m)
            x = np.column_stack([xlo + Lx * rng.random(m), r * np.cos(th), r * np.sin(th)])
            out = np.concatenate([out, x[~inside(x)]])
        return np.ascontiguousarray(out[:n])

    return sample


def body_observers(problem, uB, name: str, which: int, extra: Callable | None = None):
    """(observe, cv_observe) for a set-up: ``name`` = the x-component of the body's force
    (``which`` 0) or torque (1) on the fluid with the body moving at ``uB``, and for the twins'
    loads alone with the body at rest; ``extra(u) -> dict`` adds more."""

    def make(vel):
        def observe(u, p, load, x):
            out = {name: float(body_force_and_torque(problem, u, vel)[which][0])}
            if extra is not None:
                out.update(extra(u))
            return out

        return observe

    return make(uB), make(np.zeros_like(uB))


def setup_info(bm, problem, solver, timings: dict, **more) -> dict:
    """The ``info`` dict of a coupled set-up."""
    return {"cells": int(bm.mesh.t.shape[1]), "velocity_dofs": int(3 * problem.n_free), **more,
            "solver": dict(solver.info), "timings": timings}


def section_view(bm, half_width: float) -> dict:
    """The cross-section x = mid-box, ``half_width`` around the axis."""
    m = bm.mesh
    x_mid = 0.5 * (m.p[0].min() + m.p[0].max())
    return {"kind": "section", "origin": (x_mid, 0.0, 0.0), "normal": (1.0, 0.0, 0.0), "window": half_width,
            "frame": "lab frame, held rotation"}
