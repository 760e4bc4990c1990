"""Oldroyd-B flow past a confined cylinder: the standard viscoelastic benchmark.

Cylinder radius R = 1 centred in a channel of half-width H = 2R (blockage 0.5),
β = η_s/(η_s+η_p) = 0.59, η_0 = η_s + η_p = 1, mean inflow velocity U = 1
(fully developed Poiseuille inflow u = 1.5 U (1 − y²/H²), no-slip walls and
cylinder, solvent do-nothing outflow 25R downstream, inflow 15R upstream).
Drag coefficient K = F_x/(η_0 U) per unit depth; Wi = λU/R.

Published values (Alves, Pinho & Oliveira 2001, J. Non-Newtonian Fluid Mech. 97, 207,
extrapolated; Hulsen, Fattal & Kupferman 2005, JNNFM 127, 27, agree to 0.01):
    Wi = 0: 132.358   0.1: 130.363   0.3: 123.193   0.6: 117.775
(from the literature as remembered: the search tool found both papers but no
table excerpt, so these four numbers are not re-confirmed here).

Usage:  python studies/oldroyd_cylinder.py [--levels 0.1,0.05,0.025] [--wi 0,0.1,0.3,0.6] [--log]

``--log`` adds the log-conformation form for Wi > 0: it is time-stepped at ``--log-dt`` (its
steady state carries the O(dt) splitting error, so no large pseudo-time steps) to t = 10 λ, and
reported next to the stress form; the checks stay on the stress form.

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

PUBLISHED = {0.0: 132.358, 0.1: 130.363, 0.3: 123.193, 0.6: 117.775}  # K(Wi), see the docstring [-]
BETA, R, U, H = 0.59, 1.0, 1.0, 2.0  # viscosity ratio [-], cylinder radius, mean inflow, channel half-width

levels = [0.1, 0.05]  # element sizes at the cylinder, one mesh each [R]
wis = [0.0, 0.1, 0.3, 0.6]  # Weissenberg numbers Wi = λU/R [-], increasing
dt = 0.2  # pseudo-time step of the stress form to its steady state [R/U]
max_steps = 1000  # pseudo-time steps allowed to reach the steady state [-]
steady_tol = 1e-7  # relative change of K per step that counts as steady [-]
log = False  # also run the log-conformation form for Wi > 0
log_dt = 0.02  # time step of the log form (to t = 10 λ) [R/U]
out = None  # write the result rows to this JSON file (path), or None
full = True  # the levels the tolerances were measured at (finest ≤ 0.05); False: SMALL's coarse level

PARAMETERS = ("levels", "wis", "dt", "max_steps", "steady_tol", "log", "log_dt", "out", "full")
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
                sl = solver(mesh, wi, log_conformation=True)
                try:
                    sl.run(10 * wi * R / U, p.log_dt, monitor_every=10)
                    row["K_log"], row["log_status"] = float(sl.force("cylinder")[0]), "t = 10 λ"
                except ViscoelasticBreakdown as e:
                    row["K_log"], row["log_status"] = float("nan"), f"breakdown: {e.reason} at t = {e.time:.3g}"
                row["log_seconds"] = time.perf_counter() - t1
                print(f"    log form (dt {p.log_dt}): K = {row['K_log']:.3f} ({row['log_status']}, "
                      f"{row['log_seconds']:.0f} s)", flush=True)

    if p.out:
        with open(p.out, "w") as fh:
            json.dump(results, fh, indent=1)
    return results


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
    a = ap.parse_args(argv)
    return {"levels": [float(h) for h in a.levels.split(",")], "wis": [float(w) for w in a.wi.split(",")],
            "dt": a.dt, "out": a.out, "log": a.log, "log_dt": a.log_dt}


if __name__ == "__main__":
    main(**parse_args())
