"""What a run writes for a researcher: pictures, the ParaView time series, results read back.

Pictures (image regression): the pictures of a run still show what they showed.

A seeded dumbbell run on the coarse helix (a regression case, on the stored mesh of
``tests/regression/meshes``: the same numbers in every fresh process) writes its PNGs; the
cross-section, a stress contour, a structure map and the series plot are compared with the
baselines in ``tests/images/`` by :func:`matplotlib.testing.compare.compare_images` (RMS of the
pixel difference, 0-255 scale).  ``pytest --regenerate-images tests/test_outputs.py`` rewrites
the baselines from the run (look at them before committing).

Tolerance ``TOL`` = 1.0: the same code and libraries draw identical pixels (RMS 0 measured, two
fresh runs), so the tolerance is only a margin for anti-aliasing and font-rendering differences
of other builds of freetype/Agg (not measured: one machine, one set of library versions),
while a change of content is far above it — measured: the cross-section without its
streamlines differs from its baseline by RMS 28.7
(:func:`test_a_changed_picture_fails_the_comparison` keeps that honest).

Time series: the same dumbbell run and the embedded Oldroyd-B sheet write ``fields_series.pvd``
with a VTU per frame, read back with meshio and checked against what the run itself reports;
the writer's resume rule (frames after the checkpoint step dropped) is tested on a stand-in
stepper (the command-line resume of whole runs: tests/test_recovery.py).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from matplotlib.testing.compare import compare_images
from regression.cases import scene_for, unpack_meshes

IMAGES = Path(__file__).parent / "images"
TOL = 1.0  # RMS, 0-255 (module doc)

#: Baseline name -> the file the run writes.
COMPARED = {"helix-hookean-cross_section.png": "cross_section.png",
            "helix-hookean-tau_p_trace.png": "tau_p_trace.png",
            "helix-hookean-structure_trace.png": "structure_trace.png",
            "helix-hookean-series.png": "series.png"}


@pytest.fixture(scope="module")
def hookean(tmp_path_factory):
    from fem_flag.runner import run

    d = tmp_path_factory.mktemp("pictures")
    meshes = unpack_meshes(d / "meshes")
    scene = scene_for("helix-hookean").with_updates(output={"png": True, "fields_every": 2})
    result = run(scene, out=d / "out", cache_dir=meshes)
    return d / "out", result


def _compare(request, produced: Path, baseline_name: str, tol: float = TOL):
    baseline = IMAGES / baseline_name
    if request.config.getoption("--regenerate-images"):
        IMAGES.mkdir(exist_ok=True)
        shutil.copy(produced, baseline)
        return None
    assert baseline.exists(), f"no baseline {baseline}: run pytest --regenerate-images {__file__}"
    return compare_images(str(baseline), str(produced), tol, in_decorator=True)


@pytest.mark.parametrize("baseline", sorted(COMPARED))
def test_picture_matches_its_baseline(hookean, request, baseline):
    out, _ = hookean
    diff = _compare(request, out / COMPARED[baseline], baseline)
    assert diff is None, f"{baseline}: RMS {diff['rms']:.2f} > {TOL} (difference image {diff['diff']})"


def test_a_changed_picture_fails_the_comparison(hookean, tmp_path):
    # the same section drawn without its streamlines must not pass as the baseline
    from fem_flag.fem.points import PointEvaluator
    from fem_flag.figures import _section
    from fem_flag.io.results import vertex_fields
    from fem_flag.viz.section import section_png

    _, res = hookean
    m = res.body_mesh.mesh
    s, how = _section(res, vertex_fields(m.p.shape[1], res.fields), PointEvaluator(m, period=res.body_mesh.period))
    speed = np.where(~s["body"], np.linalg.norm(s["u"], axis=-1), np.nan)
    png = section_png(s["a"], s["b"], speed, tmp_path / "no_streamlines.png", label="speed |u|  (ω/k)",
                      title=f"{res.scene.name}: speed{how['where']}, streamlines of the in-plane flow ({how['frame']})",
                      axis_labels=how["axes"], body=s["body"], contours=24, lines=False)
    diff = compare_images(str(IMAGES / "helix-hookean-cross_section.png"), str(png), TOL, in_decorator=True)
    assert diff is not None and diff["rms"] > 10 * TOL, diff


def test_every_picture_kind_is_written(hookean):
    out, _ = hookean
    for name in ("cross_section", "tau_p_trace", "tau_p_n1", "polymer_density", "tau_p_surface",
                 "structure_trace", "structure_n1", "structure_density", "series"):
        assert (out / f"{name}.png").stat().st_size > 10_000, name
    # the 3-D view (pyvista, off-screen) is not blank: the coloured helix covers part of it
    from PIL import Image

    im = np.asarray(Image.open(out / "tau_p_surface.png").convert("RGB"), dtype=float)
    coloured = (im.max(axis=2) - im.min(axis=2)) > 60  # saturated pixels: the colour map, not grey/white
    assert 0.01 < coloured.mean() < 0.5, coloured.mean()


def test_sampling_uses_the_p2_shape_functions():
    # a quadratic field interpolated in P2 is reproduced exactly at any point: the sampled picture
    # carries the P2 solution, not a linear shading of the mesh (which would err by O(h^2) here)
    import skfem

    from fem_flag.fem.sampling import sample_plane

    mesh = skfem.MeshTet.init_tensor(*(np.linspace(-1, 1, 5),) * 3)
    basis = skfem.Basis(mesh, skfem.ElementTetP2())
    x = basis.doflocs
    u = np.stack([x[1] ** 2, x[2] ** 2, x[1] * x[2]])
    s = sample_plane(mesh, origin=(0.3, 0.0, 0.0), extent=((-0.9, 0.9), (-0.9, 0.9)), n=41, p2={"u": u},
                     p1={"y": mesh.p[1]})
    Y, Z = np.meshgrid(s["a"], s["b"])
    exact = np.stack([Y ** 2, Z ** 2, Y * Z], axis=-1)
    assert np.allclose(s["u"], exact, atol=1e-12)  # round-off of the barycentric evaluation
    assert np.allclose(s["y"], Y, atol=1e-12)  # a linear field in P1: exact as well
    assert s["inside"].all() and not s["body"].any()


# ------------------------------------------------------------------------------ time series
def _lumped_volume(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """∫φ_a dV of the P1 hat functions (a quarter of each tetrahedron's volume per vertex)."""
    p = points[tets]
    vol = np.abs(np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]))) / 6
    return np.bincount(tets.ravel(), weights=np.repeat(vol / 4, 4), minlength=len(points))


