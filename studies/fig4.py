"""The reference study's Fig. 4b–d: the small-Gd helix (Gd = 0.0055) with Hookean dumbbells against
both Oldroyd-B forms over De = 0.1–2.

Points: dumbbells at De 0.1 and 0.5 with 4·10⁴ and at 0.2 and 0.5 with 1.6·10⁵
(``studies/sweeps/fig4-bd.toml``), 0.2 with 4·10⁴ (``fig6-de02-n40k.toml``: with 10⁴ the point ran
away), 0.5 and 2 with 10⁴ (``fig5cd.toml``), 1 with 10⁴ (``fig5a.toml``), and 0.5 and 0.2 with 4·10⁴
and the second-order step (``fig4-bd-it2.toml``, polymer.iterations 2), the same with the grad-div
term g = 3 (``fig4-bd-gd.toml``, flow.grad_div), all with fig5a.toml's coarse helix (r_f = 0.2, box 6, h_body 0.1414), γ = 0.05, dt 0.02, t = 40,
dumbbells seeded in the cylinder r < 3 that the square box holds (the study seeds its whole box:
the corners outside r = 3 carry ~3 % of the continuum's polymer torque, fig5ab.py).  Oldroyd-B:
the stress form (BDF2) at De 0.1, 0.2, 0.5, 1, 2 and the log-conformation form (first order) at
De 0.2, 1, 2 (``fig4-oldroyd.toml``; the log form at De 1 is ``fig5-oldroyd.toml``'s), dt 0.025, from
rest to t = 4–15 (growing with De), the continuum in the whole box.  Transients of N/N0 and U/U0, and the dumbbells' tr τ_p map at
De = 0.5 (the Oldroyd-B map is not drawn: the sweep points keep no fields)::

    python studies/fig4.py --runs results            # runs what is missing (~1 h on 2 cores), then as --report
    python studies/fig4.py --runs results --report   # tables, figure and checks from disk

The torque trend with De.  In the small-amplitude (linear viscoelastic) limit the rotating helix's
velocity at a fixed point is a travelling wave, a sum of harmonics n ω (n = 0, 1, 2, …), and each
harmonic sees the complex viscosity η_s + η_p/(1 + i n De): the polymer torque is
γ Σ w_n/(1 + n² De²) (w_n ≥ 0 each harmonic's share of the Newtonian dissipation), which can only
fall with De.  An increase with De therefore needs the nonlinear (finite-strain) response; the
table gives our Oldroyd-B and dumbbell values at this helix's finite amplitude to decide it.

Checks (physics): the dumbbells are the Oldroyd-B fluid in the limit of many dumbbells: at each
De ≤ 1 run with two or more ensemble sizes N, the 1/N extrapolation of N/N0 and U/U0 (a bias of the
mean from the flow's fluctuations is O(1/N); with three sizes the 1/N law must fit, χ² p > 10⁻³)
matches the stress form within 3 standard errors plus 0.1 γ (fig5ab.py's bound: the unseeded
corners and the dumbbells' size); single-ensemble points are reported with their gap, not asserted
(the comparison at the largest N alone failed at De 0.2 and 0.5: the Results section); points
with the second-order step and the grad-div term g = 3 (``fig4-bd-gd.toml``: neither cause of the
near-surface loss, ``advection_order.py``) match the stress form within the same bound without
extrapolation; the second-order points without the term (``fig4-bd-it2.toml``) are recorded (at
De 0.2 their torque drifts down, 0.018 below the continuum); the two Oldroyd-B
forms' polymer torques agree within 10 % at De ≤ 1 (the log form's first-order splitting error at
dt 0.025: measured on the sheet at dt 0.05 as ≤ 0.6 % of U at De ≤ 1, i.e. a few % of the polymer
part); at the smallest De the continuum is close to its Newtonian limit η_s + η_p, N/N0 → 1 + γ and
U/U0 → 1, with departures first order in De: |(N/N0 − 1)/γ − 1| < 2 De and |U/U0 − 1| < 2 De γ.
"""

# %% [markdown]
# ## Parameters

