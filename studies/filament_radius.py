"""The filament radius: how the coupled helix's N/N0 and U/U0 move with r_f towards the slender limit.

The reference study's filament is r_f = 10⁻³ (lengths in 1/k) on an immersed-boundary grid; a
conforming mesh cannot go there cheaply, so our figures use r_f = 0.2 (Figs. 4–7, ``fig5a.toml``).
Here the Fig. 5a point (Hookean, De = 1, γ = 0.05, 10⁴ dumbbells in r < 3, dt 0.02, t = 40) is
repeated at r_f = 0.1 and 0.05 for Gd = 0.055 and 0.55 (``studies/sweeps/filament-radius.toml``),
h_body scaled with r_f (h_body/r_f = 0.707) so the filament keeps its elements across; r_f = 0.2 is
``fig5a.toml``'s point::

    python studies/filament_radius.py --runs results            # runs what is missing, then as --report
    python studies/filament_radius.py --runs results --report   # tables, figure and checks from disk

What to expect.  At fixed ω a thinner filament moves the same fluid with a smaller torque (slender
body: the torque per length falls like 1/ln(λ/r_f)) while its near-field shear rate, ~ωR/r_f, grows:
the polymer near the filament is sheared harder and over a thinner layer.  Dumbbells of size Gd
(in 1/k) against a layer of thickness ~r_f feel less of it as r_f falls, so at fixed Gd the polymer
torque (N/N0 − 1)/γ should fall with r_f, and the Gd at which it starts to fall should move down.

Checks (physics): the Newtonian torque N0 falls with r_f (slender-body theory; the same meshes'
Newtonian solves), and the dumbbells only add stress (N/N0 > 1 − 3σ at every radius).  The trend of
the polymer torque with r_f is reported, not asserted: it is what this study measures.
"""

# %% [markdown]
# ## Parameters

# %%
import itertools
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sweeps = {"rf": ROOT / "sweeps" / "filament-radius.toml", "rf02": ROOT / "sweeps" / "fig5a.toml"}
gds = [0.055, 0.55]  # the Gradient numbers of the trend [-]
runs = Path("results")  # the sweeps' directories: runs/<file stem>/
tables = ROOT / "results" / "filament-radius"  # the committed table (filament-radius.csv)
fig5_tables = ROOT / "results" / "fig5"  # the committed r_f = 0.2 table (fig5a.csv)
out = ROOT / "results" / "filament-radius"
report_only = False  # True: tables from the points on disk, run nothing
full = True  # False: the committed tables, figure and checks only

PARAMETERS = ("sweeps", "gds", "runs", "tables", "fig5_tables", "out", "report_only", "full")
SMALL = {"full": False}
OBS = ("U_over_U0", "N_over_N0")


def settings(**overrides):
    from fem_flag.studies import literate

    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Run

# %%
def run(p) -> dict:
    """Rows of the r_f sweep and of fig5a.toml (r_f = 0.2)."""
    from fem_flag.studies.figsweeps import sweep_rows

    common = {"runs": p.runs, "full": p.full, "report_only": p.report_only}
    rows = sweep_rows({"rf": p.sweeps["rf"]}, tables=p.tables, out=p.out, **common)
    rows |= sweep_rows({"rf02": p.sweeps["rf02"]}, tables=p.fig5_tables, out=p.out, copy=False, **common)
    return rows


# %% [markdown]
# ## Table

# %%
def table(p, rows: dict) -> dict:
    """Per Gd: one entry per filament radius (largest first) with N0, U0 and the dumbbells' values."""
    from fem_flag.studies.figsweeps import setting, value

    out = {}
    for name, rs in rows.items():
        for r in rs:
            gd = float(setting(r, p.sweeps[name], "polymer.Gd"))
            if not any(math.isclose(gd, g) for g in p.gds):
                continue
            e = {"r_f": float(setting(r, p.sweeps[name], "geometry.filament_radius")),
                 "h_body": float(setting(r, p.sweeps[name], "mesh.h_body")), "status": r["status"],
                 "reason": r.get("reason"), "wall_s": r.get("wall_seconds")}
            e["gamma"] = float(setting(r, p.sweeps[name], "polymer.gamma"))
            if r["status"] == "done":
                e["N0"], e["U0"] = float(r["N0"]), float(r["U0"])
                for o in OBS:
                    e[o], e[f"{o}_se"], e[f"{o}_reliable"] = value(r, o)
            out.setdefault(gd, []).append(e)
    for es in out.values():
        es.sort(key=lambda e: -e["r_f"])
        for e in es:
            if e["status"] == "done":
                e["polymer_torque_over_gamma"] = (e["N_over_N0"] - 1) / e["gamma"]
                e["polymer_torque_over_gamma_se"] = e["N_over_N0_se"] / e["gamma"]
    return {"points": [{"Gd": g, "radii": out.get(g, [])} for g in sorted(out)]}


