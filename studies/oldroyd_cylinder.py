"""Oldroyd-B flow past a confined cylinder: the standard viscoelastic benchmark.

Cylinder radius R = 1 centred in a channel of half-width H = 2R (blockage 0.5),
β = η_s/(η_s+η_p) = 0.59, η_0 = η_s + η_p = 1, mean inflow velocity U = 1
(fully developed Poiseuille inflow u = 1.5 U (1 − y²/H²), no-slip walls and
cylinder, solvent do-nothing outflow 25R downstream, inflow 15R upstream).
Drag coefficient K = F_x/(η_0 U) per unit depth; Wi = λU/R.

Published values (Alves, Pinho & Oliveira 2001, J. Non-Newtonian Fluid Mech. 97, 207,
extrapolated; Hulsen, Fattal & Kupferman 2005, JNNFM 127, 27, agree to 0.01):
    Wi = 0: 132.358   0.1: 130.363   0.3: 123.193   0.6: 117.775   0.7: 117.32
(from the literature as remembered: the search tool found both papers but no
table excerpt, so these numbers — 0.7 from the same two papers, whose values there
agree to about 0.01 — are not re-confirmed here).

Usage:  python studies/oldroyd_cylinder.py [--levels 0.1,0.05,0.025] [--wi 0,0.1,0.3,0.6] [--log]
        python studies/oldroyd_cylinder.py --levels 0.1 --wi 0.7 --log-dts 0.04,0.02,0.01 --log-splitting strang

``--log`` adds the log-conformation form for Wi > 0: it is time-stepped at ``--log-dt`` (its
steady state carries the O(dt) splitting error, so no large pseudo-time steps) to t = 10 λ, and
reported next to the stress form; the checks stay on the stress form.  ``--log-splitting strang``
takes the second-order Strang step instead of Lie's.  ``--log-dts`` runs the log form only, at each
of three steps (dt, dt/2, dt/4), and reports K(t = 10 λ)'s observed order in dt, its Richardson
limit dt → 0 and the largest step within 0.1 % of that limit (error ∝ dt^p from the finest pair).
Measured (h = 0.1, 3263 cells, Wi = 0.7, dt 0.04/0.02/0.01): Lie order 1.08, within 0.1 % for
dt ≤ 0.011; Strang errors 7× smaller (5.9e-4, 3.1e-4, 1.6e-4) but order 0.94 (0.95 with 0.02/0.01/
0.005), so its order check (2 ± 0.5) fails there.  The order grows with refinement (K at t = 2,
dt 0.02/0.01/0.005: 1.27 at h = 0.1, 1.92 at h = 0.05), as an O(dt·h^q) term would (not proven).
Wi = 0.7 with ``--log --log-splitting strang`` (dt 0.02, t = 10 λ): K = 119.821 at h = 0.05 (8591
cells) and 118.237 at h = 0.025 (32,027 cells; 118.265 at t = 20 λ), min eig(c) > 0 throughout (at
h = 0.025 0.18 at its lowest, 0.35 at the end) — positive definite, but +0.8 % from the published
117.32 at the finest level.

From a test or a notebook: ``main(**SMALL)`` runs the same cells on one coarse level.
"""

# %% [markdown]
# ## Parameters
# Every knob of the benchmark; `main(**overrides)` and the command line override them.
# Lengths in R, times in R/U, viscosities in η_0.

# %%
import argparse
import json
import time
from types import SimpleNamespace

import numpy as np

from fem_flag.mesh.channel import cylinder_channel_mesh
from fem_flag.polymer.oldroyd import OldroydBSolver, ViscoelasticBreakdown
from fem_flag.studies import literate

PUBLISHED = {0.0: 132.358, 0.1: 130.363, 0.3: 123.193, 0.6: 117.775, 0.7: 117.32}  # K(Wi), see the docstring [-]
BETA, R, U, H = 0.59, 1.0, 1.0, 2.0  # viscosity ratio [-], cylinder radius, mean inflow, channel half-width

