"""Self-exclusion of the weighted dumbbells (issue: dumbbells, item 4): does a simulated dumbbell
feel its own point forces?

A simulated dumbbell stands for w real ones (w ∝ γ V / (N Gd²)), so the flow its own forces
induce at its beads scales as w H Q / (η_s h): a spurious extra relaxation that grows as the
mesh is refined and vanishes only as N → ∞.  With ``self_exclusion`` (the default) each half of
the ensemble is advected by the other half's doubled flow (fem_flag.polymer.engine).

Scene: the prolate spheroid (a/b = 0.35) rotating about its axis in the x-periodic box 4×10×10,
Hookean dumbbells De = 0.1, Gd = 0.05, γ = 0.05 (Oldroyd-B limit: N/N0 ≈ 1 + γ less a thin
depletion layer at the wall), on two meshes, with and without self-exclusion.

    python studies/self_exclusion.py [--dumbbells 50000] [--t-end 1.5]     # ~6 minutes

Check: with self-exclusion the two meshes agree within 4 combined standard errors (control-
variate estimates, the precise ones); without it the finer mesh is lower by more than that.

From a test or a notebook: ``main(**SMALL)`` runs the same cells on two coarse meshes with few
dumbbells for a few relaxation times.
"""

# %% [markdown]
# ## Parameters
# Every knob of the study; `main(**overrides)` and the command line override them.
# Lengths in the spheroid's semi-axis b, times in 1/ω.

# %%
import argparse
import json
import math
from types import SimpleNamespace

import numpy as np

from fem_flag.cases import coupled_setup
from fem_flag.polymer.params import PolymerParams
from fem_flag.runner import simulate_coupled
from fem_flag.scene import scene_from_dict
from fem_flag.studies import literate

h_bodies = (0.12, 0.08)  # element sizes at the spheroid, coarse then fine [b]
h_far = 1.5  # element size far from the spheroid [b]
dumbbells = 50000  # simulated dumbbells [-]
t_end = 1.5  # end of each run from rest [1/ω]
dt = 0.005  # time step [1/ω]
seed = 2  # random seed of the Brownian increments [-]
De, Gd, gamma = 0.1, 0.05, 0.05  # Deborah number λω, dumbbell size ratio, polymer viscosity ratio [-]
cache_dir = None  # mesh cache directory; None: the package default
full = True  # the settings at which the spurious relaxation exceeds 4 standard errors

PARAMETERS = ("h_bodies", "h_far", "dumbbells", "t_end", "dt", "seed", "De", "Gd", "gamma", "cache_dir", "full")
# small settings for a quick run (tests): two coarse meshes, 1000 dumbbells to t = 0.3 (3 λ)
SMALL = {"h_bodies": (0.3, 0.2), "h_far": 2.0, "dumbbells": 1000, "t_end": 0.3, "full": False}


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Problem
# N/N0 of the rotating spheroid with coupled Hookean dumbbells (control-variate estimate) on a
# coarse and a fine mesh, with and without self-exclusion.  Reference: a mesh-independent
# result with self-exclusion; without it the spurious self-relaxation, growing as h shrinks,
# lowers the fine mesh's torque.

# %%
def problem(p: SimpleNamespace, h: float):
    """Mesh, problem, solver: factored once per mesh."""
    scene = scene_from_dict({"geometry": {"kind": "spheroid", "semi_axes": [1.0, 0.35], "box": [4.0, 10.0, 10.0],
                                          "motion": "rotation"},
                             "mesh": {"h_body": h, "h_far": p.h_far}})
    return coupled_setup(scene, cache_dir=p.cache_dir)


# %% [markdown]
# ## Run

# %%
def run(p: SimpleNamespace) -> list[dict]:
    rows = []
    for h in p.h_bodies:
        setup = problem(p, h)
        for se in (False, True):
            pp = PolymerParams(model="hookean", De=p.De, Gd=p.Gd, gamma=p.gamma, dumbbells=p.dumbbells, seed=p.seed,
                               dt=p.dt, t_end=p.t_end, control_variate=True, self_exclusion=se)
            q = simulate_coupled(params=pp, progress=False, setup=setup).quasi_steady
            row = {"h_body": h, "cells": setup.info["cells"], "self_exclusion": se,
                   "N_over_N0": q["N_over_N0"], "N_cv_over_N0": q["N_cv_over_N0"]}
            rows.append(row)
            print(json.dumps(row, default=str), flush=True)

    print(f"\n{'h_body':>7} {'cells':>6} {'self-excl.':>10} {'N/N0 raw':>18} {'N/N0 cv':>18}")
    for r in rows:
        a, c = r["N_over_N0"], r["N_cv_over_N0"]
        print(f"{r['h_body']:>7} {r['cells']:>6} {str(r['self_exclusion']):>10} {a['mean']:>10.4f} ± {a['se']:.4f} "
              f"{c['mean']:>10.4f} ± {c['se']:.4f}")
    return rows


# %% [markdown]
# ## Checks

# %%
def gap(rows: list[dict], se: bool) -> tuple[float, float]:
    """coarse − fine N_cv/N0 and its combined standard error."""
    coarse, fine = (r["N_cv_over_N0"] for r in rows if r["self_exclusion"] is se)
    return coarse["mean"] - fine["mean"], math.hypot(coarse["se"], fine["se"])


def checks(rows: list[dict], p: SimpleNamespace) -> dict:
    d_on, s_on = gap(rows, True)
    d_off, s_off = gap(rows, False)
    print(f"coarse − fine: self-exclusion {d_on:+.4f} ± {s_on:.4f}; without {d_off:+.4f} ± {s_off:.4f}")
    if p.full:
        assert abs(d_on) < 4 * s_on, "with self-exclusion the result should not depend on the mesh"
        assert d_off > 4 * s_off, "without self-exclusion the finer mesh should lose polymer torque"
    else:
        # few dumbbells on coarse meshes: the spurious relaxation is below the noise, so neither
        # 4σ statement is decidable; the polymer must still add torque, by at most the Oldroyd-B
        # limit γ (N/N0 ≤ 1 + γ, less depletion) with 4 standard errors of noise on either side
        for r in rows:
            c = r["N_cv_over_N0"]
            assert np.isfinite(c["mean"]) and c["se"] > 0, r
            assert 1 - 4 * c["se"] < c["mean"] < 1 + p.gamma + 4 * c["se"], r
    print("checks passed")
    return {"gap_self_exclusion": (d_on, s_on), "gap_without": (d_off, s_off)}


def main(**overrides) -> dict:
    """Run the study with the Parameters overridden; returns its rows and gaps after the checks."""
    p = settings(**overrides)
    rows = run(p)
    return {"rows": rows, **checks(rows, p)}


def parse_args(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dumbbells", type=int, default=dumbbells)
    ap.add_argument("--t-end", type=float, default=t_end)
    ap.add_argument("--seed", type=int, default=seed)
    return vars(ap.parse_args(argv))


if __name__ == "__main__":
    main(**parse_args())
