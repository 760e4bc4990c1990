"""Cases: one module per body shape, registered by the scene's ``geometry.kind``.

``CASES[kind]`` is the case object of that shape (:class:`fem_flag.cases.base.Case`); the driver
composes it with a model of :data:`fem_flag.models.MODELS`.  A new shape is one module here and
one line in :data:`CASES`.
"""

from __future__ import annotations

import time

from .base import Case, NewtonianSolution, OldroydPlan, lateral_facets
from .couette import couette_setup
from .helix import HelixCase, helix_candidates
from .sheet import SheetCase, sheet_solver
from .spheroid import SpheroidCase

CASES: dict[str, Case] = {"helix": HelixCase(), "spheroid": SpheroidCase(), "sheet": SheetCase()}


def case_for(scene) -> Case:
    """The case of ``scene.geometry.kind``."""
    return CASES[scene.geometry.kind]


def coupled_setup(scene, body_mesh=None, cache_dir=None, solver_kind: str | None = None,
                  region_radius: float | None = None):
    """The dumbbell engine's set-up of a helix or spheroid scene: mesh (or reuse ``body_mesh``),
    assemble, factor, locate and the Newtonian reference (for studies, tests and benchmarks)."""
    case = case_for(scene)
    t0 = time.perf_counter()
    bm = case.build_mesh(scene, cache_dir=cache_dir) if body_mesh is None else body_mesh
    t_mesh = time.perf_counter() - t0
    setup = case.coupled_setup(scene, bm, solver_kind=solver_kind, region_radius=region_radius)
    setup.info["timings"] = {"mesh": t_mesh, **setup.info["timings"]}
    return setup


__all__ = ["CASES", "Case", "NewtonianSolution", "OldroydPlan", "case_for", "couette_setup", "coupled_setup",
           "helix_candidates", "lateral_facets", "sheet_solver"]