levels = [0.1, 0.05]  # element sizes at the cylinder, one mesh each [R]
wis = [0.0, 0.1, 0.3, 0.6]  # Weissenberg numbers Wi = λU/R [-], increasing
dt = 0.2  # pseudo-time step of the stress form to its steady state [R/U]
max_steps = 1000  # pseudo-time steps allowed to reach the steady state [-]
steady_tol = 1e-7  # relative change of K per step that counts as steady [-]
log = False  # also run the log-conformation form for Wi > 0
log_dt = 0.02  # time step of the log form (to t = 10 λ) [R/U]
log_splitting = "lie"  # the log form's step: "lie" (first order) or "strang" (second order)
log_dts = None  # three steps [R/U] (dt, dt/2, dt/4): time-step study of the log form instead of the benchmark
out = None  # write the result rows to this JSON file (path), or None
full = True  # the levels the tolerances were measured at (finest ≤ 0.05); False: SMALL's coarse level

PARAMETERS = ("levels", "wis", "dt", "max_steps", "steady_tol", "log", "log_dt", "log_splitting", "log_dts", "out",
              "full")
# small settings for a quick run (tests): one level h = 0.2 and Wi ≤ 0.3 (about a minute)
SMALL = {"levels": [0.2], "wis": [0.0, 0.1, 0.3], "full": False}


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Problem
# The steady drag coefficient K(Wi) of the stress form (pseudo-time-stepped to its steady
# state, which does not depend on dt), on each mesh level, against the published values;
# the drag decreases with Wi (the published trend up to Wi ≈ 0.7).

# %%
def inflow(x):
    return np.array([1.5 * U * (1 - x[1] ** 2 / H**2), 0 * x[1]])


def channel(h: float):
    """h at the cylinder; the wake strip (where the stress boundary layer leaves the cylinder)
    gets 2h; elsewhere the size grows to 8h (at most 0.5)."""
    return cylinder_channel_mesh(h_cyl=h, h_far=min(0.5, 8 * h), growth=0.3, upstream=15, downstream=25,
                                 h_wake=2 * h, wake_length=8).mesh


def solver(mesh, wi: float, **kw) -> OldroydBSolver:
    return OldroydBSolver(mesh, eta_s=BETA, eta_p=1 - BETA, lam=wi * R / U,
                          dirichlet={"inlet": inflow, "walls": [0, 0], "cylinder": [0, 0]}, **kw)


# %% [markdown]
# ## Run
# For each mesh level and Wi, pseudo-time-step to the steady state.

# %%
def run(p: SimpleNamespace) -> list[dict]:
    results = []
    for h in p.levels:
        mesh = channel(h)
        for wi in p.wis:
            t0 = time.perf_counter()
            s = solver(mesh, wi, breakdown_eigenvalue=-np.inf)  # record, do not stop: see the report
            status, min_eig_pd = "steady", []
            K_old = np.inf
            try:
                for k in range(p.max_steps if wi > 0 else 0):
                    if wi > 0:
                        s.step(p.dt)
                    K = s.force("cylinder")[0]
                    min_eig_pd.append(s.min_conformation_eigenvalue())
                    if abs(K - K_old) < p.steady_tol * abs(K):
                        break
                    K_old = K
                else:
                    if wi > 0:
                        status = "not converged"
                    K = s.force("cylinder")[0]
                    min_eig_pd.append(s.min_conformation_eigenvalue())
            except ViscoelasticBreakdown as e:
                status, K = f"breakdown: {e.reason} at t = {e.time:.3g}", float("nan")
            row = dict(h=h, cells=int(mesh.t.shape[1]), Wi=wi, K=float(K), published=PUBLISHED.get(wi),
                       steps=s.steps, min_eig=float(min(min_eig_pd)), final_min_eig=float(min_eig_pd[-1]),
                       status=status, seconds=time.perf_counter() - t0)
            results.append(row)
            pub = row["published"]
            err = f"{100 * (row['K'] - pub) / pub:+.3f} %" if pub else ""
            print(f"h={h:<6} cells={row['cells']:<6} Wi={wi:<4} K={row['K']:.3f} (published {pub}) {err} "
                  f"min eig(c)={row['min_eig']:.3f} steps={row['steps']} {row['seconds']:.0f} s {status}",
                  flush=True)
            if p.log and wi > 0:
                t1 = time.perf_counter()
                sl = solver(mesh, wi, log_conformation=True, log_splitting=p.log_splitting)
                try:
                    sl.run(10 * wi * R / U, p.log_dt, monitor_every=10)
                    row["K_log"], row["log_status"] = float(sl.force("cylinder")[0]), "t = 10 λ"
                except ViscoelasticBreakdown as e:
                    row["K_log"], row["log_status"] = float("nan"), f"breakdown: {e.reason} at t = {e.time:.3g}"
                row["log_seconds"] = time.perf_counter() - t1
                print(f"    log form ({p.log_splitting}, dt {p.log_dt}): K = {row['K_log']:.3f} ({row['log_status']}, "
                      f"min eig(c) {sl.min_conformation_eigenvalue():.3g}, {row['log_seconds']:.0f} s)", flush=True)

    return _save(results, p.out)


