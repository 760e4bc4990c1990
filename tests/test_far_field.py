"""The rotlet far field on the helix's lateral boundary (fem_flag.fem.farfield): U without the box's
1/L² co-rotation bias, and the rotlet pseudo-traction it imposes."""

import math

import numpy as np
import pytest

from fem_flag import load_scene, run
from fem_flag.fem.farfield import rotlet_pseudo_traction
from fem_flag.scene import SceneError


def _U(L: float, lateral: str, cache) -> float:
    scene = load_scene("helix-newtonian").with_updates(mesh={"h_body": 0.1, "h_far": 1.5},
                                                        geometry={"lateral_size": L},
                                                        flow={"lateral_boundary": lateral})
    return run(scene, cache_dir=cache).observables["U"]


def test_rotlet_traction_is_the_rotlet_gradient():
    # finite differences of u_R = (0, -z, y)/(4π ρ²) at a few points: central differences, error ~1e-8
    rng = np.random.default_rng(0)
    x = rng.uniform(1, 3, (3, 5))
    n = rng.normal(size=(3, 5))
    n /= np.linalg.norm(n, axis=0)

    def u(p):
        r2 = p[1] ** 2 + p[2] ** 2
        return np.array([-p[2], p[1]]) / (4 * math.pi * r2)

    h = 1e-5
    grad = np.zeros((2, 3, 5))
    for j in range(3):
        e = np.zeros((3, 1))
        e[j] = h
        grad[:, j] = (u(x + e) - u(x - e)) / (2 * h)
    t = np.einsum("ijk,jk->ik", grad, n)
    ty, tz = rotlet_pseudo_traction(x, n)
    assert np.allclose(ty, t[0], atol=1e-8) and np.allclose(tz, t[1], atol=1e-8)


def test_rotlet_far_field_removes_the_box_bias(tmp_path):
    # Measured at h_body 0.1 (one mesh each): zero-gradient U(7)/U(14) − 1 = −1.39 % (the co-rotation
    # law 0.76/L² gives −1.16 %, the helical modes' tail at L = 7 about −0.17 % more); rotlet −0.25 %.
    # Bounds: zero-gradient below −0.9 %, rotlet within ±0.65 %: each 3 × the 0.13 % mesh noise of a
    # difference of two meshes (sd 0.09 % per mesh at h_body 0.1, five shifts) from the measurement.
    zg = _U(7.0, "zero-gradient", tmp_path) / _U(14.0, "zero-gradient", tmp_path) - 1
    rot = _U(7.0, "rotlet", tmp_path) / _U(14.0, "rotlet", tmp_path) - 1
    assert zg < -0.009, zg
    assert abs(rot) < 0.0065, rot


def test_rotlet_only_for_the_newtonian_helix():
    with pytest.raises(SceneError, match="rotlet"):
        load_scene("spheroid-rotation").with_updates(flow={"lateral_boundary": "rotlet"})
    with pytest.raises(SceneError, match="rotlet|zero-gradient"):
        load_scene("helix-newtonian").with_updates(flow={"lateral_boundary": "rotlet"},
                                                   polymer={"model": "oldroyd-b", "De": 1.0, "gamma": 0.1},
                                                   time={"dt": 0.01, "t_end": 0.1})
