"""The reference study's Fig. 3: the swimming sheet (Case B) with two-way coupled Hookean dumbbells
against the Oldroyd-B sheet, over De = 0.1 … 5.

Fig. 3a: the quasi-steady U/U_N (mean ± standard error over the second half of each run; a point
with fewer than 30 independent samples drawn hollow) of the dumbbells and of the Oldroyd-B sheet;
Fig. 3b: the transients U(t)/U_N from rest; Fig. 3c: the time-averaged polymer distension
tr τ_p = τ_xx + τ_yy (by η_p ω) at De = 1 and 5, Oldroyd-B at the end of the run and dumbbells
averaged over the second half.  The sheet: b k = 0.4π, d k = 0.02π, walls at y = ±2π, γ = 1,
Gd = 0.089, transverse kinematics in the frame of the wave (:mod:`fem_flag.cases.sheet`); the
dumbbells of :mod:`fem_flag.polymer.sheet_coupled`.

Two sweep files (``studies/sweeps/fig3.toml``, ``fig3-oldroyd.toml``) are run by ``fem-flag sweep``
into ``--runs DIR/<file stem>``; the tables and figures go to ``studies/results/fig3/``::

    python studies/fig3.py --runs results            # the sweeps, then tables, figures, checks
    python studies/fig3.py --runs results --report   # tables, figures and checks from disk

Settings and what limits them are in the sweep files' comments: 5·10⁴ dumbbells seeded in
|y| < 2.5 without self-exclusion (with it, the runs blew up), t = 6 λ, h_body = 0.05.

Checks (what the committed tables must show, not the paper's agreement): every Oldroyd-B point
finished with U/U_N decreasing in De (the elastic slow-down); the dumbbells' transients start at
the Newtonian speed (|U/U_N − 1| < 5 standard deviations of the first tenth of the run at the
smallest De, whose polymer has not yet been stretched); and the dumbbell points that finished are
recorded with their standard errors.  The agreement with the Oldroyd-B sheet that the reference
study reports is *not* reached here (the "Measured" section of :mod:`fem_flag.polymer.sheet_coupled`:
a dumbbell-sized layer at the sheet, where bounce-back confines the connectors, carries a stress the
continuum does not have, and it loads the sheet directly); the table states the differences in
standard errors.
"""

# %% [markdown]
# ## Parameters

# %%
import json
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
sweeps = {"bd": ROOT / "sweeps" / "fig3.toml", "oldroyd": ROOT / "sweeps" / "fig3-oldroyd.toml"}
runs = Path("results")  # the sweeps' directories: runs/<file stem>/
tables = ROOT / "results" / "fig3"  # the committed tables (<file stem>.csv, fig3-transients.csv)
out = ROOT / "results" / "fig3"  # where the tables, figures and fig3.json are written
report_only = False  # True: the sweeps' tables from their points on disk, run nothing
full = True  # False: read the committed tables (no sweep), write the figures to out, run the checks
maps_de = (1.0, 5.0)  # De of the tr τ_p maps (Fig. 3c) [-]

PARAMETERS = ("sweeps", "runs", "tables", "out", "report_only", "full", "maps_de")
# small settings (tests): the committed tables through the Table, Figure and Checks cells (seconds)
SMALL = {"full": False}


def settings(**overrides):
    from fem_flag.studies import literate

    return literate.settings(globals(), PARAMETERS, overrides)


def _fig5ab():
    """The sibling script (studies/ is not a package): its table reader and sweep runner."""
    from fem_flag.studies import literate

    return literate.sibling(__file__, "fig5ab")


# %% [markdown]
# ## Run

# %%
def _points(p, name: str):
    """(De, point directory) of a sweep's points."""
    from fem_flag.sweep.spec import load_sweep

    d = Path(p.runs) / Path(p.sweeps[name]).stem / "points"
    return [(float(q.values["polymer.De"]), d / q.hash) for q in load_sweep(p.sweeps[name]).points]


def transients(p) -> list[dict]:
    """U/U_N(t) of every finished point, every 5th step (from the points' results.json)."""
    rows = []
    for name in ("bd", "oldroyd"):
        for de, d in _points(p, name):
            f = d / "results.json"
            if not f.exists():
                continue
            s = json.loads(f.read_text()).get("series") or {}
            t, u = s.get("t", []), s.get("U_over_U_N", [])
            rows += [{"model": name, "De": de, "t": t[i], "U_over_U_N": u[i]} for i in range(0, len(t), 5)]
    return rows


