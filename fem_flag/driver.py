"""The driver: compose a scene's case with its model and run them.

Data path::

    scene (validated TOML) → case.build_mesh → case.operator / model set-up → model steps
      (one time loop, :class:`fem_flag.operations.March`, for every unsteady model)
      → observables and fields → RunResult → writers (:mod:`fem_flag.io`, :mod:`fem_flag.viz`)

The driver picks ``CASES[scene.geometry.kind]`` and ``MODELS[scene.polymer.model]``; neither
branches on the other.  It writes no files: operations given to :meth:`Driver.run` (checkpoint
writers, breakdown reports) and the writers of :func:`fem_flag.runner.run` do.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .auto import choose
from .cases import CASES
from .errors import NonFiniteResult
from .models import MODELS
from .numbers import finite
from .provenance import provenance
from .scene import Scene

logger = logging.getLogger(__name__)

__all__ = ["Driver", "RunResult", "summary"]

#: Observables a summary shows first (when present), with their ``_se``.
HEADLINE = ("U", "torque", "drag", "U_over_U0", "N_over_N0", "D_over_D0", "U_over_U_N", "U_N")


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def summary(kind: str, scene: dict, observables: dict, mesh: dict | None = None, series: dict | None = None,
            timings: dict | None = None, files: list[str] | None = None) -> str:
    """A few lines on a run for the eye (``print(result)``): the scene, the mesh, the headline
    observables with their standard errors, the time series' extent and the wall time."""
    g, pm = scene.get("geometry", {}), (scene.get("polymer") or {}).get("model", "none")
    lines = [f"{kind}: scene {scene.get('name', '?')!r} ({g.get('kind', '?')}, polymer {pm})"]
    if mesh:
        lines.append("  mesh: " + ", ".join(f"{k} {mesh[k]}" for k in ("cells", "velocity_dofs") if k in mesh))
    shown = [k for k in HEADLINE if _number(observables.get(k))]
    if not shown:
        shown = [k for k, v in observables.items() if _number(v) and not k.endswith("_se")][:6]
    for k in shown:
        se = observables.get(f"{k}_se")
        lines.append(f"  {k} = {observables[k]:.6g}" + (f" ± {se:.2g}" if _number(se) and se else ""))
    if series and len(series.get("t", [])):
        t = series["t"]
        lines.append(f"  series: {len(t)} steps, t = {float(t[0]):.4g} .. {float(t[-1]):.4g}"
                     + (f"; averaged over t = {observables['averaging_window'][0]:.4g} .. {observables['averaging_window'][1]:.4g}"
                        if observables.get("averaging_window") else ""))
    if timings and _number(timings.get("total")):
        lines.append(f"  wall time: {timings['total']:.1f} s")
    if files:
        lines.append("  files: " + ", ".join(files))
    return "\n".join(lines)


@dataclass
class RunResult:
    """What a run produced.  ``observables`` holds plain floats (units of :mod:`fem_flag.cases.base`)."""

    scene: Scene
    observables: dict
    mesh_info: dict
    timings: dict
    solver_info: dict
    fields: dict = field(repr=False, default_factory=dict)
    series: dict | None = field(repr=False, default=None)
    polymer: dict | None = None
    structure: dict | None = field(repr=False, default=None)  # helical-symmetry bins (dumbbell scenes)
    problem: object = field(repr=False, default=None)
    body_mesh: object = field(repr=False, default=None)
    solver: object = field(repr=False, default=None)  # the factored solver, reusable for more right-hand sides
    view: dict = field(repr=False, default_factory=dict)  # how the case frames its pictures
    auto: dict | None = None  # polymer.model = "auto": the model chosen and why (fem_flag.auto)
    plan: dict | None = None  # the cost estimated before the run (fem_flag.plan), beside what it cost
    built: dict | None = None  # what the run built and wrote (fem_flag.runner.built)

    def __str__(self) -> str:
        return summary("RunResult", self.scene.to_dict(), self.observables, self.mesh_info, self.series, self.timings)

    def __repr__(self) -> str:
        return self.__str__()

    def to_dict(self) -> dict:
        """results.json: scene, observables, mesh, solver, timings, provenance (+ polymer, series)."""
        out = {
            "scene": self.scene.to_dict(),
            "observables": self.observables,
            "mesh": self.mesh_info,
            "solver": self.solver_info,
            "timings": self.timings,
            "provenance": provenance(self.scene),
        }
        accuracy = self.scene.accuracy_record()
        if accuracy is not None:
            out["accuracy"] = accuracy
        if self.auto is not None:
            out["auto"] = self.auto
        if self.plan is not None:
            out["plan"] = self.plan
        if self.built is not None:
            out["built"] = self.built
        if self.polymer is not None:
            out["polymer"] = self.polymer
        if self.series is not None:
            out["series"] = {k: np.asarray(v).tolist() for k, v in self.series.items()}
        return out


class Driver:
    """Run one scene: ``Driver(scene).run(operations=...)``.

    Parameters
    ----------
    scene : a validated :class:`~fem_flag.scene.Scene`.
    cache_dir : mesh cache directory (default: :func:`fem_flag.mesh.default_cache_dir`).
    """

    def __init__(self, scene: Scene, cache_dir=None):
        self.auto = None
        if scene.polymer.model == "auto":
            requested = scene
            scene, self.auto = choose(scene)
            self.auto["requested"] = requested.model_dump(mode="json", exclude_unset=True).get("polymer", {})
            logger.info("auto: chose %s", self.auto["model"])
            for reason in self.auto["reasons"]:
                logger.info("auto: %s", reason)
        self.scene = scene
        self.cache_dir = cache_dir
        self.case = CASES[scene.geometry.kind]
        self.model = MODELS[scene.polymer.model]

    def run(self, operations=(), **model_options) -> RunResult:
        """Mesh, then the model on the case; ``operations`` are attached to the time loop of an
        unsteady model (ignored by a Newtonian one).  ``timings`` holds seconds per phase."""
        timings: dict = {}
        t0 = time.perf_counter()
        bm = self.case.body_mesh(self.scene, self.case.build_mesh(self.scene, cache_dir=self.cache_dir))
        timings["mesh"] = time.perf_counter() - t0
        logger.info("mesh: %d cells (%s)", bm.stats["cells"], "cached" if bm.stats.get("cached") else "generated")
        out = self.model.run(self.scene, self.case, bm, timings, operations=operations, **model_options)
        bad: list = []
        finite(out.observables, replaced=bad)  # None (an error that could not be estimated) is fine
        if bad:
            raise NonFiniteResult(0, f"non-finite observable {bad[0]} (the solve failed: check the mesh "
                                     f"and flow.penalty)", details={"cause": "non-finite observable"})
        return RunResult(scene=self.scene, observables=out.observables, mesh_info=out.mesh_info, timings=timings,
                         solver_info=out.solver_info, fields=out.fields, series=out.series, polymer=out.polymer,
                         structure=out.structure, problem=out.problem, body_mesh=bm, solver=out.solver,
                         view=self.case.view(self.scene, bm), auto=self.auto)
