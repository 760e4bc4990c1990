"""The reference study's Fig. 5c and 5d: the polymer torque (N/N0 − 1)/γ and the swimming speed U/U0
against the Gradient number Gd at De = 0.5, 1 and 2 (Hookean dumbbells, two-way coupled), the
large-Gd exponent with its confidence interval, and the critical Gd where the polymer
contribution starts to fall.

De = 0.5 and 2 are ``studies/sweeps/fig5cd.toml``; De = 1 is Fig. 5a's sweep (``fig5a.toml``), all
with the same settings (see ``studies/fig5ab.py``)::

    python studies/fig5cd.py --runs results            # ~50 min on 2 shared cores from nothing (measured: 51 min, beside other jobs)
    python studies/fig5cd.py --runs results --report   # from disk

Reading of the curve, per De: the plateau y0 is the mean of (N/N0 − 1)/γ over the two smallest Gd
that finished; the large-Gd law y = A·Gd^(−α) is a weighted least-squares line in log-log through the
points with Gd ≥ 0.55 (95 % interval from its covariance, inflated by χ²/dof, and Student's t), with
the local exponents between neighbouring points beside it (the curve need not be a power law); the
critical Gd is where y falls below 0.9 y0 (log-log interpolation; its interval from 4000 draws of
the points within their errors).  The study's claims, α = 1/2 and a critical Gd that falls with De,
are compared in the README's table, not asserted.

Checks (physics): at every De the polymer torque falls at large Gd (each step from Gd = 0.55 on is
down by more than 3 combined standard errors) and the speed returns to the Newtonian one (U/U0 at the largest Gd within 3 standard
errors plus 0.005 of 1: the polymer contribution left at Gd = 3 is a few tenths of a percent of N0);
a point either finished or failed with its reason (Hookean dumbbells at De = 2 can stretch without
bound where the extension rate exceeds 1/(2λ): such a point is a recorded breakdown, not a number).
"""

# %% [markdown]
# ## Parameters

# %%
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
sweeps = {"gd": ROOT / "sweeps" / "fig5cd.toml", "de1": ROOT / "sweeps" / "fig5a.toml"}
runs = Path("results")  # the sweeps' directories: runs/<file stem>/
tables = ROOT / "results" / "fig5"  # the committed tables (<file stem>.csv)
out = ROOT / "results" / "fig5"
report_only = False
full = True  # False: read the committed tables (no sweep)
fit_from = 0.55  # smallest Gd of the large-Gd power law [-]

PARAMETERS = ("sweeps", "runs", "tables", "out", "report_only", "full", "fit_from")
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
def run_sweeps(p) -> list[dict]:
    import tomllib

    rows = _fig5ab().run_sweeps(p)
    out = []
    for name in ("gd", "de1"):  # a key the sweep sets for all its points is not a column: from its [set]
        fixed = tomllib.loads(Path(p.sweeps[name]).read_text()).get("set", {})
        out += [{**{k: fixed[k] for k in ("polymer.De", "polymer.gamma") if k in fixed}, **r} for r in rows[name]]
    return out


# %% [markdown]
# ## Table

# %%
def curves(rows: list[dict]) -> dict:
    """Per De, the points sorted by Gd: polymer torque y = (N/N0 − 1)/γ and U/U0 with errors."""
    out: dict = {}
    for r in rows:
        de, gd = r["polymer.De"], r["polymer.Gd"]
        pt = {"Gd": gd, "status": r["status"], "reason": r.get("reason")}
        if r["status"] == "done":
            g = r["polymer.gamma"]
            pt |= {"y": (r["N_over_N0"] - 1) / g, "y_se": r["N_over_N0_se"] / g,
                   "y_reliable": r.get("N_over_N0_reliable", True),
                   "U": r["U_over_U0"], "U_se": r["U_over_U0_se"], "U_reliable": r.get("U_over_U0_reliable", True)}
        out.setdefault(de, []).append(pt)
    return {de: sorted(v, key=lambda q: q["Gd"]) for de, v in sorted(out.items())}


