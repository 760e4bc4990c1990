"""Velocity boundary conditions of a Taylor–Hood problem on a (possibly x-periodic) mesh.

One helper serves the Newtonian core (:mod:`fem_flag.fem.stokes`, walls at
rest given as facets) and the Oldroyd-B solver (:mod:`fem_flag.polymer.oldroyd`,
Dirichlet data per named boundary):

* Dirichlet data: a constant velocity or a callable of the dof coordinates
  x (dim, n) -> (dim, n), evaluated at one full-mesh representative of each
  reduced (periodically merged) dof; velocities in units ω/k, lengths 1/k.
* Natural facets: boundary facets that are neither Dirichlet nor on the two
  periodic x faces.  There the weak form imposes its natural (zero-traction,
  "zero-gradient") condition.
* Pressure pin: with no natural facet the pressure is defined up to a
  constant, which is fixed by removing the first reduced pressure unknown
  (its value is 0).

Dofs are in the reduced numbering of the merge matrix ``P`` of
:func:`fem_flag.fem.periodic.periodic_projection` (full -> reduced).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Callable, Mapping, Union

import numpy as np
import scipy.sparse as sp

logger = logging.getLogger(__name__)

#: A Dirichlet value: a constant vector or ``callable(x) -> (dim, n)`` of x (dim, n).
DirichletValue = Union[float, np.ndarray, list, tuple, Callable[[np.ndarray], np.ndarray]]

__all__ = [
    "BoundaryConditions",
    "boundary_dofs",
    "evaluate",
    "natural_facets",
    "reduced_index",
    "representative_dofs",
    "velocity_conditions",
]


def reduced_index(P: sp.spmatrix) -> np.ndarray:
    """Reduced dof of every full dof of a 0/1 merge matrix with one entry per row."""
    P = P.tocsr()
    return P.indices[P.indptr[:-1]].astype(np.int64)


def representative_dofs(P: sp.spmatrix) -> np.ndarray:
    """One full dof per reduced dof (the first merged one) of a merge matrix."""
    csc = P.tocsc()
    return csc.indices[csc.indptr[:-1]]


def evaluate(value: DirichletValue, x: np.ndarray, ncomp: int) -> np.ndarray:
    """A constant or ``callable(x)`` at points x (dim, ...) as an array (ncomp, ...)."""
    if callable(value):
        out = np.asarray(value(x), dtype=float)
    else:
        out = np.asarray(value, dtype=float)
        if out.ndim <= 1:
            out = np.broadcast_to(out.reshape(-1, 1), (out.size, x.shape[1]))
    return np.broadcast_to(out, (ncomp,) + x.shape[1:]).astype(float)


def boundary_dofs(basis, P: sp.spmatrix, facets: np.ndarray) -> np.ndarray:
    """Sorted reduced dofs of ``basis`` on the given facets."""
    full = basis.get_dofs(facets=np.asarray(facets)).all()
    return np.unique(reduced_index(P)[full])


def natural_facets(mesh, dirichlet_facets: np.ndarray, period: float | None) -> np.ndarray:
    """Boundary facets that are neither Dirichlet nor on the periodic x faces.

    Parameters
    ----------
    mesh : skfem.Mesh
        The mesh (lengths 1/k).
    dirichlet_facets : int array
        Facets carrying Dirichlet data.
    period : float or None
        x period (1/k): facets on x = x_min or x = x_min + period are merged
        periodically and so are not boundaries; ``None`` for open x ends.
    """
    natural = np.setdiff1d(mesh.boundary_facets(), np.asarray(dirichlet_facets, dtype=np.int64))
    if period is not None and natural.size:
        xf = mesh.p[0, mesh.facets[:, natural]]
        x0 = mesh.p[0].min()
        on_x = np.all(np.abs(xf - x0) < 1e-6 * period, axis=0) | np.all(
            np.abs(xf - (x0 + period)) < 1e-6 * period, axis=0
        )
        natural = natural[~on_x]
    return natural


@dataclass
class BoundaryConditions:
    """Velocity conditions in the reduced numbering.

    Attributes
    ----------
    dofs : dict
        Boundary name -> sorted reduced velocity dofs on it (every named boundary).
    fixed_mask : bool array (n_reduced,)
        Reduced velocity dofs with Dirichlet data (all components prescribed).
    fixed_values : array (dim, n_reduced)
        Their prescribed velocity (ω/k); 0 at the free dofs.
    natural : int array
        Natural facets (:func:`natural_facets`).
    representatives : int array (n_reduced,)
        One full dof per reduced dof (:func:`representative_dofs`).
    """

    dofs: dict
    fixed_mask: np.ndarray
    fixed_values: np.ndarray
    natural: np.ndarray
    representatives: np.ndarray
    dirichlet_facets: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def pin_pressure(self) -> bool:
        """True when no boundary is natural: one pressure unknown is pinned to 0."""
        return self.natural.size == 0


def velocity_conditions(
    mesh,
    ubasis,
    Pu: sp.spmatrix,
    dirichlet: Mapping[str, DirichletValue] | None,
    period: float | None,
) -> BoundaryConditions:
    """Dirichlet data per named boundary, the natural facets and the pressure pin.

    Parameters
    ----------
    mesh : skfem.Mesh
        Mesh with named ``mesh.boundaries`` (facet index arrays).
    ubasis : skfem.Basis
        Scalar velocity basis (P2).
    Pu : sparse (n_full, n_reduced)
        Periodic merge matrix of the velocity dofs.
    dirichlet : dict, optional
        ``{boundary_name: value}``, value as in :func:`evaluate` (ω/k).
    period : float or None
        x period (1/k).

    Raises
    ------
    KeyError
        When a Dirichlet boundary is not among the mesh's boundaries.
    """
    dim = mesh.dim()
    dirichlet = dict(dirichlet or {})
    bnd = mesh.boundaries or {}
    for name in dirichlet:
        if name not in bnd:
            raise KeyError(f"dirichlet: no boundary named {name!r}; mesh has {sorted(bnd)}")
    dofs = {name: boundary_dofs(ubasis, Pu, facets) for name, facets in bnd.items()}
    nred = Pu.shape[1]
    values = np.full((dim, nred), np.nan)
    rep = representative_dofs(Pu)
    for name, value in dirichlet.items():
        d = dofs[name]
        values[:, d] = evaluate(value, ubasis.doflocs[:, rep[d]], dim)
    mask = ~np.isnan(values[0])
    dir_fac = np.unique(np.concatenate([np.asarray(bnd[n]) for n in dirichlet] or [np.zeros(0, int)]))
    natural = natural_facets(mesh, dir_fac, period)
    logger.debug("velocity conditions: %d fixed dofs, %d natural facets", int(mask.sum()), natural.size)
    return BoundaryConditions(dofs=dofs, fixed_mask=mask, fixed_values=np.nan_to_num(values),
                              natural=natural, representatives=rep, dirichlet_facets=dir_fac)
