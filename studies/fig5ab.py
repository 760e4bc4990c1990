"""The reference study's Fig. 5a and 5b: the polymer size and concentration dependence of the
coupled helix (Hookean dumbbells, two-way coupled Brownian dynamics).

Fig. 5a: U/U0 and N/N0 against the Gradient number Gd (dumbbell size over the flow length 1/k) at
De = 1, γ = 0.05, with the Oldroyd-B continuum (the Gd → 0 limit) as a line and the E. coli point
(De = 0.7, Gd = 0.34).  Fig. 5b: the polymer torque (N − N0)/N0 against γ at Gd = 0.55, De = 1,
with the apparent polymer viscosity γ (slope 1) as the dashed line.

Four sweep files (``studies/sweeps/fig5a.toml``, ``fig5b.toml``, ``fig5a-ecoli.toml``,
``fig5-oldroyd.toml``) are run by ``fem-flag sweep`` into ``--runs DIR/<file stem>`` (resumable: a
rerun only runs what is missing; killed points resume from their checkpoints); the tables and
figures go to ``studies/results/fig5/``::

    python studies/fig5ab.py --runs results            # ~1 h on 2 shared cores from nothing (measured: 47 min, beside other jobs)
    python studies/fig5ab.py --runs results --report   # tables, figures and checks from disk

Settings (coarse helix r_f = 0.2, box 6, h_body = 0.1414, h_far = 1; dt = 0.02; t = 40; 10⁴
dumbbells seeded in r < 3): on the dumbbell front ``studies/results/tradeoff/helix-coarse-hookean-t40``
(De 0.2) h_body 0.2, 0.14 and 0.1 give N/N0 within its standard error (0.00056) and dt 0.04 moves it
by 1.5σ (not resolved), so a point's error is its own standard error (n_eff from the
autocorrelation time; a point with fewer than 30 independent samples is drawn hollow).  The study's
filament is r_f = 10⁻³ on an immersed-boundary grid: ours is 200 times thicker, so its polymer
torque is made over a larger surface and at smaller gradients (see the README's Results).

Checks (physics): the smallest dumbbells (Gd = 0.0055) reproduce the Oldroyd-B continuum within 3
standard errors plus 0.1 γ (the polymer-free box corners, ~3 % of the polymer torque, and the
dumbbells' finite size); the polymer torque falls at large Gd (the largest Gd's N/N0 − 1 below half
the smallest's, U/U0 closer to 1); and in Fig. 5b the polymer torque is linear in γ (a line through
the origin fits within χ², p > 10⁻³) with a slope below 1 (the flagellum feels less than η_s + η_p).
"""

# %% [markdown]
# ## Parameters

# %%
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
sweeps = {"gd": ROOT / "sweeps" / "fig5a.toml", "gamma": ROOT / "sweeps" / "fig5b.toml",
          "ecoli": ROOT / "sweeps" / "fig5a-ecoli.toml", "oldroyd": ROOT / "sweeps" / "fig5-oldroyd.toml"}
runs = Path("results")  # the sweeps' directories: runs/<file stem>/
tables = ROOT / "results" / "fig5"  # the committed tables (<file stem>.csv, each sweep's sweep_combined.csv)
out = ROOT / "results" / "fig5"  # where the tables, figures and fig5ab.json are written
report_only = False  # True: the sweeps' tables from their points on disk, run nothing
full = True  # False: read the committed tables (no sweep), write the figures to out, run the checks

PARAMETERS = ("sweeps", "runs", "tables", "out", "report_only", "full")
# small settings (tests): the committed tables through the Table, Figure and Checks cells (seconds)
SMALL = {"full": False}


def settings(**overrides):
    from fem_flag.studies import literate

    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Run

# %%
from fem_flag.studies.figsweeps import value


def run_sweeps(p) -> dict:
    """Run (or only report) every sweep, copy its combined table to ``out``; the rows by name.
    With ``full`` False nothing runs: the rows are the committed tables'."""
    from fem_flag.studies.figsweeps import sweep_rows

    return sweep_rows(p.sweeps, runs=p.runs, tables=p.tables, out=p.out, full=p.full, report_only=p.report_only)


# %% [markdown]
# ## Table

# %%
OBS = ("U_over_U0", "N_over_N0")


