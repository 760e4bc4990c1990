"""The body as a boundary (``flow.body = "surface"``) and the curved body surface (``mesh.curved``).

Exact references: a sphere of radius a rotating (rotlet, torque 8π a³) or translating (Stokes
flow, drag 6π a) in a box whose outer faces carry the exact unbounded velocity, so no box effect
enters; the reaction force and torque at the body-surface dofs (fem_flag.fem.observables) are
compared with them.  The mesh is the spheroid builder's with equal semi-axes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from skfem import Functional

from fem_flag.fem.observables import reaction_force_and_torque
from fem_flag.fem.solvers import make_solver
from fem_flag.fem.stokes import assemble_stokes
from fem_flag.mesh import spheroid_mesh
from fem_flag.mesh.surface import curve_interface, fluid_only, helix_projection, spheroid_projection
from fem_flag.scene import SceneError, load_scene

A = 0.5  # sphere radius (1/k)


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    """Sphere of radius 0.5 in the box [-1.5, 1.5]³ (h_body 0.1, h_far 0.5): ~3000 fluid cells."""
    return spheroid_mesh((A, A), (3.0, 3.0, 3.0), "box", False, 0.1, 0.5, 0.5,
                         cache_dir=tmp_path_factory.mktemp("sphere-mesh"))


def rotlet(x):
    """u = x̂ × x a³/r³ outside the sphere (rigid rotation on it)."""
    s = np.minimum(A**3 / np.linalg.norm(x, axis=0) ** 3, 1.0)
    return np.vstack([0 * x[0], -x[2] * s, x[1] * s])


def stokes_sphere(x):
    """Unit translation along x: u = (3a/4)(e/r + x x_1/r³) + (a³/4)(e/r³ − 3 x x_1/r⁵), e = x̂."""
    r = np.maximum(np.linalg.norm(x, axis=0), A)
    e = np.array([1.0, 0.0, 0.0])[:, None]
    return 0.75 * A * (e / r + x * x[0] / r**3) + 0.25 * A**3 * (e / r**3 - 3 * x * x[0] / r**5)


def solve_exact_box(bm, exact):
    """Surface body carrying ``exact``, outer faces carrying ``exact``: F, N of the reaction."""
    m = bm.mesh
    outer = np.setdiff1d(m.boundary_facets(), m.boundaries["interface"])
    prob = assemble_stokes(m, body_cells=np.zeros(0, np.int64), penalty=1.0, no_slip_facets=outer,
                           body_facets=m.boundaries["interface"])
    uB = exact(prob.ubasis.doflocs)
    x = make_solver(prob, "direct").solve(prob.rhs(body_velocity=uB, wall_velocity=exact))
    u, p = prob.expand(x, wall_velocity=exact, body_velocity=uB)
    return reaction_force_and_torque(prob, u, p)


@pytest.mark.parametrize("curved", [False, True])
@pytest.mark.parametrize("motion", ["rotation", "translation"])
def test_sphere_reactions_against_exact(sphere, curved, motion):
    # rotation: the torque 8π a³ (rotlet); translation: the drag 6π a (Stokes; the pressure part of
    # the reaction).  Measured on this mesh: torque −0.30 % straight, +0.93 % curved; drag −0.28 %,
    # +0.64 %.  The curved torque converges at order ≈ 2 from above (+4.3, +1.9, +0.9, +0.5 % at
    # h 0.2, 0.14, 0.1, 0.07); the straight one partly cancels that against its polyhedral deficit.
    # 2 % bounds the P2 error at this h; the Laplacian-form reaction (no (∇u)ᵀ term) gives 2/3 of the
    # exact torque (theory).  The other component (net force of a rotation, axial torque of a
    # translation) measures the mesh's asymmetry, an error of the same kind (≤ 0.14 % measured), so
    # the same 2 % bounds it.
    bm = fluid_only(sphere)
    if curved:
        bm = curve_interface(bm, spheroid_projection(A, A))
    if motion == "rotation":
        F, N = solve_exact_box(bm, rotlet)
        value, exact, other = N[0], 8 * math.pi * A**3, np.abs(F).max()
    else:
        F, N = solve_exact_box(bm, stokes_sphere)
        value, exact, other = F[0], 6 * math.pi * A, abs(N[0])
    assert value == pytest.approx(exact, rel=0.02)
    assert other < 0.02 * value


def test_curved_surface_encloses_the_exact_volume(sphere):
    # the straight surface is an inscribed polyhedron (second-order volume deficit); the quadratic
    # one is third-order close: measured 1.4e-2 against 2.6e-5 relative body volume at h 0.1.
    straight = fluid_only(sphere)
    curved = curve_interface(straight, spheroid_projection(A, A))
    box, body = 27.0, 4 / 3 * math.pi * A**3

    def body_volume(bm):
        from skfem import Basis, ElementTetP2

        vol = Functional(lambda w: 1.0 + 0 * w.x[0]).assemble(Basis(bm.mesh, ElementTetP2(), intorder=4))
        return box - vol

    e_straight = abs(body_volume(straight) / body - 1)
    e_curved = abs(body_volume(curved) / body - 1)
    assert e_curved < e_straight / 10, (e_straight, e_curved)


def test_helix_projection_lands_on_the_tube():
    alpha, R, rf, phase = math.cos(0.27 * math.pi), math.sin(0.27 * math.pi), 0.2, -0.7
    rng = np.random.default_rng(3)
    s = rng.uniform(-1, 8, 200)
    # points off the tube by up to ±30 % of r_f in random directions
    c = np.vstack([alpha * s, R * np.cos(s + phase), R * np.sin(s + phase)])
    d = rng.normal(size=(3, 200))
    x = c + rf * (1 + rng.uniform(-0.3, 0.3, 200)) * d / np.linalg.norm(d, axis=0)
    y = helix_projection(alpha, R, rf, phase)(x)
    # distance of y to the centreline by dense sampling (resolution 1e-4 in s gives ~1e-9 in distance)
    ss = np.linspace(-2, 9, 110001)
    cc = np.vstack([alpha * ss, R * np.cos(ss + phase), R * np.sin(ss + phase)])
    dist = np.array([np.min(np.linalg.norm(cc - y[:, [k]], axis=0)) for k in range(0, 200, 10)])
    assert np.allclose(dist, rf, atol=1e-6)
    assert np.allclose(helix_projection(alpha, R, rf, phase)(y), y, atol=1e-12)  # a fixed point on the tube


def test_surface_and_curved_scene_rules():
    s = load_scene("spheroid-rotation")
    assert s.with_updates(flow={"body": "penalty"}, mesh={"curved": False}).hash() == s.hash()  # old keys kept
    assert s.with_updates(flow={"body": "surface"}).hash() != s.hash()
    hook = {"model": "hookean", "De": 1.0, "Gd": 0.1, "gamma": 0.05, "dumbbells": 100}
    for upd in ({"flow": {"body": "surface"}}, {"mesh": {"curved": True}}):
        with pytest.raises(SceneError, match="Newtonian"):
            load_scene("helix-newtonian").with_updates(polymer=hook, time={"dt": 0.01, "t_end": 0.1}, **upd)
    with pytest.raises(SceneError, match="flow.body"):
        s.with_updates(flow={"body": "cells"})
