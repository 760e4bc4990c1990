"""The near-surface loss of small dumbbells around a rotating body, and the time step's order.

The small-Gd coupled runs around rotating bodies (the helix of Figs. 4–7, the spheroid of Fig. 8a)
lose polymer torque steadily in time, and their dumbbells' mid-points leave the layer next to the
surface (README, Results).  The hypothesis this script tests: the explicit step causes it.  Euler–Maruyama (``polymer.iterations =
1``, the Hookean default) advects a mid-point on a circular orbit of radius ρ and angular velocity Ω
to ρ·sqrt(1 + (Ω dt)²), an outward spiral at ρ Ω² dt / 2 per unit time (0.0035 at the spheroid's
equator, a = 0.35, Ω = 1, dt = 0.02), while the dumbbells diffuse at D = Gd²/(24 De) ≈ 10⁻⁶ and
cannot refill the layer.  One trapezoidal corrector with the flow re-solved at the predicted beads
(``polymer.iterations = 2``) makes the advection second order: the spiral falls to ρ Ω⁴ dt³/8.

``studies/sweeps/advection-order.toml`` runs Fig. 8a's smallest point (spheroid, De 0.5,
Gd = 0.0035 over the major semi-axis, 2·10⁴ dumbbells, dt 0.02, t = 40) with both::

    python studies/advection_order.py --runs results            # the iterations = 2 point (~8 min), then as --report
    python studies/advection_order.py --runs results --report   # tables, figure and checks from disk

Committed: ``studies/results/advection-order/`` (the sweep's table, ``profile.csv`` the mid-points'
number density at t = 40 in shells of the level set s = sqrt(x²/b² + ρ²/a²) over its uniform value,
``transients.csv``; ``diagnostics.csv`` the same profile for the tests of the second cause,
``near-surface-tracers.toml`` and ``near-surface-coupling.toml``, reported, not asserted).

What the runs show: the second-order step raises the torque towards the continuum (N/N0 1.0320 ±
0.0006 → 1.0405 ± 0.0020 against 1.0477; on the helix at De 0.5, 1.0379 → 1.0439 ± 0.0006 against
1.0445, ``fig4.py``) but the mid-points still leave the layer s = 1.05–1.4 (0.4–0.5 of uniform at
t = 40 with either step), so the spiral is one cause and a second one is open; the first check
below fails and the test marks it as a known failure.

Checks (physics): with the second-order step the mid-points stay uniform next to the surface
(every shell s < 1.4 within 3 Poisson standard errors of 1: an incompressible flow keeps a uniform
seeding uniform), the torque does not drift (the mean over t = 30–40 within 3σ of that over 10–20,
σ from each window's autocorrelation time, ``fem_flag.stats.mean_and_error``), and the torque matches the Oldroyd-B body (Fig. 8a's continuum line)
within 3 standard errors plus 0.1 γ (fig5ab.py's bound); with the Euler step the layer s < 1.2 is
emptier than with the second-order one by more than 3σ (the spiral).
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
sweep = ROOT / "sweeps" / "advection-order.toml"
# the tests of the second cause (reported, not asserted): the dumbbells as tracers on two meshes, and
# the coupled dumbbells with self-exclusion on and off
diagnostics = {"tracers": ROOT / "sweeps" / "near-surface-tracers.toml",
               "coupling": ROOT / "sweeps" / "near-surface-coupling.toml"}
oldroyd = ROOT / "results" / "fig8" / "fig8-oldroyd.csv"  # the Oldroyd-B body at De 0.5 (fig8ab.py)
semi_axes = (1.0, 0.35)  # the spheroid's (b, a) [major semi-axis units]
period = 4.0  # the box's x period [b]
region_radius = 3.0  # the seeded cylinder's radius [b]
shells = [1.0, 1.05, 1.1, 1.2, 1.4, 1.7, 2.0]  # level-set shell edges s [-]
runs = Path("results")
tables = ROOT / "results" / "advection-order"
out = ROOT / "results" / "advection-order"
report_only = False
full = True  # False: the committed tables, figure and checks only

PARAMETERS = ("sweep", "diagnostics", "oldroyd", "semi_axes", "period", "region_radius", "shells", "runs", "tables", "out",
              "report_only", "full")
SMALL = {"full": False}


def settings(**overrides):
    from fem_flag.studies import literate

    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Run

# %%
def profile(p, rc: np.ndarray) -> list[dict]:
    """Number density of the mid-points ``rc`` in the level-set shells over the uniform value, with
    its Poisson standard error."""
    b, a = p.semi_axes
    x = (rc[:, 0] + p.period / 2) % p.period - p.period / 2
    s = np.sqrt((x / b) ** 2 + (np.hypot(rc[:, 1], rc[:, 2]) / a) ** 2)
    v_region = math.pi * p.region_radius**2 * p.period - 4 / 3 * math.pi * a * a * b
    rows = []
    for s1, s2 in zip(p.shells[:-1], p.shells[1:]):
        expected = len(rc) * 4 / 3 * math.pi * a * a * b * (s2**3 - s1**3) / v_region
        n = int(np.count_nonzero((s >= s1) & (s < s2)))
        rows.append({"s_lo": s1, "s_hi": s2, "density": n / expected, "density_se": math.sqrt(expected) / expected})
    return rows


def run(p) -> dict:
    """The sweep's rows; in a full run also profile.csv and transients.csv from its points."""
    import h5py

    from fem_flag.studies.figsweeps import point_dirs, sweep_rows

    rows = sweep_rows({"order": p.sweep}, runs=p.runs, tables=p.tables, out=p.out, full=p.full,
                      report_only=p.report_only)
    if p.full:
        prof, tr = [], []
        for values, d in point_dirs(Path(p.runs) / Path(p.sweep).stem):
            it = values["polymer.iterations"]
            if not (d / "results.json").exists():
                continue
            with h5py.File(d / "checkpoint.h5", "r") as h:
                prof += [{"iterations": it, "t": float(h.attrs["t"]), **r} for r in profile(p, h["state/rc"][:])]
            s = json.loads((d / "results.json").read_text())["series"]
            tr += [{"iterations": it, "t": t, "N_over_N0": n} for t, n in zip(s["t"], s["N_over_N0"])]
        diag = []
        for name, path in p.diagnostics.items():
            sweep_rows({name: path}, runs=p.runs, tables=p.tables, out=p.out, full=True, report_only=p.report_only)
            for values, d in point_dirs(Path(p.runs) / Path(path).stem):
                if not (d / "results.json").exists():
                    continue
                sc = json.loads((d / "results.json").read_text())["scene"]
                tag = {"sweep": name, "h_body": sc["mesh"]["h_body"], "gamma": sc["polymer"]["gamma"],
                       "self_exclusion": sc["polymer"]["self_exclusion"]}
                with h5py.File(d / "checkpoint.h5", "r") as h:
                    diag += [{**tag, "t": float(h.attrs["t"]), **r} for r in profile(p, h["state/rc"][:])]
        for name, data in (("profile.csv", prof), ("transients.csv", tr), ("diagnostics.csv", diag)):
            if not data:
                continue
            with (Path(p.out) / name).open("w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(data[0]))
                w.writeheader()
                w.writerows(data)
    return rows


# %% [markdown]
# ## Table

# %%
def table(p, rows: dict) -> dict:
    from fem_flag.stats import mean_and_error
    from fem_flag.studies.figsweeps import read_csv, value

    src = Path(p.out) if p.full else Path(p.tables)
    prof = read_csv(src / "profile.csv")
    tr = read_csv(src / "transients.csv")
    ob = value(read_csv(Path(p.oldroyd))[0], "N_over_N0")[0]
    pts = []
    for r in sorted(rows["order"], key=lambda r: r["polymer.iterations"]):
        it = int(r["polymer.iterations"])
        q = {"iterations": it, "status": r["status"], "wall_s": r.get("wall_seconds")}
        if r["status"] == "done":
            q["N_over_N0"], q["N_over_N0_se"], q["N_over_N0_reliable"] = value(r, "N_over_N0")
            t = np.array([x["t"] for x in tr if x["iterations"] == it])
            n = np.array([x["N_over_N0"] for x in tr if x["iterations"] == it])
            early, late = mean_and_error(n[(t >= 10) & (t < 20)]), mean_and_error(n[(t >= 30) & (t <= 40)])
            q["drift"], q["drift_se"] = late["mean"] - early["mean"], math.hypot(early["se"], late["se"])
            q["profile"] = [x for x in prof if x["iterations"] == it]
        pts.append(q)
    diag = read_csv(src / "diagnostics.csv") if (src / "diagnostics.csv").exists() else []
    return {"points": pts, "oldroyd_N_over_N0": ob, "diagnostics": diag}


def show(t: dict) -> None:
    print(f"Oldroyd-B body: N/N0 = {t['oldroyd_N_over_N0']:.4f}")
    for q in t["points"]:
        if q["status"] != "done":
            print(f"iterations {q['iterations']}: {q['status']}")
            continue
        print(f"iterations {q['iterations']}: N/N0 = {q['N_over_N0']:.4f} ± {q['N_over_N0_se']:.4f}, drift (t 30–40 "
              f"minus 10–20) {q['drift']:+.4f} ± {q['drift_se']:.4f}, wall {q['wall_s']:.0f} s")
        print("   density by shell: " + "; ".join(f"s {x['s_lo']:g}–{x['s_hi']:g}: {x['density']:.3f} ± {x['density_se']:.3f}"
                                               for x in q["profile"]))
    runs = sorted({(x["sweep"], x["h_body"], x["gamma"], x["self_exclusion"]) for x in t["diagnostics"]})
    for key in runs:  # the tests of the second cause (iterations 2)
        sel = [x for x in t["diagnostics"] if (x["sweep"], x["h_body"], x["gamma"], x["self_exclusion"]) == key]
        print(f"{key[0]}: h_body {key[1]:g}, γ {key[2]:g}, self-exclusion {key[3]}: " + "; ".join(
            f"s {x['s_lo']:g}–{x['s_hi']:g}: {x['density']:.3f} ± {x['density_se']:.3f}" for x in sel))


# %% [markdown]
# ## Figure

# %%
def figure(p, t: dict, tr: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.3), constrained_layout=True)
    for q in t["points"]:
        if q["status"] != "done":
            continue
        lab = "Euler–Maruyama (iterations 1)" if q["iterations"] == 1 else "trapezoidal corrector (iterations 2)"
        mid = [(x["s_lo"] + x["s_hi"]) / 2 for x in q["profile"]]
        ax0.errorbar(mid, [x["density"] for x in q["profile"]], yerr=[x["density_se"] for x in q["profile"]],
                     xerr=[(x["s_hi"] - x["s_lo"]) / 2 for x in q["profile"]], fmt="o", capsize=3, label=lab)
        rows = [x for x in tr if x["iterations"] == q["iterations"]]
        ax1.plot([x["t"] for x in rows][::10], [x["N_over_N0"] for x in rows][::10], lw=0.9, label=lab)
    ax0.axhline(1, color="k", lw=0.6)
    ax0.set_xlabel("shell of s = √(x²/b² + ρ²/a²) (s = 1: the surface)")
    ax0.set_ylabel("mid-point number density / uniform, t = 40/Ω")
    ax0.set_title("dumbbells next to the rotating spheroid (Gd$_a$ = 0.01, 2·10⁴)", fontsize=9)
    ax1.axhline(t["oldroyd_N_over_N0"], color="k", ls="--", label="Oldroyd-B body")
    ax1.set_xlabel("t (1/Ω)")
    ax1.set_ylabel("N/N$_0$")
    ax1.set_title("torque transients (every 10th step), De = 0.5, γ = 0.05, dt = 0.02", fontsize=9)
    for ax in (ax0, ax1):
        ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# %% [markdown]
