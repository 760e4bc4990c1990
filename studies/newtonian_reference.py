"""Newtonian reference values of the reference study (IV.3, IV.4) from the finite-element scenes.

Reproduces, on the embedded scenes, the Newtonian numbers every polymer result is
normalised by, and sets them against exact and slender-body theory:

* spheroid (b = 1, a = 0.35) rotating about its axis: torque N0 vs Jeffery/Chwang–Wu
  exact and the slender formula (study Eq. 25; the study reports 16.90 a²b);
* the same spheroid translating between walls: drag D0 vs Oberbeck (unbounded) and
  the slender formula (Eq. 24; the study reports 10.37 b);
* the default helix: U0 and N0 vs resistive-force theory (Gray–Hancock, Lighthill);
* the study's E. coli RFT coefficients (â, b̂, d̂).

    python studies/newtonian_reference.py        # ~1 minute on 2 cores

From a test or a notebook: ``main(**SMALL)`` runs the same cells on meshes twice as coarse.
"""

# %% [markdown]
# ## Parameters
# Every knob of the study; `main(**overrides)` overrides them.

# %%
import math
from types import SimpleNamespace

from fem_flag import load_scene, run
from fem_flag.analytic import rft, spheroid
from fem_flag.studies import literate

a, b = 0.35, 1.0  # spheroid semi-axes, equatorial and polar [length]; those of the spheroid scenes
phi = 0.27 * math.pi  # helix pitch angle [rad]; that of the helix scene
scenes = {"rotation": "spheroid-rotation", "translation": "spheroid-translation", "helix": "helix-newtonian"}
mesh = {}  # mesh overrides per scene key, e.g. {"helix": {"h_body": 0.08}} [length]; {}: the scenes' own
cache_dir = None  # mesh cache directory; None: the package default
full = True  # the scenes' own meshes, where the tolerances below were measured

PARAMETERS = ("a", "b", "phi", "scenes", "mesh", "cache_dir", "full")
# small settings for a quick run (tests): every mesh twice as coarse (about 15 s in all)
SMALL = {"mesh": {"rotation": {"h_body": 0.16, "h_far": 2.0}, "translation": {"h_body": 0.16, "h_far": 1.5},
                  "helix": {"h_body": 0.08, "h_far": 2.0}}, "full": False}


def settings(**overrides) -> SimpleNamespace:
    """The Parameters above with ``overrides`` applied (an unknown name is an error)."""
    return literate.settings(globals(), PARAMETERS, overrides)


# %% [markdown]
# ## Problem
# The Newtonian torque of the rotating spheroid, the drag of the translating one (between
# no-slip walls 2.5 from the axis) and the force-free speed U0 and torque N0 of one pitch of
# the rotating helix.  References: the exact unbounded spheroid torque and drag, the slender
# formulas, resistive-force theory for the helix and the study's E. coli RFT coefficients.

# %%
def scene(p: SimpleNamespace, key: str):
    sc = load_scene(p.scenes[key])
    return sc.with_updates(mesh=p.mesh[key]) if p.mesh.get(key) else sc


# %% [markdown]
# ## Run

# %%
def run_study(p: SimpleNamespace) -> dict:
    rot = run(scene(p, "rotation"), cache_dir=p.cache_dir).observables
    tra = run(scene(p, "translation"), cache_dir=p.cache_dir).observables
    hel = run(scene(p, "helix"), cache_dir=p.cache_dir).observables
    r_f = scene(p, "helix").geometry.filament_radius
    a, b, phi = p.a, p.b, p.phi

    N_exact, N_slender = spheroid.torque_axial_exact(a, b), spheroid.torque_axial_slender(a, b)
    D_exact, D_slender = spheroid.drag_axial_exact(a, b), spheroid.drag_axial_slender(a, b)
    print(f"spheroid torque  FE {rot['torque']:.4f} = {rot['torque'] / (a * a * b):.2f} a²b | exact {N_exact:.4f} "
          f"({rot['torque'] / N_exact - 1:+.2%}) | slender {N_slender:.4f} ({rot['torque'] / N_slender - 1:+.2%}) "
          f"| study 16.90 a²b = {16.90 * a * a * b:.4f}")
    print(f"spheroid drag    FE {tra['drag']:.4f} (walls 2.5 from the axis) | unbounded exact {D_exact:.4f} "
          f"({tra['drag'] / D_exact - 1:+.2%}) | slender {D_slender:.4f} | study 10.37")
    helix_rft = {}
    for theory in ("gray-hancock", "lighthill"):
        c = rft.resistance_coefficients(phi, r_f, theory=theory)
        U, N = c["b"] / c["a"], c["d"] - c["b"] ** 2 / c["a"]
        helix_rft[theory] = {"U": U, "torque": N}
        print(f"helix r_f={r_f}: FE U0 {hel['U']:.5f} N0 {hel['torque']:.4f} | {theory}: U {U:.5f} "
              f"({U / hel['U'] - 1:+.1%}) N {N:.4f} ({N / hel['torque'] - 1:+.1%})")
    ec = rft.ecoli_coefficients(n_w=1.0)
    print(f"E. coli RFT per wavelength: â {ec['a']:.3f} µm, b̂ {ec['b']:.4f} µm², d̂ {ec['d']:.4f} µm³ "
          "(study: 3.8, 0.26, 0.28)")
    return {"torque": rot["torque"], "torque_exact": N_exact, "torque_slender": N_slender,
            "drag": tra["drag"], "drag_exact": D_exact, "drag_slender": D_slender,
            "helix_U": hel["U"], "helix_torque": hel["torque"], "filament_radius": r_f, "helix_rft": helix_rft,
            "ecoli": dict(ec)}


# %% [markdown]
# ## Checks

# %%
def checks(r: dict, p: SimpleNamespace) -> None:
    if p.full:
        assert abs(r["torque"] / r["torque_exact"] - 1) < 0.025  # images, walls, penalty, h: see tests/test_newtonian.py
    else:
        # meshes twice as coarse: the O(h²) error grows at most 4×, so within 4 × 2.5 % (measured −2.7 %)
        assert abs(r["torque"] / r["torque_exact"] - 1) < 0.1, r["torque"]
    assert r["drag_exact"] < r["drag"] < 1.6 * r["drag_exact"]  # walls raise the drag
    ec = r["ecoli"]
    assert round(ec["a"], 1) == 3.8 and round(ec["b"], 2) == 0.26 and round(ec["d"], 2) == 0.28
    c = rft.resistance_coefficients(p.phi, r["filament_radius"], theory="lighthill")
    assert abs(c["b"] / c["a"] / r["helix_U"] - 1) < 1 / math.log(2 * math.pi * math.cos(p.phi) / r["filament_radius"])
    print("checks passed")


def main(**overrides) -> dict:
    """Run the study with the Parameters overridden; returns its numbers after the checks."""
    p = settings(**overrides)
    r = run_study(p)
    checks(r, p)
    return r


if __name__ == "__main__":
    main()
