"""Run a scene and write what it produced: the top of the package, above the driver, io and viz.

:func:`run` composes :class:`fem_flag.driver.Driver` with the file-writing operations
(checkpoints, breakdown report) and, at the end, the writers: ``results.json`` (first, so a
failing picture loses nothing), ``fields.vtu``, ``structure.h5`` and the PNGs the case's view and
the fields present call for.  :func:`simulate_coupled` is the library entry for a prepared
dumbbell set-up (studies, tests, benchmarks) with the same checkpoint writer.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from .driver import Driver, RunResult
from .io.checkpoint import read_checkpoint, restore_generator
from .io.results import vertex_fields, write_json, write_structure, write_vtu
from .io.writers import BreakdownWriter, CheckpointWriter
from .models import CoupledResult, simulate
from .models.dumbbells import OnStep
from .operations import Operation
from .scene import Scene, load_scene

logger = logging.getLogger(__name__)

__all__ = ["run", "simulate_coupled", "write_outputs"]

#: Structure-map PNGs of a dumbbell helix run: binned key -> colour-bar label.
STRUCTURE_LABELS = {"trace": "tr(tau_p)", "n1": "tau_tt - tau_rr", "density": "n / n_p"}


def run(scene: Scene | str | Path, out: Path | str | None = None, cache_dir: Path | None = None) -> RunResult:
    """Run a scene and, when ``out`` is given, write results.json, VTU and PNG there.

    Parameters
    ----------
    scene : Scene, path or embedded scene name
    out : directory for outputs (created); ``None`` writes nothing.
    cache_dir : mesh cache directory (default: the repository's ``meshes/``).
    """
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    t_start = time.perf_counter()
    ops: list[Operation] = []
    if out is not None:
        out = Path(out)
        ops.append(BreakdownWriter(out / "breakdown.json"))
        if scene.polymer.checkpoint_every:
            out.mkdir(parents=True, exist_ok=True)
            ops.append(CheckpointWriter(out / "checkpoint.h5", scene.polymer.checkpoint_every))
    result = Driver(scene, cache_dir=cache_dir).run(operations=ops)
    if out is not None:
        t0 = time.perf_counter()
        write_outputs(result, out)
        result.timings["output"] = time.perf_counter() - t0
    result.timings["total"] = time.perf_counter() - t_start
    if out is not None:
        write_json(result.to_dict(), out / "results.json")
    return result


def simulate_coupled(setup, params, progress: bool = True, checkpoint=None, restart=None,
                     operations=(), on_step=None) -> CoupledResult:
    """The coupled dumbbell time loop on a prepared set-up (:func:`fem_flag.cases.coupled_setup`,
    :func:`fem_flag.cases.couette_setup`).

    Parameters
    ----------
    checkpoint : HDF5 path written every ``params.checkpoint_every`` steps and at the end.
    restart : HDF5 checkpoint to continue from (same params except t_end/checkpoint_every; runs on
        to ``params.t_end``); bit-identical to an uninterrupted run.
    on_step : ``on_step(state, t)`` after every step (read only), e.g. to accumulate statistics.

    Raises
    ------
    PolymerBlowUp with the step index and reason; the last good checkpoint is named in it.
    """
    ck = None
    if restart is not None:
        ck = read_checkpoint(restart)
        ck.update(rng=restore_generator(ck["rng_state"]), path=restart)
    ops = list(operations)
    if on_step is not None:
        ops.append(OnStep(on_step))
    if checkpoint is not None:
        existing = Path(checkpoint) if (restart is not None and Path(checkpoint).exists()) else None
        ops.append(CheckpointWriter(checkpoint, params.checkpoint_every, existing=existing))
    return simulate(setup, params, operations=ops, restart=ck, progress=progress)


def write_outputs(result: RunResult, out: Path) -> dict:
    """Write results.json, fields.vtu, structure.h5 and the PNGs into ``out``; a failing PNG is
    logged, not raised."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {"results": write_json(result.to_dict(), out / "results.json")}
    m = result.body_mesh.mesh
    body = m.subdomains["body"]
    point_data = vertex_fields(m.p.shape[1], result.fields)
    if result.scene.output.vtu:
        files["vtu"] = write_vtu(m.p.T, m.t.T, point_data, out / "fields.vtu", body_cells=body)
    if result.structure is not None:
        files["structure"] = write_structure(result.structure, out / "structure.h5")
    if result.scene.output.png:
        try:
            files.update(_pictures(result, point_data, out))
        except Exception as err:  # a plot must never cost the numbers
            logger.warning("PNG not written: %s", err)
    return files


def _pictures(result: RunResult, point_data: dict, out: Path) -> dict:
    """The PNGs of a result, framed by the case's view (``section`` of a 3-D field or a 2-D ``plane``)."""
    from .viz.export import binned_png, plane_contour_png, triangle_png

    m, view, name = result.body_mesh.mesh, result.view, result.scene.name
    body = m.subdomains["body"]
    continuum = (result.polymer or {}).get("model") == "oldroyd-b"
    tau_label = "tr(tau_p)/(eta_p omega) " + ("at t_end (Oldroyd-B)" if continuum
                                              else "time-averaged, projected on the mesh")
    files = {}
    if view["kind"] == "plane":
        def draw(scalar, path, label):
            return triangle_png(m.p.T, m.t.T, point_data, scalar, path, body_cells=body, label=label,
                                title=f"{name}: {label or scalar} ({view['frame']})", window=view["window"])
    else:
        origin = view["origin"]

        def draw(scalar, path, label):
            title = f"{name}: {label or 'speed'} on the section x = {origin[0]:.3g}"
            if label is None:
                title += f" ({view['frame']})"
            return plane_contour_png(m.p.T, m.t.T, point_data, scalar, path, origin=origin, normal=view["normal"],
                                     body_cells=body, title=title, window=view["window"])
    files["png"] = draw("velocity magnitude", out / "cross_section.png", None)
    if "tau_p_trace" in point_data:
        files["png_tau_p_trace"] = draw("tau_p_trace", out / "tau_p_trace.png", tau_label)
    st = result.structure
    if st is not None:
        for key, label in STRUCTURE_LABELS.items():
            files[f"png_{key}"] = binned_png(
                st["edges"], st[key], out / f"structure_{key}.png",
                title=(f"{name}: {label}, mean of {st['snapshots']} snapshots, "
                       f"t = {st['window'][0]:.3g}-{st['window'][1]:.3g} (helical symmetry)"),
                label=label)
    return files