def table(rows: dict) -> dict:
    def points(key, sel):
        pts = []
        for r in sel:
            if r.get("status") != "done":
                pts.append({key: r[f"polymer.{key}"], "status": r.get("status"), "reason": r.get("reason")})
                continue
            pt = {key: r[f"polymer.{key}"], "status": "done", "wall_s": r.get("wall_seconds")}
            for o in OBS:
                pt[o], pt[o + "_se"], pt[o + "_reliable"] = value(r, o)
            pts.append(pt)
        return sorted(pts, key=lambda q: q[key])

    ob = rows["oldroyd"][0]
    return {"fig5a": points("Gd", rows["gd"]), "fig5b": points("gamma", rows["gamma"]),
            "ecoli": points("Gd", rows["ecoli"]),
            "oldroyd": {o: value(ob, o)[0] for o in OBS} | {"De": ob["polymer.De"], "gamma": ob["polymer.gamma"]}}


def fit_through_origin(x, y, se) -> dict:
    """Weighted least squares y = s·x; slope, its standard error and the χ² p-value of the line."""
    from scipy import stats

    x, y, w = np.asarray(x), np.asarray(y), 1 / np.asarray(se) ** 2
    s = float(np.sum(w * x * y) / np.sum(w * x * x))
    s_se = float(1 / math.sqrt(np.sum(w * x * x)))
    chi2 = float(np.sum(w * (y - s * x) ** 2))
    return {"slope": s, "slope_se": s_se, "chi2": chi2, "dof": len(x) - 1,
            "p": float(stats.chi2.sf(chi2, len(x) - 1))}


def fig5b_points(t: dict) -> list[dict]:
    """Fig. 5b's points: its own sweep plus fig5a's Gd = 0.55 point (γ = 0.05, the same scene)."""
    extra = [dict(q, gamma=0.05) for q in t["fig5a"] if q["status"] == "done" and math.isclose(q["Gd"], 0.55)]
    return sorted([q for q in t["fig5b"] if q["status"] == "done"] + extra, key=lambda q: q["gamma"])


def show(t: dict) -> None:
    ob = t["oldroyd"]
    print(f"Oldroyd-B (De {ob['De']:g}, γ {ob['gamma']:g}): U/U0 = {ob['U_over_U0']:.4f}, N/N0 = {ob['N_over_N0']:.4f}")
    for key, pts in (("Gd", t["fig5a"]), ("Gd", t["ecoli"]), ("gamma", fig5b_points(t))):
        print(f"\n{key:>8s} {'U/U0':>18s} {'N/N0':>18s}  wall s")
        for q in pts:
            if q["status"] != "done":
                print(f"{q[key]:8.4g} {q['status']}: {q.get('reason')}")
                continue
            cells = [f"{q[o]:.4f} ± {q[o + '_se']:.4f}{'' if q[o + '_reliable'] else '*'}" for o in OBS]
            print(f"{q[key]:8.4g} {cells[0]:>18s} {cells[1]:>18s}  {q['wall_s']:.0f}")
    print("(* fewer than 30 independent samples: the error bar is an underestimate)")


# %% [markdown]
# ## Figure