def _save(rows: list[dict], path) -> list[dict]:
    """Write the rows as JSON to ``path`` (if given) and return them."""
    if path:
        with open(path, "w") as fh:
            json.dump(rows, fh, indent=1)
    return rows


# %% [markdown]
# ## Time steps of the log form
# K(t = 10 λ) of the log form at dt, dt/2, dt/4 on each level and Wi: the observed order
# p = log2(|K(dt) − K(dt/2)| / |K(dt/2) − K(dt/4)|), the Richardson limit and the largest step whose
# error is below 0.1 % (error ∝ dt^p from the finest pair).

# %%
def time_steps(p: SimpleNamespace) -> list[dict]:
    rows = []
    for h in p.levels:
        mesh = channel(h)
        for wi in [w for w in p.wis if w > 0]:
            Ks, eigs, secs = [], [], []
            for step in p.log_dts:
                t0 = time.perf_counter()
                s = solver(mesh, wi, log_conformation=True, log_splitting=p.log_splitting)
                K_hist = []
                s.run(10 * wi * R / U, step, monitor_every=10, callback=lambda sol: K_hist.append(sol.force("cylinder")[0]))
                Ks.append(float(s.force("cylinder")[0]))
                eigs.append(float(min(s.monitor.min_eig)))
                secs.append(time.perf_counter() - t0)
                print(f"h={h} cells={mesh.t.shape[1]} Wi={wi} {p.log_splitting} dt={step:g}: K = {Ks[-1]:.5f} "
                      f"(change over the last λ {abs(K_hist[-1] - K_hist[-1 - max(1, int(wi / (10 * step)))]):.1e}), "
                      f"min eig(c) {eigs[-1]:.3g}, {secs[-1]:.0f} s", flush=True)
            d1, d2 = Ks[0] - Ks[1], Ks[1] - Ks[2]
            order = float(np.log2(abs(d1 / d2))) if d1 != 0 and d2 != 0 else float("nan")
            limit = Ks[2] - d2 / (2**order - 1) if np.isfinite(order) and order > 0 else float("nan")
            err = [abs(k - limit) / abs(limit) for k in Ks]
            dt_1e3 = (p.log_dts[2] * (1e-3 / err[2]) ** (1 / order)
                      if np.isfinite(order) and order > 0 and err[2] > 0 else float("nan"))
            rows.append(dict(h=h, cells=int(mesh.t.shape[1]), Wi=wi, splitting=p.log_splitting, dt=list(p.log_dts),
                             K=Ks, min_eig=eigs, seconds=secs, observed_order=order, limit=float(limit),
                             relative_error=err, dt_within_0_1_percent=float(dt_1e3), published=PUBLISHED.get(wi)))
            print(f"  order {order:.2f}; dt → 0: K = {limit:.5f}; relative errors "
                  f"{', '.join(f'{e:.1e}' for e in err)}; largest dt within 0.1 %: {dt_1e3:.3g}", flush=True)
    return _save(rows, p.out)


