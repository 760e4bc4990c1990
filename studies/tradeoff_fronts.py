"""The speed–accuracy fronts of the README: four scenes through ``fem-flag study tradeoff``.

The default helix (Newtonian), the rotating spheroid (Newtonian), an Oldroyd-B helix and a
coupled (Hookean dumbbell) helix — the last two on the coarse helix (r_f = 0.2, box 6), where a
configuration costs seconds to minutes on two cores.  Each scene's study lives in
``studies/results/tradeoff/<scene>/`` (its rows are kept, so a rerun only runs what is missing)::

    python studies/tradeoff_fronts.py [--only helix-newtonian] [--budget 1800]

Checks (physics, not the numbers of one run): the torque converges under h_body refinement with
an observed order between 1.5 and 3.5 (P2/P1 with a penalty body whose surface is straight-sided:
second order expected), its changes shrinking along the ladder; refining the mesh away from the
body (growth → 0) lowers the torque (a coarse graded mesh over-estimates the dissipation); the
standard error of N/N0 falls as N^(-1/2) over the three ensemble sizes of the dumbbell front (the
log-log slope within 3 of its standard errors of −1/2, each error estimate from n_eff ≥ 30 samples
being uncertain by at most 13 %), and no error bar there rests on fewer than 30 independent
samples; and every configuration either finished or failed with a reason.
"""

# %% [markdown]
# ## Parameters

# %%
import argparse
import math
from pathlib import Path

import numpy as np

from fem_flag.scene import load_scene, scene_from_dict
from fem_flag.studies import literate
from fem_flag.studies.tradeoff import tradeoff_study, write_tradeoff

ROOT = Path(__file__).resolve().parent
scenes = ("spheroid-rotation", "helix-newtonian", "studies/scenes/helix-coarse-oldroyd.toml",
          "studies/scenes/helix-coarse-hookean-t40.toml")  # embedded names or TOML paths (from the repository root)
out_root = ROOT / "results" / "tradeoff"  # one folder per scene
budget = None  # seconds of new runs per scene; None: all configurations
only = None  # run one scene (its name) only
full = True  # the committed scenes (the checks on the dumbbell front need them)

PARAMETERS = ("scenes", "out_root", "budget", "only", "full")
# small settings (tests): one very coarse helix, every Newtonian knob, ~1 minute
SMALL = {"scenes": ({"name": "helix-tiny", "geometry": {"kind": "helix", "filament_radius": 0.25, "lateral_size": 5.0},
                     "mesh": {"h_body": 0.12, "h_far": 1.5}},), "full": False}


def settings(**overrides):
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Run

# %%
def run_all(p) -> dict:
    tables = {}
    for source in p.scenes:
        if isinstance(source, dict):
            scene = scene_from_dict(source)
        else:
            scene = load_scene(ROOT.parent / source if source.endswith(".toml") else source)
        if p.only and scene.name != p.only:
            continue
        out = Path(p.out_root) / scene.name
        table = tradeoff_study(scene, out, budget=p.budget)
        write_tradeoff(table, out)
        tables[scene.name] = table
    return tables


# %% [markdown]
# ## Table

# %%
def show(tables: dict) -> None:
    for name, t in tables.items():
        print(f"\n## {name} ({t['family']})")
        for obs, ref in t["reference"].items():
            if ref.get("value") is not None:
                print(f"reference {obs} = {ref['value']:.6g} ± {ref['uncertainty']:.2g} ({ref['method']})")
        print(f"{'configuration':24s} {'time s':>8s} {'GB':>6s} " + " ".join(f"{'err ' + h:>14s}" for h in t["headline"]))
        for r in t["rows"]:
            if "failed" in r:
                print(f"{r['label']:24s} failed: {r['failed']}")
                continue
            errs = " ".join(f"{r['errors'].get(h, float('nan')):14.2e}" for h in t["headline"])
            mark = " *" if r.get("pareto") else ""
            print(f"{r['label']:24s} {r['wall_s']:8.1f} {r['peak_memory_bytes'] / 1e9:6.2f} {errs}{mark}")


# %% [markdown]
# ## Checks

# %%
def check(tables: dict, p) -> None:
    for name, t in tables.items():
        assert all("failed" in r or "errors" in r for r in t["rows"]), name
        if t["family"].startswith("newtonian"):
            head = t["headline"][0]
            order = t["reference"][head]["order"]
            assert order is not None and 1.5 < order < 3.5, (name, order)
            ladder = sorted((r for r in t["rows"] if r["knob"] == "h_body" and "failed" not in r),
                            key=lambda r: -r["settings"]["mesh.h_body"])
            values = [r["observables"][head] for r in ladder]
            changes = [abs(b - a) for a, b in zip(values, values[1:])]
            assert all(a > b for a, b in zip(changes, changes[1:])), (name, values)
            # the graded mesh away from the body over-estimates the dissipation: finer growth lowers it
            assert t["reference"][head]["corrections"]["growth"]["correction"] < 0, name
        if t["family"] == "dumbbells" and p.full:
            n = t["scene"]["polymer"]["dumbbells"]
            full = next(r for r in t["rows"] if r["knob"] == "h_body" and "failed" not in r
                        and math.isclose(r["settings"]["mesh.h_body"], t["scene"]["mesh"]["h_body"]))
            sizes = [(n, full)] + [(r["settings"]["polymer.dumbbells"], r) for r in t["rows"]
                                   if r["knob"] == "dumbbells" and "failed" not in r]
            reliable = all("N_over_N0" not in r.get("unreliable", ["N_over_N0"]) for _, r in sizes)
            assert reliable, f"{name}: N/N0's error bars rest on fewer than 30 independent samples: run longer"
            assert len(sizes) >= 3, f"{name}: the 1/sqrt(N) law needs three ensemble sizes"
            # the standard error of N/N0 against the ensemble size: slope -1/2 in log-log.  Each error
            # estimate from n_eff >= 30 samples is itself uncertain by 1/sqrt(2 n_eff) <= 13 %; the
            # slope's tolerance is 3 of its standard errors from that
            x = np.log([m for m, _ in sizes])
            y = np.log([r["observables"]["N_over_N0_se"] for _, r in sizes])
            slope = float(np.polyfit(x, y, 1)[0])
            tol = 3 * (1 / math.sqrt(2 * 30)) / math.sqrt(float(np.sum((x - x.mean()) ** 2)))
            assert abs(slope + 0.5) < tol, (name, slope, tol)


def main(**overrides) -> dict:
    p = settings(**overrides)
    tables = run_all(p)
    show(tables)
    check(tables, p)
    return tables


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only")
    ap.add_argument("--budget", type=float)
    a = ap.parse_args()
    main(only=a.only, budget=a.budget)
