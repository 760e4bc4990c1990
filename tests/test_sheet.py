"""The swimming sheet (paper Case B): mesh, Newtonian speed against Taylor's series, Oldroyd-B
against Lauga's small-amplitude law.

The sheet's material points move only transversely (DLM body velocity (−1, −b cos x) in the frame
of the wave), so the Newtonian reference is the transverse-kinematics series
U/c = ε²/2 − ε⁴/2 + 7ε⁶/12 (studies/sheet_series.py), not Taylor's inextensible ε²/2(1 − 19ε²/16).
"""

import math

import numpy as np
import pytest

from fem_flag.analytic.sheet import lauga_ratio, taylor_speed
from fem_flag.mesh.sheet import sheet_mesh


def test_mesh_is_conforming_periodic_and_the_body_is_the_sheet():
    b, d = 0.2, 0.02 * math.pi
    sm = sheet_mesh(amplitude=b, thickness=d, h_body=0.05)
    m = sm.mesh
    # the x = 0 and x = 2π columns carry the same y values (exact periodic merge)
    left = np.sort(m.p[1, np.isclose(m.p[0], 0.0)])
    right = np.sort(m.p[1, np.isclose(m.p[0], 2 * math.pi)])
    assert left.size == right.size and np.allclose(left, right, atol=1e-12)
    # the body's area is d·2π exactly (a vertical shear of the strip |η| < d/2 keeps areas)
    from skfem import Basis, ElementTriP0, Functional

    @Functional
    def one(w):
        return 1.0 + 0 * w.x[0]

    area = one.assemble(Basis(m, ElementTriP0(), elements=m.subdomains["body"]))
    assert area == pytest.approx(2 * math.pi * d, rel=1e-12)
    # the body's vertices lie on y = b sin x ± d/2 or between
    v = np.unique(m.t[:, m.subdomains["body"]])
    off = m.p[1, v] - b * np.sin(m.p[0, v])
    assert np.abs(off).max() == pytest.approx(d / 2, rel=1e-12)
    assert set(m.boundaries) >= {"walls", "top", "bottom"}


def _newtonian_speed(b, H, h_body=0.04):
    from fem_flag.scene import scene_from_dict
    from fem_flag.cases import sheet_solver

    scene = scene_from_dict({"geometry": {"kind": "sheet", "amplitude": b, "half_height": H},
                             "mesh": {"h_body": h_body, "h_far": 0.4, "growth": 0.3}})
    return sheet_solver(scene, sheet_mesh(amplitude=b, half_height=H, h_body=h_body, h_far=0.4, growth=0.3).mesh)


def test_newtonian_sheet_speed_against_the_transverse_series():
    # b k = 0.2, walls at H = 3π (their effect on U is ~1e-3 relative at H = 2π and ~e^{-2H} smaller
    # here), h_body = 0.04 (U changes by 1e-4 relative when halved).  Measured: U = 0.019231 against
    # the series 0.019237 (its ε⁸ remainder is ~1e-4 relative); tolerance 1e-3.  The inextensible
    # series (0.019091) is 0.8 % away: the test tells the kinematics apart.
    s = _newtonian_speed(0.2, 3 * math.pi)
    U = s.free_velocity
    assert U == pytest.approx(taylor_speed(0.2, order=6), rel=1e-3)
    assert abs(U / taylor_speed(0.2, order=6, kinematics="inextensible") - 1) > 5e-3
    # force-free: the body's penalty force vanishes, the walls carry none either
    assert abs(s.force("body")[0]) < 1e-9 * abs(s.force("walls")[1]) + 1e-9


def test_sheet_scene_runs_and_reports_the_references():
    from fem_flag import run
    from fem_flag.scene import scene_from_dict

    scene = scene_from_dict({"geometry": {"kind": "sheet", "amplitude": 0.1},
                             "mesh": {"h_body": 0.05, "h_far": 0.5, "growth": 0.3}})
    o = run(scene).observables
    # amplitude 0.1, walls at 2π: U_N/U_taylor measured 1.0003; the references are stored alongside
    assert o["U_N_over_taylor"] == pytest.approx(1.0, abs=2e-3)
    assert o["U_taylor"] == pytest.approx(taylor_speed(0.1, order=6))


@pytest.mark.slow
def test_oldroyd_sheet_against_lauga():
    # De = 1, γ = 1 (the reference study's γ), b k = 0.1, from rest to t = 8 (8 λ), window t 4–8.
    # Lauga's law is O(ε²): (1 + De²/(1+γ))/(1 + De²) = 0.75; measured U/U_N = 0.7512 (dt 0.05),
    # so the ε² corrections at ε = 0.1 are ~0.2 %; tolerance 1 % (ε² = 1 % relative).
    from fem_flag import run
    from fem_flag.scene import scene_from_dict

    scene = scene_from_dict({"geometry": {"kind": "sheet", "amplitude": 0.1},
                             "mesh": {"h_body": 0.04, "h_far": 0.4, "growth": 0.3},
                             "polymer": {"model": "oldroyd-b", "De": 1.0, "gamma": 1.0},
                             "time": {"dt": 0.05, "t_end": 8.0}})
    r = run(scene)
    o = r.observables
    assert o["U_over_U_N"] == pytest.approx(lauga_ratio(1.0, 1.0), rel=0.01)
    # the speed starts Newtonian (no stress at t = 0+) and relaxes to the viscoelastic value
    assert r.series["U_over_U_N"][0] == pytest.approx(1.0, abs=0.01)
    assert o["min_conformation_eigenvalue"] > 0
