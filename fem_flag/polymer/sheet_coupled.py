r"""Two-way coupled Brownian-dynamics dumbbells on the 2-D swimming sheet (the reference study's Case B).

The sheet (:mod:`fem_flag.cases.sheet`) is a planar flow: u = (u_x(x, y), u_y(x, y), 0), the same
in every plane z = const.  The polymer molecules in it are three-dimensional, so the dumbbells here
are those of :mod:`fem_flag.polymer.engine` — mid-points and connectors with three components,
Gd = sqrt(3 k_BT/H)·k, the same spring units — seen by a flow that does not depend on z: beads are
located, and the flow is evaluated and their forces spread, in their (x, y) projection on the
triangle mesh, and z enters nothing but the spring (the connector's z component relaxes as at
equilibrium; it matters only for FENE, through |Q|²).  The xy block of the Kramers–Kirkwood stress
of Hookean dumbbells then obeys the upper-convected Maxwell equation of the 2-D Oldroyd-B sheet
exactly (the z row decouples), which is what the comparison with
:class:`~fem_flag.polymer.oldroyd.OldroydBSolver` tests.  Everything is per unit depth in z: the
seeded "volume" is the area A of the seeded band, w H = 3 γ A/(De Gd² N) (engine doc, with V → A).

Seeded region: the band |y| < Y (``region_radius``, at most the wall height H) minus the sheet,
uniform.  Outside it there are no polymers (the flow disturbance decays as e^{−|y|}, so the
polymer stress there would be O(e^{−2Y}) of the sheet's; its absence only saves noise).
Dumbbells whose two beads lie on opposite sides of the sheet (a connector through it) are
redrawn at the start; afterwards a bead cannot cross the sheet, whose thickness is many times the
beads' displacement per step.

Frame and flow: the mesh is at rest in the frame of the wave, where the sheet's shape is steady;
beads are advected with that frame's flow.  The flow is the Newtonian sheet (η_p = 0) plus the
linear response to the spread polymer loads, each with the walls' speed W that keeps the sheet
force-free (:meth:`OldroydBSolver.load_responses`); U = W is the swimming speed, U/U_N against
the Newtonian sheet of the same mesh.

Step (the engine's scheme, :mod:`fem_flag.polymer.engine` items 1–9, with the unfused kernels
of :mod:`fem_flag.kernels.coupled`): locate the beads (warm start), spread ±c F̂(Q̂) per
self-exclusion half, one back-solve of both halves' loads, U at t_n from the whole flow; each half
advected by the base flow plus twice the other half's response; Hookean: Euler–Maruyama
Q̂' = Q̂ + (V̂ − Q̂/2)dτ + √dτ ξ_Q, rc' = rc + v̄ dt + sqrt(k_BT/ζ dt) ξ_c; FENE: Öttinger's
predictor–corrector with the field of t_n at the predicted beads; then bounce-back from the
sheet (:func:`fem_flag.fem.points.bounce_sheet`), mirror at the walls y = ±H, x wrapped.
The noise comes from the run's numpy Generator (PCG64, ``seed``), drawn in dumbbell order: the
run is reproducible and independent of the numba thread count.  No control variate, no
checkpoints (the sheet runs are minutes long).

Measured (b k = 0.4π, d k = 0.02π, Gd = 0.089, γ = 1, De = 1, h_body = 0.05)
---------------------------------------------------------------------------
* Away from the sheet the dumbbells are the Oldroyd-B fluid: one-way (``feedback=False``, 10⁵
  dumbbells, t = λ) their τ_xx + τ_yy in the bands 0.2–0.4, 0.4–0.8, 0.8–1.5 above the sheet is
  0.487, 0.347, 0.235 against the Oldroyd-B 0.450, 0.347, 0.228 (tests/test_sheet_coupled.py).
* Within one dumbbell size of the sheet (0.03–0.1) the bounce-back confines the connectors:
  −0.32 against +0.54.  That layer loads the sheet directly, and the one-way U/U_N falls about
  twice as fast as the Oldroyd-B sheet's at small γ (0.883 against 0.937 at t = λ, 0.746
  against 0.870 at t = 1.5 λ), with Gd = 0.02 as with 0.089 (0.892 at t = λ, noisier).
* Self-exclusion halves make the two-way runs unstable: pairs of dumbbells of different halves
  in the thin cells by the sheet (d/3 across) stretch each other through twice their point-force
  flows; U/U_N ran away at t = 4.5 λ (2·10⁴ dumbbells), 6.5 λ (5·10⁴) at De = 1 and 7 λ at
  De = 0.1 (2·10⁴).  Without self-exclusion the runs are stable but each dumbbell feels its
  own regularised force pair: V̂·Q̂/|Q̂|² = −0.06 to −0.22 per unit connector at 2·10⁴ dumbbells
  (against the spring's −1/2; ∝ 1/N), an extra relaxation.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict
from types import SimpleNamespace

import numpy as np

from fem_flag.errors import PolymerBlowUp
from fem_flag.fem.points import PointEvaluator, bounce_sheet, reflect_lateral
from fem_flag.kernels import coupled as KC
from fem_flag.kernels import dumbbells as KD
from fem_flag.polymer.dumbbells import paper_initial
from fem_flag.polymer.params import PolymerParams
from fem_flag.polymer.stress import MeshStructure
from fem_flag.stats import quasi_steady

__all__ = ["SheetDumbbells", "run_sheet_dumbbells"]

logger = logging.getLogger(__name__)


class SheetDumbbells:
    """Dumbbells two-way coupled to the force-free swimming sheet (module doc).

    Parameters
    ----------
    solver : OldroydBSolver
        The Newtonian sheet (η_p = 0) of :func:`fem_flag.cases.sheet.sheet_solver`; its initial
        state is the base flow.
    amplitude, thickness, half_height : float
        b, d and the wall height H of the sheet (units 1/k).
    params : PolymerParams
        ``model`` 'hookean' or 'fene', De, Gd, γ, N, seed, dt, t_end, ``region_radius`` = the
        seeded half-height Y (clipped to H), ``self_exclusion``; ``iterations`` must be 1 and
        ``control_variate`` False.
    groups : int
        Self-exclusion groups G (with ``params.self_exclusion``): each is advected by the base flow
        plus G/(G − 1) × the other groups' responses.
    feedback : bool
        False: the dumbbells are advected by the Newtonian flow alone (one-way coupling, the
        γ → 0 limit of their dynamics; independent dumbbells), U still from their loads.

    Attributes
    ----------
    area : float
        Area A of the seeded band minus the sheet (1/k²).
    wH, c : float
        Statistical weight times spring constant and the point force per unit F̂ (engine doc).
    U_N : float
        Newtonian swimming speed of this mesh (ω/k).
    """

    def __init__(self, solver, amplitude: float, thickness: float, half_height: float, params: PolymerParams,
                 groups: int = 2, feedback: bool = True):
        if not isinstance(params, PolymerParams):
            raise TypeError("params must be a PolymerParams")
        if params.iterations != 1:
            raise ValueError(f"polymer.iterations = {params.iterations}: the sheet's dumbbells take 1 "
                             "(Euler–Maruyama, FENE predictor–corrector)")
        if params.control_variate:
            raise ValueError("polymer.control_variate: not available on the sheet")
        if solver.eta_p != 0 or solver.free_velocity is None:
            raise ValueError("the sheet's dumbbells need the force-free Newtonian sheet solver (eta_p = 0)")
        self.sol, self.params, self.feedback = solver, params, bool(feedback)
        self.b_amp, self.d, self.H = float(amplitude), float(thickness), float(half_height)
        self.Y = min(float(params.region_radius), self.H)
        if not self.Y > self.b_amp + self.d:
            raise ValueError(f"polymer.region_radius = {params.region_radius}: the seeded band must "
                             f"contain the sheet (> b + d = {self.b_amp + self.d:.4g})")
        self.period = 2 * math.pi
        self.area = self.period * (2 * self.Y - self.d)
        self.evaluator = PointEvaluator(solver.mesh, period=self.period)
        self.s, self.bk = params.s, params.b_kernel
        self.wH = params.weight_H(self.area)
        self.c = self.wH * self.s
        self.dt = float(params.dt)
        self.dtau = self.dt / params.De
        self.sc = math.sqrt(params.Gd**2 / (12.0 * params.De) * self.dt)
        self.rel_scale = params.De / self.s
        self.u_base = solver.u.copy()
        self.U_N = float(solver.free_velocity)
        n = params.dumbbells
        G = min(int(groups), n) if params.self_exclusion else 1
        if G < 1 or (params.self_exclusion and G < 2 and n >= 2):
            raise ValueError(f"groups = {groups}: self-exclusion needs at least 2 groups")
        self.edges = [int(e) for e in np.linspace(0, n, G + 1).round()]
        self.timings = {k: 0.0 for k in ("locate", "evaluate", "spread", "solve", "integrate", "boundary")}
        self.diagnostics = {"fene_clips": 0, "redrawn_straddling": 0}

    # --- geometry ---------------------------------------------------------------------------
    def _side(self, xy: np.ndarray) -> np.ndarray:
        return np.sign(xy[:, 1] - self.b_amp * np.sin(xy[:, 0]))

    def boundary(self, beads: np.ndarray) -> np.ndarray:
        """Bounce-back from the sheet, then the mirror at the walls y = ±H (beads (n, 3))."""
        out, _ = bounce_sheet(beads, self.b_amp, self.d)
        return reflect_lateral(out, [-self.H], [self.H], axes=(1,))

    def _beads(self, rc, Q):
        beads = np.empty((2 * rc.shape[0], 3))
        KC.beads_from(rc, Q, self.s, beads)
        return beads

    def _set_from_beads(self, beads, rc, Q):
        KC.from_beads(beads, self.s, 0.0, self.period, rc, Q)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n mid-points (n, 3) uniform in the seeded band minus the sheet (z = 0)."""
        out = np.empty((0, 3))
        while out.shape[0] < n:
            m = int(1.1 * (n - out.shape[0])) + 16
            x = np.column_stack([self.period * rng.random(m), self.Y * (2 * rng.random(m) - 1), np.zeros(m)])
            keep = np.abs(x[:, 1] - self.b_amp * np.sin(x[:, 0])) >= self.d / 2
            out = np.concatenate([out, x[keep]])
        return np.ascontiguousarray(out[:n])

    def initial_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(rc, Q̂): the engine's start (uniform mid-points, paper connectors, beads through the
        boundaries), with straddling dumbbells (beads on opposite sides of the sheet) redrawn."""
        p = self.params
        rc = self.sample(p.dumbbells, rng)
        Q = paper_initial(p.dumbbells, p.spring, rng)
        for _ in range(100):
            beads = self.boundary(self._beads(rc, Q))
            n = rc.shape[0]
            bad = self._side(beads[:n]) != self._side(beads[n:])
            if not bad.any():
                break
            k = int(bad.sum())
            self.diagnostics["redrawn_straddling"] += k
            rc[bad] = self.sample(k, rng)
            Q[bad] = paper_initial(k, p.spring, rng)
        else:
            raise RuntimeError("initial_state: could not place the dumbbells off the sheet")
        self._set_from_beads(beads, rc, Q)
        if p.model == "fene":
            self.diagnostics["fene_clips"] += int(KC.clip_fene(Q, self.bk, 1.0 - 1e-9))
        return rc, Q

    # --- flow --------------------------------------------------------------------------------
    def locate(self, beads: np.ndarray, hint=None, step: int = 0):
        t0 = time.perf_counter()
        loc = self.evaluator.locate(np.ascontiguousarray(beads[:, :2]), cells_hint=hint)
        self.timings["locate"] += time.perf_counter() - t0
        if np.any(loc.cells < 0):
            raise PolymerBlowUp(step, f"{int(np.count_nonzero(loc.cells < 0))} beads outside the mesh")
        return loc

    def loads(self, Q: np.ndarray, locs: list) -> list[np.ndarray]:
        """Per group: the (2, N_P2) load of ±c F̂(Q̂) at its located beads (force on the fluid)."""
        t0 = time.perf_counter()
        out = []
        for g, loc in enumerate(locs):
            a, b = self.edges[g], self.edges[g + 1]
            F = np.empty((b - a, 3))
            KD.spring_forces(np.ascontiguousarray(Q[a:b]), self.bk, F)
            f = np.empty((2 * (b - a), 3))
            KC.bead_loads(F, self.c, f)
            out.append(self.evaluator.spread(np.ascontiguousarray(f[:, :2]), loc))
        self.timings["spread"] += time.perf_counter() - t0
        return out

    def flows(self, loads: list[np.ndarray]) -> tuple[float, list[np.ndarray]]:
        """U of the whole ensemble and the field (2, N_P2) each group is advected with: the base
        flow plus G/(G − 1) × the other groups' responses (G = 1: the whole flow)."""
        t0 = time.perf_counter()
        resp = self.sol.load_responses(loads)
        self.timings["solve"] += time.perf_counter() - t0
        U = self.U_N + sum(r[1] for r in resp)
        if not self.feedback:
            return U, [self.u_base] * len(resp)
        if len(resp) == 1:
            return U, [self.u_base + resp[0][0]]
        G = len(resp)
        du = sum(r[0] for r in resp)
        return U, [self.u_base + (G / (G - 1)) * (du - r[0]) for r in resp]

    def _velocities(self, u: np.ndarray, loc) -> np.ndarray:
        """(2m, 3) bead velocities (u_x, u_y, 0) of the field u (2, N_P2)."""
        t0 = time.perf_counter()
        v = np.zeros((len(loc), 3))
        v[:, :2] = self.evaluator.evaluate(u, loc)
        self.timings["evaluate"] += time.perf_counter() - t0
        return v

    # --- step --------------------------------------------------------------------------------
    def step(self, rc: np.ndarray, Q: np.ndarray, cells: list, rng: np.random.Generator, step: int) -> float:
        """Advance (rc, Q̂) in place by dt; ``cells`` (per group, bead cells or None) are the
        location hints, replaced.  Returns U at the start of the step."""
        p = self.params
        locs = []
        for g in range(len(self.edges) - 1):
            a, b = self.edges[g], self.edges[g + 1]
            locs.append(self.locate(self._beads(rc[a:b], Q[a:b]), cells[g], step))
        U, seen = self.flows(self.loads(Q, locs))
        for g, loc in enumerate(locs):
            a, b = self.edges[g], self.edges[g + 1]
            m = b - a
            cells[g] = loc.cells
            xi = rng.standard_normal((m, 6))
            V = np.empty((m, 3))
            vbar = np.empty((m, 3))
            KC.relative_and_mean(self._velocities(seen[g], loc), self.rel_scale, np.zeros(3), V, vbar)
            t0 = time.perf_counter()
            Qn, rcn = np.empty((m, 3)), np.empty((m, 3))
            Q0 = np.ascontiguousarray(Q[a:b])
            if p.model == "hookean":
                KC.hookean_predictor(Q0, V, self.dtau, xi, math.sqrt(self.dtau), Qn)
                KC.centre_predictor(rc[a:b], vbar, self.dt, xi, self.sc, rcn)
            else:
                Qs, rcs = np.empty((m, 3)), np.empty((m, 3))
                KD.fene_predictor(Q0, V, self.dtau, self.bk, xi, math.sqrt(self.dtau), Qs)
                KC.centre_predictor(rc[a:b], vbar, self.dt, xi, self.sc, rcs)
                self.timings["integrate"] += time.perf_counter() - t0
                ploc = self.locate(self.boundary(self._beads(rcs, Qs)), loc.cells, step)
                V1, vbar1 = np.empty((m, 3)), np.empty((m, 3))
                KC.relative_and_mean(self._velocities(seen[g], ploc), self.rel_scale, np.zeros(3), V1, vbar1)
                t0 = time.perf_counter()
                Qn[:] = Q0
                KD.fene_corrector(Qn, V, V1, self.dtau, self.bk, xi, math.sqrt(self.dtau))
                KC.centre_corrector(rc[a:b], vbar, vbar1, self.dt, xi, self.sc, rcn)
            self.timings["integrate"] += time.perf_counter() - t0
            t0 = time.perf_counter()
            bad = KC.bad_state(rcn, Qn, 0.0, self.bk)
            if bad.any():
                raise PolymerBlowUp(step, f"bad dumbbell state (code {int(bad.max())}, {int(np.count_nonzero(bad))} dumbbells)")
            self._set_from_beads(self.boundary(self._beads(rcn, Qn)), rc[a:b], Q[a:b])
            if p.model == "fene":
                self.diagnostics["fene_clips"] += int(KC.clip_fene(Q[a:b], self.bk, 1.0 - 1e-9))
            self.timings["boundary"] += time.perf_counter() - t0
        if not math.isfinite(U) or abs(U) > 10 * abs(self.U_N) > 0:
            raise PolymerBlowUp(step, f"runaway U = {U:.3g} (U_N = {self.U_N:.3g})")
        return U

    def structure(self) -> MeshStructure:
        """An empty lumped-mass P1 projection of the ensemble on this mesh (τ_p by η_p ω)."""
        shim = SimpleNamespace(pbasis=self.sol.pb, Pp=self.sol.Pp)
        return MeshStructure(shim, self.evaluator, volume=self.area, n_dumbbells=self.params.dumbbells,
                             De=self.params.De, b=self.params.b if self.params.b is not None else math.inf,
                             body_cells=self.sol.body_cells)