def crossing(pts: list[dict], level: float) -> float | None:
    """First Gd where y falls below ``level`` (log-log interpolation between the bracketing points)."""
    for p0, p1 in zip(pts, pts[1:]):
        if p0["y"] >= level > p1["y"] > 0:
            f = math.log(p0["y"] / level) / math.log(p0["y"] / p1["y"])
            return float(math.exp(math.log(p0["Gd"]) + f * math.log(p1["Gd"] / p0["Gd"])))
    return None


def law(points: list[dict], fit_from: float, draws: int = 4000, seed: int = 0) -> dict:
    """Plateau, large-Gd exponent (95 % interval; local exponents between neighbours) and
    critical Gd (where the polymer torque falls below 90 % of its plateau) of one De's curve."""
    from scipy import stats

    done = [q for q in points if q["status"] == "done"]
    big = [q for q in done if q["Gd"] >= fit_from * (1 - 1e-9) and q["y"] > 0]
    res: dict = {"points_in_fit": len(big)}
    if len(done) >= 2:
        y0 = float(np.mean([q["y"] for q in done[:2]]))
        y0_se = float(math.sqrt(sum(q["y_se"] ** 2 for q in done[:2])) / 2)
        res |= {"plateau": y0, "plateau_se": y0_se, "plateau_from": [q["Gd"] for q in done[:2]]}
    res["local_exponents"] = [
        {"Gd": [a["Gd"], b["Gd"]], "alpha": float(math.log(a["y"] / b["y"]) / math.log(b["Gd"] / a["Gd"])),
         "se": float(math.hypot(a["y_se"] / a["y"], b["y_se"] / b["y"]) / math.log(b["Gd"] / a["Gd"]))}
        for a, b in zip(big, big[1:])]
    if len(big) >= 3:
        x = np.log([q["Gd"] for q in big])
        ly = np.log([q["y"] for q in big])
        w = np.array([(q["y"] / q["y_se"]) ** 2 for q in big])  # 1/var of log y
        X = np.stack([np.ones_like(x), x], axis=1)
        cov = np.linalg.inv(X.T @ (w[:, None] * X))
        beta = cov @ X.T @ (w * ly)
        dof = len(big) - 2
        chi2 = float(np.sum(w * (ly - X @ beta) ** 2))
        cov = cov * (max(1.0, chi2 / dof) if dof > 0 else 1.0)  # inflated by the scatter beyond the bars
        tq = float(stats.t.ppf(0.975, max(dof, 1)))
        res |= {"alpha": float(-beta[1]), "alpha_se": float(math.sqrt(cov[1, 1])),
                "alpha_95": tq * float(math.sqrt(cov[1, 1])), "chi2": chi2, "dof": dof}
    if "plateau" in res:
        gdc = crossing(done, 0.9 * res["plateau"])
        if gdc is not None:
            rng = np.random.default_rng(seed)
            sample = []
            for _ in range(draws):
                pts = [dict(q, y=rng.normal(q["y"], q["y_se"])) for q in done]
                y0 = float(np.mean([q["y"] for q in pts[:2]]))
                g = crossing(pts, 0.9 * y0)
                if g is not None:
                    sample.append(g)
            res |= {"Gd_c": gdc, "Gd_c_95": [float(np.quantile(sample, 0.025)), float(np.quantile(sample, 0.975))]}
    return res


def show(c: dict, laws: dict, fit_from: float) -> None:
    for de, pts in c.items():
        print(f"\nDe = {de:g}")
        print(f"{'Gd':>8s} {'(N/N0-1)/γ':>18s} {'U/U0':>18s}")
        for q in pts:
            if q["status"] != "done":
                print(f"{q['Gd']:8.4g} {q['status']}: {q['reason']}")
                continue
            print(f"{q['Gd']:8.4g} {q['y']:10.4f} ± {q['y_se']:.4f}{'' if q['y_reliable'] else '*'} "
                  f"{q['U']:10.4f} ± {q['U_se']:.4f}{'' if q['U_reliable'] else '*'}")
        lw = laws[de]
        if "alpha" in lw:
            loc = ", ".join(f"{e['alpha']:.2f} ± {e['se']:.2f} ({e['Gd'][0]:g}–{e['Gd'][1]:g})" for e in lw["local_exponents"])
            print(f"power law over Gd ≥ {fit_from:g}: α = {lw['alpha']:.2f} ± {lw['alpha_95']:.2f} (95 %), "
                  f"χ² = {lw['chi2']:.0f} on {lw['dof']}; local exponents {loc}")
        if "Gd_c" in lw:
            lo, hi = lw["Gd_c_95"]
            print(f"plateau {lw['plateau']:.3f} ± {lw['plateau_se']:.3f}; critical Gd (90 % of it) = {lw['Gd_c']:.3g} "
                  f"(95 %: {lo:.3g}–{hi:.3g})")
    print("(* fewer than 30 independent samples: the error bar is an underestimate)")