# %%
import csv
import json
import math
import textwrap
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parent
SW = ROOT / "sweeps"
bd_sweeps = {"fig4-bd": SW / "fig4-bd.toml", "fig6-de02-n40k": SW / "fig6-de02-n40k.toml",
             "fig4-bd-it2": SW / "fig4-bd-it2.toml",  # the second-order step (polymer.iterations 2)
             "fig4-bd-gd": SW / "fig4-bd-gd.toml"}  # the second-order step and the grad-div term g = 3
fig5_sweeps = {"fig5a": SW / "fig5a.toml", "fig5cd": SW / "fig5cd.toml", "fig5-oldroyd": SW / "fig5-oldroyd.toml"}
oldroyd_sweep = SW / "fig4-oldroyd.toml"
gd = 0.0055  # the small-Gd helix [-]
map_de = 0.5  # the De of the tr τ_p map [-]
every = 10  # transients.csv keeps every 10th step [-]
runs = Path("results")
tables = ROOT / "results" / "fig4"
fig5_tables = ROOT / "results" / "fig5"
out = ROOT / "results" / "fig4"
report_only = False
full = True  # False: the committed tables, figure and checks only

PARAMETERS = ("bd_sweeps", "fig5_sweeps", "oldroyd_sweep", "gd", "map_de", "every", "runs", "tables", "fig5_tables",
              "out", "report_only", "full")
SMALL = {"full": False}
OBS = ("U_over_U0", "N_over_N0")


def settings(**overrides):
    from fem_flag.studies import literate

    return literate.settings(globals(), PARAMETERS, overrides)


def _study(name: str):
    """A sibling study script (studies/ is not a package)."""
    from fem_flag.studies import literate

    return literate.sibling(__file__, name)


# %% [markdown]
# ## Run

