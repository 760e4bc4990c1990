"""Control-variate variance reduction of the coupled dumbbell helix (issue: dumbbells, item 6).

Equilibrium twins, driven by the main dumbbells' Brownian increments (rotated into each twin's
local frame) and not coupled to the flow, are subtracted from the force/torque estimate (their
expectation vanishes by the helix's dyad symmetry, fem_flag.polymer.engine); the variance-
reduction factor is (se_raw / se_cv)² of the quasi-steady U/U0 and N/N0 (standard errors from
the integrated autocorrelation time, so the factors themselves are uncertain by tens of percent
at this run length).

    python studies/variance_reduction.py [--dumbbells 20000] [--t-end 6]    # ~4 minutes

Coarse mesh (r_f = 0.2, box 6, h_body 0.1): the factors, not the absolute values, are the point.

From a test or a notebook: ``main(**SMALL)`` runs the same cells at De = 0.5 only with 2000
dumbbells to t = 1 (about a minute).
"""

# %% [markdown]
# ## Parameters
# Every knob of the study; `main(**overrides)` and the command line override them.
# Lengths in helix radii, times in 1/ω.

# %%
import argparse
import json
from types import SimpleNamespace

import numpy as np

from fem_flag.cases import coupled_setup
from fem_flag.polymer.params import PolymerParams
from fem_flag.runner import simulate_coupled
from fem_flag.scene import scene_from_dict
from fem_flag.studies import literate

des = (0.5, 1.0)  # Deborah numbers De = λω [-]
dumbbells = 20000  # simulated dumbbells [-]
t_end = 6.0  # end of each run from rest [1/ω]
dt = 0.02  # time step [1/ω]
seed = 7  # random seed of the Brownian increments [-]
Gd, gamma = 0.55, 0.05  # dumbbell size to flow length ratio [-], polymer viscosity ratio η_p/η_s [-]
geometry = {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0}  # the coarse helix [helix radii]
mesh = {"h_body": 0.1, "h_far": 1.0}  # element sizes at the helix and far away [helix radii]
cache_dir = None  # mesh cache directory; None: the package default
full = True  # the run length at which the standard errors are reliable enough for the 4σ check

PARAMETERS = ("des", "dumbbells", "t_end", "dt", "seed", "Gd", "gamma", "geometry", "mesh", "cache_dir", "full")
# small settings for a quick run (tests): De 0.5 only, 2000 dumbbells to t = 1
SMALL = {"des": (0.5,), "dumbbells": 2000, "t_end": 1.0, "full": False}


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Problem
# Hookean dumbbells coupled to the rotating helix, with the control variate switched on:
# raw and twin-corrected quasi-steady U/U0 and N/N0, their standard errors, the factor
# (se_raw/se_cv)² and the correlation of the main and twin signals over the second half of the
# run.  Reference: the twins' expectation is zero, so the corrected mean must not move beyond
# the combined error bars; the twins must carry part of the main noise.

# %%
def problem(p: SimpleNamespace):
    """Mesh, problem, solver (factored once, shared by all runs)."""
    return coupled_setup(scene_from_dict({"geometry": p.geometry, "mesh": p.mesh}), cache_dir=p.cache_dir)


# %% [markdown]
# ## Run

# %%
def run(p: SimpleNamespace) -> dict:
    setup = problem(p)
    factors = {}
    for De in p.des:
        pp = PolymerParams(model="hookean", De=De, Gd=p.Gd, gamma=p.gamma, dumbbells=p.dumbbells, seed=p.seed,
                           dt=p.dt, t_end=p.t_end, control_variate=True)
        res = simulate_coupled(params=pp, progress=False, setup=setup)
        q = res.quasi_steady
        half = len(res.series["t"]) // 2
        row = {"De": De, "window": q["window"]}
        for raw, cv, obs in (("U_over_U0", "U_cv_over_U0", "U"), ("N_over_N0", "N_cv_over_N0", "torque")):
            row[raw], row[cv] = q[raw], q[cv]
            row[raw + "_factor"] = (q[raw]["se"] / q[cv]["se"]) ** 2
            row[obs + "_corr"] = float(np.corrcoef(res.series[obs][half:], res.series[obs + "_eq"][half:])[0, 1])
        factors[De] = row
        print(json.dumps(row, default=str))
    return factors


# %% [markdown]
# ## Checks

# %%
def checks(factors: dict, p: SimpleNamespace) -> None:
    for De, row in factors.items():
        for raw, cv in (("U_over_U0", "U_cv_over_U0"), ("N_over_N0", "N_cv_over_N0")):
            diff = abs(row[raw]["mean"] - row[cv]["mean"])
            if p.full:
                # the twin-corrected estimate must not move beyond 4 combined standard errors from the
                # raw one (the twins' expectation is zero)
                assert diff < 4 * (row[raw]["se"] ** 2 + row[cv]["se"] ** 2) ** 0.5, (De, raw, row)
            else:
                # a short run: the standard errors rest on ~10 independent samples (not reliable), so
                # only bound the shift by the whole polymer effect γ, which a zero-mean correction
                # cannot exceed unless it is wrong (measured 0.008 in U, 0.0003 in N)
                assert np.isfinite(row[cv]["mean"]) and row[cv]["se"] > 0, (De, cv, row)
                assert diff < p.gamma, (De, raw, row)
        # the twins must carry part of the main noise (U); measured 0.73 at SMALL
        assert row["U_corr"] > 0.3, row
    print("checks passed")


def main(**overrides) -> dict:
    """Run the study with the Parameters overridden; returns {De: row} after the checks."""
    p = settings(**overrides)
    factors = run(p)
    checks(factors, p)
    return factors


def parse_args(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dumbbells", type=int, default=dumbbells)
    ap.add_argument("--t-end", type=float, default=t_end)
    ap.add_argument("--seed", type=int, default=seed)
    return vars(ap.parse_args(argv))


if __name__ == "__main__":
    main(**parse_args())
