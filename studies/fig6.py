"""The reference study's Fig. 6: structure maps of the coupled helix by helical symmetry.

Rows: tr τ_p at De = 1, N1 = τ_θθ − τ_rr (polar about the helix axis) at De = 0.2, and the
dumbbells' number density at De = 1; columns Gd = 0.0055, 0.055, 0.55.  Each map is a point's
``structure.h5`` (the mean of 50 snapshots over t = 20.4–40, dumbbells rotated by θ = −x/α onto
the plane x = 0, bins 0.05/k; :func:`fem_flag.polymer.stress.helical_bins`).  The De = 1 points
are ``studies/sweeps/fig5a.toml``'s, the De = 0.2 points ``fig6-de02.toml``'s (its Gd = 0.0055
point ran away with 10⁴ dumbbells and is ``fig6-de02-n40k.toml``'s, 4·10⁴), and
``fig6-mesh.toml`` runs De = 1, Gd = 0.0055 as tracers on two meshes for the density test below::

    python studies/fig6.py --runs results            # runs what is missing (~25 min on 2 cores), then as --report
    python studies/fig6.py --runs results --report   # maps, table, figure and checks from disk

The maps and layer table are committed in ``studies/results/fig6/`` (``maps.h5``, float32), so
``main(full=False)`` draws and checks them without the runs.

Error bars of layer means: the density's are Poisson with each dumbbell counted once over the
50 snapshots (``count`` per bin is the per-snapshot mean; mid-points move slowly, so this
overstates the error); the stresses' use the Gaussian bound var(Q·Q) ≤ 2 (tr C)² per dumbbell
(C = ⟨QQ⟩ in spring units; exact for Hookean dumbbells in a linear flow; it also bounds
var(Q_θ² − Q_r²)) over the snapshots' independent samples, S (1 − ρ)/(1 + ρ) with
ρ = exp(−2Δ/De) (QQ's equilibrium relaxation between snapshots Δ = 0.4 apart).

Checks (physics): near the filament (the layer 0.05–0.3/k from its surface) the polymer stress at
Gd = 0.55 is below Gd = 0.0055's by more than 3σ (the dumbbells span the gradients and stop
adding stress: Fig. 5a's torque); at Gd = 0.0055, De = 0.2 the hoop stress N1 is positive beside
the filament on its inner and outer sides (azimuthal shear, flow along θ, gradient along r: the
first normal-stress difference of a simple shear, 2 λ η_p γ̇², is positive).

The density row is not migration.  The smallest dumbbells' mid-points barely diffuse
(D = Gd²/(24 De) ≈ 10⁻⁶), so in an exactly incompressible flow a uniform seeding stays uniform;
``fig6-mesh.toml`` runs them as tracers (γ = 0.001) and finds the same deficit in the layer as the
coupled run, on both meshes.  This script was written to assert that the deficit is the
Taylor–Hood velocity's pointwise divergence and shrinks from h_body 0.1414 to 0.1; the runs refute
it (deficit 0.137 ± 0.052 and 0.157 ± 0.051, the coupled run 0.168 ± 0.051), so the check now
records that test (``density_deficit``: ``shrinks_with_h``) instead of asserting it: the deficit
is kinematic (tracers show it) and of an origin not yet found (candidates: the penalty body's
diffuse surface with the beads' bounce-back; the seeding).
"""

# %% [markdown]
# ## Parameters

# %%
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
sweeps = {"de1": ROOT / "sweeps" / "fig5a.toml", "de02": ROOT / "sweeps" / "fig6-de02.toml",
          "de02_n40k": ROOT / "sweeps" / "fig6-de02-n40k.toml", "mesh": ROOT / "sweeps" / "fig6-mesh.toml"}
