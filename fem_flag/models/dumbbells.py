"""Two-way coupled Brownian-dynamics dumbbells (``polymer.model = 'hookean' | 'fene'``).

The engine (:mod:`fem_flag.polymer.engine`) advances the ensemble on the case's factored operator;
this module steps it in the driver's time loop (:class:`fem_flag.operations.March`), samples the
structure maps over the averaging window, and turns the series into observables: the Newtonian
U0, N0 or D0 of the same mesh and the quasi-steady means and standard errors
(autocorrelation-time based, :mod:`fem_flag.stats`) of U, N, D and their ratios over the second
half of the run (``unreliable_errors`` lists those with fewer than 30 effective samples).

Random numbers: one numpy Generator per run (PCG64 seeded with ``seed``).  A checkpoint payload
holds the generator state, the state arrays and the located-cell hints, so a restarted run
continues bit-identically.
"""

from __future__ import annotations

import hashlib
import logging
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from fem_flag.errors import PolymerBlowUp, RestartMismatch
from fem_flag.operations import March, Operation, ProgressBar, Window
from fem_flag.polymer.engine import CoupledEngine, CoupledSetup, CoupledState
from fem_flag.polymer.params import PolymerParams
from fem_flag.polymer.stress import MeshStructure, helical_bins
from fem_flag.scene import TimeSpec
from fem_flag.stats import quasi_steady

from .base import ModelOutput

logger = logging.getLogger(__name__)

#: Observables reported from the quasi-steady series (series key -> observable name).
REPORTED = (("U", "U"), ("torque", "torque"), ("drag", "drag"), ("U_over_U0", "U_over_U0"),
            ("N_over_N0", "N_over_N0"), ("D_over_D0", "D_over_D0"), ("U_cv_over_U0", "U_over_U0_cv"),
            ("N_cv_over_N0", "N_over_N0_cv"), ("D_cv_over_D0", "D_over_D0_cv"))


@dataclass
class CoupledResult:
    """A coupled run: series (with the ratios to the Newtonian reference), quasi-steady means,
    timings, the final state, parameters, diagnostics and the statistical weight."""

    series: dict
    newtonian: dict
    quasi_steady: dict
    timings: dict
    state: dict = field(repr=False)
    params: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    weight: dict = field(default_factory=dict)
    setup_info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"series": {k: np.asarray(v).tolist() for k, v in self.series.items()},
                "newtonian": self.newtonian, "quasi_steady": self.quasi_steady,
                "timings": self.timings, "params": self.params, "diagnostics": self.diagnostics,
                "weight": self.weight}


def normalise(series: dict, newt: dict) -> dict:
    """Series as arrays with U/U0, N/N0, D/D0 (and their control-variate forms) added."""
    out = {k: np.asarray(v, dtype=float) for k, v in series.items()}
    for key, ref, ratio, cv in (("U", "U0", "U_over_U0", "U_cv_over_U0"), ("drag", "D0", "D_over_D0", "D_cv_over_D0"),
                                ("torque", "N0", "N_over_N0", "N_cv_over_N0")):
        if key in out and ref in newt:
            out[ratio] = out[key] / newt[ref]
            if key + "_eq" in out:
                out[cv] = (out[key] - out[key + "_eq"]) / newt[ref]
    return out


def params_from_scene(scene) -> PolymerParams:
    """The dumbbell parameters of a validated scene: ``scene.polymer`` and ``scene.time`` (the
    :class:`~fem_flag.scene.TimeSpec` defaults if the scene has no ``[time]``).  The scene applied
    the same value rules (:func:`fem_flag.polymer.params.first_violation`) when it was loaded."""
    ps = scene.polymer
    ts = scene.time if scene.time is not None else TimeSpec()
    return PolymerParams(model=ps.model, De=ps.De, Gd=ps.Gd, gamma=ps.gamma, b=ps.b, dumbbells=ps.dumbbells,
                         seed=ps.seed, dt=ts.dt, t_end=ts.t_end, region_radius=ps.region_radius,
                         iterations=ps.iterations, checkpoint_every=ps.checkpoint_every,
                         control_variate=ps.control_variate, self_exclusion=ps.self_exclusion)


