"""The Oldroyd-B continuum (``polymer.model = 'oldroyd-b'``) on any case that offers it.

η_s = 1, η_p = γ, λ = De (time unit 1/ω), from rest at t = 0, stress form (BDF2) or, with
``polymer.log_conformation``, the log-conformation form, second order (``polymer.log_splitting =
'strang'``, the default) or first order ('lie') in dt (:mod:`fem_flag.polymer.oldroyd`).  Every step records the case's observables and the minimum
conformation eigenvalue; the quasi-steady means over the second half of the run
(:func:`fem_flag.stats.quasi_steady`) become the observables, with the ratios to the Newtonian
reference of the same mesh.  Loss of positive definiteness (or a diverging log) stops the run
with a named reason (:class:`~fem_flag.errors.PolymerBlowUp`, ``details`` for the breakdown report).

Checkpoints: the stepper's payload is the solver's state (:meth:`OldroydBSolver.state
<fem_flag.polymer.oldroyd.OldroydBSolver.state>`), the series so far and, in ``meta``, the model
name, the case and the parameters a continuing run must share (:func:`oldroyd_meta`); there is
no random generator (``rng_state = None``).  ``OldroydModel.run(..., restart=checkpoint)`` restores
the solver and continues the series bit-identically (both forms; tests/test_checkpoint.py).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from fem_flag.errors import PolymerBlowUp
from fem_flag.operations import March, ProgressBar
from fem_flag.polymer.oldroyd import ViscoelasticBreakdown
from fem_flag.stats import quasi_steady

from .base import ModelOutput

logger = logging.getLogger(__name__)


def oldroyd_meta(scene, case) -> dict:
    """What a checkpoint must share with the run that continues it: the model, the case and the
    polymer and time-step parameters (not ``t_end``, which a continued run may extend)."""
    ps = scene.polymer
    params = {"De": float(ps.De), "gamma": float(ps.gamma), "log_conformation": bool(ps.log_conformation),
              "dt": float(scene.time.dt)}
    if ps.log_splitting != "lie":  # recorded only off "lie": checkpoints from before the key still match
        params["log_splitting"] = ps.log_splitting
    return {"model": OldroydModel.name, "case": case.kind, "params": params}


class OldroydStepper:
    """One Oldroyd-B step per ``advance`` (the last one shortened to land on ``t_end``).

    Parameters
    ----------
    sol : OldroydBSolver
        The solver (possibly restored from a checkpoint).
    observe : callable(sol) -> dict
        The case's observables of the current state.
    dt, t_end : float
        Step and end time (1/ω).
    meta : dict, optional
        Stored in every checkpoint (:func:`oldroyd_meta`).
    """

    def __init__(self, sol, observe, dt: float, t_end: float, meta: dict | None = None):
        self.sol, self.observe, self.dt, self.t_end = sol, observe, float(dt), float(t_end)
        self.n_steps = int(round(t_end / dt))
        self.meta = dict(meta or {"model": OldroydModel.name})

    @property
    def step(self) -> int:
        return self.sol.steps

    def done(self) -> bool:
        return self.sol.next_step(self.t_end, self.dt) is None

    def advance(self) -> tuple[float, dict]:
        sol = self.sol
        try:
            sol.step(sol.next_step(self.t_end, self.dt))
            sol.check()
        except ViscoelasticBreakdown as e:
            raise PolymerBlowUp(sol.steps, f"Oldroyd-B: {e}", details={
                "cause": e.reason, "time": e.time, "min_eigenvalue": e.min_eigenvalue,
                "failed_step": int(round(e.time / self.dt))}) from None
        obs = self.observe(sol)
        obs["min_eigenvalue"] = sol.monitor.min_eig[-1]
        return sol.time, obs

    def field_frame(self) -> dict:
        """The current fields for a time series (:class:`fem_flag.io.timeseries.FieldSeriesWriter`):
        the mesh (``points`` (n, dim), ``cells``, ``body_cells``), the time ``t`` and ``fields`` as
        for fields.vtu: ``u`` (P2), ``p`` (P1) and the vertex fields of :func:`stress_fields`
        (τ_p, tr τ_p, N1 in 3-D and the conformation c)."""
        sol, params = self.sol, self.meta.get("params", {})
        fields = {"u": sol.u, "p": sol.p}
        if "gamma" in params:
            fields.update(stress_fields(sol, params["gamma"], params.get("De")))
        return {"t": sol.time, "points": sol.mesh.p.T, "cells": sol.mesh.t.T, "body_cells": sol.body_cells,
                "fields": fields}

    def checkpoint_payload(self, series: dict) -> dict:
        """What :func:`fem_flag.io.checkpoint.write_checkpoint` stores: the solver's state (numpy
        arrays and scalars), the series so far and :attr:`meta`; no generator state."""
        sol = self.sol
        return dict(step=sol.steps, t=sol.time, state=sol.state(), series=series, rng_state=None,
                    meta=dict(self.meta))


def restore_from(sol, restart: dict, meta: dict) -> dict:
    """Restore ``sol`` from a checkpoint (as read by :func:`fem_flag.io.checkpoint.read_checkpoint`,
    with ``path``); return the series to continue, as lists.

    Raises
    ------
    ValueError
        When the checkpoint was written by another model, case or parameters, or its state does
        not fit this solver.
    """
    where = restart.get("path", "(in memory)")
    got = restart.get("meta", {})
    if got.get("model") != meta["model"]:
        raise ValueError(f"restart: checkpoint {where} was written by model {got.get('model')!r}, not {meta['model']!r}")
    if {k: got.get(k) for k in ("case", "params")} != {k: meta[k] for k in ("case", "params")}:
        raise ValueError(f"restart: checkpoint {where} was written with different parameters "
                         f"({got.get('case')}, {got.get('params')}; this run: {meta['case']}, {meta['params']})")
    try:
        sol.restore(restart["state"])
    except (KeyError, ValueError) as err:
        raise ValueError(f"restart: checkpoint {where} does not fit this solver: {err}") from None
    if sol.steps != int(restart["step"]):
        raise ValueError(f"restart: checkpoint {where} is at step {restart['step']}, its state at {sol.steps}")
    logger.info("Oldroyd-B: continuing from %s at t = %.6g (step %d)", where, sol.time, sol.steps)
    return {k: [float(x) for x in np.asarray(v).ravel()] for k, v in restart["series"].items()}


def stress_fields(sol, gamma: float, De: float | None = None) -> dict:
    """Vertex fields of the P1 polymer stress, by η_p ω: ``tau_p`` (diagonal, then xy, xz, yz)
    and its trace; in 3-D also ``tau_p_n1`` = τ_θθ − τ_rr (polar components about the x axis,
    as the dumbbells' :class:`~fem_flag.polymer.stress.MeshStructure`); with ``De`` also the
    ``conformation`` c = I + De τ_p (same component order; η_p = γ and λ = De in these units)."""
    dim = sol.mesh.dim()
    nv = sol.mesh.p.shape[1]
    tau = sol.tau[:, :, :nv] / (gamma if gamma > 0 else 1.0)
    pairs = [(i, i) for i in range(dim)] + [(i, j) for i in range(dim) for j in range(i + 1, dim)]
    out = {"tau_p": np.stack([tau[i, j] for i, j in pairs], axis=1),
           "tau_p_trace": sum(tau[i, i] for i in range(dim))}
    if dim == 3:
        y, z = sol.mesh.p[1], sol.mesh.p[2]
        r = np.hypot(y, z)
        r[r == 0] = 1.0
        c, s = y / r, z / r  # e_r = (0, c, s), e_theta = (0, -s, c)
        t_rr = c * c * tau[1, 1] + 2 * c * s * tau[1, 2] + s * s * tau[2, 2]
        t_tt = s * s * tau[1, 1] - 2 * c * s * tau[1, 2] + c * c * tau[2, 2]
        out["tau_p_n1"] = t_tt - t_rr
    if De is not None:
        out["conformation"] = np.stack([float(i == j) + De * tau[i, j] for i, j in pairs], axis=1)
    return out


class OldroydModel:
    """The Oldroyd-B model (module doc)."""

    name = "oldroyd-b"

    def run(self, scene, case, bm, timings: dict, operations=(), restart: dict | None = None) -> ModelOutput:
        """Run the scene's Oldroyd-B case (module doc).

        Parameters
        ----------
        restart : dict, optional
            A checkpoint as read by :func:`fem_flag.io.checkpoint.read_checkpoint` (with
            ``path``) of the same scene; the run continues from it to ``time.t_end``.
        """
        ps, ts = scene.polymer, scene.time
        plan = case.oldroyd(scene, bm, timings)
        sol = plan.solver
        meta = oldroyd_meta(scene, case)
        series0 = {"t": []} if restart is None else restore_from(sol, restart, meta)
        stepper = OldroydStepper(sol, plan.observe, ts.dt, ts.t_end, meta=meta)
        march = March(stepper, series0, [ProgressBar(f"Oldroyd-B {case.kind}"), *operations],
                      context={"scene": scene, "newtonian": plan.newtonian, "dt": ts.dt})
        t0 = time.perf_counter()
        series = march.run()
        timings["time_loop"] = time.perf_counter() - t0
        series = {k: np.asarray(v, dtype=float) for k, v in series.items()}
        for key, (ref, ratio) in plan.ratios.items():
            series[ratio] = series[key] / plan.newtonian[ref]
        qs = quasi_steady({k: v for k, v in series.items() if k != "min_eigenvalue"})
        obs = dict(plan.newtonian)
        for k in plan.report:
            if k in qs:
                obs[k] = qs[k]["mean"]
                obs[k + "_se"] = qs[k]["se"]  # time fluctuation of a deterministic run: ~0 once steady
                if qs[k]["se"] is None:
                    obs[k + "_se_reason"] = qs[k]["se_reason"]
        obs.update(plan.extra)
        obs["averaging_window"] = qs["window"]
        obs["min_conformation_eigenvalue"] = float(series["min_eigenvalue"].min())
        fields = {"u": sol.u, "p": sol.p, **stress_fields(sol, ps.gamma, ps.De)}
        polymer = {"model": "oldroyd-b", "De": ps.De, "gamma": ps.gamma, "log_conformation": ps.log_conformation,
                   **({"log_splitting": ps.log_splitting} if ps.log_splitting != "lie" else {}),
                   "quasi_steady": qs,
                   "solver": {"steps": sol.steps, "stress_factorizations": sol.stress_factorizations,
                              "gmres_iterations": sol.gmres_iterations, "timings": dict(sol.timings)}}
        return ModelOutput(observables=obs, fields=fields, mesh_info=plan.mesh_info, solver_info=plan.solver_info,
                           series=series, polymer=polymer, problem=plan.problem, solver=plan.core_solver)
