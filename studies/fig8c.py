"""The reference study's Fig. 8c with finite-element resistance coefficients: the speed of a
bacterium against the viscosity ratio Λ = η_c/η_s for n_w = 6, 10, 14, 20 (E. coli) and for
V. cholerae, from the corrected Eq. 29, with the helix's Purcell coefficients (â, b̂, d̂) and the
body's drag and torque (â0, d̂0) computed by fem_flag next to the study's resistive-force (RFT)
and slender-body ones; Λ_c (the argmax of U) for each, and how far it moves.

Helix.  One pitch of the helix (lengths in 1/k, k the arclength wavenumber) between no-slip
walls (square box, side L), x-periodic: two solves (held rotation, unit translation) give the
resistance matrix per wavelength, F = â U − b̂ ω, N = −b̂ U + d̂ ω (force and torque on the fluid,
η = 1).  Confinement: a periodic filament carrying a net axial force has no unbounded limit (the
Stokes paradox of a line force): the mobility M = R⁻¹ grows with the box only in its U–F entry,
by ln(L₂/L₁)/(2π P) (P the pitch; the axial flow of a line force f in a duct is
f ln(ρ_c/ρ)/(2π η), ρ_c = 0.5394 L the square's conformal radius).  The Run cell measures that
law (a check) and replaces the box's cut-off ρ_c by that of a finite flagellum of ``turns``
wavelengths: a line force of length ℓ = turns·P drags the fluid along it on average by
f (ln(ℓ/ρ) + ln 2 − 3/2)/(2π η), i.e. ρ_c = 2 e^(−3/2) ℓ.  The study adds independent flagella
(n_w = the total number of wavelengths on 3-5 flagella of 2-4 wavelengths), so the cut-off is a
single flagellum's (3 wavelengths; 2 and 4 give the band) and the coefficients stay ∝ n_w.

Filament radius.  The study's r_f = 0.01 µm is 0.025/k (E. coli) and 0.020/k (V. cholerae; the
study gives no r_f for it, E. coli's is used).  We solve at r_f = 0.2, 0.1, 0.05 (h_body = r_f/2)
and extrapolate the local mobility as m0 + m1 ln r_f + m2 r_f² (slender-body theory's log and its
O(r_f²) finite-radius terms); fits quadratic and linear in ln r_f give the spread.  One direct
solve at E. coli's r_f (h_body = r_f/2: 86 s, 3.6 GB peak, measured) checks the extrapolation
(â, b̂, d̂ within 0.1, 0.2, 1.0 %).

Body.  The spheroid translating along its axis between no-slip walls (open x ends; box
12×5×5 µm and 24×10×10 µm) and rotating about it in an x-periodic box (4×10×10 and 8×20×20 µm):
wall corrections go as 1/L for the drag and as 1/L³ for the torque, removed by Richardson
extrapolation in the two boxes.  The motor law (A, B) is the study's E. coli one for both cells.

What the force balance decides.  â and b̂ alone depend on the far-field cut-off; the force-free
combinations U/ω = b̂/â and d̂ − b̂²/â do not, and are compared with slender-body (Lighthill) RFT
within its O(1/ln(λ/r_f)) error; the study's Gray–Hancock d̂ is far too low.  The argmax of U from
the linear force/torque/motor balance (no closed form) equals the corrected Eq. 30 and differs
from that of the printed Eq. 29 (B/(â0Λ)).  The study reads V. cholerae's motility as reduced
(Λ_c < 1), which is what the printed formula's argmax gives (0.51 with the study's coefficients);
the force balance gives Λ_c = 1.20 (RFT) and 1.16 (FEM), gains of 0.8 % and 0.5 % before the speed
falls (the table's "gain" column).

    python studies/fig8c.py              # the 27 FEM solves (measured 17 min beside 2 other jobs on 2 cores), tables, figure, checks
    python studies/fig8c.py --resume     # only the solves missing from results/fig8c/solves.csv
    python studies/fig8c.py --report     # tables, figure and checks from the committed solves (seconds)

From a test or a notebook: ``main(**SMALL)`` is the report (committed ``solves.csv``).
"""

# %% [markdown]
# ## Parameters
# Every knob of the study; `main(**overrides)` and the command line override them.

# %%
import argparse
import csv
import json
import logging
import math
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from scipy.optimize import minimize_scalar

from fem_flag.analytic import rft, spheroid, swimming
from fem_flag.studies import literate

logger = logging.getLogger("fig8c")

ROOT = Path(__file__).resolve().parent
# flagella: pitch angle φ/π, the length unit 1/k in µm, the study's r_f [µm], wavelengths per flagellum
# (E. coli: wavelength along the filament 2.5 µm, so 1/k = 2.5/(2π) µm; V. cholerae: pitch 2 µm,
# 1/k = 2/(2π cos φ) µm; V. cholerae's r_f is not given by the study: its E. coli value is used)
helices = {"ecoli": {"pitch_angle": 0.23, "unit_um": 2.5 / (2 * math.pi), "r_f_um": 0.01, "turns": 3.0},
           "vcholerae": {"pitch_angle": 0.286, "unit_um": 2.0 / (2 * math.pi * math.cos(0.286 * math.pi)),
                         "r_f_um": 0.01, "turns": 3.0}}