def show(t: dict) -> None:
    print("r_f    h_body  Gd      N0 [η ω/k³]   U0 [ω/k]   N/N0                 U/U0                 (N/N0-1)/γ")
    for q in t["points"]:
        for e in q["radii"]:
            if e["status"] != "done":
                print(f"{e['r_f']:<6g} {e['h_body']:<7g} {q['Gd']:<7g} {e['status']}: {e['reason']}")
                continue
            cells = [f"{e[o]:.4f} ± {e[f'{o}_se']:.4f}{'' if e[f'{o}_reliable'] else '*'}" for o in ("N_over_N0", "U_over_U0")]
            print(f"{e['r_f']:<6g} {e['h_body']:<7g} {q['Gd']:<7g} {e['N0']:<13.4f} {e['U0']:<10.5f} "
                  f"{cells[0]:<20s} {cells[1]:<20s} {e['polymer_torque_over_gamma']:.3f} ± {e['polymer_torque_over_gamma_se']:.3f}")
    print("(* fewer than 30 independent samples: the error bar is an underestimate)")


# %% [markdown]
# ## Figure

# %%
def figure(t: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    for i, q in enumerate(t["points"]):
        done = [e for e in q["radii"] if e["status"] == "done"]
        for ax, key, se in ((axes[0], "polymer_torque_over_gamma", "polymer_torque_over_gamma_se"),
                            (axes[1], "U_over_U0", "U_over_U0_se")):
            ax.plot([e["r_f"] for e in done], [e[key] for e in done], "-", color=f"C{i}", label=f"Gd = {q['Gd']:g}")
            flag = "N_over_N0_reliable" if key.startswith("polymer") else f"{key}_reliable"
            for reliable in (True, False):  # hollow: fewer than 30 independent samples
                sel = [e for e in done if e[flag] == reliable]
                if sel:
                    ax.errorbar([e["r_f"] for e in sel], [e[key] for e in sel], yerr=[e[se] for e in sel], fmt="o",
                                color=f"C{i}", mfc=f"C{i}" if reliable else "white", capsize=3)
        if i == 0:
            axes[2].plot([e["r_f"] for e in done], [e["N0"] for e in done], "ks-", label="N0 (Newtonian)")
    axes[0].set_ylabel("(N/N$_0$ − 1)/γ  (polymer torque over η$_p$/η$_s$)")
    axes[1].set_ylabel("U/U$_0$")
    axes[1].axhline(1, color="k", lw=0.6)
    axes[2].set_ylabel("N$_0$ (η$_s$ω/k³ per period)")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("filament radius r$_f$ (1/k)")
        ax.legend(fontsize=8)
    fig.suptitle("Coupled helix, Hookean, De = 1, γ = 0.05, h$_{body}$ = 0.707 r$_f$: the trend with the "
                 "filament radius (hollow: n$_{eff}$ < 30)", fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# %% [markdown]
# ## Checks

# %%
def check(t: dict) -> dict:
    trend = {}
    for q in t["points"]:
        done = [e for e in q["radii"] if e["status"] == "done"]
        n0 = [e["N0"] for e in done]  # largest radius first
        assert all(a > b for a, b in itertools.pairwise(n0)), (q["Gd"], n0)  # a thinner filament needs less torque
        for e in done:  # dumbbells only add stress
            assert e["N_over_N0"] > 1 - 3 * e["N_over_N0_se"], (q["Gd"], e)
        trend[q["Gd"]] = [[e["r_f"], e.get("polymer_torque_over_gamma"), e.get("polymer_torque_over_gamma_se"),
                           e.get("U_over_U0"), e.get("U_over_U0_se")] if e["status"] == "done"
                          else [e["r_f"], e["status"]] for e in q["radii"]]
    assert any(len([e for e in q["radii"] if e["status"] == "done"]) >= 2 for q in t["points"]), t
    return {"trend": trend}


def main(**overrides) -> dict:
    p = settings(**overrides)
    rows = run(p)
    t = table(p, rows)
    show(t)
    png = figure(t, Path(p.out) / "filament_radius.png")
    checks = check(t)
    from fem_flag.io.results import write_json

    write_json({**t, "trend": {str(k): v for k, v in checks["trend"].items()}, "figure": png.name},
               Path(p.out) / "filament_radius.json")
    return {**t, **checks}


if __name__ == "__main__":
    from fem_flag.studies import literate

    literate.figure_cli(main, __doc__)
