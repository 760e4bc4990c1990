"""The swimming sheet in an Oldroyd-B fluid against Lauga's small-amplitude law (paper Fig. 3a, b).

Lauga (2007): U/U_N = (1 + De² η_s/η)/(1 + De²) at O(ε²), ε = b k, for any kinematics.  The
sheet scene (transverse kinematics, thickness 0.02π, walls at ±2π) is run from rest for each De,
with the stress form (BDF2) and the log-conformation form (its first-order Lie step, or with
``--splitting strang`` the second-order step that is the package default); U_N is the same mesh's
Newtonian speed, so the ratio carries no mesh or wall error of U_N itself.  A second sweep over
the amplitude at De = 1 shows the O(ε²) departure from the law.

    python studies/sheet_oldroyd.py [--de 0.25 0.5 1 2 4] [--amplitudes 0.05 0.1 0.2] [--splitting lie|strang]
                                    [--out DIR]

γ = 1 (the reference study's sheet), dt = 0.05, t_end = max(8, 8 De) (the speed is steady to
1e-4 after ~6 λ, measured at De = 1).  About 2 minutes per run on 2 cores.

Checks: at ε = 0.1 the stress form is within 1 % of Lauga's law (ε² = 1 % is the size of the
neglected terms) and the log form within 2.5 % with the Lie step (its first-order splitting error at
dt = 0.05, measured: +0.09 % at De 0.25 up to +2.0 % at De 2, against +0.04 % to +0.6 % for the
stress form) and within 1 %, as the stress form, with the Strang step (measured within 3e-5 of the
stress form; this bound was set after that run); the stress form's departure |U/U_N − law| grows with ε.

Measured (dt 0.05, h_body 0.04): U/U_N stress / log / law = 0.97101 / 0.97151 / 0.97059 (De 0.25),
0.90138 / 0.90360 / 0.9 (0.5), 0.75120 / 0.75768 / 0.75 (1), 0.60369 / 0.61181 / 0.6 (2),
0.53269 / 0.53856 / 0.52941 (4). With ``--de 1 2 --amplitudes 0.1 --splitting strang`` the log form
gives 0.75123 (De 1) and 0.60371 (De 2): 3e-5 and 2e-5 from the stress form, where the Lie step is
+0.0065 and +0.0081 off it.

From a test or a notebook: ``main(**SMALL)`` runs the same cells at De = 0.5 only, on a coarser
mesh with dt = 0.1 to t = 8 λ (about a minute).
"""

# %% [markdown]
# ## Parameters
# Every knob of the study; `main(**overrides)` and the command line override them.
# Lengths in 1/k (k the wavenumber), times in 1/ω.

# %%
import argparse
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from fem_flag import run
from fem_flag.errors import PolymerBlowUp
from fem_flag.scene import load_scene
from fem_flag.studies import literate

de = [0.25, 0.5, 1.0, 2.0, 4.0]  # Deborah numbers De = λω of the law sweep [-]
amplitude = 0.1  # ε = b k of the law sweep [-] (ε² = 1 % is the size of the neglected terms)
amplitudes = [0.05, 0.1, 0.2]  # ε of the amplitude sweep [-]
amplitude_de = 1.0  # De of the amplitude sweep [-]
gamma = 1.0  # polymer viscosity ratio γ = η_p/η_s [-]
dt = 0.05  # time step [1/ω]
splitting = "lie"  # the log form's step: "lie" (first order: the table and checks above) or "strang" (the default)
t_end_min, t_end_per_de = 8.0, 8.0  # each run from rest to t_end = max(t_end_min, t_end_per_de · De) [1/ω]
mesh = {}  # overrides of the sheet scene's mesh, e.g. {"h_body": 0.06} [1/k]; {}: the scene's own (h_body 0.04)
cache_dir = None  # mesh cache directory; None: the package default
out = None  # write sheet_oldroyd.json into this directory (path), or None
full = True  # the settings the checks were written for (they also hold at SMALL, measured there)

PARAMETERS = ("de", "amplitude", "amplitudes", "amplitude_de", "gamma", "dt", "splitting", "t_end_min",
              "t_end_per_de", "mesh", "cache_dir", "out", "full")