gds = [0.0055, 0.055, 0.55]  # the columns' Gradient numbers [-]
layer = (0.05, 0.3)  # the near-filament layer: distance from the filament surface [1/k]
side_angle = 45.0  # "inner and outer sides": within this angle of the radial direction about the filament centre [deg]
extent = 2.0  # the maps' half-width [1/k]
merge = 2  # the figure's bins: merge × merge of the runs' 0.05/k bins (one dumbbell per fine bin per snapshot)
runs = Path("results")  # the sweeps' directories: runs/<file stem>/
tables = ROOT / "results" / "fig6"  # the committed maps.h5 and tables
out = ROOT / "results" / "fig6"  # where maps.h5, fig6.png and fig6.json are written
report_only = False  # True: maps from the points on disk, run nothing
full = True  # False: the committed maps (no sweep), figure and checks only

PARAMETERS = ("sweeps", "gds", "layer", "side_angle", "extent", "merge", "runs", "tables", "out", "report_only", "full")
SMALL = {"full": False}


def settings(**overrides):
    from fem_flag.studies import literate

    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Run
# The maps of every point, keyed "<sweep>/<Gd>", gathered into one small HDF5 file.

# %%
def gather(p) -> Path:
    """Run the sweeps (resumable) and write their points' maps to ``out/maps.h5``."""
    import h5py

    from fem_flag.studies.figsweeps import point_dirs, sweep_rows

    sweep_rows(p.sweeps, runs=p.runs, tables=p.tables, out=p.out, full=True, report_only=p.report_only,
               copy=False)
    path = Path(p.out) / "maps.h5"
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        for name, sweep in p.sweeps.items():
            for values, d in point_dirs(Path(p.runs) / Path(sweep).stem):
                if not (d / "structure.h5").exists():
                    continue
                import json

                scene = json.loads((d / "results.json").read_text())["scene"]
                gd = scene["polymer"]["Gd"]
                if not any(math.isclose(gd, x) for x in p.gds):
                    continue
                with h5py.File(d / "structure.h5") as s:
                    g = f.create_group(f"{name}/{gd:g}/{scene['mesh']['h_body']:g}")
                    for k in ("count", "trace", "n1"):
                        g.create_dataset(k, data=s[k][:].astype(np.float32), compression="gzip", shuffle=True)
                    g["edges"] = s["edges"][:]
                    cnt, den = s["count"][:], s["density"][:]
                    times = s["times"][:]
                    g.attrs.update(snapshots=int(s["snapshots"][()]), window=s["window"][:],
                                   spacing=float(np.mean(np.diff(times))), density_per_count=float(den.sum() / cnt.sum()),
                                   De=scene["polymer"]["De"], Gd=gd,
                                   dumbbells=scene["polymer"]["dumbbells"], h_body=scene["mesh"]["h_body"],
                                   pitch_angle=scene["geometry"]["pitch_angle"],
                                   filament_radius=scene["geometry"]["filament_radius"])
    return path


def load(path: Path) -> dict:
    import h5py

    maps = {}
    with h5py.File(path) as f:
        for name in f:
            for gd in f[name]:
                for h in f[name][gd]:
                    g = f[name][gd][h]
                    m = {**{k: g[k][:].astype(float) for k in ("count", "trace", "n1", "edges")}, **dict(g.attrs)}
                    m["density"] = m["count"] * m["density_per_count"]
                    maps[(name, float(gd), float(h))] = m
    return maps


def find(maps: dict, name: str, gd: float, h: float | None = None) -> dict | None:
    """The map of sweep ``name`` at ``gd`` (and h_body ``h``; None: any), or None."""
    return next((m for (n, g, hh), m in maps.items()
                 if n == name and math.isclose(g, gd) and (h is None or math.isclose(hh, h))), None)


# %% [markdown]
# ## Table
# Layer means with conservative standard errors (module doc).

