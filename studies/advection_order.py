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

(the re-solves of ``divergence.csv`` use the sweeps' shared mesh cache ``runs/meshes``, the mesh the
points ran on).

Committed: ``studies/results/advection-order/`` (the sweep's table, ``profile.csv`` the mid-points'
number density at t = 40 in shells of the level set s = sqrt(x²/b² + ρ²/a²) over its uniform value,
``transients.csv``, both for every (g, iterations) point; ``diagnostics.csv`` the same profile for
the earlier tests of the second cause, ``near-surface-tracers.toml`` and
``near-surface-coupling.toml``, reported, not asserted; ``divergence.csv`` below).

The second cause (``near-surface-graddiv.toml``): the Taylor–Hood velocity is only weakly
divergence-free, and the flow of the dumbbells' spread forces has an element-scale divergence next to
the body, shell means of ±0.03 Ω in s < 1.4 (the base flow's: ≤ 0.002 Ω), which moves mid-points
across the first element layer.  ``divergence.csv`` re-solves the corrector point's t = 40 state with
the grad-div term g∫(∇·u)(∇·v) (``flow.grad_div``) at g = 0, 1, 3, 10: the largest shell mean falls
0.029, 0.016, 0.009, 0.004.  Rerun with g = 3: the corrector's layer stays within 3σ of uniform and
its torque reaches the continuum (1.0485 ± 0.0019 against 1.0477; without the term 1.0405 ±
0.0020); Euler–Maruyama with the term still loses torque (1.0365 ± 0.0011: the spiral).  g = 10 with
the corrector blew up at t = 29 (a few dumbbells next to the body stretched without bound; the
mechanism is not analysed); g is a measured trade (README).

Checks (physics), for the grad-div run g = ``recommended``: with the corrector the mid-points stay
uniform next to the surface (every shell s < 1.4 within 3 Poisson standard errors of 1: an
incompressible flow keeps a uniform seeding uniform), the torque does not drift (the mean over
t = 30–40 within 3σ of that over 10–20, σ from each window's autocorrelation time,
``fem_flag.stats.mean_and_error``), and matches the Oldroyd-B body (Fig. 8a's continuum line) within 3
standard errors plus 0.1 γ (fig5ab.py's bound); with the Euler step the torque is lower than with
the corrector by more than 3σ (the spiral; the layer counts of 2·10⁴ dumbbells are reported, they
resolve it to 2.6σ only); the largest shell-mean divergence of the polymer-forced flow in s < 1.4
falls with g.
"""

# %% [markdown]
# ## Parameters

# %%
import csv
import itertools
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
graddiv = ROOT / "sweeps" / "near-surface-graddiv.toml"  # the same point with flow.grad_div 3 and 10, both steps
recommended = 3.0  # the grad-div g under test with both steps (g = 10 with the corrector blew up, see README)
divergence_g = [0.0, 1.0, 3.0, 10.0]  # g of the re-solves of divergence.csv (the corrector point's t = 40 state)
divergence_samples = 50_000  # Monte Carlo points per shell for the shell-mean divergence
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

PARAMETERS = ("sweep", "graddiv", "recommended", "divergence_g", "divergence_samples", "diagnostics", "oldroyd",
              "semi_axes", "period", "region_radius", "shells", "runs", "tables", "out", "report_only", "full")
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


def divergence_profile(p, point_dir: Path, scene, gs) -> list[dict]:
    """Shell means of ∇·u of the fields the dumbbells are advected with, from the mid-points and
    connectors of ``point_dir``'s checkpoint, re-solved with the grad-div term g for each g in
    ``gs`` (Monte Carlo points uniform in each shell; the standard error is that of the sampling).

    The mesh must be the one the run used (its cell indices): it is read from the sweeps' shared
    cache ``runs/meshes``; the checkpoint records its mesh, and a mismatch stops with one line
    (:func:`fem_flag.models.dumbbells.check_restart_mesh`)."""
    from fem_flag.cases import CASES
    from fem_flag.io.checkpoint import read_checkpoint
    from fem_flag.models.dumbbells import check_restart_mesh, params_from_scene
    from fem_flag.polymer.engine import CoupledEngine

    ck = read_checkpoint(point_dir / "checkpoint.h5")
    rc, Q = np.ascontiguousarray(ck["state"]["rc"]), np.ascontiguousarray(ck["state"]["Q"])
    b, a = p.semi_axes
    rng = np.random.default_rng(1)
    samples = []
    for s1, s2 in zip(p.shells[:-1], p.shells[1:]):  # uniform in the shell by rejection from its box
        pts = np.empty((0, 3))
        while len(pts) < p.divergence_samples:
            x = rng.uniform(-1, 1, (200_000, 3)) * s2 * np.array([b, a, a])
            s = np.sqrt((x[:, 0] / b) ** 2 + (x[:, 1] ** 2 + x[:, 2] ** 2) / a**2)
            pts = np.concatenate([pts, x[(s >= s1) & (s < s2)]])
        samples.append((s1, s2, pts[: p.divergence_samples]))
    case = CASES[scene.geometry.kind]
    bm = case.build_mesh(scene, cache_dir=Path(p.runs) / "meshes")  # g does not change the mesh
    check_restart_mesh(ck["meta"].get("mesh"), ck["state"]["cells"], bm.mesh, f"{point_dir}/checkpoint.h5")
    rows = []
    for g in gs:
        sc = scene.with_updates(flow={"grad_div": g})
        params = params_from_scene(sc)
        setup = case.coupled_setup(sc, bm, solver_kind=sc.flow.solver, region_radius=params.region_radius)
        eng = CoupledEngine(setup, params)
        e = eng.group_edges
        loads = [eng.load(Q[e[k]:e[k + 1]], eng.locate(rc[e[k]:e[k + 1]], Q[e[k]:e[k + 1]])) for k in range(len(e) - 1)]
        u, _, _, seen = eng.group_flows(loads)
        ub = eng.base_flow()[0]
        for s1, s2, pts in samples:
            loc = setup.evaluator.locate(pts)
            row = {"grad_div": g, "s_lo": s1, "s_hi": s2, "N0": setup.newtonian["N0"]}
            for name, f in (("base", ub), ("seen", sum(seen) / len(seen)), ("polymer", u - ub)):
                div = np.einsum("nii->n", setup.evaluator.evaluate_gradient(f, loc))
                row[f"div_{name}"], row[f"div_{name}_se"] = float(div.mean()), float(div.std() / math.sqrt(div.size))
            rows.append(row)
    return rows


def run(p) -> dict:
    """The sweeps' rows; in a full run also profile.csv, transients.csv, diagnostics.csv and
    divergence.csv from their points."""
    import h5py

    from fem_flag.studies.figsweeps import point_dirs, sweep_rows
    from fem_flag.sweep.spec import load_sweep

    rows = sweep_rows({"order": p.sweep, "graddiv": p.graddiv}, runs=p.runs, tables=p.tables, out=p.out,
                      full=p.full, report_only=p.report_only)
    if p.full:
        prof, tr = [], []
        for sweep in (p.sweep, p.graddiv):
            for values, d in point_dirs(Path(p.runs) / Path(sweep).stem):
                if not (d / "checkpoint.h5").exists():
                    continue
                sc = json.loads((d / ("results.json" if (d / "results.json").exists() else "results.partial.json")
                                 ).read_text())
                key = {"grad_div": sc["scene"]["flow"].get("grad_div", 0.0), "iterations": values["polymer.iterations"]}
                with h5py.File(d / "checkpoint.h5", "r") as h:
                    prof += [{**key, "t": float(h.attrs["t"]), **r} for r in profile(p, h["state/rc"][:])]
                if (d / "results.json").exists():
                    s = sc["series"]
                    tr += [{**key, "t": t, "N_over_N0": n} for t, n in zip(s["t"], s["N_over_N0"])]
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
        second = next(pt for pt in load_sweep(p.sweep).points if pt.values["polymer.iterations"] == 2)
        div = divergence_profile(p, Path(p.runs) / Path(p.sweep).stem / "points" / second.hash, second.scene,
                                 p.divergence_g)
        for name, data in (("profile.csv", prof), ("transients.csv", tr), ("diagnostics.csv", diag),
                           ("divergence.csv", div)):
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
    both = [(r, 0.0) for r in rows["order"]] + [(r, float(r["flow.grad_div"])) for r in rows["graddiv"]]
    for r, g in sorted(both, key=lambda x: (x[1], x[0]["polymer.iterations"])):
        it = int(r["polymer.iterations"])
        q = {"grad_div": g, "iterations": it, "status": r["status"], "wall_s": r.get("wall_seconds"),
             "reason": r.get("reason") or None}
        q["profile"] = [x for x in prof if x["iterations"] == it and x["grad_div"] == g]
        if r["status"] == "done":
            q["N_over_N0"], q["N_over_N0_se"], q["N_over_N0_reliable"] = value(r, "N_over_N0")
            sel = [x for x in tr if x["iterations"] == it and x["grad_div"] == g]
            t = np.array([x["t"] for x in sel])
            n = np.array([x["N_over_N0"] for x in sel])
            early, late = mean_and_error(n[(t >= 10) & (t < 20)]), mean_and_error(n[(t >= 30) & (t <= 40)])
            q["drift"], q["drift_se"] = late["mean"] - early["mean"], math.hypot(early["se"], late["se"])
        pts.append(q)
    diag = read_csv(src / "diagnostics.csv") if (src / "diagnostics.csv").exists() else []
    div = read_csv(src / "divergence.csv") if (src / "divergence.csv").exists() else []
    return {"points": pts, "oldroyd_N_over_N0": ob, "diagnostics": diag, "divergence": div}


def _label(q: dict) -> str:
    step = "Euler–Maruyama" if q["iterations"] == 1 else "corrector"
    return f"{step}, g = {q['grad_div']:g}"


def show(t: dict) -> None:
    print(f"Oldroyd-B body: N/N0 = {t['oldroyd_N_over_N0']:.4f}")
    for q in t["points"]:
        if q["status"] != "done":
            print(f"{_label(q)}: {q['status']} ({q['reason']})")
            continue
        print(f"{_label(q)}: N/N0 = {q['N_over_N0']:.4f} ± {q['N_over_N0_se']:.4f}, drift (t 30–40 minus 10–20) "
              f"{q['drift']:+.4f} ± {q['drift_se']:.4f}, wall {q['wall_s']:.0f} s")
        print("   density by shell: " + "; ".join(f"s {x['s_lo']:g}–{x['s_hi']:g}: {x['density']:.3f} ± {x['density_se']:.3f}"
                                               for x in q["profile"]))
    runs = sorted({(x["sweep"], x["h_body"], x["gamma"], x["self_exclusion"]) for x in t["diagnostics"]})
    for key in runs:  # the tests of the second cause (iterations 2)
        sel = [x for x in t["diagnostics"] if (x["sweep"], x["h_body"], x["gamma"], x["self_exclusion"]) == key]
        print(f"{key[0]}: h_body {key[1]:g}, γ {key[2]:g}, self-exclusion {key[3]}: " + "; ".join(
            f"s {x['s_lo']:g}–{x['s_hi']:g}: {x['density']:.3f} ± {x['density_se']:.3f}" for x in sel))
    for g in sorted({x["grad_div"] for x in t["divergence"]}):
        sel = [x for x in t["divergence"] if x["grad_div"] == g]
        print(f"shell-mean div u (corrector point, t = 40, re-solved with g = {g:g}; N0 {sel[0]['N0']:.4f}): polymer "
              + "; ".join(f"s {x['s_lo']:g}–{x['s_hi']:g}: {x['div_polymer']:+.1e}" for x in sel)
              + " | base " + "; ".join(f"{x['div_base']:+.1e}" for x in sel))


# %% [markdown]
# ## Figure

# %%
def figure(p, t: dict, tr: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax0, ax1, ax2) = plt.subplots(1, 3, figsize=(17, 4.6), constrained_layout=True)
    for k, q in enumerate(t["points"]):
        if not q["profile"]:
            continue
        mid = [(x["s_lo"] + x["s_hi"]) / 2 + 0.006 * (k - 2) for x in q["profile"]]
        tt = q["profile"][0]["t"]
        ax0.errorbar(mid, [x["density"] for x in q["profile"]], yerr=[x["density_se"] for x in q["profile"]],
                     fmt="o-" if q["grad_div"] == p.recommended else "o:", capsize=3, ms=4,
                     label=_label(q) + ("" if q["status"] == "done" else f" ({q['status']}, t = {tt:g})"))
        rows = [x for x in tr if x["iterations"] == q["iterations"] and x["grad_div"] == q["grad_div"]]
        if rows:
            n = np.array([x["N_over_N0"] for x in rows])
            m = (len(n) // 100) * 100
            ax1.plot(np.array([x["t"] for x in rows])[:m].reshape(-1, 100).mean(1), n[:m].reshape(-1, 100).mean(1),
                     "-" if q["grad_div"] == p.recommended else ":", lw=1.3, label=_label(q))
    ax0.axhline(1, color="k", lw=0.6)
    ax0.set_xlabel("shell of s = √(x²/b² + ρ²/a²) (s = 1: the surface)")
    ax0.set_ylabel("mid-point number density / uniform, t = 40/Ω")
    ax0.set_title("dumbbells next to the rotating spheroid (Gd$_a$ = 0.01, 2·10⁴)", fontsize=9)
    ax1.axhline(t["oldroyd_N_over_N0"], color="k", ls="--", label="Oldroyd-B body")
    ax1.set_xlabel("t (1/Ω)")
    ax1.set_ylabel("N/N$_0$ (means over 100 steps)")
    ax1.set_title("torque transients, De = 0.5, γ = 0.05, dt = 0.02 (g: flow.grad_div)", fontsize=9)
    for g in sorted({x["grad_div"] for x in t["divergence"]}):
        sel = [x for x in t["divergence"] if x["grad_div"] == g]
        ax2.errorbar([(x["s_lo"] + x["s_hi"]) / 2 for x in sel], [x["div_polymer"] for x in sel],
                     yerr=[x["div_polymer_se"] for x in sel], fmt="o-", capsize=2, ms=4, label=f"polymer flow, g = {g:g}")
    if t["divergence"]:
        sel = [x for x in t["divergence"] if x["grad_div"] == 0]
        ax2.plot([(x["s_lo"] + x["s_hi"]) / 2 for x in sel], [x["div_base"] for x in sel], "k--", label="base flow, g = 0")
    ax2.axhline(0, color="k", lw=0.6)
    ax2.set_xlabel("shell of s")
    ax2.set_ylabel("shell mean of ∇·u (Ω)")
    ax2.set_title("divergence of the Taylor–Hood velocity (corrector point's t = 40 state)", fontsize=9)
    for ax in (ax0, ax1, ax2):
        ax.legend(fontsize=7)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# %% [markdown]
# ## Checks

# %%
def check(t: dict, recommended: float = 3.0) -> dict:
    g = 0.05

    def pick(gd, it):
        return next(q for q in t["points"] if q["grad_div"] == gd and q["iterations"] == it)

    euler, second = pick(recommended, 1), pick(recommended, 2)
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

    (me, se), (ms, ss) = layer(euler), layer(second)  # reported: 2·10⁴ dumbbells do not resolve it (2.6σ at g = 3)
    # the Euler spiral (the first cause) lowers the torque against the corrector at the same g
    assert second["N_over_N0"] - euler["N_over_N0"] > 3 * math.hypot(second["N_over_N0_se"], euler["N_over_N0_se"]), \
        (euler, second)
    # the second cause: the element-scale divergence of the polymer-forced flow next to the body falls
    # with g (the largest shell mean in s < 1.4, each re-solve of the same state)
    worst = {}
    for x in t["divergence"]:
        if x["s_hi"] <= 1.4:
            worst[x["grad_div"]] = max(worst.get(x["grad_div"], 0.0), abs(x["div_polymer"]))
    gs = sorted(worst)
    assert len(gs) >= 2 and all(worst[a] > worst[b] for a, b in itertools.pairwise(gs)), worst
    return {"layer_density": {"euler": [me, se], "second_order": [ms, ss]}, "max_shell_divergence": worst,
            "plain_corrector": {k: pick(0.0, 2).get(k) for k in ("N_over_N0", "N_over_N0_se", "drift", "drift_se")}}


def main(**overrides) -> dict:
    from fem_flag.studies.figsweeps import read_csv

    p = settings(**overrides)
    rows = run(p)
    t = table(p, rows)
    show(t)
    src = Path(p.out) if p.full else Path(p.tables)
    png = figure(p, t, read_csv(src / "transients.csv"), Path(p.out) / "advection_order.png")
    from fem_flag.studies import literate

    return literate.checked(t, lambda tt: check(tt, p.recommended), Path(p.out) / "advection_order.json",
                            figure=png.name)


if __name__ == "__main__":
    from fem_flag.studies import literate

    literate.figure_cli(main, __doc__)