def run_sheet_dumbbells(solver, amplitude: float, thickness: float, half_height: float, params: PolymerParams,
                        *, maps: int = 0, progress=None) -> dict:
    """Run the coupled sheet from the paper's start to ``params.t_end``.

    Parameters
    ----------
    solver, amplitude, thickness, half_height, params
        As :class:`SheetDumbbells`.
    maps : int
        Snapshots of the ensemble projected on the mesh over the second half of the run (0: none).
    progress : callable or None
        ``progress(step, n_steps, U)`` after every step.

    Returns
    -------
    dict
        ``series`` (``t``, ``U`` (ω/k), ``U_over_U_N``; at the start of each step), ``quasi_steady``
        (:func:`fem_flag.stats.quasi_steady` over the second half: mean, autocorrelation-time se,
        n_eff), ``U_N``, ``weight``, ``timings`` (s), ``diagnostics``, ``params``, and with
        ``maps`` the vertex fields ``tau_p_xy_trace`` (τ_xx + τ_yy by η_p ω, the normalisation of
        :class:`~fem_flag.polymer.stress.MeshStructure` and of the Oldroyd-B ``tau_p_trace``) and
        ``polymer_density``.
    """
    t_start = time.perf_counter()
    eng = SheetDumbbells(solver, amplitude, thickness, half_height, params)
    rng = np.random.Generator(np.random.PCG64(params.seed))
    rc, Q = eng.initial_state(rng)
    cells = [None] * (len(eng.edges) - 1)
    n = params.n_steps
    snap = eng.structure() if maps else None
    every = max(1, (n - n // 2) // maps) if maps else 0
    t, U = np.empty(n), np.empty(n)
    for k in range(n):
        t[k] = k * params.dt
        U[k] = eng.step(rc, Q, cells, rng, k)
        if snap is not None and k + 1 > n // 2 and (k + 1 - n // 2) % every == 0:
            snap.add(rc, Q, (k + 1) * params.dt)
        if progress is not None:
            progress(k + 1, n, U[k])
    series = {"t": t, "U": U, "U_over_U_N": U / eng.U_N}
    out = {"series": series, "quasi_steady": quasi_steady(series), "U_N": eng.U_N, "params": asdict(params),
           "weight": {"wH": eng.wH, "area": eng.area, "point_force_per_F": eng.c},
           "timings": {**eng.timings, "total": time.perf_counter() - t_start}, "diagnostics": dict(eng.diagnostics)}
    if snap is not None and snap.snapshots:
        f = snap.fields()
        out["maps"] = {"tau_p_xy_trace": f["tau_p"][:, 0] + f["tau_p"][:, 1],
                       "polymer_density": f["polymer_density"], "snapshots": snap.snapshots}
    logger.info("sheet dumbbells: %d steps of %d, U/U_N = %.4g in %.1f s", n, params.dumbbells,
                out["quasi_steady"]["U_over_U_N"]["mean"], out["timings"]["total"])
    return out
