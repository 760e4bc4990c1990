"""``polymer.model = "auto"``: the cheapest model that answers the scene within its accuracy.

The decision, in order (each rule's threshold and where it was measured):

1. γ = 0 → **Newtonian** (``none``): no polymer machinery is built, no time loop.
2. Gd²·De ≤ 3·10⁻⁵ and De ≤ 1 → **Oldroyd-B**, if the dumbbell–continuum difference measured there
   is within the target.  Measured (README, "Dumbbells against the continuum";
   ``studies/bd_vs_oldroyd.py``, coarse helix, Gd = 0.0055, γ = 0.05): at De = 0.1, 0.5, 1 the
   dumbbells' N/N0 is 0.25 %, 0.30 % and 0.12 % below the stress form's (all within 3σ + 0.1γ),
   their U/U0 1.0 ± 0.6 %, 0.3 % and 0.8 % away; from De = 1.5 on they part.  So the headline N/N0
   agrees to 0.3 % (draft and standard targets), not to 0.1 % (fine).  Between Gd²De = 3·10⁻⁵
   and 0.3 (Gd = 0.55, De = 1, where the dumbbells' N/N0 is 1.018 against the continuum's ≈ 1.04)
   nothing was measured, so dumbbells are chosen there.  The **log form** is chosen for De above
   0.5, the highest De at which the stress form held on the default helix mesh (it lost positive
   definiteness at De = 0.75; README, "Highest stable De").
3. dumbbells with ``b`` given: **Hookean** springs if finite extensibility changes N/N0 by less
   than the target, estimated as γ·(1 − s(Wi, b)) with s the FENE-P shear-thinning factor of the
   polymer viscosity at the scene's Weissenberg number Wi = De·γ̇ (``fem_flag.analytic.rheology
   .fenep_shear_steady``), γ̇ the surface shear rate of the body's motion (helix: ω R_h / r_f;
   spheroid: 3ω, a rotating sphere's largest; sheet: ω b k / (d k)); **FENE** otherwise.
4. otherwise **dumbbells**, with the ensemble size the target needs when ``dumbbells`` is not set:
   se(N/N0)² ≈ C / (N_d · T_w), T_w the averaging window (half the run), C measured by the
   speed–accuracy study of the coupled coarse helix (``fem_flag/data/presets.json``,
   ``dumbbell_variance``).

The target is the scene's accuracy preset's (:data:`fem_flag.presets.TARGETS`), "standard" when
none is given.
"""

from __future__ import annotations

import logging
import math

from .analytic.rheology import fenep_shear_steady
from .presets import TARGETS, family_of, presets, variance
from .scene import Scene, scene_from_dict

logger = logging.getLogger(__name__)

__all__ = ["choose", "GD2DE_CONTINUUM", "DE_CONTINUUM", "STRESS_FORM_DE"]

GD2DE_CONTINUUM = 3e-5  # largest Gd²·De where dumbbells and Oldroyd-B were measured to agree
DE_CONTINUUM = 1.0  # ... up to this De (they part from De = 1.5)
BD_CONTINUUM_N_DIFF = 0.003  # largest measured |N/N0 (BD) − N/N0 (Oldroyd-B)| there
STRESS_FORM_DE = 0.5  # highest De at which the stress form held on the default helix


def _concrete(d: dict, reasons: list) -> Scene:
    """The chosen scene; an accuracy preset the chosen model has no measurement for is dropped
    (the target still decided the model) and the reasons say so."""
    level = (d.get("run") or {}).get("accuracy")
    if level is not None:
        fam = family_of(d)
        if level not in presets().get(fam, {}):
            d["run"] = {k: v for k, v in d["run"].items() if k != "accuracy"}
            reasons.append(f"no measured {level!r} preset for {fam} scenes: the scene's own mesh and time settings")
    return scene_from_dict(d)


def _shear_rate(scene: Scene) -> float:
    g = scene.geometry
    if g.kind == "helix":
        return g.helix_radius / g.filament_radius
    if g.kind == "spheroid":
        return 3.0
    return g.amplitude / g.thickness


