"""The price of the grad-div term on the Newtonian core: how much ``flow.grad_div`` moves the torque
(and the helix's speed), how that falls under refinement, and what it costs the factorisation.

The grad-div term g∫(∇·u)(∇·v) (:mod:`fem_flag.fem.stokes`) keeps the dumbbells' Taylor–Hood velocity
closer to divergence-free next to a body (``advection_order.py``: the second cause of the
near-surface loss).  It is consistent — zero for the exact solution — so it changes the discrete
solution only through the discretisation error: on a general tetrahedral mesh a large g restricts
P2 towards its poor discretely divergence-free subspace and the torque rises ("locking").  The
sweeps solve the Newtonian rotating spheroid (Fig. 8a's scene at h_body 0.1, 0.07, 0.05;
``grad-div-newtonian.toml``) and the figures' helix (r_f 0.2, box 6, h_body 0.1414 and 0.1;
``grad-div-helix.toml``) at g = 0 … 10::

    python studies/grad_div.py --runs results            # runs what is missing (minutes), then as --report
    python studies/grad_div.py --runs results --report   # tables, figure and checks from disk

Checks (physics): the term is consistent, so at every g > 0 the relative change of the torque
against g = 0 on the same mesh is smaller on the finest mesh than on the coarsest (for the spheroid
and the helix); the torque rises with g on every mesh (the discrete space is restricted, the
operator only stiffens: a Rayleigh-quotient argument for the rotating body's dissipation).  The
factorisation's cost (the velocity components are coupled, more fill) is reported, not asserted.
"""

# %% [markdown]
# ## Parameters

# %%
import itertools
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sweeps = {"spheroid": ROOT / "sweeps" / "grad-div-newtonian.toml", "helix": ROOT / "sweeps" / "grad-div-helix.toml"}
runs = Path("results")  # the sweeps' directories: runs/<file stem>/
tables = ROOT / "results" / "grad-div"  # the committed tables
out = ROOT / "results" / "grad-div"
report_only = False  # True: tables from the points on disk, run nothing
full = True  # False: the committed tables, figure and checks only

PARAMETERS = ("sweeps", "runs", "tables", "out", "report_only", "full")
SMALL = {"full": False}


def settings(**overrides):
    from fem_flag.studies import literate

    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Run

# %%
def run(p) -> dict:
    """The sweeps' rows, each with the factorisation facts of its point (``costs.csv`` in a full run)."""
    import csv

    from fem_flag.studies.figsweeps import point_dirs, read_csv, sweep_rows

    rows = sweep_rows(p.sweeps, runs=p.runs, tables=p.tables, out=p.out, full=p.full, report_only=p.report_only)
    if p.full:
        costs = []
        for name, path in p.sweeps.items():
            for values, d in point_dirs(Path(p.runs) / Path(path).stem):
                if not (d / "results.json").exists():
                    continue
                r = json.loads((d / "results.json").read_text())
                sol, mesh = r.get("solver", {}), r.get("mesh", {})
                costs.append({"case": name, "h_body": values["mesh.h_body"], "grad_div": values["flow.grad_div"],
                              "unknowns": (mesh.get("velocity_dofs") or 0) + (mesh.get("pressure_dofs") or 0) or None,
                              "factor_s": sol.get("factor_seconds"),
                              "factor_bytes": sol.get("memory_analysis")})
        with (Path(p.out) / "costs.csv").open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(costs[0]))
            w.writeheader()
            w.writerows(costs)
    src = Path(p.out) if p.full else Path(p.tables)
    return {**rows, "costs": read_csv(src / "costs.csv")}


# %% [markdown]
# ## Table

