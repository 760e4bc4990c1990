"""Convergence of the helix's swimming speed U (studies/u_convergence.py has the full table).

U's mesh error has an h_body part and a size-field-growth part of the same size; the growth part
was never refined by the old ladders (h_body, or h_body and h_far, at a fixed growth), so their
changes did not shrink.  Refined alone, the growth converges cleanly.
"""

import math

import pytest

from fem_flag import load_scene, run


def _U(growth: float, cache) -> float:
    scene = load_scene("helix-newtonian").with_updates(mesh={"h_body": 0.07, "h_far": 1.5, "growth": growth})
    return run(scene, cache_dir=cache).observables["U"]


@pytest.mark.slow
def test_U_converges_under_growth_refinement(tmp_path):
    # growth 0.5, 0.354, 0.25 at h_body 0.07 (ratio √2; ~2 min, 1.5 GB for the finest): measured
    # changes −0.249 %, −0.102 %, observed order 2.6, mesh noise (sd over shifts) ≤ 5e-5 relative
    # at growth ≤ 0.35.  Checks: both changes negative, the second smaller, order in (1.5, 4) —
    # wide because one mesh per level carries up to 5e-5 noise on changes of 2e-4.
    g = [0.5, 0.5 / math.sqrt(2), 0.25]
    U = [_U(x, tmp_path) for x in g]
    d1, d2 = U[1] - U[0], U[2] - U[1]
    assert d1 < 0 and d2 < 0, U
    order = math.log(d1 / d2) / math.log(math.sqrt(2))
    assert 1.5 < order < 4.0, (U, order)
    # and the growth error of the default growth 0.5 is below 0.6 % (Richardson: 0.43 %)
    extrapolated = U[2] + d2 / (math.sqrt(2) ** order - 1)
    assert 0 < U[0] / extrapolated - 1 < 0.006, (U, extrapolated)