def maps(p) -> dict:
    """(model, De) -> (points (n, 2), triangles, tr τ_p at the vertices) from the points' fields.vtu."""
    import meshio

    out = {}
    for name in ("bd", "oldroyd"):
        for de, d in _points(p, name):
            f = d / "fields.vtu"
            if any(math.isclose(de, m) for m in p.maps_de) and f.exists():
                m = meshio.read(f)
                out[(name, de)] = (m.points[:, :2], m.cells_dict["triangle"], np.asarray(m.point_data["tau_p_trace"]))
    return out


def run_sweeps(p) -> tuple[dict, list[dict], dict]:
    """The sweeps (run or read), the combined tables by name, the transients and (full) the maps."""
    import csv

    rows = _fig5ab().run_sweeps(p)
    tr_csv = Path(p.tables) / "fig3-transients.csv"
    mp = {}
    if p.full:
        tr = transients(p)
        Path(p.out).mkdir(parents=True, exist_ok=True)
        tr_csv = Path(p.out) / "fig3-transients.csv"
        with tr_csv.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=["model", "De", "t", "U_over_U_N"])
            w.writeheader()
            w.writerows(tr)
        mp = maps(p)
    from fem_flag.studies.figsweeps import read_csv

    tr = read_csv(tr_csv)
    return rows, tr, mp


# %% [markdown]
# ## Table

# %%
def table(rows: dict) -> dict:
    """Per model, the points sorted by De: U/U_N, its standard error and reliability, or the reason."""
    value = _fig5ab().value
    out = {}
    for name, sel in rows.items():
        pts = []
        for r in sel:
            pt = {"De": r["polymer.De"], "status": r.get("status"), "reason": r.get("reason"),
                  "wall_s": r.get("wall_seconds")}
            if r.get("status") == "done":
                pt["U"], pt["U_se"], pt["U_reliable"] = value(r, "U_over_U_N")
            pts.append(pt)
        out[name] = sorted(pts, key=lambda q: q["De"])
    ob = {q["De"]: q for q in out["oldroyd"] if q["status"] == "done"}
    for q in out["bd"]:
        o = ob.get(q["De"])
        if q["status"] == "done" and o is not None and q["U_se"] and q["U_se"] > 0:
            q["minus_oldroyd"] = q["U"] - o["U"]
            q["sigmas"] = (q["U"] - o["U"]) / q["U_se"]
    return out


def show(t: dict) -> None:
    print(f"{'De':>5s} {'Oldroyd-B U/U_N':>16s} {'dumbbells U/U_N':>20s} {'BD − OB':>9s} {'σ':>6s}")
    ob = {q["De"]: q for q in t["oldroyd"]}
    for q in t["bd"]:
        o = ob.get(q["De"], {})
        oc = f"{o['U']:.4f}" if o.get("status") == "done" else str(o.get("status"))
        if q["status"] == "done":
            bc = f"{q['U']:.4f} ± {q['U_se']:.4f}{'' if q['U_reliable'] else '*'}"
            diff = f"{q.get('minus_oldroyd', float('nan')):+.4f} {q.get('sigmas', float('nan')):+6.1f}"
        else:
            bc, diff = f"{q['status']}: {q.get('reason')}", ""
        print(f"{q['De']:5.2g} {oc:>16s} {bc:>20s} {diff}")
    print("(* fewer than 30 independent samples: the error bar is an underestimate)")


# %% [markdown]
# ## Figure

