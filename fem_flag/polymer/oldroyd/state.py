"""Checkpoint state of the Oldroyd-B solver: what a continued run needs, as plain arrays.

:func:`solver_state` collects the evolving state of an :class:`~.solver.OldroydBSolver`
(reduced numbering, units of the solver: time 1/ω, stress η_s ω, velocity ω/k) and
:func:`restore_solver` puts it back into a solver built with the same arguments, so that
the restored solver continues exactly like the uninterrupted one:

- ``time`` (1/ω), ``steps``;
- ``tau_r`` (ncomp, ns), ``G_r`` (dim, dim, ns), ``psi_r`` (log form only);
- the momentum state ``x`` (velocity and pressure unknowns, u_r and p_r are views of it),
  its right-hand side ``b_full`` (boundary reactions are ``S x − b``) and the force-free
  ``free_velocity`` (ω/k) when there is one;
- the BDF2 history ``tau_prev``, ``u_prev``, ``G_prev`` (stress form after its first step;
  the Strang log form keeps ``u_prev``, ``G_prev`` and the last step ``dt_prev``, 1/ω);
- the monitor's ``monitor_t`` and ``monitor_min_eig``;
- the stress linear solver's counters and the operator its lagged LU was factored from
  (:meth:`~.stress_form.StressLinearSolver.state`), re-factored on restore: the stress
  form's GMRES is preconditioned with that LU, so its iterates depend on it;
- ``dims`` = (dim, nu, np, ns, ncomp), checked on restore.

Everything is constant after set-up except these; timings are those of the running process.
"""

from __future__ import annotations

import logging

import numpy as np

from .monitor import Monitor

logger = logging.getLogger(__name__)

__all__ = ["restore_solver", "solver_state"]

#: Optional entries: absent (None) until the solver has them.
_HISTORY = (("tau_prev", "_tau_prev"), ("u_prev", "_u_prev"), ("G_prev", "_G_prev"))


def _dims(sol) -> np.ndarray:
    return np.array([sol.dim, sol.nu, sol.np_, sol.ns, sol.ncomp], dtype=np.int64)


def solver_state(sol) -> dict:
    """The evolving state of ``sol`` (module doc), copied: numpy arrays and Python scalars only.

    Parameters
    ----------
    sol : OldroydBSolver
        The solver (any form, any number of steps done).

    Returns
    -------
    dict
        Entry name -> array or scalar; entries the solver does not have yet are left out.
    """
    st = {"dims": _dims(sol), "time": float(sol.time), "steps": int(sol.steps),
          "tau_r": sol.tau_r.copy(), "G_r": sol.G_r.copy(), "x": sol._x.copy(), "b_full": sol._b_full.copy(),
          "monitor_t": np.asarray(sol.monitor.t, dtype=float),
          "monitor_min_eig": np.asarray(sol.monitor.min_eig, dtype=float)}
    if sol.psi_r is not None:
        st["psi_r"] = sol.psi_r.copy()
    if sol.free_velocity is not None:
        st["free_velocity"] = float(sol.free_velocity)
    for key, attr in _HISTORY:
        value = getattr(sol, attr)
        if value is not None:
            st[key] = value.copy()
    if getattr(sol, "_dt_prev", None) is not None:
        st["dt_prev"] = float(sol._dt_prev)
    st.update(sol._linear.state())
    return st


def _array(state: dict, key: str, shape: tuple) -> np.ndarray:
    """``state[key]`` as a C-contiguous float64 array of ``shape`` (ValueError otherwise)."""
    a = np.ascontiguousarray(state[key], dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"solver state: {key} has shape {a.shape}, this solver needs {shape}")
    return a


def restore_solver(sol, state: dict) -> None:
    """Put ``state`` (from :func:`solver_state` of a solver built with the same arguments) into ``sol``.

    Raises
    ------
    ValueError
        When the state belongs to a different discretisation (unknown counts) or form
        (stress vs log conformation).
    """
    dims = np.asarray(state["dims"], dtype=np.int64)
    if not np.array_equal(dims, _dims(sol)):
        raise ValueError(f"solver state: unknowns (dim, nu, np, ns, ncomp) = {tuple(dims.tolist())}, "
                         f"this solver has {tuple(_dims(sol).tolist())}")
    if ("psi_r" in state) != sol.log_conformation:
        raise ValueError("solver state: written by the " + ("log" if "psi_r" in state else "stress")
                         + "-conformation form, this solver uses the other one")
    dim, nu, ns, nc = sol.dim, sol.nu, sol.ns, sol.ncomp
    sol.time, sol.steps = float(state["time"]), int(state["steps"])
    sol.tau_r = _array(state, "tau_r", (nc, ns))
    sol.G_r = _array(state, "G_r", (dim, dim, ns))
    sol.psi_r = _array(state, "psi_r", (nc, ns)) if sol.log_conformation else None
    x = _array(state, "x", (dim * nu + sol.np_,))
    sol._x, sol.u_r, sol.p_r = x, x[: dim * nu].reshape(dim, nu), x[dim * nu:]
    sol._b_full = _array(state, "b_full", x.shape)
    sol.free_velocity = float(state["free_velocity"]) if "free_velocity" in state else None
    shapes = {"tau_prev": (nc, ns), "u_prev": (dim, nu), "G_prev": (dim, dim, ns)}
    for key, attr in _HISTORY:
        setattr(sol, attr, _array(state, key, shapes[key]) if key in state else None)
    sol._dt_prev = float(state["dt_prev"]) if "dt_prev" in state else None
    sol.monitor = Monitor(t=[float(v) for v in np.asarray(state["monitor_t"]).ravel()],
                          min_eig=[float(v) for v in np.asarray(state["monitor_min_eig"]).ravel()])
    sol._linear.restore(state)
    logger.info("Oldroyd-B solver restored at t = %.6g (step %d)", sol.time, sol.steps)