def params_meta(params: PolymerParams) -> dict:
    """The parameters a checkpoint must share with the run that continues it."""
    return {k: v for k, v in asdict(params).items() if k not in ("checkpoint_every", "t_end")}


def mesh_meta(mesh) -> dict:
    """The mesh a checkpoint's dumbbell state refers to (its cell indices): cell and node counts and
    a digest of the node coordinates and the connectivity."""
    h = hashlib.sha256(np.ascontiguousarray(mesh.p).tobytes())
    h.update(np.ascontiguousarray(mesh.t).tobytes())
    return {"cells": int(mesh.t.shape[1]), "nodes": int(mesh.p.shape[1]), "sha256": h.hexdigest()[:16]}


def check_restart_mesh(recorded: dict | None, cells: np.ndarray, mesh, where: str = "checkpoint") -> None:
    """Refuse a dumbbell state whose cell indices refer to another mesh than ``mesh``.

    ``recorded`` is the checkpoint's :func:`mesh_meta` (None for a layout that records none: then its
    ``cells`` must exist in ``mesh``).

    Raises
    ------
    RestartMismatch
        One line naming both meshes.
    """
    here, there = mesh_meta(mesh), recorded
    top = int(np.max(cells, initial=-1))
    if there is None and top >= here["cells"]:  # an earlier layout records no mesh: check its cell indices
        there = {"cells": f"> {top}", "sha256": "unrecorded"}
    if there is not None and there != here:
        raise RestartMismatch(
            f"{where} was written on another mesh ({there['cells']} cells, {there['sha256']}; this run's: "
            f"{here['cells']} cells, {here['sha256']}): resume with the mesh it was written on (the first "
            "run's mesh cache, e.g. FEM_FLAG_MESH_DIR)")


