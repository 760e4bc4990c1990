"""What every model returns to the driver."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ModelOutput:
    """A model's answer on one case: observables (plain floats, units of :mod:`fem_flag.cases.base`),
    fields at the dofs (``u``, ``p``, polymer fields at the vertices), the series of an unsteady
    run, the polymer record, structure maps, and what the writers need (mesh and solver info)."""

    observables: dict
    fields: dict
    mesh_info: dict
    solver_info: dict
    series: dict | None = None
    polymer: dict | None = None
    structure: dict | None = None
    problem: object = None
    solver: object = None