# %%
def figures(t: dict, tr: list[dict], mp: dict, out: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    files = {}
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    ob = [q for q in t["oldroyd"] if q["status"] == "done"]
    a.plot([q["De"] for q in ob], [q["U"] for q in ob], "s-", color="C1", label="Oldroyd-B")
    bd = [q for q in t["bd"] if q["status"] == "done"]
    for reliable in (True, False):
        sel = [q for q in bd if q["U_reliable"] == reliable]
        if sel:
            a.errorbar([q["De"] for q in sel], [q["U"] for q in sel], yerr=[q["U_se"] for q in sel], fmt="o",
                       color="C0", mfc="C0" if reliable else "white", capsize=3,
                       label="Hookean dumbbells, Gd = 0.089" + ("" if reliable else " (n$_{eff}$ < 30)"))
    a.axhline(1.0, color="k", lw=0.8)
    a.set_xscale("log")
    a.set_xlabel("De = λω")
    a.set_ylabel("U/U$_N$ (quasi-steady)")
    a.set_title("(a) swimming speed, γ = 1")
    a.legend(fontsize=7)
    des = sorted({r["De"] for r in tr})
    for i, de in enumerate(des):
        for name, ls in (("oldroyd", "-"), ("bd", ":")):
            s = [r for r in tr if r["model"] == name and r["De"] == de]
            if s:
                b.plot([r["t"] / de for r in s], [r["U_over_U_N"] for r in s], ls, color=f"C{i}", lw=1,
                       label=f"De = {de:g}" if name == "oldroyd" else None)
    b.set_xlabel("t/λ")
    b.set_ylabel("U(t)/U$_N$")
    b.set_title("(b) transients: Oldroyd-B (solid), dumbbells (dotted)")
    b.legend(fontsize=7)
    files["fig3ab"] = out / "fig3ab.png"
    fig.savefig(files["fig3ab"], dpi=120)
    plt.close(fig)
    if mp:
        des = sorted({k[1] for k in mp})
        fig, axes = plt.subplots(len(des), 2, figsize=(11, 2.6 * len(des)), constrained_layout=True, squeeze=False)
        for row, de in zip(axes, des):
            vals = [mp[k][2] for k in (("oldroyd", de), ("bd", de)) if k in mp]
            hi = max(np.nanpercentile(np.abs(v[np.isfinite(v)]), 99.5) for v in vals)
            lo = min(0.0, min(np.nanmin(v) for v in vals))
            for ax, name in zip(row, ("oldroyd", "bd")):
                if (name, de) not in mp:
                    ax.set_axis_off()
                    continue
                pts, tri, v = mp[(name, de)]
                im = ax.tripcolor(pts[:, 0], pts[:, 1], tri, np.where(np.isfinite(v), v, lo), shading="gouraud",
                                  cmap="viridis", vmin=lo, vmax=hi)
                ax.set_ylim(-2.5, 2.5)
                ax.set_aspect("equal")
                ax.set_title(f"{'Oldroyd-B (end of run)' if name == 'oldroyd' else 'dumbbells (2nd half)'}, "
                             f"De = {de:g}: tr τ$_p$ by η$_p$ω", fontsize=9)
            fig.colorbar(im, ax=list(row), shrink=0.9)
        files["fig3c"] = out / "fig3c.png"
        fig.savefig(files["fig3c"], dpi=110)
        plt.close(fig)
    return files


# %% [markdown]
# ## Checks

# %%
def check(t: dict, tr: list[dict]) -> dict:
    ob = t["oldroyd"]
    assert all(q["status"] == "done" for q in ob) and len(ob) >= 3, [q for q in ob if q["status"] != "done"]
    U = [q["U"] for q in ob]
    assert all(u1 < u0 for u0, u1 in zip(U, U[1:])) and U[-1] < 1, U  # the elastic slow-down grows with De
    bd = [q for q in t["bd"] if q["status"] == "done"]
    assert bd, "no dumbbell point finished"
    assert all(q["U_se"] is not None and q["U_se"] > 0 for q in bd)
    de0 = min(q["De"] for q in bd)
    s = np.array([r["U_over_U_N"] for r in tr if r["model"] == "bd" and r["De"] == de0])
    head = s[: max(4, s.size // 10)]
    assert abs(head[0] - 1) < 5 * head.std(ddof=1) + 1e-3, (head[0], head.std())  # starts Newtonian
    return {"failed_bd": [q for q in t["bd"] if q["status"] != "done"]}


def main(**overrides) -> dict:
    p = settings(**overrides)
    rows, tr, mp = run_sweeps(p)
    t = table(rows)
    show(t)
    files = figures(t, tr, mp, Path(p.out))
    checks = check(t, tr)
    from fem_flag.io.results import write_json

    write_json({**t, **checks, "figures": {k: v.name for k, v in files.items()}}, Path(p.out) / "fig3.json")
    return t


if __name__ == "__main__":
    from fem_flag.studies import literate

    literate.figure_cli(main, __doc__)
