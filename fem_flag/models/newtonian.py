"""The Newtonian solvent alone (``polymer.model = 'none'``): one factorisation, one or two solves,
no time loop and no polymer machinery."""

from __future__ import annotations

from .base import ModelOutput


class NewtonianModel:
    """Solve the case's Newtonian responses."""

    name = "none"

    def run(self, scene, case, bm, timings: dict, operations=()) -> ModelOutput:
        sol = case.solve_newtonian(scene, bm, timings)
        return ModelOutput(observables=sol.observables, fields=sol.fields, mesh_info=sol.mesh_info,
                           solver_info=sol.solver_info, problem=sol.problem, solver=sol.solver)