class DumbbellStepper:
    """One coupled step per ``advance``; observables at the start of the step (time t_n)."""

    def __init__(self, engine: CoupledEngine, params: PolymerParams, restart: dict | None = None):
        self.engine, self.params, self.dt = engine, params, params.dt
        self.mesh = mesh_meta(engine.setup.evaluator.mesh)  # once: recorded in every checkpoint
        self.n_steps = params.n_steps
        self.series: dict = {"t": []}
        if restart is not None:
            if restart["meta"].get("params") != params_meta(params):
                raise ValueError(f"restart: checkpoint {restart.get('path')} was written with different params "
                                 f"({restart['meta'].get('params')})")
            check_restart_mesh(restart["meta"].get("mesh"), restart["state"]["cells"], engine.setup.evaluator.mesh,
                               f"checkpoint {restart.get('path')}")
            st = restart["state"]
            self.state = CoupledState(rc=np.ascontiguousarray(st["rc"]), Q=np.ascontiguousarray(st["Q"]),
                                      cells=np.ascontiguousarray(st["cells"]), Q_eq=st.get("Q_eq"),
                                      cells_eq=st.get("cells_eq"), rc_eq=st.get("rc_eq"), step=restart["step"])
            engine.diagnostics.update(restart["meta"].get("diagnostics", {}))
            self.rng = restart["rng"]
            self.series = {k: list(v) for k, v in restart["series"].items()}
        else:
            self.rng = np.random.Generator(np.random.PCG64(params.seed))
            self.state = engine.initial_state(self.rng)

    @property
    def step(self) -> int:
        return self.state.step

    def done(self) -> bool:
        return self.state.step >= self.n_steps

    def advance(self) -> tuple[float, dict]:
        t_n = self.state.step * self.dt
        try:
            return t_n, self.engine.step(self.state, self.rng)
        except PolymerBlowUp as e:
            e.details.update(cause=e.reason, time=e.step * self.dt, failed_step=e.step + 1)
            raise

    def field_frame(self) -> dict:
        """The current fields for a time series (:class:`fem_flag.io.timeseries.FieldSeriesWriter`),
        at t = step·dt: the mesh (``points``, ``cells``, ``body_cells``) and ``fields`` as for
        fields.vtu — ``u``, ``p``: the coupled flow of the last step (solved at its start, t − dt,
        with the ensemble's spring forces), and this one snapshot of the ensemble projected on the
        mesh (:class:`~fem_flag.polymer.stress.MeshStructure`: ``polymer_density``, ``tau_p``,
        ``tau_p_trace``, ``tau_p_n1``; one snapshot of N dumbbells, so as noisy as N makes it)."""
        eng, s = self.engine, self.state
        setup = eng.setup
        mesh = setup.evaluator.mesh
        if getattr(self, "_snapshot", None) is None:
            p = self.params
            self._snapshot = MeshStructure(setup.problem, setup.evaluator, volume=setup.volume,
                                           n_dumbbells=p.dumbbells, De=p.De, b=p.b if p.b is not None else math.inf)
        snap = self._snapshot
        snap.clear()
        snap.add(s.rc, s.Q, s.step * self.dt)
        u, pres = getattr(eng, "last_flow", None) or eng.base_flow()
        body = (getattr(mesh, "subdomains", None) or {}).get("body")
        return {"t": s.step * self.dt, "points": mesh.p.T, "cells": mesh.t.T, "body_cells": body,
                "fields": {"u": u, "p": pres, **snap.fields()}}

    def checkpoint_payload(self, series: dict) -> dict:
        """What :func:`fem_flag.io.checkpoint.write_checkpoint` stores."""
        s = self.state
        return dict(step=s.step, t=s.step * self.dt,
                    state={"rc": s.rc, "Q": s.Q, "cells": s.cells, "Q_eq": s.Q_eq, "cells_eq": s.cells_eq,
                           "rc_eq": s.rc_eq},
                    series=series, rng_state=self.rng.bit_generator.state,
                    meta={"params": params_meta(self.params), "diagnostics": self.engine.diagnostics,
                          "mesh": self.mesh})


class OnStep(Operation):
    """Calls ``fn(state, t)`` after every step (read only)."""

    def __init__(self, fn):
        self.fn = fn

    def act(self, march):
        st = march.stepper
        self.fn(st.state, st.state.step * st.dt)


def simulate(setup: CoupledSetup, params: PolymerParams, operations=(), restart: dict | None = None,
             progress: bool = True, scene=None) -> CoupledResult:
    """Run the coupled time loop on a prepared set-up (a case's :meth:`coupled_setup` or
    :func:`fem_flag.cases.couette_setup`).

    Parameters
    ----------
    operations : more operations attached to the loop (checkpoint writer, structure sampler …).
    restart : a checkpoint as read by :func:`fem_flag.io.checkpoint.read_checkpoint`, with ``rng``
        (the restored Generator); the run continues from it to ``params.t_end``.
    progress : a progress bar on stderr.
    scene : the :class:`~fem_flag.scene.Scene` run, if any: put in the loop's context for the
        operations that report it (the breakdown writer).

    Raises
    ------
    PolymerBlowUp with the step index and reason.
    """
    if not isinstance(params, PolymerParams):
        raise TypeError("params must be a PolymerParams")
    t_start = time.perf_counter()
    eng = CoupledEngine(setup, params)
    stepper = DumbbellStepper(eng, params, restart)
    ops = ([ProgressBar("coupled BD")] if progress else []) + list(operations)
    march = March(stepper, stepper.series, ops, context={"scene": scene, "newtonian": setup.newtonian, "dt": params.dt})
    t_loop = time.perf_counter()
    series = march.run()
    loop = time.perf_counter() - t_loop
    out_series = normalise(series, setup.newtonian)
    timings = dict(eng.timings)
    timings.update(setup=t_loop - t_start, loop=loop, total=time.perf_counter() - t_start,
                   per_step=loop / max(1, params.n_steps))
    state = stepper.state
    return CoupledResult(
        series=out_series, newtonian=dict(setup.newtonian),
        quasi_steady=quasi_steady(out_series) if out_series["t"].size else {},
        timings=timings,
        state={"rc": state.rc, "Q": state.Q, "Q_eq": state.Q_eq, "rc_eq": state.rc_eq, "cells": state.cells,
               "step": state.step, "t": state.step * params.dt},
        params=asdict(params), diagnostics=dict(eng.diagnostics),
        weight={"wH": eng.wH, "volume": setup.volume, "n_sim": params.dumbbells / setup.volume,
                "point_force_per_F": eng.c},
        setup_info=dict(setup.info),
    )


