"""The reference study's Fig. 8a/b: the spheroidal cell body (minor/major semi-axis 0.35) in the
dilute solution of Hookean dumbbells, two-way coupled.

Torque N/N0 of the body rotating about its axis (x-periodic 4 × 10 × 10 box, De = λ_H Ω = 0.5,
``studies/sweeps/fig8-rotation.toml``) and drag D/D0 of the body translating along it between
no-slip walls (12 × 5 × 5 box, De = λ_H U/b = 0.2, the study's Wi = λ_H U/a = 0.57,
``fig8-translation.toml``; its two smallest Gd with 8·10⁴ dumbbells, ``fig8-translation-n80k.toml``:
with 2·10⁴ they blew up), γ = 0.05, against Gd; the Oldroyd-B torque (``fig8-oldroyd.toml``) as
the Gd → 0 line.  **Gd axis:** the scenes' Gd is in units of the major semi-axis b; the study's
(and this figure's) is over the minor semi-axis a = 0.35 b, Gd_a = Gd/0.35.  The E. coli body point
is Gd_a = 0.27 (the study's value for a 1 μm-wide body), on this a/b = 0.35 body as in the study::

    python studies/fig8ab.py --runs results            # runs what is missing (~50 min on 2 cores), then as --report
    python studies/fig8ab.py --runs results --report   # tables, figure and checks from disk

Settings: h_body 0.1 (3.5 elements across the minor semi-axis; N/N0 and D/D0 are against the same
mesh's N0 and D0, so the mesh error of the Newtonian values cancels to first order), 2·10⁴
dumbbells (rotation: seeded in r < 3, where the rotating body's shear rate has fallen to 10⁻³ of
the surface's; translation: the whole box, with inflow recycling), dt 0.02, t = 40.

The critical Gd (the polymer torque, or drag, falls below 90 % of its plateau, the mean of the two
smallest Gd; log-log interpolation, 95 % interval from the points' errors) is computed as for the
flagellum in ``fig5cd.py`` and compared with the flagellum's at De = 0.5 (``fig5cd.json``, Gd over
1/k).

The Euler step with the plain Taylor–Hood velocity empties the layer next to the rotating body
(README, the near-surface loss; ``advection_order.py``): the five smallest Gd (to Gd_a 0.6) are
rerun with the corrector (``polymer.iterations`` 2) and the grad-div term g = 3 (``flow.grad_div``),
``fig8-rotation-gd.toml``, drawn as red diamonds, and so is the flagellum at De 0.5 and 1
(``fig5cd-gd.toml``, Gd 0.0055–0.55, 4·10⁴ dumbbells; De 1 for the critical Gd's trend with De).
The critical Gd is given for both steps: of the Euler points (body here, flagellum in
``fig5cd.py``) and of the consistent ones (both here), each pair like with like.

Checks (physics): the smallest dumbbells with the corrector and the grad-div term reproduce the
Oldroyd-B torque within 3 standard errors plus 0.1 γ (as in fig5ab.py: the dumbbells' finite size,
and the unseeded box outside r = 3; the Euler points extrapolated in 1/N over 2·10⁴ and 8·10⁴,
``fig8-rotation-n80k.toml``, stay 0.014 below it and are recorded, not asserted); the
polymer torque and drag fall at large Gd (the largest Gd's N/N0 − 1 and D/D0 − 1 below half the
smallest's); both stay above the solvent's (N/N0, D/D0 > 1 − 3σ: dumbbells only add stress).
"""

# %% [markdown]
# ## Parameters