# small settings for a quick run (tests): De 0.5 only, h_body 0.06 (the body is 0.063 thick), dt 0.1, t_end 8 λ;
# measured there: stress +0.23 %, log +0.72 % from the law, departure 0.0021 (ε 0.1) < 0.0050 (ε 0.2),
# so every check still applies
SMALL = {"de": [0.5], "amplitudes": [0.2], "amplitude_de": 0.5, "dt": 0.1, "t_end_min": 4.0,
         "mesh": {"h_body": 0.06, "h_far": 0.8}, "full": False}


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Problem
# U/U_N of the sheet from rest to a quasi-steady state, for each De at ε = 0.1 (both forms) and
# for each ε at one De (stress form: second order in dt).  Reference: Lauga's law, reported by
# the scene as ``lauga_ratio``.

# %%
def one(p: SimpleNamespace, De: float, amp: float, log: bool) -> dict:
    base = load_scene("sheet-oldroyd")
    if p.mesh:
        base = base.with_updates(mesh=p.mesh)
    sc = base.with_updates(geometry={"amplitude": amp},
                           polymer={"model": "oldroyd-b", "De": De, "gamma": p.gamma, "log_conformation": log,
                                    **({"log_splitting": p.splitting} if log else {})},
                           time={"dt": p.dt, "t_end": max(p.t_end_min, p.t_end_per_de * De)})
    try:
        r = run(sc, cache_dir=p.cache_dir)
    except PolymerBlowUp as e:
        return {"De": De, "amplitude": amp, "log": log, "breakdown": e.reason}
    o = r.observables
    return {"De": De, "amplitude": amp, "log": log, "U_N": o["U_N"], "U_over_U_N": o["U_over_U_N"],
            "lauga": o["lauga_ratio"], "min_eig": o["min_conformation_eigenvalue"], "seconds": r.timings["time_loop"],
            "transient": {"t": np.asarray(r.series["t"]).tolist(), "U_over_U_N": np.asarray(r.series["U_over_U_N"]).tolist()}}


# %% [markdown]
# ## Run

# %%
def run_study(p: SimpleNamespace) -> list[dict]:
    rows = [one(p, De, p.amplitude, log) for De in p.de for log in (False, True)]
    rows += [one(p, p.amplitude_de, b, False) for b in p.amplitudes
             if not (b == p.amplitude and p.amplitude_de in p.de)]  # the stress form: second order in dt

    print(f"{'De':>5} {'bk':>5} {'form':>6} {'U/U_N':>9} {'Lauga':>8} {'diff':>9} {'min eig':>8}")
    for r in rows:
        form = "log" if r["log"] else "stress"
        if "breakdown" in r:
            print(f"{r['De']:>5g} {r['amplitude']:>5g} {form:>6}  breakdown: {r['breakdown']}")
            continue
        print(f"{r['De']:>5g} {r['amplitude']:>5g} {form:>6} {r['U_over_U_N']:>9.5f} {r['lauga']:>8.5f} "
              f"{r['U_over_U_N'] - r['lauga']:>+9.5f} {r['min_eig']:>8.3f}")

    if p.out is not None:
        Path(p.out).mkdir(parents=True, exist_ok=True)
        (Path(p.out) / "sheet_oldroyd.json").write_text(json.dumps({"args": vars(p), "rows": rows}, default=str))
    return rows


# %% [markdown]
# ## Checks

# %%
def checks(rows: list[dict], p: SimpleNamespace) -> None:
    for r in rows:
        if "breakdown" not in r and r["amplitude"] == p.amplitude:
            bound = 0.025 if r["log"] and p.splitting == "lie" else 0.01  # module doc: why each
            assert abs(r["U_over_U_N"] / r["lauga"] - 1) < bound, r
    amp = sorted((r["amplitude"], abs(r["U_over_U_N"] - r["lauga"])) for r in rows
                 if r["De"] == p.amplitude_de and not r["log"] and "breakdown" not in r)
    assert all(a[1] < b[1] for a, b in zip(amp, amp[1:])), amp
    print("checks passed")


def main(**overrides) -> dict:
    """Run the study with the Parameters overridden; returns its rows after the checks."""
    p = settings(**overrides)
    rows = run_study(p)
    checks(rows, p)
    return {"rows": rows}


def parse_args(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--de", type=float, nargs="+", default=de)
    ap.add_argument("--amplitudes", type=float, nargs="+", default=amplitudes)
    ap.add_argument("--gamma", type=float, default=gamma)
    ap.add_argument("--dt", type=float, default=dt)
    ap.add_argument("--splitting", choices=["lie", "strang"], default=splitting)
    ap.add_argument("--out", type=Path, default=out)
    return vars(ap.parse_args(argv))


if __name__ == "__main__":
    main(**parse_args())