class StructureSampler(Operation):
    """Structure maps over the averaging window (the second half of the run, about 50 snapshots):
    the ensemble projected on the mesh (:class:`~fem_flag.polymer.stress.MeshStructure`) and, for
    a helix, the helical-symmetry bins (:func:`~fem_flag.polymer.stress.helical_bins`)."""

    def __init__(self, setup: CoupledSetup, params: PolymerParams, helical: dict | None, bin_size: float):
        n = params.n_steps
        self.trigger = Window(n // 2, (n - n // 2) // 50)
        self.params, self.helical, self.bin_size = params, helical, bin_size
        self.b = params.b if params.b is not None else math.inf
        self.volume = setup.volume
        self.on_mesh = MeshStructure(setup.problem, setup.evaluator, volume=setup.volume,
                                     n_dumbbells=params.dumbbells, De=params.De, b=self.b)
        self.acc: dict = {}

    def act(self, march):
        st = march.stepper
        state, t = st.state, st.state.step * st.dt
        self.on_mesh.add(state.rc, state.Q, t)
        if self.helical is None:
            return
        bins = helical_bins(state.rc, state.Q, alpha=self.helical["alpha"], period=self.helical["period"],
                            volume=self.volume, De=self.params.De, b=self.b, bin_size=self.bin_size,
                            extent=self.params.region_radius)
        for k, v in bins.items():
            self.acc[k] = v if k == "edges" else self.acc.get(k, 0.0) + v
        self.acc.setdefault("times", []).append(t)

    state_name = "structure"

    def checkpoint_state(self) -> dict:
        """The sums so far, for a checkpoint (a resumed run then averages the same snapshots)."""
        out = {f"mesh_{k}": v for k, v in self.on_mesh.state().items()}
        for k, v in self.acc.items():
            out[f"bins_{k}"] = np.asarray(v, dtype=float) if k == "times" else v
        return out

    def restore(self, state: dict) -> None:
        """Continue from :meth:`checkpoint_state` (keys without the ``structure.`` prefix)."""
        mesh = {k[5:]: v for k, v in state.items() if k.startswith("mesh_")}
        if not mesh:
            return
        self.on_mesh.restore(mesh)
        for k, v in state.items():
            if k.startswith("bins_"):
                name = k[5:]
                self.acc[name] = [float(t) for t in np.atleast_1d(v)] if name == "times" else np.array(v)

    def structure(self) -> dict | None:
        """The binned maps averaged over the snapshots, or None."""
        if not self.acc:
            return None
        acc, n = self.acc, len(self.acc["times"])
        out = {k: (v if k in ("edges", "times") else v / n) for k, v in acc.items()}
        out.update(snapshots=n, window=[acc["times"][0], acc["times"][-1]])
        return out


class DumbbellModel:
    """Hookean or FENE dumbbells on a helix or spheroid case (module doc)."""

    name = "dumbbells"

    def run(self, scene, case, bm, timings: dict, operations=(), restart: dict | None = None) -> ModelOutput:
        if case.kind == "sheet":  # the 2-D sheet has its own loop (fem_flag.polymer.sheet_coupled)
            if restart is not None:
                raise ValueError("restart: sheet dumbbell runs have no checkpoints (they are minutes long)")
            d = case.dumbbells(scene, bm, timings, params_from_scene(scene))
            res = d["result"]
            obs = quasi_steady_observables(res["quasi_steady"], d["newtonian"], (("U", "U"), ("U_over_U_N", "U_over_U_N")))
            polymer = {k: res[k] for k in ("params", "weight", "diagnostics", "quasi_steady", "timings")}
            return ModelOutput(observables=obs, fields=d["fields"], mesh_info=d["mesh_info"],
                               solver_info=d["solver_info"], series=res["series"], polymer=polymer)
        params = params_from_scene(scene)
        setup = case.coupled_setup(scene, bm, solver_kind=scene.flow.solver, region_radius=params.region_radius)
        timings.update({k: v for k, v in setup.info["timings"].items() if k != "mesh"})
        sampler = StructureSampler(setup, params, case.helical_structure(scene), scene.output.bin_size)
        if restart is not None:
            prefix = sampler.state_name + "."
            sampler.restore({k[len(prefix):]: v for k, v in restart["state"].items() if k.startswith(prefix)})
        t0 = time.perf_counter()
        res = simulate(setup, params, operations=[sampler, *operations], restart=restart, scene=scene)
        timings["time_loop"] = time.perf_counter() - t0
        obs = observables(res)
        problem, solver = setup.problem, setup.solver
        # the fields written to VTU are the Newtonian solution of this mesh (body in motion)
        u, p = problem.expand(solver.solve(problem.rhs(body_velocity=setup.body_velocity)))
        polymer = {"params": res.params, "weight": res.weight, "diagnostics": res.diagnostics,
                   "quasi_steady": res.quasi_steady, "timings": res.timings}
        fields = {"u": u, "p": p}
        on_mesh = sampler.on_mesh
        if on_mesh.snapshots:
            fields.update(on_mesh.fields())
            polymer["mesh_structure"] = {"snapshots": on_mesh.snapshots,
                                         "window": [on_mesh.times[0], on_mesh.times[-1]],
                                         "projection": "lumped-mass P1 (vertex fields in fields.vtu)"}
        return ModelOutput(observables=obs, fields=fields, mesh_info=case.mesh_info(bm, problem),
                           solver_info=dict(solver.info), series=res.series, polymer=polymer,
                           structure=sampler.structure(), problem=problem, solver=solver)


def observables(res: CoupledResult) -> dict:
    """The Newtonian reference and the quasi-steady means with their standard errors."""
    return quasi_steady_observables(res.quasi_steady, dict(res.newtonian), REPORTED)


def quasi_steady_observables(qs: dict, obs: dict, reported=REPORTED) -> dict:
    """``obs`` with the quasi-steady means of ``qs`` (:func:`fem_flag.stats.quasi_steady`) added:
    for each (series key, name) of ``reported`` present, ``name``, ``name_se`` (and its reason
    when None), ``unreliable_errors`` (fewer than 30 effective samples) and the window."""
    for key, name in reported:
        if key in qs:
            obs[name] = qs[key]["mean"]
            obs[name + "_se"] = qs[key]["se"]
            if qs[key]["se"] is None:
                obs[name + "_se_reason"] = qs[key]["se_reason"]
            if not qs[key]["reliable"]:
                obs.setdefault("unreliable_errors", []).append(name)
    obs["averaging_window"] = qs["window"]
    if obs.get("unreliable_errors"):
        logger.warning("fewer than 30 independent samples in the averaging window for %s (n_eff from the "
                       "autocorrelation time): the standard errors are underestimates, run longer",
                       ", ".join(obs["unreliable_errors"]))
    return obs
