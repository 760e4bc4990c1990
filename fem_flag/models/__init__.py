"""Models: the physics of the fluid, registered by the scene's ``polymer.model``.

``MODELS[model]`` runs on any case (:mod:`fem_flag.cases`) that offers the hooks it needs:
``none`` (the Newtonian solvent), ``oldroyd-b`` (the continuum, stress or log form), ``hookean``
and ``fene`` (two-way coupled dumbbells).  A new constitutive model is one module here and one
line in :data:`MODELS`.
"""

from __future__ import annotations

from .base import ModelOutput
from .dumbbells import CoupledResult, DumbbellModel, simulate
from .newtonian import NewtonianModel
from .oldroyd import OldroydModel

MODELS = {"none": NewtonianModel(), "oldroyd-b": OldroydModel(), "hookean": DumbbellModel(),
          "fene": DumbbellModel()}

__all__ = ["MODELS", "ModelOutput", "CoupledResult", "simulate"]