# %%
import csv
import json
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
sweeps = {"rotation": ROOT / "sweeps" / "fig8-rotation.toml",
          "rotation_n80k": ROOT / "sweeps" / "fig8-rotation-n80k.toml",  # the smallest Gd's N → ∞ trend
          "translation": ROOT / "sweeps" / "fig8-translation.toml",
          "translation_n80k": ROOT / "sweeps" / "fig8-translation-n80k.toml",  # the reruns of two runaways
          "oldroyd": ROOT / "sweeps" / "fig8-oldroyd.toml",
          # the five smallest Gd with the corrector and the grad-div term (the near-surface loss fixed)
          "consistent": ROOT / "sweeps" / "fig8-rotation-gd.toml",
          # the flagellum at De 0.5 with the same step (its critical Gd, like for like)
          "flagellum_consistent": ROOT / "sweeps" / "fig5cd-gd.toml"}
minor = 0.35  # the minor semi-axis a over the major b: the study's Gd_a = Gd / minor [-]
ecoli_gd_a = 0.27  # the E. coli body's Gd_a (the study's) [-]
flagellum = ROOT / "results" / "fig5" / "fig5cd.json"  # the flagellum's critical Gd (De 0.5)
every = 10  # transients.csv keeps every 10th step [-]
runs = Path("results")
tables = ROOT / "results" / "fig8"
out = ROOT / "results" / "fig8"
report_only = False
full = True  # False: the committed tables, figure and checks only

PARAMETERS = ("sweeps", "minor", "ecoli_gd_a", "flagellum", "every", "runs", "tables", "out", "report_only", "full")
SMALL = {"full": False}
OBS = {"rotation": "N_over_N0", "translation": "D_over_D0"}


def settings(**overrides):
    from fem_flag.studies import literate

    return literate.settings(globals(), PARAMETERS, overrides)


def _fig5cd():
    from fem_flag.studies import literate

    return literate.sibling(__file__, "fig5cd")


# %% [markdown]
# ## Run