# %%
def run(p) -> dict:
    from fem_flag.studies.figsweeps import point_dirs, sweep_rows

    common = {"runs": p.runs, "full": p.full, "report_only": p.report_only}
    rows = sweep_rows({**p.bd_sweeps, "fig4-oldroyd": p.oldroyd_sweep}, tables=p.tables, out=p.out, **common)
    rows |= sweep_rows(p.fig5_sweeps, tables=p.fig5_tables, out=p.out, copy=False, **common)
    if p.full:
        with (Path(p.out) / "transients.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["model", "De", "t", "U_over_U0", "N_over_N0"])
            paths = {**p.bd_sweeps, **p.fig5_sweeps, "fig4-oldroyd": p.oldroyd_sweep}
            for path in paths.values():
                for values, d in point_dirs(Path(p.runs) / Path(path).stem):
                    if not (d / "results.json").exists():
                        continue
                    r = json.loads((d / "results.json").read_text())
                    pol = r["scene"]["polymer"]
                    if pol["model"] == "hookean" and not math.isclose(pol["Gd"], p.gd):
                        continue
                    model = (("log" if pol["log_conformation"] else "stress") if pol["model"] == "oldroyd-b"
                             else "bd" if pol["dumbbells"] == 10_000 else f"bd N={pol['dumbbells']}")
                    model += " it2" if pol["model"] == "hookean" and pol["iterations"] == 2 else ""
                    model += " gd" if r["scene"]["flow"].get("grad_div", 0) > 0 else ""
                    s = r["series"]
                    for k in range(0, len(s["t"]), p.every):
                        w.writerow([model, pol["De"], s["t"][k], s["U_over_U0"][k], s["N_over_N0"][k]])
        maps = SimpleNamespace(sweeps={"bd": p.fig5_sweeps["fig5cd"]}, gds=[p.gd], runs=p.runs, tables=p.tables,
                               out=p.out, report_only=True)
        _study("fig6").gather(maps)
    return rows


def transients(path: Path) -> dict:
    out: dict = {}
    with path.open(newline="") as fh:
        for r in csv.DictReader(fh):
            d = out.setdefault((r["model"], float(r["De"])), {"t": [], "U_over_U0": [], "N_over_N0": []})
            for k in d:
                d[k].append(float(r[k]))
    return {k: {q: np.array(v) for q, v in d.items()} for k, d in out.items()}


# %% [markdown]
# ## Table

# %%
def table(p, rows: dict) -> dict:
    """Per De: the dumbbell points (one per ensemble size N) and the Oldroyd-B values of both forms."""
    from fem_flag.studies.figsweeps import setting, value

    paths = {**p.bd_sweeps, **p.fig5_sweeps, "fig4-oldroyd": p.oldroyd_sweep}
    pts: dict = {}
    for name in (*p.bd_sweeps, "fig5a", "fig5cd"):
        for r in rows[name]:
            if not math.isclose(setting(r, paths[name], "polymer.Gd"), p.gd):
                continue
            de = float(setting(r, paths[name], "polymer.De"))
            b = {"N": int(setting(r, paths[name], "polymer.dumbbells")), "status": r["status"],
                 "reason": r.get("reason"), "sweep": name, "wall_s": r.get("wall_seconds"),
                 "iterations": int(setting(r, paths[name], "polymer.iterations") or 1),
                 "grad_div": float(setting(r, paths[name], "flow.grad_div") or 0.0)}
            if r["status"] == "done":
                for o in OBS:
                    b[o], b[f"{o}_se"], b[f"{o}_reliable"] = value(r, o)
            pts.setdefault(de, {"De": de, "bd": []})["bd"].append(b)
    for name in ("fig4-oldroyd", "fig5-oldroyd"):
        for r in rows[name]:
            form = "log" if str(setting(r, paths[name], "polymer.log_conformation")) == "True" else "stress"
            de = float(setting(r, paths[name], "polymer.De"))
            q = pts.setdefault(de, {"De": de, "bd": []})
            q[f"{form}_status"] = r["status"]
            for o in OBS:
                q[f"{form}_{o}"] = value(r, o)[0] if r["status"] == "done" else math.nan
    for q in pts.values():
        q["bd"].sort(key=lambda b: b["N"])
    return {"gd": p.gd, "points": [pts[k] for k in sorted(pts)]}


def show(t: dict) -> None:
    print(f"Gd = {t['gd']:g}: Oldroyd-B (stress form, log form), then the dumbbells (N: value ± s.e.)")
    for q in t["points"]:
        for o in ("N_over_N0", "U_over_U0"):
            ob = "  ".join(f"{q.get(f'{f}_{o}', math.nan):.4f}" for f in ("stress", "log"))
            bd = []
            for b in q["bd"]:
                if b["status"] == "done":
                    star = "" if b[f"{o}_reliable"] else "*"
                    tag = (" it2" if b["iterations"] == 2 else "") + (f" g{b['grad_div']:g}" if b["grad_div"] else "")
                    bd.append(f"{b['N']:.2g}{tag}: {b[o]:.4f} ± {b[f'{o}_se']:.4f}{star}")
                else:
                    bd.append(f"{b['N']:.2g}: {b['status']} ({b['reason']})")
            print(f"De {q['De']:4g} {o:>9s}: {ob}   " + "; ".join(bd))
    print("(* fewer than 30 independent samples: the error bar is an underestimate)")


# %% [markdown]
# ## Figure

# %%
def figure(p, t: dict, tr: dict, maps: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f6 = _study("fig6")
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5), constrained_layout=True)
    pts = t["points"]
    for col, (o, label) in enumerate(zip(OBS, ("U/U$_0$", "N/N$_0$"))):
        ax = axes[0, col]
        for f, mk in (("stress", "-s"), ("log", "--^")):
            sel = [q for q in pts if np.isfinite(q.get(f"{f}_{o}", math.nan))]
            ax.plot([q["De"] for q in sel], [q[f"{f}_{o}"] for q in sel], mk, ms=4,
                    label=f"Oldroyd-B, {'stress form (BDF2)' if f == 'stress' else 'log-conformation (1st order)'}")
        for n_dumb, mk in ((10_000, "o"), (40_000, "D"), (160_000, "s")):
            for reliable in (True, False):
                sel = [(q["De"], b) for q in pts for b in q["bd"] if b["N"] == n_dumb and b["iterations"] == 1
                       and not b["grad_div"] and b["status"] == "done" and b[f"{o}_reliable"] == reliable]
                if sel:
                    ax.errorbar([d for d, _ in sel], [b[o] for _, b in sel], yerr=[b[f"{o}_se"] for _, b in sel],
                                fmt=mk, color="k", mfc="k" if reliable else "white", capsize=3,
                                label=f"Hookean dumbbells, Gd = {t['gd']:g}, N = {n_dumb:.2g}"
                                + ("" if reliable else " (n$_{eff}$ < 30)"))
        for gdv, mk, colour, what in ((0.0, "*", "C3", "second-order step (iterations 2)"),
                                   (3.0, "P", "C2", "second-order step and grad-div g = 3")):
            sel = [(q["De"], b) for q in pts for b in q["bd"]
                   if b["iterations"] == 2 and b["grad_div"] == gdv and b["status"] == "done"]
            if sel:
                ax.errorbar([d for d, _ in sel], [b[o] for _, b in sel], yerr=[b[f"{o}_se"] for _, b in sel], fmt=mk,
                            ms=9, color=colour, capsize=3, label=f"Hookean dumbbells, Gd = {t['gd']:g}, {what}")
        if o == "N_over_N0":
            ax.axhline(1.05, color="grey", ls=":", label="1 + γ (De → 0)")
        ax.axhline(1.0, color="k", lw=0.6)
        ax.set_xscale("log")
        ax.set_xlabel("De = λ$_H$ω")
        ax.set_ylabel(label)
        ax.set_title(f"(b) quasi-steady {label} against De", fontsize=9)
        ax.legend(fontsize=7)
        ax = axes[1, col]
        des = sorted({de for (m, de) in tr})
        for i, de in enumerate(des):
            for m in sorted(m for (m, d) in tr if d == de):  # bd (10⁴ dumbbells), bd N=…, stress, log
                ls, lw = {"stress": ("--", 0.9), "log": (":", 0.9), "bd": ("-", 0.6),
                          "bd N=40000": ("-.", 1.0), "bd N=40000 it2": ("-", 2.0),
                          "bd N=40000 it2 gd": ("-", 3.0)}.get(m, ("-", 1.6))  # thickest: it2 with grad-div
                ax.plot(tr[(m, de)]["t"], tr[(m, de)][o], ls, color=f"C{i}", lw=lw, label=f"{m}, De = {de:g}")
        ax.set_xlabel("t (1/ω)")
        ax.set_ylabel(label)
        ax.set_title(f"(c) transients of {label}\n(bd: 10⁴ dumbbells, bd N: more; stress, log: Oldroyd-B)", fontsize=9)
        ax.legend(fontsize=6, ncol=3)
    ax = axes[0, 2]
    m = next((v for (_, g, _), v in maps.items() if math.isclose(g, t["gd"]) and math.isclose(v["De"], p.map_de)), None)
    if m is None:
        ax.text(0.5, 0.5, "not run", ha="center", transform=ax.transAxes)
    else:
        m = f6.coarsen(m, 2)
        v = np.ma.masked_invalid(np.where(m["count"] > 0, m["trace"], np.nan).T)
        lo, hi = np.nanpercentile(v.filled(np.nan), [0.5, 99.5])
        im = ax.pcolormesh(m["edges"], m["edges"], v, cmap="viridis", vmin=lo, vmax=hi)
        _, _, (g, h, inside) = f6.geometry(m)
        ax.contour(g, h, inside.T.astype(float), levels=[0.5], colors="w", linewidths=1.0)
        fig.colorbar(im, ax=ax, shrink=0.9).set_label("tr τ$_p$ / (η$_p$ω)")
        ax.set_xlim(-2, 2)
        ax.set_ylim(-2, 2)
        ax.set_aspect("equal")
    ax.set_xlabel("y' (1/k)")
    ax.set_ylabel("z' (1/k)")
    ax.set_title(f"(d) dumbbells' tr τ$_p$, De = {p.map_de:g}, Gd = {t['gd']:g} (helical symmetry, bins 0.1/k)", fontsize=9)
    axes[1, 2].axis("off")
    failed = [f"De {q['De']:g}, N = {b['N']:.2g}: {b['reason'] or b['status']}" for q in t["points"] for b in q["bd"]
              if b["status"] != "done"]
    if failed:  # the dumbbell points that did not finish, and why
        axes[1, 2].text(0, 1, "dumbbell points not drawn:\n" + "\n".join(textwrap.fill(f, 60) for f in failed),
                        va="top", fontsize=8, transform=axes[1, 2].transAxes)
    fig.suptitle("Fig. 4b–d: small-Gd helix (φ = 0.27π, r$_f$ = 0.2/k, γ = 0.05), dumbbells against Oldroyd-B", fontsize=11)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# %% [markdown]
