"""Time-step independence of the Oldroyd-B helix runs (issue: Oldroyd-B, item 1).

The same scene from rest to the same t_end with dt, dt/2, dt/4; the quasi-steady N/N0 and U/U0
(last value) and the whole transient N/N0(t) (max difference at the coarse run's times) are
compared, the observed order is p = log2(|q(dt) − q(dt/2)| / |q(dt/2) − q(dt/4)|), and the
Richardson estimate of the dt → 0 limit gives the error left at each dt.

    python studies/oldroyd_timestep.py                                   # log form, default mesh, De 1
    python studies/oldroyd_timestep.py --form stress --mesh coarse --de 0.5
    python studies/oldroyd_timestep.py --splitting strang                # log form, Strang step

Default: the log-conformation form (first order, Lie splitting) on the default helix mesh at De = 1
(where the stress form breaks), dt = 0.1, 0.05, 0.025 to t = 4 (quasi-steady: N/N0 changes by
< 1e-4 after t ≈ 4, measured), about 8 minutes on 2 cores.  Measured: N/N0 = 1.035568, 1.036595,
1.037163 (order 0.86, dt → 0: 1.03786), U/U0 = 0.995008, 0.993905, 0.993269 (order 0.79): the
splitting error is 1.3e-3 at dt = 0.05 — 3.5 % of the polymer effect N/N0 − 1 — and 7e-4 at 0.025.

Checks: the observed order is that of the scheme within ±0.5 (1 for the log form, 2 for BDF2
stress form once the start-up step's first-order error is small), and at the finest dt the
estimated error of N/N0 and U/U0 is below 1e-3 (the size of the BD error bars it is compared with);
the step that reaches 1e-3 is printed (error ∝ dt^p from the finest pair).

From a test or a notebook: ``main(**SMALL)`` runs the same cells on the coarse mesh with
dt = 0.2, 0.1, 0.05 to t = 1 (about a minute).
"""

# %% [markdown]
# ## Parameters
# Every knob of the study; `main(**overrides)` and the command line override them.
# Times in 1/ω (ω the helix's angular velocity).

# %%
import argparse
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from fem_flag import load_scene, run
from fem_flag.studies import literate

form = "log"  # "log": log-conformation form; "stress": stress form (BDF2)
splitting = "lie"  # log form's step: "lie" (first order) or "strang" (second order)
mesh = "default"  # "default": the helix-newtonian scene's mesh; "coarse": r_f 0.2, box 6, h_body 0.1
de = 1.0  # Deborah number De = λω [-]
gamma = 0.05  # polymer viscosity ratio γ = η_p/η_s [-]
dt = 0.1  # largest time step; the others are dt/2, dt/4 [1/ω]
t_end = 4.0  # end of each run from rest [1/ω]
cache_dir = None  # mesh cache directory; None: the package default
full = True  # the settings the checks were written for (they also hold at SMALL, measured there)

PARAMETERS = ("form", "splitting", "mesh", "de", "gamma", "dt", "t_end", "cache_dir", "full")
# small settings for a quick run (tests): coarse mesh, dt 0.2/0.1/0.05 to t = 1 (measured there: orders
# 0.89 (N) and 0.84 (U), errors at the finest dt 6e-4 and 4e-4, so every check still applies)
SMALL = {"mesh": "coarse", "dt": 0.2, "t_end": 1.0, "full": False}
KEYS = ("N_over_N0", "U_over_U0")


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Problem
# The rotating helix in Oldroyd-B fluid from rest: N/N0 and U/U0 at t_end for three time steps.
# Reference: the scheme's order (1 for the log form's Lie splitting, 2 for its Strang splitting and BDF2) and the
# Richardson limit dt → 0, whose distance from the finest run must be below the BD error bars.