def choose(scene: Scene) -> tuple[Scene, dict]:
    """The concrete scene for ``polymer.model = "auto"`` and the decision (model, reasons, target).

    Raises
    ------
    SceneError
        The scene cannot be answered by any model (e.g. dumbbells needed but Gd not given).
    """
    from .scene import SceneError

    p, level = scene.polymer, scene.run.accuracy or "standard"
    target = TARGETS[level]
    d = scene.model_dump(mode="json", exclude_unset=True)
    pol = {k: v for k, v in d.get("polymer", {}).items() if k != "model"}
    reasons = [f"target {target:.2g} in N/N0 ({'accuracy ' + repr(level) if scene.run.accuracy else 'standard, the default'})"]
    if p.gamma == 0:
        d.pop("time", None)
        d["polymer"] = {"model": "none"}
        reasons.append("gamma = 0: the solvent alone (no polymer built)")
        return _concrete(d, reasons), {"model": "none", "reasons": reasons, "target": target}
    gd2de = (p.Gd or 0.0) ** 2 * p.De
    continuum_ok = (p.Gd is None or gd2de <= GD2DE_CONTINUUM) and p.De <= DE_CONTINUUM \
        and BD_CONTINUUM_N_DIFF <= target
    if continuum_ok or (scene.geometry.kind == "sheet"):
        log = p.De > STRESS_FORM_DE
        d["polymer"] = {"model": "oldroyd-b", "De": p.De, "gamma": p.gamma, "log_conformation": log,
                        **({"checkpoint_every": p.checkpoint_every} if p.checkpoint_every else {})}
        if scene.geometry.kind == "sheet":
            reasons.append("sheet scenes take the continuum only")
        else:
            reasons.append(f"Gd²·De = {gd2de:.2g} ≤ {GD2DE_CONTINUUM:g} and De ≤ {DE_CONTINUUM:g}: dumbbells and "
                           f"Oldroyd-B measured to agree in N/N0 within {BD_CONTINUUM_N_DIFF:.1%} ≤ target")
        reasons.append(f"{'log' if log else 'stress'} form: De {'>' if log else '≤'} {STRESS_FORM_DE}, the stress "
                       "form's measured stability limit on the default helix")
        return _concrete(d, reasons), {"model": "oldroyd-b", "reasons": reasons, "target": target}
    if p.Gd is None:
        raise SceneError(f"polymer.model = 'auto': Gd²·De or De is above the range where Oldroyd-B was measured "
                         f"to agree with dumbbells within {target:.2g}; give polymer.Gd for a dumbbell run")
    reasons.append(f"Gd²·De = {gd2de:.2g} > {GD2DE_CONTINUUM:g} or De > {DE_CONTINUUM:g} or target < "
                   f"{BD_CONTINUUM_N_DIFF:.1%}: dumbbells")
    model = "hookean"
    if p.b is not None:
        wi = p.De * _shear_rate(scene)
        s = fenep_shear_steady(wi, p.b)["eta"]
        change = p.gamma * (1 - s)
        if change < target:
            pol.pop("b")
            reasons.append(f"FENE b = {p.b:g} at Wi ≈ {wi:.3g} thins η_p to {s:.4f} (FENE-P): N/N0 changes by "
                           f"≈ {change:.2g} < target: Hookean springs")
        else:
            model = "fene"
            reasons.append(f"FENE b = {p.b:g} at Wi ≈ {wi:.3g} thins η_p to {s:.4f} (FENE-P): N/N0 changes by "
                           f"≈ {change:.2g} ≥ target: FENE springs")
    if "dumbbells" not in pol:
        c = _variance_constant()
        if c is None:
            raise SceneError("polymer.model = 'auto' needs dumbbells: give polymer.dumbbells (no variance per "
                             "dumbbell has been measured for this installation's presets)")
        t_w = 0.5 * scene.time.t_end
        n = int(math.ceil(c / (target**2 * t_w)))
        pol["dumbbells"] = max(1000, n)
        reasons.append(f"{pol['dumbbells']} dumbbells: se(N/N0)² ≈ {c:.3g}/(N·T_w) with T_w = {t_w:g} for se ≤ target")
    d["polymer"] = {"model": model, **{k: v for k, v in pol.items() if k != "log_conformation"}}
    return _concrete(d, reasons), {"model": model, "reasons": reasons, "target": target}


def _variance_constant() -> float | None:
    """C of se(N/N0)² ≈ C/(N_d T_w), measured (``fem_flag/data/presets.json``), or None."""
    v = variance()
    return None if v is None else v["C"]