# %%
def table(p, rows: dict) -> dict:
    """Per case and mesh: the observables at each g and their relative change against g = 0."""
    obs = {"spheroid": ("torque",), "helix": ("torque", "U")}
    cost = {(c["case"], float(c["h_body"]), float(c["grad_div"])): c for c in rows["costs"]}
    out = {}
    for name in p.sweeps:
        meshes = {}
        for r in rows[name]:
            if r["status"] != "done":
                continue
            h, g = float(r["mesh.h_body"]), float(r["flow.grad_div"])
            c = cost.get((name, h, g), {})
            meshes.setdefault(h, []).append({"grad_div": g, **{o: float(r[o]) for o in obs[name]},
                                             "unknowns": c.get("unknowns"), "factor_s": c.get("factor_s"),
                                             "factor_bytes": c.get("factor_bytes")})
        for h, es in meshes.items():
            es.sort(key=lambda e: e["grad_div"])
            ref = next(e for e in es if e["grad_div"] == 0)
            for e in es:
                for o in obs[name]:
                    e[f"{o}_change"] = e[o] / ref[o] - 1
                if e["factor_s"] and ref["factor_s"]:
                    e["factor_time_ratio"] = e["factor_s"] / ref["factor_s"]
                if e["factor_bytes"] and ref["factor_bytes"]:
                    e["factor_memory_ratio"] = e["factor_bytes"] / ref["factor_bytes"]
        out[name] = {"observables": list(obs[name]), "meshes": [{"h_body": h, "points": meshes[h]}
                                                                for h in sorted(meshes, reverse=True)]}
    return out


def show(t: dict) -> None:
    for name, c in t.items():
        for m in c["meshes"]:
            for e in m["points"]:
                vals = "  ".join(f"{o} {e[o]:.5f} ({e[f'{o}_change']:+.3%})" for o in c["observables"])
                extra = (f"  factor ×{e['factor_time_ratio']:.2f} time" if e.get("factor_time_ratio") else "") + \
                        (f", ×{e['factor_memory_ratio']:.2f} memory" if e.get("factor_memory_ratio") else "")
                print(f"{name:8s} h_body {m['h_body']:<6g} g {e['grad_div']:<4g} {vals}{extra}")


# %% [markdown]
# ## Figure

# %%
def figure(t: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    for ax, (name, c) in zip(axes, t.items()):
        for i, m in enumerate(c["meshes"]):
            for o, ls in zip(c["observables"], ("-", "--")):
                ax.plot([e["grad_div"] for e in m["points"]], [100 * e[f"{o}_change"] for e in m["points"]], ls,
                        marker="o", color=f"C{i}", label=f"{o}, h_body = {m['h_body']:g}")
        ax.axhline(0, color="k", lw=0.6)
        ax.set_xlabel("grad-div g (flow.grad_div)")
        ax.set_ylabel("change against g = 0 on the same mesh (%)")
        ax.set_title(f"Newtonian {name}", fontsize=10)
        ax.legend(fontsize=8)
    fig.suptitle("The grad-div term's effect on the Newtonian core (consistent: it falls under refinement)",
                 fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# %% [markdown]
# ## Checks

# %%
def check(t: dict) -> dict:
    changes = {}
    for name, c in t.items():
        ms = c["meshes"]  # coarsest first
        assert len(ms) >= 2, (name, ms)
        for m in ms:  # the torque only rises with g (the operator stiffens)
            o = c["observables"][0]
            vals = [e[o] for e in m["points"]]
            assert all(a < b for a, b in itertools.pairwise(vals)), (name, m["h_body"], vals)
        coarse, fine = ({e["grad_div"]: e for e in m["points"]} for m in (ms[0], ms[-1]))
        for g in sorted(set(coarse) & set(fine) - {0.0}):  # consistency: the change falls under refinement
            for o in c["observables"]:
                a, b = coarse[g][f"{o}_change"], fine[g][f"{o}_change"]
                assert abs(b) < abs(a), (name, o, g, a, b)
                changes[f"{name} {o} g={g:g}"] = [a, b]
    return {"change_coarse_fine": changes}


def main(**overrides) -> dict:
    p = settings(**overrides)
    rows = run(p)
    t = table(p, rows)
    show(t)
    png = figure(t, Path(p.out) / "grad_div.png")
    from fem_flag.studies import literate

    return literate.checked(t, check, Path(p.out) / "grad_div.json", figure=png.name)


if __name__ == "__main__":
    from fem_flag.studies import literate

    literate.figure_cli(main, __doc__)
