"""Refinement / penalty study machinery: order and Richardson on known sequences, outputs."""

import csv
import json

import numpy as np
import pytest

from fem_flag.scene import load_scene
from fem_flag.studies.convergence import observed_order, richardson, richardson_graded
from fem_flag.studies.refine import refinement_study, write_refinement


def test_graded_richardson_recovers_a_known_ladder():
    # v = 2 + 0.3 h^2.5 on the uneven ladder of the peer benchmark: limit and order exactly (bisection
    # to 1e-12 of p); a ladder whose changes alternate in sign has no estimate
    hs = [0.1, 0.07, 0.05, 0.035]
    r = richardson_graded(hs, [2 + 0.3 * h**2.5 for h in hs])
    assert r["order"] == pytest.approx(2.5, abs=1e-9) and r["value"] == pytest.approx(2.0, abs=1e-12)
    assert richardson_graded(hs, [1.0, 1.1, 1.05, 1.06]) is None


def test_observed_order_and_richardson_recover_a_known_sequence():
    # v(h) = 2 + 3 h² at h = 1, 1/2, 1/4: order exactly 2, Richardson exactly 2
    # (exact arithmetic up to round-off: 1e-12).
    h = np.array([1.0, 0.5, 0.25])
    v = 2 + 3 * h**2
    assert observed_order(v, 2.0)[-1] == pytest.approx(2.0, abs=1e-12)
    assert richardson(v, 2.0)[-1] == pytest.approx(2.0, abs=1e-12)
    # a fixed order is honoured; non-monotone sequences give no order
    assert richardson(v[:2], 2.0, order=2.0)[-1] == pytest.approx(2.0, abs=1e-12)
    assert np.isnan(observed_order(np.array([1.0, 2.0, 1.5]), 2.0)[-1])


def test_refinement_study_writes_table(tmp_path):
    scene = load_scene("spheroid-rotation").with_updates(mesh={"h_body": 0.3, "h_far": 2.0})
    table = refinement_study(scene, levels=2, cache_dir=tmp_path / "m", out=tmp_path / "out")
    files = write_refinement(table, tmp_path / "out")
    rows = list(csv.DictReader(open(files["csv"])))
    assert [float(r["h_body"]) for r in rows] == [0.3, 0.15]
    assert int(rows[1]["cells"]) > int(rows[0]["cells"])
    data = json.loads(files["json"].read_text())
    change = data["analysis"]["torque"]["change"][1]
    assert 0 < change < 0.1  # a refinement of a resolved spheroid changes the torque by a few %
    assert files["png"].stat().st_size > 0


def test_undefined_richardson_is_null_with_a_reason(tmp_path):
    # U of the helix under body-only refinement (changes growing): the observed order is ≤ 0, so
    # no Richardson estimate; the JSON must be strict (null, not NaN) and say why.
    from fem_flag.studies.refine import _tabulate

    scene = load_scene("helix-newtonian")
    rows = [{"level": i, "h_body": 0.1 / 2**i, "h_far": 1.5, "cells": 1, "velocity_dofs": 1, "pressure_dofs": 1,
             "wall_seconds": 0.0, "U": u, "torque": n}
            for i, (u, n) in enumerate([(0.18278, 11.66), (0.18255, 11.79), (0.18207, 11.82)])]
    table = _tabulate(scene, rows)
    data = json.loads(write_refinement(table, tmp_path)["json"].read_text())  # strict: no NaN token
    assert data["summary"]["U"]["richardson"] is None
    assert "do not shrink" in data["summary"]["U"]["note"]
    assert data["summary"]["torque"]["note"] is None and data["summary"]["torque"]["richardson"] > 11.82
    alternating = _tabulate(scene, [dict(r, U=u) for r, u in zip(rows, (1.0, 2.0, 1.5))])
    assert "alternate" in alternating["summary"]["U"]["note"]


def test_uniform_refinement_scales_growth_too(monkeypatch, tmp_path):
    # "all" must shrink the size field everywhere: h_body, h_far and growth divided by the ratio
    # (with growth fixed the near field is never refined and U converges to a growth-dependent value).
    import fem_flag.studies.refine as refine

    seen = []

    class Fake:
        def __init__(self, scene):
            m = scene.mesh
            seen.append((m.h_body, m.h_far, m.growth))
            self.observables = {"U": 0.18 + m.h_body**2 + m.growth**2}
            self.mesh_info = {"cells": 1, "velocity_dofs": 1, "pressure_dofs": 1}

    monkeypatch.setattr(refine, "run", lambda scene, cache_dir=None: Fake(scene))
    scene = load_scene("helix-newtonian").with_updates(mesh={"h_body": 0.1, "h_far": 1.5, "growth": 0.5})
    r = 2**0.5
    table = refinement_study(scene, levels=3, refine="all", ratio=r)
    assert seen == [pytest.approx((0.1 / r**i, 1.5 / r**i, 0.5 / r**i), rel=1e-12) for i in range(3)]
    assert [row["growth"] for row in table["rows"]] == pytest.approx([0.5 / r**i for i in range(3)], rel=1e-12)
    # the order is computed with the ratio used: U − 0.18 ∝ h² exactly here
    assert table["summary"]["U"]["order"] == pytest.approx(2.0, abs=1e-9)
    seen.clear()
    refinement_study(scene, levels=2, refine="body")
    assert [s[1:] for s in seen] == [(1.5, 0.5), (1.5, 0.5)]
    with pytest.raises(ValueError, match="ratio"):
        refinement_study(scene, levels=2, ratio=1.0)