# %%
def scene(p: SimpleNamespace, step: float):
    sc = load_scene("helix-newtonian")
    if p.mesh == "coarse":
        sc = sc.with_updates(geometry={"filament_radius": 0.2, "lateral_size": 6.0},
                             mesh={"h_body": 0.1, "h_far": 1.0})
    log = {"log_conformation": True, "log_splitting": p.splitting} if p.form == "log" else {}
    return sc.with_updates(polymer={"model": "oldroyd-b", "De": p.de, "gamma": p.gamma, **log},
                           time={"dt": step, "t_end": p.t_end})


# %% [markdown]
# ## Run
# Three runs, then final values, transients on the coarse run's times, order, Richardson limit.

# %%
def run_study(p: SimpleNamespace) -> dict:
    runs = []
    for k in range(3):
        step = p.dt / 2**k
        r = run(scene(p, step), cache_dir=p.cache_dir)
        s = r.series
        runs.append({"dt": step, "t": np.asarray(s["t"]), **{q: np.asarray(s[q]) for q in KEYS},
                     "seconds": r.timings["time_loop"], "min_eig": float(np.min(s["min_eigenvalue"]))})
        print(f"dt = {step:<7g} N/N0 = {s['N_over_N0'][-1]:.6f}  U/U0 = {s['U_over_U0'][-1]:.6f}  "
              f"min eig {runs[-1]['min_eig']:.3f}  ({runs[-1]['seconds']:.0f} s)", flush=True)

    report = {"args": vars(p), "dt": [r["dt"] for r in runs]}
    for q in KEYS:
        v = [r[q][-1] for r in runs]
        d1, d2 = v[0] - v[1], v[1] - v[2]
        order = math.log2(abs(d1 / d2)) if d2 != 0 and d1 != 0 else float("nan")
        limit = v[2] - d2 / (2**order - 1) if np.isfinite(order) and order > 0 else float("nan")
        err = [abs(x - limit) for x in v]
        t0 = runs[0]["t"]
        trans = [float(np.max(np.abs(np.interp(t0, r["t"], r[q]) - runs[0][q]))) for r in runs[1:]]
        dt_1e3 = (runs[2]["dt"] * (1e-3 / err[2]) ** (1 / order)
                  if np.isfinite(order) and order > 0 and err[2] > 0 else float("nan"))
        report[q] = {"final": v, "observed_order": order, "limit": limit, "error": err,
                     "max_transient_difference_to_dt": trans, "dt_for_1e-3": dt_1e3}
        print(f"{q}: final {', '.join(f'{x:.6f}' for x in v)}; order {order:.2f}; dt→0 {limit:.6f}; "
              f"errors {', '.join(f'{e:.1e}' for e in err)}; transient max |Δ| vs dt {trans[0]:.1e}, {trans[1]:.1e}; "
              f"dt for 1e-3: {dt_1e3:.3g}")
    print(json.dumps(report, default=lambda x: str(x) if isinstance(x, (str, Path)) else float(x)))
    return report


# %% [markdown]
# ## Checks

# %%
def checks(report: dict, p: SimpleNamespace) -> None:
    expected = 1.0 if p.form == "log" and p.splitting == "lie" else 2.0
    for q in KEYS:
        assert abs(report[q]["observed_order"] - expected) < 0.5, (q, report[q]["observed_order"])
        assert report[q]["error"][2] < 1e-3, (q, report[q]["error"])
    print("checks passed")


def main(**overrides) -> dict:
    """Run the study with the Parameters overridden; returns its report after the checks."""
    p = settings(**overrides)
    report = run_study(p)
    checks(report, p)
    return report


def parse_args(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--form", choices=["log", "stress"], default=form)
    ap.add_argument("--splitting", choices=["lie", "strang"], default=splitting)
    ap.add_argument("--mesh", choices=["default", "coarse"], default=mesh)
    ap.add_argument("--de", type=float, default=de)
    ap.add_argument("--gamma", type=float, default=gamma)
    ap.add_argument("--dt", type=float, default=dt, help="largest step; the others are dt/2, dt/4")
    ap.add_argument("--t-end", type=float, default=t_end)
    return vars(ap.parse_args(argv))


if __name__ == "__main__":
    main(**parse_args())