turns_band = (2.0, 4.0)  # wavelengths per flagellum bracketing the far-field cut-off [-]
radii = [0.2, 0.1, 0.05]  # FEM filament radii [1/k], coarsest first
h_ratio = 0.5  # h_body = h_ratio · r_f [-]
h_far = 1.5  # far-field mesh size of the helix [1/k]
boxes = [12.0, 24.0]  # lateral sides of the helix's no-slip box [1/k]
h_levels = [0.2, 0.1, 0.05]  # helix mesh refinement at r_f = radii[0], box boxes[0] [1/k]
# cell bodies: semi-axes (major along the axis, minor) [µm]
bodies = {"ecoli": (1.0, 0.5), "vcholerae": (1.1, 0.3)}
body_h_ratio = 0.16  # body h_body = body_h_ratio · minor semi-axis [-]
translation_boxes = [[12.0, 5.0, 5.0], [24.0, 10.0, 10.0]]  # [µm]; the second is the first doubled
rotation_boxes = [[4.0, 10.0, 10.0], [8.0, 20.0, 20.0]]  # [µm]; ditto
# E. coli body rotation in rotation_boxes[0]: refinement by √2 down to the production h [µm]
# (h = 0.04 would need ~4 GB for the direct factorisation)
body_h_levels = [0.16, 0.08 * math.sqrt(2), 0.08]
n_ws = [6, 10, 14, 20]  # E. coli wavelengths n_w [-]
n_w_vc = 3  # V. cholerae's single flagellum [-]
lam_min, lam_max, n_lam = 1.0, 6.0, 101  # Λ grid of the curves [-]
# flagella solved also at the study's own r_f (E. coli: 0.0251/k, h_body 0.0126: 86 s, 3.6 GB peak,
# measured), to check the extrapolation in r_f
validate = ["ecoli"]
resume = False  # True: keep the solves already in out/solves.csv, run only the missing ones
cache_dir = None  # mesh cache directory; None: the package default
tables = ROOT / "results" / "fig8c"  # the committed solves.csv read when full is False
out = ROOT / "results" / "fig8c"  # where solves.csv, coefficients.csv, curves.csv, fig8c.json/png go
full = True  # True: run the FEM solves; False: read tables/solves.csv and run Table, Figure, Checks

PARAMETERS = ("helices", "turns_band", "radii", "h_ratio", "h_far", "boxes", "h_levels", "bodies",
              "body_h_ratio", "translation_boxes", "rotation_boxes", "body_h_levels", "n_ws", "n_w_vc",
              "lam_min", "lam_max", "n_lam", "validate", "resume", "cache_dir", "tables", "out", "full")
# small settings (tests): the committed solves through the Table, Figure and Checks cells (seconds)
SMALL = {"full": False}


def square_conformal_radius(rho: float = 0.01, n_terms: int = 20000) -> float:
    """Conformal radius of the unit square seen from its centre [side lengths]: ρ_c = ρ exp(2π G), G the
    Dirichlet Green's function of −∇² at distance ρ from the source (its sine series in x, exact in y);
    0.53935 (the O(ρ²) remainder is below 1e-6 at ρ = 0.01)."""
    k = np.pi * np.arange(1, n_terms + 1)
    a, b = 0.5 * k, (0.5 - rho) * k  # sinh(a) sinh(b) / sinh(k) in exponentials that cannot overflow
    g = np.sum(np.sin(0.5 * k) ** 2 / k * (np.exp(a + b - k) - np.exp(a - b - k) - np.exp(b - a - k)
                                           + np.exp(-a - b - k)) / (1 - np.exp(-2 * k)))
    return rho * math.exp(2 * math.pi * g)


RHO_SQUARE = square_conformal_radius()  # a square duct of side L is, for a line force at its centre, a tube of radius 0.5394 L
END_FACTOR = 2 * math.exp(-1.5)  # ρ_c = END_FACTOR · ℓ for a line force of length ℓ (module doc)


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Run
# Every FEM solve is one row of ``solves.csv``: the helix's â, b̂, d̂ per wavelength [1/k, 1/k²,
# 1/k³] or the body's drag [µm] and torque [µm³] (η = 1, unit speed and rate), its wall time [s]
# (meshing included) and peak memory [GB]; each runs in its own process.

# %%
FIELDS = ("kind", "organism", "r_f", "h_body", "box", "a", "b", "d", "drag", "torque", "reciprocity", "seconds",
          "peak_GB")


def helix_scene(phi_over_pi: float, r_f: float, h_body: float, side: float, h_far_: float):
    from fem_flag.scene import scene_from_dict

    return scene_from_dict({"geometry": {"kind": "helix", "pitch_angle": phi_over_pi, "filament_radius": r_f,
                                         "lateral_size": side},
                            "mesh": {"h_body": h_body, "h_far": h_far_}, "flow": {"lateral_boundary": "no-slip"}})


def body_scene(motion: str, axes: tuple, box: list, h_body: float):
    from fem_flag.scene import load_scene

    name = "spheroid-translation" if motion == "translation" else "spheroid-rotation"
    return load_scene(name).with_updates(geometry={"semi_axes": list(axes), "box": list(box)},
                                         mesh={"h_body": h_body})


