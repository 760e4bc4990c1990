"""Run a scene and write what it produced: the top of the package, above the driver, io and viz.

:func:`run` composes :class:`fem_flag.driver.Driver` with the file-writing operations
(checkpoints, breakdown report, the fields time series of ``[output] fields_every``) and, at the
end, the writers: ``results.json`` (first, so a failing picture loses nothing), ``fields.vtu``,
``structure.h5`` and the PNGs (:mod:`fem_flag.figures`) the case's view and the fields present
call for.  :func:`simulate_coupled` is the library entry for a prepared
dumbbell set-up (studies, tests, benchmarks) with the same checkpoint writer.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from .driver import Driver, RunResult
from .fem.resources import check_memory, forced_memory
from .figures import pictures
from .io.checkpoint import read_checkpoint, restore_generator
from .io.results import vertex_fields, write_json, write_structure, write_vtu
from .io.timeseries import FieldSeriesWriter
from .io.writers import BreakdownWriter, CheckpointWriter
from .models import CoupledResult, simulate
from .models.dumbbells import OnStep
from .operations import Operation, SignalStop
from .scene import LATER_KEYS, Scene, load_scene

logger = logging.getLogger(__name__)

__all__ = ["run", "simulate_coupled", "write_outputs", "OutputError", "prepare_output", "read_resume"]


class OutputError(ValueError):
    """The output directory cannot be used as asked (one line for the user; CLI exit status 2)."""


#: Files whose presence marks an output directory as holding an earlier run.
RUN_FILES = ("results.json", "checkpoint.h5", "results.partial.json", "breakdown.json", "fields_series.pvd")


def prepare_output(out: Path, resume: bool, force: bool) -> None:
    """Refuse to overwrite an earlier run unless asked; check the directory can be written.

    When overwriting, the earlier run's results, checkpoint and reports are removed first, so that
    nothing of it can be mistaken for the new run's.

    Raises
    ------
    OutputError
        One line: the directory holds results (say how to resume or force), or it cannot be
        written (permissions, a full disk, a file in the way).
    """
    out = Path(out)
    held = [f for f in RUN_FILES if (out / f).exists()]
    if resume and not (out / "checkpoint.h5").exists():
        raise OutputError(f"--resume: {out} holds no checkpoint.h5 to continue from")
    if held and not (resume or force):
        raise OutputError(f"{out} holds an earlier run ({', '.join(held)}): --resume continues it, "
                          f"--force overwrites it")
    if held and not resume:  # overwriting: no stale checkpoint or report of the earlier run may remain
        for f in held:
            (out / f).unlink()
        shutil.rmtree(out / "fields_series", ignore_errors=True)  # the frames of fields_series.pvd
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test-"):
            pass
    except OSError as err:
        raise OutputError(f"cannot write to the output directory {out}: {err.strerror or err}") from None


def _differences(a, b, where: str = "") -> list[str]:
    """Dotted keys at which two scene dicts differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b)) for d in _differences(a.get(k), b.get(k), f"{where}.{k}".lstrip("."))]
    return [] if a == b else [where]


def read_resume(out: Path, scene: Scene) -> dict:
    """The checkpoint of ``out`` for a resumed run of ``scene``; refuses a different scene.

    Raises
    ------
    OutputError
        The checkpoint is unreadable or corrupt, or was written by a scene that differs from
        ``scene`` in anything but ``time.t_end`` and the ``[output]`` keys.
    """
    path = Path(out) / "checkpoint.h5"
    try:
        ck = read_checkpoint(path)
    except (OSError, ValueError) as err:
        raise OutputError(f"--resume: {err}") from None
    stored = ck["meta"].get("scene")
    if stored is None:
        raise OutputError(f"--resume: {path} records no scene: it was not written by fem-flag run")
    for (section, key), default in LATER_KEYS.items():  # written before the key existed: its value then
        if isinstance(stored.get(section), dict):
            stored[section].setdefault(key, default)
    diff = [d for d in _differences(stored, scene.to_dict())
            if not (d == "time.t_end" or d.startswith("output.") or d == "output")]
    if diff:
        raise OutputError(f"--resume: {path} was written by a different scene ({', '.join(diff[:3])} differ); "
                          "only time.t_end and [output] keys may change")
    if ck.get("rng_state") is not None:
        ck["rng"] = restore_generator(ck["rng_state"])
    ck["path"] = path
    return ck