def test_dumbbell_run_writes_a_time_series_meshio_reads(hookean):
    import json

    import meshio

    from fem_flag.io.timeseries import read_pvd

    out, res = hookean
    frames = read_pvd(out / "fields_series.pvd")
    dt = res.scene.time.dt
    assert [f["step"] for f in frames] == [2, 4, 6, 8, 10]  # every fields_every = 2 of the 10 steps
    assert np.allclose([f["t"] for f in frames], [dt * f["step"] for f in frames], rtol=0, atol=1e-12)
    volume = json.loads((out / "results.json").read_text())["polymer"]["weight"]["volume"]
    for f in frames:
        m = meshio.read(f["file"])
        n = len(m.points)
        assert m.point_data["velocity"].shape == (n, 3) and np.isfinite(m.point_data["velocity"]).all()
        assert m.point_data["tau_p"].shape == (n, 6)
        # the snapshot's density is a lumped-mass projection, exact for the integral: ∫ n/n_sim dV = V
        # (every dumbbell lies in the mesh), to round-off of the sums over 500 dumbbells and 2148 vertices
        rho = np.nan_to_num(m.point_data["polymer_density"])
        total = rho @ _lumped_volume(m.points, m.cells_dict["tetra"])
        assert abs(total / volume - 1) < 1e-9, (f["step"], total, volume)
    # frames differ: the ensemble moves (a series of one picture repeated would pass the rest)
    first, last = (meshio.read(frames[i]["file"]).point_data["tau_p_trace"] for i in (0, -1))
    assert not np.allclose(np.nan_to_num(first), np.nan_to_num(last))


@pytest.fixture(scope="module")
def sheet(tmp_path_factory):
    from fem_flag.runner import run
    from fem_flag.scene import load_scene

    d = tmp_path_factory.mktemp("sheet")
    scene = load_scene("sheet-oldroyd").with_updates(time={"dt": 0.05, "t_end": 0.25},
                                                     output={"fields_every": 1, "png": False})
    return d, run(scene, out=d, cache_dir=d / "meshes")


def test_oldroyd_run_writes_a_time_series_meshio_reads(sheet):
    import meshio

    from fem_flag.io.timeseries import read_pvd

    out, res = sheet
    frames = read_pvd(out / "fields_series.pvd")
    assert np.allclose([f["t"] for f in frames], res.series["t"], rtol=0, atol=1e-12)
    De = res.scene.polymer.De
    for f, lam_min in zip(frames, res.series["min_eigenvalue"]):
        pd = meshio.read(f["file"]).point_data
        # the conformation field is c = I + De tau_p of the same frame (xx, yy, xy in 2-D) …
        c, tau = pd["conformation"], pd["tau_p"]
        assert np.allclose(c - De * tau, [1.0, 1.0, 0.0], rtol=0, atol=1e-12)
        # … and its smallest eigenvalue over the vertices is the run's own monitor of that step
        # (the stress lives on the vertices: P1), to round-off of the 2x2 eigenvalues
        C = np.stack([np.stack([c[:, 0], c[:, 2]], -1), np.stack([c[:, 2], c[:, 1]], -1)], -2)
        assert abs(np.linalg.eigvalsh(C)[:, 0].min() - lam_min) < 1e-12
    # the last frame is the final state: the fields of fields.vtu, bit for bit
    last, final = meshio.read(frames[-1]["file"]).point_data, meshio.read(out / "fields.vtu").point_data
    for k in ("velocity", "pressure", "tau_p", "conformation"):
        assert np.array_equal(last[k], final[k]), k