# %% [markdown]
# ## Figure

# %%
def figure(c: dict, laws: dict, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for i, (de, pts) in enumerate(c.items()):
        col = f"C{i}"
        done = [q for q in pts if q["status"] == "done"]
        for key, ax in (("y", a), ("U", b)):
            for rel in (True, False):
                sel = [q for q in done if q[key + "_reliable"] == rel]
                if sel:
                    ax.errorbar([q["Gd"] for q in sel], [q[key] for q in sel], yerr=[q[key + "_se"] for q in sel],
                                fmt="o", color=col, mfc=col if rel else "white", capsize=3,
                                label=f"De = {de:g}" + ("" if rel else " (n$_{eff}$ < 30)"))
            ax.plot([q["Gd"] for q in done], [q[key] for q in done], "-", color=col, lw=0.8)
        failed = [q for q in pts if q["status"] != "done"]
        if failed:
            floor = 0.8 * min(q["y"] for q in done)  # drawn below the curves (log axis)
            a.plot([q["Gd"] for q in failed], [floor] * len(failed), "x", color=col, ms=8,
                   label=f"De = {de:g}: stopped (runaway: Hookean dumbbells stretched without bound)")
        lw = laws[de]
        if "Gd_c" in lw:
            a.axvline(lw["Gd_c"], color=col, ls=":", lw=1, label=f"De = {de:g}: critical Gd {lw['Gd_c']:.2g}")
    gg = np.geomspace(0.3, 3.0, 10)
    a.plot(gg, 0.5 * gg ** -0.5, ":", color="grey", label="Gd$^{-1/2}$ (the study's law)")
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_xlabel("Gd = $\\sqrt{3 k_BT/H}\\,k$")
        ax.legend(fontsize=7)
    a.set_yscale("log")
    a.set_ylabel("(N/N$_0$ − 1)/γ (polymer viscosity felt, units of η$_p$)")
    b.axhline(1.0, color="k", lw=0.8)
    b.set_ylabel("U/U$_0$")
    fig.suptitle("Figs. 5c, 5d: coupled helix, γ = 0.05, r$_f$ = 0.2/k; mean ± standard error")
    path = out / "fig5cd.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# %% [markdown]
# ## Checks

# %%
def check(c: dict, laws: dict, fit_from: float) -> None:
    for de, pts in c.items():
        assert all(q["status"] == "done" or q["reason"] for q in pts), de
        # the polymer torque falls at large Gd: every step from Gd = fit_from on is down by more than 3
        # combined standard errors (the power law is a reading of the curve, not the check: it fails χ²)
        big = [q for q in pts if q["status"] == "done" and q["Gd"] >= fit_from * (1 - 1e-9)]
        assert len(big) >= 3 and all(a["y"] - b["y"] > 3 * math.hypot(a["y_se"], b["y_se"])
                                     for a, b in zip(big, big[1:])), (de, big)
        last = [q for q in pts if q["status"] == "done"][-1]
        assert abs(last["U"] - 1) < 3 * last["U_se"] + 0.005, (de, last)


def main(**overrides) -> dict:
    p = settings(**overrides)
    c = curves(run_sweeps(p))
    laws = {de: law(pts, p.fit_from) for de, pts in c.items()}
    show(c, laws, p.fit_from)
    png = figure(c, laws, Path(p.out))
    check(c, laws, p.fit_from)
    from fem_flag.io.results import write_json

    write_json({"curves": {str(k): v for k, v in c.items()}, "laws": {str(k): v for k, v in laws.items()},
                "figure": png.name}, Path(p.out) / "fig5cd.json")
    return {"curves": c, "laws": laws}


if __name__ == "__main__":
    from fem_flag.studies import literate

    literate.figure_cli(main, __doc__)