# %%
def figures(t: dict, out: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    files = {}
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    gamma = t["oldroyd"]["gamma"]
    for ax, o, label in zip(axes, OBS, ("U/U$_0$ (swimming speed)", "N/N$_0$ (torque)")):
        pts = [q for q in t["fig5a"] if q["status"] == "done"]
        for reliable in (True, False):
            sel = [q for q in pts if q[o + "_reliable"] == reliable]
            if sel:
                ax.errorbar([q["Gd"] for q in sel], [q[o] for q in sel], yerr=[q[o + "_se"] for q in sel],
                            fmt="o", mfc="C0" if reliable else "white", color="C0", capsize=3,
                            label="Hookean dumbbells, De = 1" + ("" if reliable else " (n$_{eff}$ < 30)"))
        ax.plot(sorted(q["Gd"] for q in pts), [q[o] for q in sorted(pts, key=lambda q: q["Gd"])], "-", color="C0", lw=0.8)
        ax.axhline(t["oldroyd"][o], color="C1", ls="--", label="Oldroyd-B (Gd → 0), De = 1")
        ax.axhline(1.0, color="k", lw=0.8, label="Newtonian solvent")
        if o == "N_over_N0":
            ax.axhline(1 + gamma, color="grey", ls=":", label="1 + γ (apparent viscosity)")
        for q in t["ecoli"]:
            if q["status"] == "done":
                ax.errorbar([q["Gd"]], [q[o]], yerr=[q[o + "_se"]], fmt="s", color="k", capsize=3,
                            mfc="k" if q[o + "_reliable"] else "white",
                            label="E. coli: De = 0.7, Gd = 0.34" + ("" if q[o + "_reliable"] else " (n$_{eff}$ < 30)"))
        ax.set_xscale("log")
        ax.set_xlabel("Gd = $\\sqrt{3 k_BT/H}\\,k$ (dumbbell size × k)")
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    fig.suptitle(f"Fig. 5a: coupled helix (φ = 0.27π, r$_f$ = 0.2/k), γ = {gamma:g}; mean ± standard error")
    files["fig5a"] = out / "fig5a.png"
    fig.savefig(files["fig5a"], dpi=120)
    plt.close(fig)

    pts = fig5b_points(t)
    fig, ax = plt.subplots(figsize=(5, 4), constrained_layout=True)
    g = np.array([q["gamma"] for q in pts])
    y = np.array([q["N_over_N0"] - 1 for q in pts])
    se = np.array([q["N_over_N0_se"] for q in pts])
    rel = np.array([q["N_over_N0_reliable"] for q in pts], bool)
    for sel, tag in ((rel, ""), (~rel, " (n$_{eff}$ < 30)")):
        if sel.any():
            ax.errorbar(g[sel], y[sel], yerr=se[sel], fmt="o", color="C0", mfc="C0" if tag == "" else "white",
                        capsize=3, label="Hookean dumbbells, Gd = 0.55, De = 1" + tag)
    gg = np.linspace(0, max(g) * 1.05, 50)
    if len(pts) >= 2:
        f = fit_through_origin(g, y, se)
        ax.plot(gg, f["slope"] * gg, "-", color="C0", lw=0.8,
                label=f"fit (N−N$_0$)/N$_0$ = ({f['slope']:.3f} ± {f['slope_se']:.3f}) γ")
    ax.plot(gg, gg, "k--", label="γ (apparent polymer viscosity)")
    ax.set_xlabel("γ = η$_p$/η$_s$")
    ax.set_ylabel("(N − N$_0$)/N$_0$ (polymer torque)")
    ax.set_title("Fig. 5b: polymer torque against concentration\n(coupled helix, r$_f$ = 0.2/k; mean ± standard error)", fontsize=10)
    ax.legend(fontsize=7)
    files["fig5b"] = out / "fig5b.png"
    fig.savefig(files["fig5b"], dpi=120)
    plt.close(fig)
    return files


# %% [markdown]
# ## Checks

# %%
def check(t: dict) -> dict:
    gamma, ob = t["oldroyd"]["gamma"], t["oldroyd"]
    pts = [q for q in t["fig5a"] if q["status"] == "done"]
    assert len(pts) == len(t["fig5a"]) and len(pts) >= 8, [q for q in t["fig5a"] if q["status"] != "done"]
    small, large = pts[0], pts[-1]
    for o in OBS:  # Gd -> 0: the dumbbells are the Oldroyd-B fluid
        assert abs(small[o] - ob[o]) < 3 * small[o + "_se"] + 0.1 * gamma, (o, small[o], ob[o])
    # Gd large: the dumbbells span the flow's gradients and stop adding stress
    assert large["N_over_N0"] - 1 < 0.5 * (small["N_over_N0"] - 1), (small["N_over_N0"], large["N_over_N0"])
    assert abs(large["U_over_U0"] - 1) < abs(small["U_over_U0"] - 1) + 3 * large["U_over_U0_se"]
    b = fit_through_origin([q["gamma"] for q in fig5b_points(t)], [q["N_over_N0"] - 1 for q in fig5b_points(t)],
                           [q["N_over_N0_se"] for q in fig5b_points(t)])
    assert b["dof"] >= 3 and b["p"] > 1e-3, b  # linear in γ
    assert b["slope"] + 3 * b["slope_se"] < 1, b  # below the apparent viscosity
    return {"fig5b_fit": b}


def main(**overrides) -> dict:
    p = settings(**overrides)
    t = table(run_sweeps(p))
    show(t)
    files = figures(t, Path(p.out))
    checks = check(t)
    from fem_flag.io.results import write_json

    write_json({**t, **checks, "figures": {k: v.name for k, v in files.items()}}, Path(p.out) / "fig5ab.json")
    return t


if __name__ == "__main__":
    from fem_flag.studies import literate

    literate.figure_cli(main, __doc__)