def test_paraview_reader_sees_the_time_values(sheet):
    # pyvista's PVD reader is VTK's (what ParaView uses): it must list the frames' times
    import pyvista as pv

    out, res = sheet
    reader = pv.get_reader(str(out / "fields_series.pvd"))
    assert np.allclose(reader.time_values, res.series["t"], rtol=0, atol=1e-12)
    reader.set_active_time_value(reader.time_values[-1])
    assert "conformation" in reader.read()[0].point_data


class _Stand_in:
    """A stepper with fields: one tetrahedron whose 'pressure' is the step number."""

    def __init__(self, step: int, n: int):
        self.step, self.n_steps = step, n

    def done(self):
        return self.step >= self.n_steps

    def advance(self):
        self.step += 1
        return 0.1 * self.step, {"x": float(self.step)}

    def field_frame(self):
        pts = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
        u = np.zeros((3, 10))
        return {"t": 0.1 * self.step, "points": pts, "cells": np.array([[0, 1, 2, 3]]), "body_cells": None,
                "fields": {"u": u, "p": np.full(4, float(self.step))}}


def test_resumed_run_drops_the_frames_after_its_checkpoint(tmp_path):
    import meshio

    from fem_flag.errors import Interrupted
    from fem_flag.io.timeseries import FieldSeriesWriter, read_pvd
    from fem_flag.operations import March, Operation

    March(_Stand_in(0, 8), operations=[FieldSeriesWriter(tmp_path, 2)]).run()
    assert [f["step"] for f in read_pvd(tmp_path / "fields_series.pvd")] == [2, 4, 6, 8]
    # a resume from a checkpoint at step 5: frames 6 and 8 (of the killed run) go, 6 and 8 come back
    (tmp_path / "fields_series" / "step_0000008.vtu").write_bytes(b"stale")
    March(_Stand_in(5, 8), operations=[FieldSeriesWriter(tmp_path, 2)]).run()
    frames = read_pvd(tmp_path / "fields_series.pvd")
    assert [f["step"] for f in frames] == [2, 4, 6, 8]
    assert [meshio.read(f["file"]).point_data["pressure"][0] for f in frames] == [2, 4, 6, 8]
    assert sorted(p.name for p in (tmp_path / "fields_series").iterdir()) == [f["file"].name for f in frames]
    # a fresh run (step 0) over the directory starts an empty series
    March(_Stand_in(0, 3), operations=[FieldSeriesWriter(tmp_path, 2)]).run()
    assert [f["step"] for f in read_pvd(tmp_path / "fields_series.pvd")] == [2]

    # a signal at a due step: the frame of that step is written before the run stops
    class Stop(Operation):
        def act(self, march):
            if march.stepper.step == 4:
                raise Interrupted(4, 15)

    d = tmp_path / "signalled"
    with pytest.raises(Interrupted):
        March(_Stand_in(0, 8), operations=[Stop(), FieldSeriesWriter(d, 2)]).run()
    assert [f["step"] for f in read_pvd(d / "fields_series.pvd")] == [2, 4]


def test_fields_every_is_validated():
    from fem_flag.scene import SceneError, scene_from_dict

    base = {"geometry": {"kind": "helix"}, "polymer": {"model": "oldroyd-b", "De": 1.0},
            "time": {"dt": 0.1, "t_end": 1.0}}
    assert scene_from_dict(base).output.fields_every is None  # default: no time series
    for bad in (0, 1.5, True):
        with pytest.raises(SceneError, match="output.fields_every"):
            scene_from_dict({**base, "output": {"fields_every": bad}})
    with pytest.raises(SceneError, match="Newtonian"):
        scene_from_dict({"geometry": {"kind": "helix"}, "output": {"fields_every": 2}})


# ------------------------------------------------------------------------------ read back
def test_read_results_returns_numbers_series_fields_and_a_mesh(hookean):
    import fem_flag

    out, res = hookean
    r = fem_flag.read_results(out)
    assert r.observables == __import__("json").loads((out / "results.json").read_text())["observables"]
    assert np.array_equal(r.series["U_over_U0"], res.series["U_over_U0"])
    assert r.fields["velocity"].shape == (len(r.points), 3)
    assert r.mesh.n_points == len(r.points) and "tau_p_trace" in r.mesh.point_data
    assert r.structure is not None and r.structure["trace"].ndim == 2
    assert len(r.frames) == 5 and r.read_frame(-1)["step"] == 10
    text = str(r)
    assert "U_over_U0 = " in text and "5 frames" in text and "hookean" in text
    assert str(res).startswith("RunResult: scene") and "N_over_N0 = " in repr(res)
    with pytest.raises(FileNotFoundError, match="not a run directory"):
        fem_flag.read_results(out / "fields_series")