def time_step_checks(rows: list[dict], p: SimpleNamespace) -> None:
    expected = 1.0 if p.log_splitting == "lie" else 2.0
    for r in rows:
        # c = e^ψ is SPD by construction: a non-positive eigenvalue would be a bug, not a breakdown
        assert min(r["min_eig"]) > 0, r
        # the observed order is the scheme's within ±0.5 (the band of studies/oldroyd_timestep.py:
        # three steps only, and the finest pair's difference is still a small number)
        assert abs(r["observed_order"] - expected) < 0.5, r
    print("checks passed")


# %% [markdown]
# ## Checks

# %%
def checks(results: list[dict], p: SimpleNamespace) -> None:
    levels = p.levels
    finest = min(levels)
    if p.full:
        for r in results:
            # Wi = 0 (Newtonian, η_0 = 1): within 0.1 % on the finest level (O(h²) error of the
            # polygonal cylinder: 0.24 % at h = 0.1, 0.06 % at h = 0.05, 0.02 % at h = 0.025)
            if r["h"] == finest and r["Wi"] == 0.0:
                assert abs(r["K"] - PUBLISHED[0.0]) / PUBLISHED[0.0] < (1e-3 if finest <= 0.05 else 4e-3), r
            # Wi ≤ 0.3: within 0.5 % on the finest level
            if r["h"] == finest and 0 < r["Wi"] <= 0.3:
                assert abs(r["K"] - PUBLISHED[r["Wi"]]) / PUBLISHED[r["Wi"]] < 5e-3, r
            # Wi = 0.6: within 1 % on the finest level (wake stress not resolved at these levels)
            if r["h"] == finest and r["Wi"] == 0.6:
                assert abs(r["K"] - PUBLISHED[0.6]) / PUBLISHED[0.6] < 1e-2, r
    else:
        # a coarse level: the O(h²) error 0.24 % at h = 0.1 is at most 0.24 % · (h/0.1)² at h, plus 0.5 %
        # for the polymer (the fine-level tolerance at Wi ≤ 0.3)
        for r in results:
            if r["Wi"] in PUBLISHED and r["Wi"] <= 0.3:
                bound = 2.4e-3 * (r["h"] / 0.1) ** 2 + (5e-3 if r["Wi"] > 0 else 0.0)
                assert abs(r["K"] - PUBLISHED[r["Wi"]]) / PUBLISHED[r["Wi"]] < bound, (r, bound)
    # drag decreases monotonically with Wi on every level (the published trend up to Wi ≈ 0.7)
    for h in levels:
        Ks = [r["K"] for r in results if r["h"] == h]
        assert all(np.diff(Ks) < 0), (h, Ks)
    print("checks passed")


def main(**overrides) -> dict:
    """Run the benchmark with the Parameters overridden; returns its rows after the checks."""
    p = settings(**overrides)
    if p.log_dts:
        rows = time_steps(p)
        time_step_checks(rows, p)
        return {"rows": rows}
    results = run(p)
    checks(results, p)
    return {"rows": results}


def parse_args(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default=",".join(str(h) for h in levels))
    ap.add_argument("--wi", default=",".join(str(w) for w in wis))
    ap.add_argument("--dt", type=float, default=dt)
    ap.add_argument("--out", default=out)
    ap.add_argument("--log", action="store_true", help="also run the log-conformation form")
    ap.add_argument("--log-dt", type=float, default=log_dt)
    ap.add_argument("--log-splitting", choices=["lie", "strang"], default=log_splitting)
    ap.add_argument("--log-dts", default=None, help="three steps dt,dt/2,dt/4: time-step study of the log form")
    a = ap.parse_args(argv)
    return {"levels": [float(h) for h in a.levels.split(",")], "wis": [float(w) for w in a.wi.split(",")],
            "dt": a.dt, "out": a.out, "log": a.log, "log_dt": a.log_dt, "log_splitting": a.log_splitting,
            "log_dts": None if a.log_dts is None else [float(x) for x in a.log_dts.split(",")]}


if __name__ == "__main__":
    main(**parse_args())
