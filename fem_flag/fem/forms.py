"""Weak forms of the Stokes and Oldroyd-B operators (scikit-fem forms, 2-D and 3-D).

Each form is a decorated scikit-fem form or a small factory returning one, in
the style of ``skfem.models``.  The trial function comes first, the test
function second; ``w`` carries the quadrature data (``w.n`` on facets).  The
forms are dimensionless: lengths in units 1/k, velocities ω/k, viscosities in
units of η_s (η_s = 1), so ``laplace`` is the viscous term of ∫ η ∇u:∇v without
its viscosity.

Index conventions: ``divergence(i)`` is ∫ ∂_i u q (one velocity component),
``grad_test(j)`` is ∫ s ∂_j v, ``grad_trial(j)`` is ∫ ∂_j u s and
``facet_normal(j)`` is ∫_Γ s n_j v, with s in the stress space, u and v in the
(scalar) velocity space and q in the pressure space.
"""

from __future__ import annotations

import logging

from skfem import BilinearForm, LinearForm
from skfem.helpers import dot, grad

logger = logging.getLogger(__name__)

__all__ = ["laplace", "mass", "one", "divergence", "grad_div", "grad_test", "grad_trial", "facet_normal"]


@BilinearForm
def laplace(u, v, w):
    """∫ ∇u·∇v (one scalar component of ∫ ∇u:∇v)."""
    return dot(grad(u), grad(v))


@BilinearForm
def mass(u, v, w):
    """∫ u v."""
    return u * v


@LinearForm
def one(v, w):
    """∫ v (the load of a unit density)."""
    return v


def divergence(i: int) -> BilinearForm:
    """∫ ∂_i u q: trial u (one velocity component), test q (pressure)."""

    @BilinearForm
    def d_i(u, q, w):
        return u.grad[i] * q

    return d_i


def grad_div(i: int, j: int) -> BilinearForm:
    """∫ ∂_j u ∂_i v: trial u (velocity component j), test v (component i); summed over i, j with a
    factor g it is the grad-div term g ∫ (∇·u)(∇·v)."""

    @BilinearForm
    def f(u, v, w):
        return u.grad[j] * v.grad[i]

    return f


def grad_test(j: int) -> BilinearForm:
    """∫ s ∂_j v: trial s (stress space), test v (velocity component)."""

    @BilinearForm
    def f(s, v, w):
        return s * v.grad[j]

    return f


def grad_trial(j: int) -> BilinearForm:
    """∫ ∂_j u s: trial u (velocity component), test s (stress space)."""

    @BilinearForm
    def f(u, s, w):
        return u.grad[j] * s

    return f


def facet_normal(j: int) -> BilinearForm:
    """∫_Γ s n_j v on boundary facets: trial s (stress space), test v (velocity component)."""

    @BilinearForm
    def f(s, v, w):
        return s * v * w.n[j]

    return f