def run(scene: Scene | str | Path, out: Path | str | None = None, cache_dir: Path | None = None,
        resume: bool = False, overwrite: bool = True, force_memory: bool = False,
        announce=None) -> RunResult:
    """Run a scene and, when ``out`` is given, write results.json, VTU and PNG there.

    Parameters
    ----------
    scene : Scene, path or embedded scene name
    out : directory for outputs (created); ``None`` writes nothing.
    cache_dir : mesh cache directory (default: the repository's ``meshes/``).
    resume : continue the run whose checkpoint is ``out/checkpoint.h5`` (same scene but for
        ``time.t_end`` and ``[output]``); the result equals an uninterrupted run's.
    overwrite : overwrite an earlier run in ``out`` (the default from Python; the command line
        refuses unless ``--force`` is given).
    force_memory : run even when the memory estimate exceeds the available memory (the plan's,
        before meshing, and the solver's, before factorising; otherwise
        :class:`~fem_flag.errors.ResourceError`).
    announce : ``announce(text)`` receives the plan (:func:`fem_flag.plan.format_plan`) before any
        work (the command line prints it); the plan is also logged and kept in results.json.

    Unsteady runs stop cleanly on SIGINT/SIGTERM after the step in progress: with ``out`` a final
    checkpoint and ``results.partial.json`` are written, and :class:`~fem_flag.errors.Interrupted`
    is raised.
    """
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    t_start = time.perf_counter()
    ops: list[Operation] = [SignalStop()]
    restart = None
    if out is not None:
        out = Path(out)
        prepare_output(out, resume, overwrite)
        if resume:
            restart = read_resume(out, scene)
        ops.append(BreakdownWriter(out / "breakdown.json"))
        if scene.output.fields_every:  # before the checkpoint writer: a checkpointed step has its frame
            ops.append(FieldSeriesWriter(out, scene.output.fields_every))
        ops.append(CheckpointWriter(out / "checkpoint.h5", scene.polymer.checkpoint_every,
                                    existing=out / "checkpoint.h5" if resume else None, scene=scene,
                                    partial=out / "results.partial.json",
                                    at_end=bool(scene.polymer.checkpoint_every)))
    elif resume:
        raise OutputError("--resume needs --out DIR (the directory of the run to continue)")
    with forced_memory(force_memory):
        driver = Driver(scene, cache_dir=cache_dir)
        estimate = _plan_and_check(driver.scene, announce)
        result = driver.run(operations=ops, **({"restart": restart} if restart else {}))
    result.plan = estimate
    files = {}
    if out is not None:
        t0 = time.perf_counter()
        files = write_outputs(result, out)
        if (out / "fields_series.pvd").exists():
            files["time_series"] = out / "fields_series.pvd"
        result.timings["output"] = time.perf_counter() - t0
    result.timings["total"] = time.perf_counter() - t_start
    result.built = built(result, files)
    if result.plan is not None:
        result.plan["measured"] = {"cells": result.mesh_info.get("cells"),
                                   "unknowns": (result.mesh_info.get("velocity_dofs") or 0)
                                   + (result.mesh_info.get("pressure_dofs") or 0),
                                   "total_s": result.timings["total"]}
    if out is not None:
        write_json(result.to_dict(), out / "results.json")
        partial = out / "results.partial.json"
        if partial.exists():
            partial.unlink()
    return result


#: What each timed phase of a run built (``results.json["built"]``).
PHASES = {"mesh": "mesh (generated or read from the cache)", "assemble": "Stokes operator",
          "factor": "factorisation", "solve": "Newtonian solve(s)", "newtonian_solve": "Newtonian reference solve",
          "newtonian": "Newtonian reference", "locator": "point locator", "oldroyd_setup": "Oldroyd-B operators",
          "time_loop": "time loop"}


def built(result: RunResult, files: dict) -> dict:
    """What the run built, read from what it timed and wrote (not from what the scene asked)."""
    phases = [PHASES.get(k, k) for k in result.timings if k not in ("total", "output")]
    out = {"phases": phases, "files": sorted(str(Path(f).name) for f in files.values())}
    pol = result.polymer or {}
    params = pol.get("params") or {}
    if params:
        out["dumbbells"] = params.get("dumbbells")
        out["twin_ensemble"] = bool(params.get("control_variate"))
        out["self_exclusion"] = bool(params.get("self_exclusion"))
    out["structure_maps"] = result.structure is not None
    return out


def _plan_and_check(scene: Scene, announce) -> dict | None:
    """Estimate the run (:mod:`fem_flag.plan`), tell the user, refuse a factorisation that cannot fit."""
    from .plan import format_plan, plan

    try:
        p = plan(scene)
    except Exception as err:  # an estimate must never stop a run it cannot estimate
        logger.warning("no plan: %s", err)
        return None
    text = format_plan(p)
    if announce is not None:
        announce(text)
    else:
        for line in text.splitlines():
            logger.info(line)
    if scene.flow.solver in ("auto", "direct") and scene.geometry.kind != "sheet":
        check_memory(p.factor_memory_bytes, p.unknowns, what="direct factorisation (estimated before meshing)")
    return p.to_dict()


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
    body = (m.subdomains or {}).get("body", np.zeros(0, np.int64))  # none on a fluid-only mesh
    nv = getattr(m, "nvertices", m.p.shape[1])  # a curved (MeshTet2) mesh: its vertices, drawn straight
    point_data = vertex_fields(nv, result.fields)
    if result.scene.output.vtu:
        files["vtu"] = write_vtu(m.p[:, :nv].T, m.t.T, point_data, out / "fields.vtu", body_cells=body)
    if result.structure is not None:
        files["structure"] = write_structure(result.structure, out / "structure.h5")
    if result.scene.output.png:
        try:
            files.update(pictures(result, point_data, out))
        except Exception as err:  # a plot must never cost the numbers
            logger.warning("PNG not written: %s", err)
    return files