def _fresh(scene, cache_dir) -> dict:
    """Run a scene in its own spawned process (its own peak memory: successive solves in one process
    were seen to keep ~20 GB resident); the flattened observables, wall time and peak memory."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from fem_flag.studies.tradeoff import _measure

    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        return pool.submit(_measure, scene.model_dump(mode="json", exclude_unset=True), cache_dir).result()


def solve_helix(organism: str, r_f: float, h_body: float, side: float, p) -> dict:
    """One no-slip-wall resistance solve of the helix (a row of ``solves.csv``)."""
    t0 = time.perf_counter()
    m = _fresh(helix_scene(p.helices[organism]["pitch_angle"], r_f, h_body, side, p.h_far), p.cache_dir)
    o = m["observables"]
    return {"kind": "helix", "organism": organism, "r_f": r_f, "h_body": h_body, "box": side,
            **{k: o[f"resistance.{k}"] for k in "abd"}, "reciprocity": o["reciprocity_error"],
            "seconds": time.perf_counter() - t0, "peak_GB": m["peak_memory_bytes"] / 1e9}


def solve_body(organism: str, motion: str, box: list, h_body: float, p) -> dict:
    """One spheroid solve: the drag of unit translation or the torque of unit rotation."""
    t0 = time.perf_counter()
    m = _fresh(body_scene(motion, p.bodies[organism], box, h_body), p.cache_dir)
    key = "drag" if motion == "translation" else "torque"
    return {"kind": f"body-{motion}", "organism": organism, "h_body": h_body, "box": "x".join(f"{v:g}" for v in box),
            key: m["observables"][key], "seconds": time.perf_counter() - t0, "peak_GB": m["peak_memory_bytes"] / 1e9}


def run_solves(p) -> list[dict]:
    """Every solve of the study; with ``p.resume`` the rows already in ``out/solves.csv`` are kept."""
    done = read_rows(Path(p.out) / "solves.csv") if p.resume and (Path(p.out) / "solves.csv").exists() else []
    rows = []

    def add(kind, org, solve, r_f=None, h=None, box=None):  # the table is rewritten after every solve
        for r in done:
            if (r["kind"] == kind and r["organism"] == org and math.isclose(r["h_body"], h)
                    and (r_f is None or math.isclose(r["r_f"], r_f))
                    and (r["box"] == box if isinstance(box, str) else math.isclose(r["box"], box))):
                rows.append(r)
                return
        row = solve()
        rows.append(row)
        write_rows(rows, Path(p.out) / "solves.csv")
        logger.info("solve %d done: %s %s, %.1f s, %.2f GB", len(rows), kind, org, row["seconds"], row["peak_GB"])
        print("  ".join(f"{k}={row[k]:.6g}" if isinstance(row[k], float) else f"{k}={row[k]}"
                        for k in FIELDS if k in row), flush=True)

    def helix(org, r_f, h, side):
        add("helix", org, lambda: solve_helix(org, r_f, h, side, p), r_f, h, side)

    def body(org, motion, box, h):
        add(f"body-{motion}", org, lambda: solve_body(org, motion, box, h, p), None, h,
            "x".join(f"{v:g}" for v in box))

    for org in p.helices:
        for r_f in p.radii:
            for side in p.boxes:
                helix(org, r_f, p.h_ratio * r_f, side)
        for h in p.h_levels:
            if not math.isclose(h, p.h_ratio * p.radii[0]):
                helix(org, p.radii[0], h, p.boxes[0])
    for org, (_, minor) in p.bodies.items():
        for box in p.translation_boxes:
            body(org, "translation", box, p.body_h_ratio * minor)
        for box in p.rotation_boxes:
            body(org, "rotation", box, p.body_h_ratio * minor)
    for h in p.body_h_levels:
        if not math.isclose(h, p.body_h_ratio * p.bodies["ecoli"][1]):
            body("ecoli", "rotation", p.rotation_boxes[0], h)
    for org in p.validate:  # the study's own r_f, directly: a check of the extrapolation in r_f
        r_star = p.helices[org]["r_f_um"] / p.helices[org]["unit_um"]
        helix(org, r_star, p.h_ratio * r_star, max(p.boxes))
    return rows


def write_rows(rows: list[dict], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{r[k]:.10g}" if isinstance(r.get(k), float) else r.get(k, "")) for k in FIELDS})


def read_rows(path: Path) -> list[dict]:
    def conv(k, v):
        if v == "" or k in ("kind", "organism"):
            return v if v != "" else None
        try:
            return float(v)
        except ValueError:
            return v

    with path.open(newline="") as fh:
        return [{k: conv(k, v) for k, v in r.items()} for r in csv.DictReader(fh)]


# %% [markdown]
# ## Table
# From the solves: the helix mobility per wavelength with the box's far-field cut-off exchanged
# for a flagellum's, extrapolated in ln r_f to the study's r_f; the body's coefficients
# extrapolated in the box; then U(Λ) and Λ_c for each coefficient set.

# %%
E_UU = np.array([[1.0, 0.0], [0.0, 0.0]])


def mobility(r: dict) -> np.ndarray:
    """M = R⁻¹ of a helix row, R = [[â, −b̂], [−b̂, d̂]] (η = 1, lengths 1/k)."""
    return np.linalg.inv(np.array([[r["a"], -r["b"]], [-r["b"], r["d"]]]))


def resistance(M: np.ndarray) -> dict:
    R = np.linalg.inv(M)
    return {"a": float(R[0, 0]), "b": float(-R[0, 1]), "d": float(R[1, 1])}


def pitch(phi_over_pi: float) -> float:
    """The pitch P = 2π cos φ [1/k]."""
    return 2 * math.pi * math.cos(phi_over_pi * math.pi)


def sbt_slope(phi_over_pi: float) -> np.ndarray:
    """dM/d ln(1/r_f) of slender-body theory's local term, (I + t̂t̂)/(4π η) per length, on the rigid
    motions of one wavelength (filament length 2π/k): [[1 + c², cs/R], [cs/R, (1 + s²)/R²]]/(8π²),
    R = sin φ the helix radius."""
    phi = phi_over_pi * math.pi
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[1 + c * c, c], [c, (1 + s * s) / s**2]]) / (8 * math.pi**2)


def observed_order(h: list, v: list) -> tuple[float, float]:
    """Order p and the extrapolated value v∞ from three levels of one refinement ratio q.

    v(h) = v∞ + C hᵖ: p = ln|(v₀ − v₁)/(v₁ − v₂)| / ln q and v∞ = v₂ − (v₁ − v₂)/(qᵖ − 1), levels
    ordered coarse to fine.
    """
    i = np.argsort(h)[::-1]
    (h0, h1, h2), (v0, v1, v2) = (np.asarray(h)[i]), (np.asarray(v)[i])
    q = h0 / h1
    if not math.isclose(h1 / h2, q, rel_tol=1e-6):
        raise ValueError(f"refinement levels {sorted(h)} do not share one ratio")
    p = math.log(abs((v0 - v1) / (v1 - v2))) / math.log(q)
    return p, float(v2 - (v1 - v2) / (q**p - 1))


def helix_analysis(rows: list[dict], org: str, p) -> dict:
    g = p.helices[org]
    P, unit = pitch(g["pitch_angle"]), g["unit_um"]
    rows = [r for r in rows if r["kind"] == "helix" and r["organism"] == org]
    prod = {(r["r_f"], r["box"]): r for r in rows if math.isclose(r["h_body"], p.h_ratio * r["r_f"])}
    L1, L2 = min(p.boxes), max(p.boxes)
    box_law, local = [], {}
    for r_f in p.radii:
        M1, M2 = mobility(prod[(r_f, L1)]), mobility(prod[(r_f, L2)])
        box_law.append({"r_f": r_f, "dM_UU": M2[0, 0] - M1[0, 0], "predicted": math.log(L2 / L1) / (2 * math.pi * P),
                        "dM_Uw_rel": (M2[0, 1] - M1[0, 1]) / M2[0, 1], "dM_ww_rel": (M2[1, 1] - M1[1, 1]) / M2[1, 1]})
        local[r_f] = M2 - E_UU * math.log(RHO_SQUARE * L2) / (2 * math.pi * P)
    x = np.log(np.array(p.radii))
    r_star, ls = g["r_f_um"] / unit, math.log(g["r_f_um"] / unit)
    m = np.array([local[r] for r in p.radii]).reshape(len(x), 4)
    # primary: m0 + m1 ln r_f + m2 r_f² through the three radii (slender-body theory's log plus its
    # O(r_f²) finite-radius terms, e.g. the filament's spin about its centreline, 4π η r_f² cos²φ per length)
    X = np.column_stack([np.ones_like(x), x, np.exp(2 * x)])
    c_r2 = np.linalg.lstsq(X, m, rcond=None)[0]
    m_r2 = (c_r2[0] + c_r2[1] * ls + c_r2[2] * r_star**2).reshape(2, 2)
    # alternatives, their spread the extrapolation's uncertainty: quadratic in ln r_f (the slope's own
    # O(1/ln²) drift), and the line through the two finest radii
    c_q = np.polyfit(x, m, 2)
    m_quad = (c_q[0] * ls**2 + c_q[1] * ls + c_q[2]).reshape(2, 2)
    fi = np.argsort(p.radii)[:2]
    slope2 = (m[fi[0]] - m[fi[1]]) / (x[fi[0]] - x[fi[1]])
    m_lin = (m[fi[0]] + slope2 * (ls - x[fi[0]])).reshape(2, 2)
    slope = c_r2[1].reshape(2, 2)  # dM/d ln r_f of the primary fit

    def at(Mloc, turns):
        M = Mloc + E_UU * math.log(END_FACTOR * turns * P) / (2 * math.pi * P)
        c = resistance(M)
        return {"a": c["a"] * unit, "b": c["b"] * unit**2, "d": c["d"] * unit**3}

    raw = prod[(min(p.radii), L2)]
    sets = {"fem": at(m_r2, g["turns"]), "fem_quadratic_log": at(m_quad, g["turns"]),
            "fem_linear_log": at(m_lin, g["turns"]),
            "fem_turns_lo": at(m_r2, p.turns_band[0]), "fem_turns_hi": at(m_r2, p.turns_band[1]),
            "fem_box_raw": {"a": raw["a"] * unit, "b": raw["b"] * unit**2, "d": raw["d"] * unit**3}}
    phi = g["pitch_angle"] * math.pi
    for theory, name in (("gray-hancock", "rft"), ("lighthill", "lighthill")):
        c = rft.resistance_coefficients(phi, g["r_f_um"], k=1 / unit, theory=theory)
        sets[name] = {"a": c["a"], "b": c["b"], "d": c["d"]}
    direct = [r for (rf, box), r in prod.items() if math.isclose(rf, r_star, rel_tol=1e-6) and box == L2]
    validation = None
    if direct:  # the study's r_f solved directly: the extrapolation's check
        Md = mobility(direct[0]) - E_UU * math.log(RHO_SQUARE * L2) / (2 * math.pi * P)
        validation = {"direct": at(Md, g["turns"]), "seconds": direct[0]["seconds"]}
        validation["rel_diff"] = {k: validation["direct"][k] / sets["fem"][k] - 1 for k in "abd"}
    force_free = {k: {"U_over_omega": c["b"] / c["a"], "torque": c["d"] - c["b"] ** 2 / c["a"]}
                  for k, c in sets.items()}  # µm/rad and µm³ (η = 1): independent of M_UU, i.e. of the cut-off
    conv = {}
    lev = sorted([r for r in rows if math.isclose(r["r_f"], p.radii[0]) and math.isclose(r["box"], L1)],
                 key=lambda r: -r["h_body"])
    if len(lev) >= 3:
        hs = [r["h_body"] for r in lev]
        i = next(j for j, r in enumerate(lev) if math.isclose(r["h_body"], p.h_ratio * p.radii[0]))
        for k in "abd":
            order, limit = observed_order(hs, [r[k] for r in lev])
            conv[k] = {"order": order, "h": hs, "values": [r[k] for r in lev], "limit": limit,
                       "production_rel_error": float(lev[i][k] / limit - 1)}  # the production h = h_ratio·r_f
    return {"pitch": P, "unit_um": unit, "r_star": r_star, "box_law": box_law, "slope": slope.tolist(),
            "sbt_slope": (-sbt_slope(g["pitch_angle"])).tolist(), "local": {r: local[r].tolist() for r in p.radii},
            "m_r2": m_r2.tolist(), "m_quad": m_quad.tolist(), "m_lin": m_lin.tolist(), "sets": sets, "convergence": conv,
            "force_free": force_free, "validation": validation,
            "seconds": sum(r["seconds"] for r in rows)}


def body_analysis(rows: list[dict], org: str, p) -> dict:
    major, minor = p.bodies[org]
    h = p.body_h_ratio * minor

    def pick(kind, box):
        key = "x".join(f"{v:g}" for v in box)
        return next(r for r in rows if r["kind"] == kind and r["organism"] == org and r["box"] == key
                and math.isclose(r["h_body"], h))

    F1, F2 = (pick("body-translation", b)["drag"] for b in p.translation_boxes)
    N1, N2 = (pick("body-rotation", b)["torque"] for b in p.rotation_boxes)
    a0 = 1 / (2 / F2 - 1 / F1)  # mobility linear in 1/L (walls): 1/F∞ = 2/F(2L) − 1/F(L)
    d0 = N2 + (N2 - N1) / 7  # periodic images: N(L) = N∞(1 + c/L³)
    out = {"a0_boxes": [F1, F2], "d0_boxes": [N1, N2], "a0_fem": a0, "d0_fem": d0,
           "a0_exact": spheroid.drag_axial_exact(minor, major), "d0_exact": spheroid.torque_axial_exact(minor, major),
           "a0_slender": spheroid.drag_axial_slender(minor, major),
           "d0_slender": spheroid.torque_axial_slender(minor, major),
           "seconds": sum(r["seconds"] for r in rows if r["kind"].startswith("body") and r["organism"] == org)}
    lev = sorted([r for r in rows if r["kind"] == "body-rotation" and r["organism"] == org
                  and r["box"] == "x".join(f"{v:g}" for v in p.rotation_boxes[0])], key=lambda r: -r["h_body"])
    if len(lev) >= 3:
        order, limit = observed_order([r["h_body"] for r in lev], [r["torque"] for r in lev])
        i = next(j for j, r in enumerate(lev) if math.isclose(r["h_body"], h))
        out["convergence"] = {"order": order, "h": [r["h_body"] for r in lev], "values": [r["torque"] for r in lev],
                              "limit": limit, "production_rel_error": lev[i]["torque"] / limit - 1}
    return out


def speed_model(hel: dict, a0: float, d0: float, n_w: float, p) -> dict:
    """U(Λ) grid, U(1) and Λ_c (closed form, corrected Eq. 30, and the numerical argmax of the solve)."""
    m = swimming.ECOLI_MOTOR
    a, b, d = (n_w * hel[k] for k in "abd")
    lams = np.linspace(p.lam_min, p.lam_max, p.n_lam)
    U = np.array([swimming.solve_bacterium(a, b, d, a0, d0, m["A"], m["B"], m["eta_s"], L)["U"] for L in lams])
    U_cf = np.array([swimming.swimming_speed_closed_form(a, b, d, a0, d0, m["A"], m["B"], m["eta_s"], L) for L in lams])
    big = [1e4, 2e4]
    Ub = [swimming.solve_bacterium(a, b, d, a0, d0, m["A"], m["B"], m["eta_s"], L)["U"] for L in big]
    c1 = a0 * (d * m["eta_s"] + m["B"])
    c0 = (a * d - b * b) * m["eta_s"] + m["B"] * (a0 * d / d0 + a)
    printed = minimize_scalar(lambda x: -swimming.swimming_speed_eq29_as_printed(
        a, b, d, a0, d0, m["A"], m["B"], m["eta_s"], math.exp(x)), bounds=(math.log(1e-3), math.log(1e3)),
        method="bounded", options={"xatol": 1e-10})
    lc = swimming.optimal_viscosity_ratio(a, b, d, a0, d0, m["B"], m["eta_s"])
    # the polymer only raises η_c: the gain is that of the best Λ ≥ 1 (zero where Λ_c ≤ 1)
    U_max = swimming.solve_bacterium(a, b, d, a0, d0, m["A"], m["B"], m["eta_s"], max(lc, 1.0))["U"]
    return {"lams": lams, "U": U, "U_closed_form_maxdev": float(np.max(np.abs(U_cf / U - 1))),
            "Lambda_c_printed": math.exp(printed.x), "gain_at_Lambda_c": U_max / U[0] - 1,
            "Lambda_c": lc,
            "Lambda_c_numerical": swimming.optimal_viscosity_ratio_numerical(a, b, d, a0, d0, m["A"], m["B"], m["eta_s"]),
            "slope_at_1e4": math.log(Ub[1] / Ub[0]) / math.log(big[1] / big[0]), "c0_over_c1": c0 / c1}


def table(rows: list[dict], p) -> dict:
    hel = {org: helix_analysis(rows, org, p) for org in p.helices}
    bod = {org: body_analysis(rows, org, p) for org in p.bodies}
    cases = {}
    for org, nws in (("ecoli", p.n_ws), ("vcholerae", [p.n_w_vc])):
        b = bod[org]
        body = {"rft": (b["a0_slender"], b["d0_slender"]), "fem": (b["a0_fem"], b["d0_fem"])}
        for n_w in nws:
            for label, hset, bset in (("rft", "rft", "rft"), ("fem", "fem", "fem"), ("fem_turns_lo", "fem_turns_lo", "fem"),
                                      ("fem_turns_hi", "fem_turns_hi", "fem"), ("fem_quadratic_log", "fem_quadratic_log", "fem"),
                                      ("fem_linear_log", "fem_linear_log", "fem"),
                                      ("fem_helix_slender_body", "fem", "rft")):
                cases[(org, n_w, label)] = speed_model(hel[org]["sets"][hset], *body[bset], n_w, p)
    return {"helix": hel, "body": bod, "cases": cases}


def show(t: dict, p) -> None:
    for org, h in t["helix"].items():
        print(f"\n{org}: pitch {h['pitch'] * h['unit_um']:.4f} µm, 1/k = {h['unit_um']:.4f} µm, "
              f"study r_f = {h['r_star']:.4f}/k; FEM solves {h['seconds']:.0f} s")
        for bl in h["box_law"]:
            print(f"  r_f {bl['r_f']:.3g}: ΔM_UU box {min(p.boxes):g}→{max(p.boxes):g} = {bl['dM_UU']:.6f} "
                  f"(line-force law {bl['predicted']:.6f}, {bl['dM_UU'] / bl['predicted'] - 1:+.2%}); "
                  f"ΔM_Uω {bl['dM_Uw_rel']:+.2%}, ΔM_ωω {bl['dM_ww_rel']:+.2%}")
        s, q = np.array(h["slope"]), np.array(h["sbt_slope"])
        print(f"  dM/d ln r_f (fit m0 + m1 ln r_f + m2 r_f²) {s[0, 0]:.5f} {s[0, 1]:.5f} {s[1, 1]:.5f} | slender-body "
              f"{q[0, 0]:.5f} {q[0, 1]:.5f} {q[1, 1]:.5f}")
        for k, c in h["convergence"].items():
            v = c["values"]
            tail = (f"order {c['order']:.2f}, error at h = r_f/2 ≈ {c['production_rel_error']:+.2%}" if c["order"] > 0.5
                    else f"no order resolved, level-to-level changes "
                         f"{', '.join(f'{v[i + 1] / v[i] - 1:+.2%}' for i in range(len(v) - 1))}")
            print(f"  mesh (r_f {p.radii[0]:g}, box {min(p.boxes):g}) {k}: h {c['h']} -> {np.round(v, 5).tolist()}, {tail}")
        print(f"  {'set':24s} {'â [µm]':>9s} {'b̂ [µm²]':>9s} {'d̂ [µm³]':>9s} {'b̂/â [µm]':>9s} {'d̂−b̂²/â':>9s}"
              "   (per wavelength)")
        for name, c in h["sets"].items():
            ff = h["force_free"][name]
            print(f"  {name:24s} {c['a']:9.4f} {c['b']:9.5f} {c['d']:9.5f} {ff['U_over_omega']:9.5f} {ff['torque']:9.5f}")
        if h["validation"]:
            v, c = h["validation"], h["validation"]["direct"]
            print(f"  {'direct at study r_f':24s} {c['a']:9.4f} {c['b']:9.5f} {c['d']:9.5f}   (vs fem: "
                  + ", ".join(f"{k} {v['rel_diff'][k]:+.2%}" for k in "abd") + f"; {v['seconds']:.0f} s)")
    for org, b in t["body"].items():
        print(f"\n{org} body {p.bodies[org]} µm: â0 boxes {np.round(b['a0_boxes'], 4).tolist()} -> FEM {b['a0_fem']:.4f} "
              f"| exact {b['a0_exact']:.4f} ({b['a0_fem'] / b['a0_exact'] - 1:+.2%}) | slender {b['a0_slender']:.4f} µm")
        print(f"  d̂0 boxes {np.round(b['d0_boxes'], 4).tolist()} -> FEM {b['d0_fem']:.4f} | exact {b['d0_exact']:.4f} "
              f"({b['d0_fem'] / b['d0_exact'] - 1:+.2%}) | slender {b['d0_slender']:.4f} µm³; FEM solves {b['seconds']:.0f} s")
        if "convergence" in b:
            c = b["convergence"]
            print(f"  torque mesh h {c['h']} -> {np.round(c['values'], 5).tolist()}: order {c['order']:.2f}, "
                  f"error at production h ≈ {c['production_rel_error']:+.2%}")
    print(f"\n{'organism':10s} {'n_w':>4s} {'U(1) RFT':>9s} {'U(1) FEM':>9s} {'Λ_c RFT':>8s} {'Λ_c FEM':>8s} "
          f"{'move':>7s} {'FEM band (2-4 turns)':>21s} {'FEM, slender body':>18s} {'gain RFT/FEM':>14s} "
          f"{'printed Eq.29 RFT':>17s}   [U in µm/s]")
    for (org, n_w, label), c in t["cases"].items():
        if label != "fem":
            continue
        r = t["cases"][(org, n_w, "rft")]
        lo, hi = t["cases"][(org, n_w, "fem_turns_lo")], t["cases"][(org, n_w, "fem_turns_hi")]
        mix = t["cases"][(org, n_w, "fem_helix_slender_body")]
        print(f"{org:10s} {n_w:4d} {1e3 * r['U'][0]:9.2f} {1e3 * c['U'][0]:9.2f} {r['Lambda_c']:8.4f} {c['Lambda_c']:8.4f} "
              f"{c['Lambda_c'] / r['Lambda_c'] - 1:+7.1%} {lo['Lambda_c']:10.4f}-{hi['Lambda_c']:<10.4f} {mix['Lambda_c']:18.4f} "
              f"{r['gain_at_Lambda_c']:+6.2%}/{c['gain_at_Lambda_c']:+6.2%} {r['Lambda_c_printed']:17.4f}")


def write_tables(t: dict, p) -> None:
    o = Path(p.out)
    o.mkdir(parents=True, exist_ok=True)
    with (o / "coefficients.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["organism", "set", "a_um", "b_um2", "d_um3", "a0_um", "d0_um3"])
        for org, h in t["helix"].items():
            b = t["body"][org]
            for name, c in h["sets"].items():
                a0, d0 = (b["a0_slender"], b["d0_slender"]) if name in ("rft", "lighthill") else (b["a0_fem"], b["d0_fem"])
                w.writerow([org, name, f"{c['a']:.6g}", f"{c['b']:.6g}", f"{c['d']:.6g}", f"{a0:.6g}", f"{d0:.6g}"])
    with (o / "curves.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        keys = [k for k in t["cases"] if k[2] in ("rft", "fem")]
        w.writerow(["Lambda"] + [f"U_over_U1_{org}_nw{n}_{lab}" for org, n, lab in keys])
        lams = t["cases"][keys[0]]["lams"]
        for i, L in enumerate(lams):
            w.writerow([f"{L:.4g}"] + [f"{t['cases'][k]['U'][i] / t['cases'][k]['U'][0]:.6g}" for k in keys])
    summary = {"units": {"a": "µm", "b": "µm²", "d": "µm³", "a0": "µm", "d0": "µm³", "U1": "µm/s"},
               "motor": swimming.ECOLI_MOTOR,
               "settings": {"radii_over_k": p.radii, "h_ratio": p.h_ratio, "boxes_over_k": p.boxes,
                            "translation_boxes_um": p.translation_boxes, "rotation_boxes_um": p.rotation_boxes,
                            "body_h_ratio": p.body_h_ratio, "turns": {k: v["turns"] for k, v in p.helices.items()},
                            "turns_band": p.turns_band},
               "Lambda_c": {f"{org}_nw{n}_{lab}": c["Lambda_c"] for (org, n, lab), c in t["cases"].items()},
               "Lambda_c_printed_eq29": {f"{org}_nw{n}_{lab}": c["Lambda_c_printed"]
                                         for (org, n, lab), c in t["cases"].items()},
               "gain_at_Lambda_c": {f"{org}_nw{n}_{lab}": c["gain_at_Lambda_c"] for (org, n, lab), c in t["cases"].items()},
               "U1_um_per_s": {f"{org}_nw{n}_{lab}": 1e3 * c["U"][0] for (org, n, lab), c in t["cases"].items()},
               "helix": {org: {k: h[k] for k in ("pitch", "unit_um", "r_star", "box_law", "sets", "force_free", "validation",
                                                 "convergence",
                                                 "slope", "sbt_slope", "seconds")} for org, h in t["helix"].items()},
               "body": t["body"]}
    (o / "fig8c.json").write_text(json.dumps(summary, indent=1, default=float) + "\n")


# %% [markdown]
# ## Figure

# %%
def figure(t: dict, p) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9.0, 4.8))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    keys = [(org, n) for org, n, lab in t["cases"] if lab == "fem"]
    for i, (org, n) in enumerate(keys):
        col = colors[i % len(colors)]
        name = f"E. coli n_w = {n}" if org == "ecoli" else f"V. cholerae n_w = {n}"
        for lab, ls in (("rft", "--"), ("fem", "-")):
            c = t["cases"][(org, n, lab)]
            ax.plot(c["lams"], c["U"] / c["U"][0], ls, color=col,
                    label=f"{name}, {'FEM' if lab == 'fem' else 'RFT'} (Λ_c = {c['Lambda_c']:.2f})")
            if c["Lambda_c"] > c["lams"][0]:  # the maximum, where it lies on the curve (Λ ≥ 1)
                ax.plot(c["Lambda_c"], 1 + c["gain_at_Lambda_c"], "o" if lab == "fem" else "s", color=col,
                        mfc=col if lab == "fem" else "none", ms=4)
    ax.axhline(1, color="0.7", lw=0.8)
    ax.set_xlabel("Λ = η_c / η_s  [-]")
    ax.set_ylabel("U(Λ) / U(Λ = 1)  [-]")
    ax.set_title("Fig. 8c: corrected Eq. 29; FEM coefficients (solid, ●) vs RFT + slender body (dashed, □); "
                 "markers at Λ_c", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    Path(p.out).mkdir(parents=True, exist_ok=True)
    path = Path(p.out) / "fig8c.png"
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# %% [markdown]
# ## Checks

# %%
def checks(rows: list[dict], t: dict, p) -> None:
    # the square duct's cut-off: its Green's-function series converged (another ρ, ten times the terms)
    assert abs(square_conformal_radius(0.003, 200000) / RHO_SQUARE - 1) < 1e-6, RHO_SQUARE
    for r in rows:
        if r["kind"] == "helix":
            # held rotation's x-force = unit translation's torque (symmetric resistance matrix): the direct
            # solve's ~1e-15 residuals amplified by the 1e7 penalty scale (tests/test_newtonian.py)
            assert r["reciprocity"] < 1e-8, r
    for org, h in t["helix"].items():
        for bl in h["box_law"]:
            # confinement: the box changes M_UU by the line-force (Stokes paradox) law; the rest of the wall
            # effect is O((R_h/ρ_c)²) ≈ (0.78/7.1)² = 1.2 % of an entry at L = 12 — bounded by 2 % of M_UU's
            # increment (measured ≤ 0.3 %), and M_ωω, M_Uω move by less than that 1.2 %
            assert abs(bl["dM_UU"] / bl["predicted"] - 1) < 0.02, (org, bl)
            assert abs(bl["dM_ww_rel"]) < 0.012 and abs(bl["dM_Uw_rel"]) < 0.012, (org, bl)
        # the r_f dependence is slender-body theory's (I + t̂t̂) ln(1/r_f)/(4π η) local term: the fitted
        # slope within that theory's O(1/ln(P/r_f)) error at the finest pair's mean radius (the O(1)
        # nonlocal coupling to the radial force component enters the slope at that order)
        s, q = np.array(h["slope"]), np.array(h["sbt_slope"])
        eps_slope = 1 / math.log(h["pitch"] / math.sqrt(min(p.radii) * sorted(p.radii)[1]))
        for i, j in ((0, 0), (0, 1), (1, 1)):
            assert abs(s[i, j] / q[i, j] - 1) < eps_slope, (org, i, j, s, q)
        # mesh convergence: â and d̂ at the order of straight-sided P2 elements on a curved surface (2, ±0.6)
        # with the production mesh (h = r_f/2) within 2 %; b̂ ∝ (k_n − k_t) is a difference of forces 3×
        # smaller than their sum, so their ~0.07 % non-nested-mesh scatter is ~0.2 % in b̂: no order is
        # resolved there, and its level-to-level changes must stay below 0.5 %
        for k, c in h["convergence"].items():
            if k == "b":
                v = c["values"]
                assert max(abs(v[i + 1] / v[i] - 1) for i in range(len(v) - 1)) < 0.005, (org, c)
                continue
            assert 1.4 < c["order"] < 2.6, (org, k, c)
            assert abs(c["production_rel_error"]) < 0.02, (org, k, c)
        if h["validation"]:
            # the extrapolation in r_f against the direct solve at the study's r_f: within the spread of the
            # three fits (quadratic vs linear in ln r_f) plus 1 %, twice the production mesh error of d̂ (0.6 %,
            # measured at r_f = 0.2 with the same h/r_f)
            for k in "abd":
                spread = abs(h["sets"]["fem_quadratic_log"][k] - h["sets"]["fem_linear_log"][k]) / h["sets"]["fem"][k]
                assert abs(h["validation"]["rel_diff"][k]) < spread + 0.01, (org, k, h["validation"], spread)
        # FEM vs slender-body (Lighthill) RFT within that theory's own O(1/ln(λ/r_f)) error, on what does not
        # depend on the far-field cut-off (M_UU): the force-free thrust ratio U/ω = b̂/â and torque d̂ − b̂²/â;
        # â and b̂ themselves move with the cut-off (the turns band) and are compared in the table only
        ff = h["force_free"]
        eps = 1 / math.log(h["pitch"] / h["r_star"])
        for q in ("U_over_omega", "torque"):
            assert abs(ff["fem"][q] / ff["lighthill"][q] - 1) < eps, (org, q, ff, eps)
        # the study's Gray–Hancock torque is far below both (its known defect; tests/test_newtonian.py)
        assert ff["rft"]["torque"] < (1 - eps) * ff["fem"]["torque"], (org, ff)
    for org, b in t["body"].items():
        # the box-extrapolated body coefficients equal the exact unbounded ones within the discretization
        # error (≤ 2 % at the production h, measured on the torque) plus the extrapolation remainder
        # (the next wall term, (b/L)³ ≈ 1 % of the drag at L = 5)
        assert abs(b["a0_fem"] / b["a0_exact"] - 1) < 0.03, (org, b["a0_fem"], b["a0_exact"])
        assert abs(b["d0_fem"] / b["d0_exact"] - 1) < 0.03, (org, b["d0_fem"], b["d0_exact"])
        if "convergence" in b:
            assert 1.4 < b["convergence"]["order"] < 2.6, b["convergence"]
    B, eta = swimming.ECOLI_MOTOR["B"], swimming.ECOLI_MOTOR["eta_s"]
    for (org, n_w, lab), c in t["cases"].items():
        # corrected Eq. 30 = the argmax of the linear solve; corrected Eq. 29 = the solve (round-off)
        assert abs(c["Lambda_c"] / c["Lambda_c_numerical"] - 1) < 1e-6, (org, n_w, lab, c["Lambda_c"])
        assert c["U_closed_form_maxdev"] < 1e-10, (org, n_w, lab)
        assert np.all(c["U"] > 0)
        # U ∝ Λ⁻¹ as Λ → ∞: the log-slope at Λ = 10⁴ is −1 up to the next term of U⁻¹ = c1 Λ + c0 + …,
        # i.e. within 2 c0/(c1 Λ)
        assert abs(c["slope_at_1e4"] + 1) < 2 * c["c0_over_c1"] / 1e4 + 1e-9, (org, n_w, lab, c["slope_at_1e4"])
    for lab in ("rft", "fem"):
        lc = {n: t["cases"][("ecoli", n, lab)]["Lambda_c_numerical"] for n in p.n_ws}
        d1 = t["helix"]["ecoli"]["sets"][lab]["d"]
        # Λ_c ∝ n_w / sqrt(1 + n_w d̂₁ η_s / B) (per-wavelength coefficients): the study's "Λ_c ∝ n_w" up to
        # that square root, to the optimiser's tolerance
        comp = [lc[n] / n * math.sqrt(1 + n * d1 * eta / B) for n in p.n_ws]
        assert max(comp) / min(comp) - 1 < 1e-6, (lab, comp)
        assert all(lc[a] < lc[b] for a, b in zip(p.n_ws, p.n_ws[1:]))
        # the study's reading: enhancement (Λ_c > 1) at large n_w, none at n_w = 6 nor for V. cholerae
        assert lc[min(p.n_ws)] < 1 < lc[max(p.n_ws)], (lab, lc)
        # the study reads V. cholerae's motility as reduced (Λ_c < 1): that is the argmax of the printed
        # Eq. 29 (B/(â0Λ)); the argmax of the force balance itself (no closed form) is the corrected one,
        # which differs from the printed one by more than 10 %
        vc = t["cases"][("vcholerae", p.n_w_vc, lab)]
        assert abs(vc["Lambda_c_printed"] / vc["Lambda_c_numerical"] - 1) > 0.10, (lab, vc["Lambda_c_printed"])
    print("checks passed")


def main(**overrides) -> dict:
    """Run the study with the Parameters overridden; returns its numbers after the checks."""
    p = settings(**overrides)
    t0 = time.perf_counter()
    if p.full:
        rows = run_solves(p)
        write_rows(rows, Path(p.out) / "solves.csv")
    else:
        rows = read_rows(Path(p.tables) / "solves.csv")
    t = table(rows, p)
    show(t, p)
    write_tables(t, p)
    t["png"] = figure(t, p)
    checks(rows, t, p)
    t["rows"] = rows
    print(f"wall time {time.perf_counter() - t0:.1f} s")
    return t


def parse_args(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", action="store_true", help="read the committed solves.csv, run no solve")
    ap.add_argument("--resume", action="store_true", help="keep the solves in OUT/solves.csv, run the missing ones")
    ap.add_argument("--out", default=None, help="directory for the tables and the figure")
    a = ap.parse_args(argv)
    kw = {"full": not a.report, "resume": a.resume}
    if a.out:
        kw["out"] = Path(a.out)
    return kw


if __name__ == "__main__":
    main(**parse_args())