# ## Checks

# %%
def check(t: dict) -> dict:
    g = 0.05
    euler, second = (next(q for q in t["points"] if q["iterations"] == i) for i in (1, 2))
    assert second["status"] == "done" and euler["status"] == "done", t["points"]
    for x in second["profile"]:  # uniform next to the surface
        if x["s_hi"] <= 1.4:
            assert abs(x["density"] - 1) < 3 * x["density_se"], x
    assert abs(second["drift"]) < 3 * second["drift_se"], second  # no drift
    ob = t["oldroyd_N_over_N0"]
    assert abs(second["N_over_N0"] - ob) < 3 * second["N_over_N0_se"] + 0.1 * g, (second, ob)

    def layer(q):  # the mid-points in s < 1.2 over their uniform number, and its Poisson error
        sel = [x for x in q["profile"] if x["s_hi"] <= 1.2]
        w = [1 / x["density_se"] ** 2 for x in sel]  # ∝ the expected counts
        m = sum(wi * x["density"] for wi, x in zip(w, sel)) / sum(w)
        return m, 1 / math.sqrt(sum(w))

    (me, se), (ms, ss) = layer(euler), layer(second)
    assert ms - me > 3 * math.hypot(se, ss), (me, ms)  # the Euler spiral empties the layer
    return {"layer_density": {"euler": [me, se], "second_order": [ms, ss]}}


def main(**overrides) -> dict:
    from fem_flag.studies.figsweeps import read_csv

    p = settings(**overrides)
    rows = run(p)
    t = table(p, rows)
    show(t)
    src = Path(p.out) if p.full else Path(p.tables)
    png = figure(p, t, read_csv(src / "transients.csv"), Path(p.out) / "advection_order.png")
    from fem_flag.studies import literate

    return literate.checked(t, check, Path(p.out) / "advection_order.json", figure=png.name)


if __name__ == "__main__":
    from fem_flag.studies import literate

    literate.figure_cli(main, __doc__)