# %%
def geometry(m: dict):
    """Distance of each bin centre (in the plane x = 0) from the filament surface, the angle between
    its offset from the nearest centreline point and the radial direction there (0°: the
    filament's outer side, 180°: its inner side, both "sides" in :func:`check`), and a fine grid
    with the filament's cross-section mask for the outline.  The centreline is (α s, R cos s, R sin s),
    R = sin φ, α = cos φ; its section by x = 0 is a bent ellipse, not a circle."""
    phi = m["pitch_angle"] * math.pi
    R, alpha, rf = math.sin(phi), math.cos(phi), m["filament_radius"]
    s = np.linspace(-1.5, 1.5, 1501)  # the nearest centreline points of |y|, |z| < 3 lie within |s| < 1.5
    cx, cy, cz = alpha * s, R * np.cos(s), R * np.sin(s)

    def nearest(Y, Z):
        d2 = cx[None, :] ** 2 + (Y.ravel()[:, None] - cy) ** 2 + (Z.ravel()[:, None] - cz) ** 2
        k = np.argmin(d2, axis=1)
        return np.sqrt(d2[np.arange(k.size), k]).reshape(Y.shape), s[k].reshape(Y.shape)

    c = 0.5 * (m["edges"][1:] + m["edges"][:-1])
    Y, Z = np.meshgrid(c, c, indexing="ij")
    dist, sk = nearest(Y, Z)
    radial = (Y - R * np.cos(sk)) * np.cos(sk) + (Z - R * np.sin(sk)) * np.sin(sk)
    angle = np.degrees(np.arccos(np.clip(radial / np.maximum(dist, 1e-300), -1.0, 1.0)))
    g = np.linspace(R - 2 * rf, R + 2 * rf, 161)
    h = np.linspace(-3 * rf / alpha, 3 * rf / alpha, 161)
    GY, GZ = np.meshgrid(g, h, indexing="ij")
    return dist - rf, angle, (g, h, nearest(GY, GZ)[0] < rf)


def independent_snapshots(m: dict) -> float:
    """Snapshots' worth of independent stress samples: S (1 − ρ)/(1 + ρ) with ρ = exp(−2Δ/De) the
    correlation of QQ between snapshots Δ apart (a Hookean connector relaxes as exp(−t/λ_H), its
    second moment as exp(−2t/λ_H); the equilibrium law, used here for the flowing layer)."""
    rho = math.exp(-2.0 * m["spacing"] / m["De"])
    return max(1.0, m["snapshots"] * (1 - rho) / (1 + rho))


def layer_stats(m: dict, key: str, sel: np.ndarray) -> tuple[float, float]:
    """Mean of map ``key`` over the bins ``sel`` and its standard error (module doc): the density's
    counts as Poisson with every dumbbell counted once (mid-points move slowly: conservative), the
    stresses' with the Gaussian bound and :func:`independent_snapshots`."""
    cnt, per, n = m["count"][sel], m["density_per_count"], sel.sum()
    if key == "density":
        return float(m["density"][sel].mean()), per * math.sqrt(cnt.sum()) / n
    # tr C per bin from its mean tr τ_p: tr⟨QQ⟩ = 3 + De tr τ_p / density (spring units)
    dens = np.where(cnt > 0, m["density"][sel], 1.0)
    trC = np.where(cnt > 0, 3.0 + m["De"] * m["trace"][sel] / dens, 0.0)
    var = (per / m["De"]) ** 2 * np.sum(cnt * 2.0 * trC**2) / independent_snapshots(m)
    return float(m[key][sel].mean()), math.sqrt(var) / n


def table(p, maps: dict) -> dict:
    rows = []
    for (name, gd, _), m in sorted(maps.items()):
        dist, ang, _ = geometry(m)
        near = (dist > p.layer[0]) & (dist < p.layer[1])
        sides = near & ((ang < p.side_angle) | (ang > 180.0 - p.side_angle))
        row = {"sweep": name, "Gd": gd, "De": float(m["De"]), "h_body": float(m["h_body"]),
               "dumbbells": int(m["dumbbells"])}
        for key, sel, tag in (("density", near, "layer_density"), ("trace", near, "layer_trace"),
                              ("n1", sides, "sides_n1")):
            row[tag], row[tag + "_se"] = layer_stats(m, key, sel)
        rows.append(row)
    return {"layer": list(p.layer), "rows": rows}