# ## Checks

# %%
def check(t: dict) -> dict:
    from scipy.stats import chi2 as chi2_dist

    from fem_flag.studies.figsweeps import extrapolate_in_inverse_n

    g = 0.05
    pts = t["points"]
    limits, second = {}, {}
    for q in pts:
        finite = np.isfinite(q.get("stress_N_over_N0", math.nan))
        if q["De"] <= 1 and finite:
            for o in OBS:  # the dumbbells at N → ∞ are the continuum at small Gd
                e = extrapolate_in_inverse_n([(b["N"], b[o], b[f"{o}_se"]) for b in q["bd"]
                                              if b["status"] == "done" and b["iterations"] == 1])
                if e is None:
                    continue
                limits[f"De {q['De']:g} {o}"] = e
                assert abs(e["value"] - q[f"stress_{o}"]) < 3 * e["se"] + 0.1 * g, (q["De"], o, e, q[f"stress_{o}"])
                if e["dof"] > 0:  # the 1/N law itself (chi² p > 1e-3)
                    assert chi2_dist.sf(e["chi2"], e["dof"]) > 1e-3, (q["De"], o, e)
            for b in q["bd"]:  # the second-order step: the continuum within the same bound, no extrapolation
                if b["iterations"] == 2 and b["status"] == "done":
                    for o in OBS:
                        key = f"De {q['De']:g} {o}" + (f" grad-div {b['grad_div']:g}" if b["grad_div"] else "")
                        second[key] = [b[o], b[f"{o}_se"], q[f"stress_{o}"]]
                        if b["grad_div"] > 0:  # asserted with grad-div only (without: recorded, README)
                            assert abs(b[o] - q[f"stress_{o}"]) < 3 * b[f"{o}_se"] + 0.1 * g, (q["De"], o, b, q[f"stress_{o}"])
        if q["De"] <= 1 and finite and np.isfinite(q.get("log_N_over_N0", math.nan)):
            ps, pl = q["stress_N_over_N0"] - 1, q["log_N_over_N0"] - 1
            assert abs(ps - pl) < 0.1 * abs(ps), q  # the two forms agree to the log form's splitting error
    assert limits, "no De ≤ 1 with two ensemble sizes"
    lo = next(q for q in pts if np.isfinite(q.get("stress_N_over_N0", math.nan)))
    assert abs((lo["stress_N_over_N0"] - 1) / g - 1) < 2 * lo["De"], lo  # the Newtonian limit η_s + η_p
    assert abs(lo["stress_U_over_U0"] - 1) < 2 * lo["De"] * g, lo
    trend = [(q["De"], (q["stress_N_over_N0"] - 1) / g) for q in pts if np.isfinite(q.get("stress_N_over_N0", math.nan))]
    gaps = [{"De": q["De"], "N": b["N"], "gap": b["N_over_N0"] - q["stress_N_over_N0"], "se": b["N_over_N0_se"]}
            for q in pts for b in q["bd"] if b["status"] == "done" and np.isfinite(q.get("stress_N_over_N0", math.nan))]
    return {"oldroyd_polymer_torque_over_gamma": trend, "bd_minus_oldroyd_torque": gaps, "bd_infinite_N": limits,
            "bd_second_order": second}


def main(**overrides) -> dict:
    p = settings(**overrides)
    rows = run(p)
    src = Path(p.out) if p.full else Path(p.tables)
    t = table(p, rows)
    show(t)
    png = figure(p, t, transients(src / "transients.csv"), _study("fig6").load(src / "maps.h5"), Path(p.out) / "fig4.png")
    from fem_flag.studies import literate

    return literate.checked(t, check, Path(p.out) / "fig4.json", figure=png.name)


if __name__ == "__main__":
    from fem_flag.studies import literate

    literate.figure_cli(main, __doc__)
