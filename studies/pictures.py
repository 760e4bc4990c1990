"""The README's pictures: one of each kind a run draws, from the embedded scenes on coarse settings.

Runs (all through :func:`fem_flag.run`, so the pictures are exactly what ``fem-flag run --out``
writes):

- ``helix-newtonian`` on the coarse helix of the regression cases (r_f = 0.2, box side 6,
  h_body = 0.1, h_far = 1.0): the cross-section;
- the same helix with Hookean dumbbells (De = 1, Gd = 0.55, γ = 0.05, ``dumbbells``, seed 1,
  dt = 0.02 to ``t_end_bd``): stress and density contours, structure maps, the series;
- the same helix in Oldroyd-B (De = 1, γ = 0.05, log-conformation, dt = 0.05 to ``t_end_ob``):
  N1 on the section, tr τ_p on the helix in 3-D, the series with the conformation eigenvalue;
- ``sheet-oldroyd`` as embedded, to ``t_end_sheet``: the 2-D section of the swimming sheet.

    python studies/pictures.py [--out studies/results/pictures]        # ~10 minutes on 2 cores

Check: every picture kind is written and each PNG is under 150 KB (they are committed).
"""

# %% [markdown]
# ## Parameters

# %%
import argparse
import shutil
import tempfile
from pathlib import Path

import fem_flag
from fem_flag.studies import literate

out = "studies/results/pictures"
dumbbells = 5000
t_end_bd = 2.0
t_end_ob = 1.0
t_end_sheet = 4.0
cache_dir = None
full = True

PARAMETERS = ("out", "dumbbells", "t_end_bd", "t_end_ob", "t_end_sheet", "cache_dir", "full")
SMALL = {"dumbbells": 500, "t_end_bd": 0.2, "t_end_ob": 0.2, "t_end_sheet": 0.2, "full": False}

COARSE = {"geometry": {"filament_radius": 0.2, "lateral_size": 6.0}, "mesh": {"h_body": 0.1, "h_far": 1.0}}

#: run -> the pictures of it shown in the README (file written by the run -> name in ``out``).
SHOWN = {
    "helix-newtonian": {"cross_section.png": "helix-newtonian-cross_section.png"},
    "helix-hookean": {"tau_p_trace.png": "helix-hookean-tau_p_trace.png",
                      "polymer_density.png": "helix-hookean-polymer_density.png",
                      "structure_trace.png": "helix-hookean-structure_trace.png",
                      "series.png": "helix-hookean-series.png"},
    "helix-oldroyd": {"tau_p_n1.png": "helix-oldroyd-tau_p_n1.png",
                      "tau_p_surface.png": "helix-oldroyd-tau_p_surface.png",
                      "series.png": "helix-oldroyd-series.png"},
    "sheet-oldroyd": {"cross_section.png": "sheet-oldroyd-cross_section.png"},
}


def parameters(**overrides):
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## The scenes

# %%
def scenes(P) -> dict:
    helix = fem_flag.load_scene("helix-newtonian").with_updates(**COARSE)
    return {
        "helix-newtonian": helix,
        "helix-hookean": helix.with_updates(
            name="helix-hookean", polymer={"model": "hookean", "De": 1.0, "Gd": 0.55, "gamma": 0.05,
                                           "dumbbells": P.dumbbells, "seed": 1},
            time={"dt": 0.02, "t_end": P.t_end_bd}),
        "helix-oldroyd": helix.with_updates(
            name="helix-oldroyd", polymer={"model": "oldroyd-b", "De": 1.0, "gamma": 0.05, "log_conformation": True},
            time={"dt": 0.05, "t_end": P.t_end_ob}),
        "sheet-oldroyd": fem_flag.load_scene("sheet-oldroyd").with_updates(time={"dt": 0.05, "t_end": P.t_end_sheet}),
    }


# %% [markdown]
# ## Run and keep the pictures

# %%
def main(**overrides) -> dict:
    P = parameters(**overrides)
    dest = Path(P.out)
    dest.mkdir(parents=True, exist_ok=True)
    written = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, scene in scenes(P).items():
            run_dir = Path(tmp) / name
            fem_flag.run(scene, out=run_dir, cache_dir=P.cache_dir)
            for src, target in SHOWN[name].items():
                written[target] = shutil.copy(run_dir / src, dest / target)
    # %% [markdown]
    # ## Checks

    # %%
    sizes = {k: Path(v).stat().st_size for k, v in written.items()}
    missing = [t for shown in SHOWN.values() for t in shown.values() if t not in sizes]
    assert not missing, missing
    big = {k: s for k, s in sizes.items() if s > 150_000}
    assert not big, f"pictures over 150 KB: {big}"
    return {"sizes": sizes, "out": dest}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=out)
    ap.add_argument("--dumbbells", type=int, default=dumbbells)
    a = ap.parse_args()
    r = main(out=a.out, dumbbells=a.dumbbells)
    for k, s in r["sizes"].items():
        print(f"{k}: {s / 1000:.0f} KB")