# %%
def run(p) -> dict:
    from fem_flag.studies.figsweeps import point_dirs, sweep_rows

    rows = sweep_rows(p.sweeps, runs=p.runs, tables=p.tables, out=p.out, full=p.full, report_only=p.report_only)
    if p.full:
        with (Path(p.out) / "transients.csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["motion", "Gd", "t", "ratio"])
            for name in ("rotation", "translation", "translation_n80k"):  # one transient per Gd: 2e4 or the rerun
                motion = name.split("_")[0]
                o = OBS[motion]
                for values, d in point_dirs(Path(p.runs) / Path(p.sweeps[name]).stem):
                    if (d / "results.json").exists():
                        s = json.loads((d / "results.json").read_text())["series"]
                        for k in range(0, len(s["t"]), p.every):
                            w.writerow([motion, values["polymer.Gd"], s["t"][k], s[o][k]])
    return rows


def transients(path: Path) -> dict:
    out: dict = {}
    with path.open(newline="") as fh:
        for r in csv.DictReader(fh):
            d = out.setdefault((r["motion"], float(r["Gd"])), {"t": [], "ratio": []})
            d["t"].append(float(r["t"]))
            d["ratio"].append(float(r["ratio"]))
    return {k: {q: np.array(v) for q, v in d.items()} for k, d in out.items()}


# %% [markdown]
# ## Table

# %%
def table(p, rows: dict) -> dict:
    from fem_flag.studies.figsweeps import setting, value

    c5 = _fig5cd()
    t: dict = {}
    for motion, o in OBS.items():
        pts = []
        names = [n for n in rows if n.split("_")[0] == motion]
        by_gd: dict = {}
        for name in names:  # reruns with more dumbbells: of a point that did not finish, or the N → ∞ trend
            for r in rows[name]:
                by_gd.setdefault(r["polymer.Gd"], []).append((int(setting(r, p.sweeps[name], "polymer.dumbbells")), name, r))
        for gd in sorted(by_gd):
            runs = sorted(by_gd[gd], key=lambda e: (e[2]["status"] == "done", e[0]))
            n_dumb, name, r = runs[-1]  # the largest finished ensemble
            pt = {"Gd": gd, "Gd_a": gd / p.minor, "status": r["status"], "reason": r.get("reason"),
                  "wall_s": r.get("wall_seconds"), "N": n_dumb,
                  "ensembles": [(n, *value(e, o)[:2]) for n, _, e in runs if e["status"] == "done"]}
            if r["status"] == "done":
                v, se, ok = value(r, o)
                g = setting(r, p.sweeps[name], "polymer.gamma")
                pt |= {"ratio": v, "ratio_se": se, "ratio_reliable": ok,
                       "y": (v - 1) / g, "y_se": se / g, "y_reliable": ok}
            pts.append(pt)
        law = c5.law([dict(q, Gd=q["Gd_a"]) for q in pts], fit_from=math.inf)  # plateau and critical Gd_a only
        t[motion] = {"points": pts, "critical": {k: law[k] for k in ("plateau", "plateau_se", "Gd_c", "Gd_c_95") if k in law}}
    for name, scale in (("consistent", p.minor), ("flagellum_consistent", 1.0)):
        t[name] = []
        for r in sorted(rows.get(name, []), key=lambda r: (float(setting(r, p.sweeps[name], "polymer.De")),
                                                            float(r["polymer.Gd"]))):
            q = {"Gd": float(r["polymer.Gd"]), "Gd_a": float(r["polymer.Gd"]) / scale, "status": r["status"],
                 "reason": r.get("reason"), "wall_s": r.get("wall_seconds"),
                 "De": float(setting(r, p.sweeps[name], "polymer.De"))}
            if r["status"] == "done":
                q["ratio"], q["ratio_se"], q["ratio_reliable"] = value(r, "N_over_N0")
                g = setting(r, p.sweeps[name], "polymer.gamma")
                q |= {"y": (q["ratio"] - 1) / g, "y_se": q["ratio_se"] / g, "y_reliable": q["ratio_reliable"]}
            t[name].append(q)
    # plateau and critical Gd with the consistent step (Gd_a for the body, Gd over 1/k for the flagellum)
    t["consistent_critical"] = {}
    for name in ("consistent", "flagellum_consistent"):
        for de in sorted({q["De"] for q in t[name]}):
            law = c5.law([dict(q, Gd=q["Gd_a"]) for q in t[name] if q["De"] == de], fit_from=math.inf)
            key = name if name == "consistent" else f"{name} De {de:g}"
            t["consistent_critical"][key] = {k: law[k] for k in ("plateau", "plateau_se", "Gd_c", "Gd_c_95") if k in law}
    ob = rows["oldroyd"][0]
    t["oldroyd"] = {"N_over_N0": value(ob, "N_over_N0")[0], "De": setting(ob, p.sweeps["oldroyd"], "polymer.De")}
    fl = json.loads(Path(p.flagellum).read_text())["laws"] if Path(p.flagellum).exists() else {}
    t["flagellum_Gd_c"] = {de: lw.get("Gd_c") for de, lw in fl.items()}
    return t


def show(t: dict) -> None:
    print(f"Oldroyd-B spheroid, De {t['oldroyd']['De']:g}: N/N0 = {t['oldroyd']['N_over_N0']:.4f}")
    for motion, name in (("rotation", "N/N0"), ("translation", "D/D0")):
        print(f"\n{motion}: {'Gd (b)':>8s} {'Gd_a':>7s} {name:>20s}  wall s  dumbbells")
        for q in t[motion]["points"]:
            if q["status"] != "done":
                print(f"{'':10s}{q['Gd']:8.4g} {q['Gd_a']:7.3g} {q['status']}: {q['reason']}")
                continue
            star = "" if q["ratio_reliable"] else "*"
            print(f"{'':10s}{q['Gd']:8.4g} {q['Gd_a']:7.3g} {q['ratio']:.4f} ± {q['ratio_se']:.4f}{star:1s}  {q['wall_s']:.0f}  {q['N']:.0e}")
        c = t[motion]["critical"]
        if "Gd_c" in c:
            print(f"  plateau (polymer {name} − 1)/γ = {c['plateau']:.3f} ± {c['plateau_se']:.3f}; critical Gd_a "
                  f"{c['Gd_c']:.3g} (95 %: {c['Gd_c_95'][0]:.3g}–{c['Gd_c_95'][1]:.3g})")
    print("\nrotation, corrector + grad-div g = 3 (fig8-rotation-gd.toml):")
    for q in t["consistent"]:
        if q["status"] != "done":
            print(f"{'':10s}{q['Gd']:8.4g} {q['Gd_a']:7.3g} {q['status']}: {q['reason']}")
            continue
        star = "" if q["ratio_reliable"] else "*"
        print(f"{'':10s}{q['Gd']:8.4g} {q['Gd_a']:7.3g} {q['ratio']:.4f} ± {q['ratio_se']:.4f}{star:1s}  {q['wall_s']:.0f}")
    print("flagellum, corrector + grad-div g = 3 (fig5cd-gd.toml, Gd over 1/k):")
    for q in t["flagellum_consistent"]:
        if q["status"] == "done":
            print(f"{'':4s}De {q['De']:<4g}{q['Gd']:8.4g} {q['ratio']:.4f} ± {q['ratio_se']:.4f}"
                  f"{'' if q['ratio_reliable'] else '*'}")
    for name, c in t["consistent_critical"].items():
        if "Gd_c" in c:
            print(f"  {name}: plateau {c['plateau']:.3f} ± {c['plateau_se']:.3f}; critical Gd {c['Gd_c']:.3g} "
                  f"(95 %: {c['Gd_c_95'][0]:.3g}–{c['Gd_c_95'][1]:.3g})")
    print(f"\nflagellum's critical Gd (1/k units, fig5cd.json): {t['flagellum_Gd_c']}")
    print("(* fewer than 30 independent samples: the error bar is an underestimate)")


# %% [markdown]
# ## Figure

# %%
def figure(p, t: dict, tr: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8), constrained_layout=True)
    for col, (motion, name) in enumerate((("rotation", "N/N$_0$ (torque)"), ("translation", "D/D$_0$ (drag)"))):
        ax = axes[0, col]
        gds = sorted({gd for (m, gd) in tr if m == motion})
        for i, gd in enumerate(gds):
            s = tr[(motion, gd)]
            ax.plot(s["t"], s["ratio"], color=plt.cm.viridis(i / max(1, len(gds) - 1)), lw=0.8,
                    label=f"Gd$_a$ = {gd / p.minor:.3g}")
        ax.set_xlabel("t (1/Ω)" if motion == "rotation" else "t (b/U)")
        ax.set_ylabel(name)
        ax.set_title(f"(a) {motion}: transients (every {p.every}th step)", fontsize=9)
        ax.legend(fontsize=7, ncol=2)
        ax = axes[1, col]
        pts = [q for q in t[motion]["points"] if q["status"] == "done"]
        for reliable in (True, False):
            sel = [q for q in pts if q["ratio_reliable"] == reliable]
            if sel:
                ax.errorbar([q["Gd_a"] for q in sel], [q["ratio"] for q in sel], yerr=[q["ratio_se"] for q in sel],
                            fmt="o", color="C0", mfc="C0" if reliable else "white", capsize=3,
                            label="Hookean dumbbells" + ("" if reliable else " (n$_{eff}$ < 30)"))
        ax.plot([q["Gd_a"] for q in pts], [q["ratio"] for q in pts], "-", color="C0", lw=0.7)
        ec = [q for q in pts if math.isclose(q["Gd_a"], p.ecoli_gd_a, rel_tol=1e-3)]
        if ec:
            ax.errorbar([ec[0]["Gd_a"]], [ec[0]["ratio"]], yerr=[ec[0]["ratio_se"]], fmt="s", color="k", capsize=3,
                        label=f"E. coli body, Gd$_a$ = {p.ecoli_gd_a:g}")
        if motion == "rotation":
            ax.axhline(t["oldroyd"]["N_over_N0"], color="C1", ls="--", label="Oldroyd-B (Gd → 0)")
            cs = [q for q in t["consistent"] if q["status"] == "done"]
            if cs:
                ax.errorbar([q["Gd_a"] for q in cs], [q["ratio"] for q in cs], yerr=[q["ratio_se"] for q in cs],
                            fmt="D", color="C3", mfc="white", capsize=3, ms=5,
                            label="corrector + grad-div g = 3 (hollow: n$_{eff}$ < 30)")
                cc = t["consistent_critical"].get("consistent", {})
                if "Gd_c" in cc:
                    ax.axvline(cc["Gd_c"], color="C3", ls=":", label=f"critical Gd$_a$ ≈ {cc['Gd_c']:.2g} (consistent step)")
        c = t[motion]["critical"]
        if "Gd_c" in c:
            ax.axvline(c["Gd_c"], color="grey", ls=":", label=f"critical Gd$_a$ ≈ {c['Gd_c']:.2g} (Euler points, 90 % of plateau)")
        ax.axhline(1.0, color="k", lw=0.8, label="Newtonian solvent")
        if pts:
            ax.set_xscale("log")
        ax.set_xlabel("Gd$_a$ = $\\sqrt{3k_BT/H}$ / a (dumbbell size over the minor semi-axis)")
        ax.set_ylabel(name)
        de = "De = λΩ = 0.5" if motion == "rotation" else "Wi = λU/a = 0.57"
        ax.set_title(f"(b) {motion}, {de}, γ = 0.05; mean ± standard error", fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 8a/b: spheroidal cell body (a/b = 0.35), coupled Hookean dumbbells", fontsize=11)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# %% [markdown]
# ## Checks

# %%
def check(t: dict) -> dict:
    g = 0.05
    for motion in OBS:
        pts = [q for q in t[motion]["points"] if q["status"] == "done"]
        assert len(pts) == len(t[motion]["points"]) and len(pts) >= 6, t[motion]["points"]
        small, large = pts[0], pts[-1]
        assert large["ratio"] - 1 < 0.5 * (small["ratio"] - 1), (motion, small, large)  # falls at large Gd
        assert all(q["ratio"] > 1 - 3 * q["ratio_se"] for q in pts), motion  # dumbbells only add stress
    # the smallest dumbbells with the consistent step (corrector and grad-div: neither cause of the
    # near-surface loss) are the continuum
    ob = t["oldroyd"]["N_over_N0"]
    small = next(q for q in t["consistent"] if q["status"] == "done")
    assert abs(small["ratio"] - ob) < 3 * small["ratio_se"] + 0.1 * g, (small, ob)
    # recorded: the Euler points at N → ∞ (1/N extrapolation over 2·10⁴ and 8·10⁴) stay below it (README)
    from fem_flag.studies.figsweeps import extrapolate_in_inverse_n

    euler = t["rotation"]["points"][0]
    e = extrapolate_in_inverse_n(euler["ensembles"]) or {"value": euler["ratio"], "se": euler["ratio_se"], "N": [euler["N"]]}
    return {"rotation_smallest_Gd_consistent": small, "rotation_smallest_Gd_euler_infinite_N": e,
            "critical_Gd_consistent": t["consistent_critical"]}


def main(**overrides) -> dict:
    p = settings(**overrides)
    rows = run(p)
    src = Path(p.out) if p.full else Path(p.tables)
    t = table(p, rows)
    show(t)
    png = figure(p, t, transients(src / "transients.csv"), Path(p.out) / "fig8ab.png")
    from fem_flag.studies import literate

    return literate.checked(t, check, Path(p.out) / "fig8ab.json", figure=png.name)


if __name__ == "__main__":
    from fem_flag.studies import literate

    literate.figure_cli(main, __doc__)