def show(t: dict) -> None:
    print(f"layer {t['layer'][0]}-{t['layer'][1]}/k from the filament surface; mean ± conservative s.e.")
    print(f"{'sweep':>10s} {'De':>4s} {'Gd':>7s} {'h':>6s} {'N':>6s} {'density':>16s} {'tr tau_p':>16s} {'N1 (sides)':>16s}")
    for r in t["rows"]:
        cells = [f"{r[k]:.3f} ± {r[k + '_se']:.3f}" for k in ("layer_density", "layer_trace", "sides_n1")]
        print(f"{r['sweep']:>10s} {r['De']:4g} {r['Gd']:7g} {r['h_body']:6g} {r['dumbbells']:6d} "
              f"{cells[0]:>16s} {cells[1]:>16s} {cells[2]:>16s}")


# %% [markdown]
# ## Figure
# One grid: rows tr τ_p (De 1), N1 (De 0.2), density (De 1); shared colour scale per row.

# %%
def coarsen(m: dict, k: int) -> dict:
    """The map on k × k merged bins (counts and bin means averaged; the bin stresses are per-volume
    means, so merged bins average them); for the figure only, the checks use the fine bins."""
    nb = (len(m["edges"]) - 1) // k * k

    def merge(a):
        return a[:nb, :nb].reshape(nb // k, k, nb // k, k).mean(axis=(1, 3))

    return {**m, **{key: merge(m[key]) for key in ("count", "density", "trace", "n1")}, "edges": m["edges"][: nb + 1 : k]}


ROWS = (("de1", "trace", "tr τ$_p$ / (η$_p$ω), De = 1", False),
        ("de02", "n1", "N$_1$ = τ$_{θθ}$ − τ$_{rr}$ / (η$_p$ω), De = 0.2", True),
        ("de1", "density", "number density / n$_0$, De = 1", False))


def row_map(maps: dict, sweep: str, gd: float):
    """The map of a figure cell: the 4·10⁴-dumbbell De = 0.2 point where the 10⁴ one ran away."""
    return find(maps, sweep, gd) or (find(maps, "de02_n40k", gd) if sweep == "de02" else None)


def figure(p, maps: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(ROWS), len(p.gds), figsize=(3.3 * len(p.gds) + 1.2, 3.0 * len(ROWS)),
                             constrained_layout=True, squeeze=False)
    for i, (sweep, key, label, signed) in enumerate(ROWS):
        cells = [row_map(maps, sweep, gd) for gd in p.gds]
        cells = [None if m is None else coarsen(m, p.merge) for m in cells]
        vals = []
        for m in cells:
            if m is not None:
                v = np.where(m["count"] > 0, m[key], np.nan)
                e = m["edges"]
                c = 0.5 * (e[1:] + e[:-1])
                inside = (np.abs(c)[:, None] <= p.extent) & (np.abs(c)[None, :] <= p.extent)
                vals.append(v[inside & np.isfinite(v)])
        allv = np.concatenate(vals) if vals else np.array([0.0, 1.0])
        lo, hi = np.percentile(allv, [0.5, 99.5])  # a few noisy bins would wash out the scale
        if signed:
            hi = max(abs(lo), abs(hi))
            lo = -hi
        im = None
        for j, (gd, m) in enumerate(zip(p.gds, cells)):
            ax = axes[i, j]
            if m is None:
                ax.text(0.5, 0.5, "not run", ha="center", transform=ax.transAxes)
            else:
                v = np.ma.masked_invalid(np.where(m["count"] > 0, m[key], np.nan).T)
                im = ax.pcolormesh(m["edges"], m["edges"], v, cmap="RdBu_r" if signed else "viridis",
                                   vmin=lo, vmax=hi)
                _, _, (g, h, inside) = geometry(m)
                ax.contour(g, h, inside.T.astype(float), levels=[0.5], colors="k" if signed else "w", linewidths=1.2)
                ax.set_title(f"Gd = {gd:g}, De = {m['De']:g}, N = {int(m['dumbbells']):,}", fontsize=9)
            ax.set_xlim(-p.extent, p.extent)
            ax.set_ylim(-p.extent, p.extent)
            ax.set_aspect("equal")
            ax.set_xlabel("y' (1/k)")
            ax.set_ylabel("z' (1/k)")
        if im is not None:
            fig.colorbar(im, ax=axes[i, :].tolist(), shrink=0.9).set_label(label, fontsize=9)
    some = next(iter(maps.values()))
    bin_size = float(some["edges"][1] - some["edges"][0]) * p.merge
    fig.suptitle(f"Fig. 6: coupled helix by helical symmetry (φ = 0.27π, r$_f$ = 0.2/k, γ = 0.05; mean of "
                 f"{some['snapshots']} snapshots, t = {some['window'][0]:.3g}–{some['window'][1]:.3g}/ω; bins "
                 f"{bin_size:.2g}/k; outline: the filament's cross-section)", fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# %% [markdown]
# ## Checks

# %%
def check(p, t: dict) -> dict:
    def row(sweep, gd, h=None):  # the table row of a sweep's point
        for r in t["rows"]:
            if r["sweep"] == sweep and math.isclose(r["Gd"], gd) and (h is None or math.isclose(r["h_body"], h)):
                return r
        raise AssertionError(f"no {sweep} point at Gd {gd}")

    small, large = row("de1", p.gds[0]), row("de1", p.gds[-1])
    d = small["layer_trace"] - large["layer_trace"]  # the stress near the filament falls with Gd
    assert d > 3 * math.hypot(small["layer_trace_se"], large["layer_trace_se"]), (small, large)
    de02 = [r for r in t["rows"] if r["sweep"] in ("de02", "de02_n40k") and math.isclose(r["Gd"], p.gds[0])]
    assert de02, "no De = 0.2 point at the smallest Gd"
    for r in de02:  # hoop stress of the azimuthal shear beside the filament
        assert r["sides_n1"] > 3 * r["sides_n1_se"], r
    coarse, fine = row("mesh", p.gds[0], small["h_body"]), row("mesh", p.gds[0], 0.1)  # tracers (γ 0.001)
    deficit = {"h_coarse": coarse["h_body"], "coarse": 1 - coarse["layer_density"],
               "h_fine": fine["h_body"], "fine": 1 - fine["layer_density"],
               "coupled_coarse": 1 - small["layer_density"]}
    # the hypothesis that the tracers' deficit is the discrete flow's divergence (shrinks with h): recorded,
    # not asserted (module doc: the runs refute it)
    deficit["shrinks_with_h"] = bool(
        deficit["fine"] < deficit["coarse"] - 3 * math.hypot(coarse["layer_density_se"], fine["layer_density_se"]))
    deficit["tracers_equal_coupled"] = bool(
        abs(deficit["coupled_coarse"] - deficit["coarse"]) < 3 * math.hypot(coarse["layer_density_se"], small["layer_density_se"]))
    return {"density_deficit": deficit}


def main(**overrides) -> dict:
    p = settings(**overrides)
    path = gather(p) if p.full else Path(p.tables) / "maps.h5"
    maps = load(path)
    t = table(p, maps)
    show(t)
    png = figure(p, maps, Path(p.out) / "fig6.png")
    checks = check(p, t)
    from fem_flag.io.results import write_json

    write_json({**t, **checks, "figure": png.name}, Path(p.out) / "fig6.json")
    return {**t, **checks}


if __name__ == "__main__":
    from fem_flag.studies import literate

    literate.figure_cli(main, __doc__)
