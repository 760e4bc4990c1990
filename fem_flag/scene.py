"""Scenes: the TOML description of one run, validated before any work.

A scene declares its geometry, mesh, flow and polymer model (and later time
stepping and outputs); the driver builds only what it declares: a Newtonian scene is one
factorisation and a few solves, no time loop; an Oldroyd-B scene adds a stress field; a dumbbell
scene adds particles.
Bad input raises :class:`SceneError` whose message is one line naming the key
and what is allowed.

Stable keys (more may be added, unknown keys are errors)::

    name = "..."                       # optional
    [geometry]
    kind = "helix" | "spheroid" | "sheet"
    # helix
    pitch_angle = 0.27                 # φ/π, in (0, 0.5)
    filament_radius = 0.1              # r_f (1/k), 0 < r_f < R_h = sin φ
    lateral_size = 10.0                # box side in y and z (1/k)
    shift = 0.0                        # helix moved along x by shift·pitch, in [0, 1)
    # spheroid
    semi_axes = [1.0, 0.35]            # [major (along x), minor]
    box = [4.0, 10.0, 10.0]            # [Lx, Ly, Lz]
    outer = "box" | "tube"             # tube: coaxial cylinder of radius Ly/2
    motion = "rotation" | "translation"
    # sheet (2-D, one wavelength 2π/k, frame of the wave; Newtonian, Oldroyd-B or dumbbells)
    amplitude = 0.2                    # b k
    thickness = 0.0628                 # d k (default 0.02π)
    half_height = 6.283                # walls at y = ±H (1/k; default 2π)
    [mesh]
    h_body = 0.05                      # element size at the body
    h_far = 1.5                        # element size far away
    growth = 0.5                       # size increase per unit distance
    curved = false                     # body-surface mid-edge nodes on the exact surface (Newtonian)
    interior_growth = 0.0              # size increase per unit depth inside the body (0: h_body)
    [flow]
    lateral_boundary = "zero-gradient" | "no-slip" | "rotlet"   # rotlet: Newtonian helix, unbounded far field
    penalty = 1e-7                     # ε of the body penalty term, in [1e-12, 1)
    solver = "auto" | "direct" | "schur-cg" | "minres"
    grad_div = 0.0                     # g of the grad-div term g∫(∇·u)(∇·v), ≥ 0 (Newtonian, dumbbells)
    body = "penalty" | "surface"       # surface: body cells dropped, u = u_B on its surface (Newtonian)
    [polymer]
    model = "none" | "oldroyd-b" | "hookean" | "fene" | "auto"   # auto: fem_flag.auto picks
    De = 1.0                           # λ_H ω          (dumbbell models)
    Gd = 0.55                          # sqrt(<Q²>_0) k
    gamma = 0.05                       # η_p / η_s
    log_conformation = false           # Oldroyd-B: carry log c instead of τ
    log_splitting = "strang" | "lie"   # its step: second-order (the default) or first-order splitting
    b = 40.0                           # FENE only, > 3
    dumbbells = 10000
    seed = 0
    [time]                             # polymer scenes only
    dt = 0.01                          # 1/ω
    t_end = 10.0
    [run]
    accuracy = "draft" | "standard" | "fine"   # measured presets (fem_flag.presets); the scene's keys win
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator
from pydantic_core import PydanticCustomError


class SceneError(ValueError):
    """A scene that cannot be run; the message is one line for the user."""


class _Strict(BaseModel):
    # allow_inf_nan=False: NaN and ±Inf are refused for every float key ("gt=0" alone lets +Inf in)
    model_config = ConfigDict(extra="forbid", strict=False, frozen=True, allow_inf_nan=False)


def _not_bool(value):
    """Lax validation reads ``true`` as 1 for a number key (``De = true``, ``dumbbells = true``)."""
    if isinstance(value, bool):
        raise PydanticCustomError("bool_not_number", "a boolean where a number is expected")
    return value


Float = Annotated[float, BeforeValidator(_not_bool)]
Int = Annotated[int, BeforeValidator(_not_bool)]
Positive = Annotated[Float, Field(gt=0)]


class HelixGeometry(_Strict):
    kind: Literal["helix"]
    pitch_angle: Annotated[Float, Field(gt=0, lt=0.5)] = 0.27
    filament_radius: Positive = 0.1
    lateral_size: Positive = 10.0
    shift: Annotated[Float, Field(ge=0, lt=1)] = 0.0  # helix translated by shift·pitch along x

    @property
    def phi(self) -> float:
        """Pitch angle φ in radians."""
        return self.pitch_angle * math.pi

    @property
    def helix_radius(self) -> float:
        return math.sin(self.phi)

    @property
    def period(self) -> float:
        """x-length of one pitch, 2π cos φ (1/k)."""
        return 2 * math.pi * math.cos(self.phi)

    @property
    def thickness(self) -> float:
        return 2 * self.filament_radius

    @model_validator(mode="after")
    def _check(self):
        R = self.helix_radius
        if self.filament_radius >= R:
            raise ValueError(
                f"geometry.filament_radius = {self.filament_radius} must be below the helix radius sin(φ) = {R:.4g}"
            )
        if self.lateral_size <= 2 * (R + self.filament_radius):
            raise ValueError(
                f"geometry.lateral_size = {self.lateral_size} must exceed the helix diameter "
                f"2(R_h + r_f) = {2 * (R + self.filament_radius):.4g}: body not inside the box"
            )
        return self


class SpheroidGeometry(_Strict):
    kind: Literal["spheroid"]
    semi_axes: tuple[Positive, Positive] = (1.0, 0.35)
    box: tuple[Positive, Positive, Positive] = (4.0, 10.0, 10.0)
    outer: Literal["box", "tube"] = "box"
    motion: Literal["rotation", "translation"] = "rotation"

    @property
    def thickness(self) -> float:
        return 2 * self.semi_axes[1]

    @property
    def period(self) -> float | None:
        """x-period: rotation scenes are periodic in x, translation scenes open."""
        return self.box[0] if self.motion == "rotation" else None

    @model_validator(mode="after")
    def _check(self):
        b, a = self.semi_axes
        Lx, Ly, Lz = self.box
        if a > b:
            raise ValueError(f"geometry.semi_axes = [{b}, {a}]: the first (major, along x) must be ≥ the second (minor)")
        if 2 * b >= Lx:
            raise ValueError(f"geometry.box: Lx = {Lx} must exceed the body length 2·{b}: body not inside the box")
        side = Ly if self.outer == "tube" else min(Ly, Lz)
        if 2 * a >= side:
            raise ValueError(f"geometry.box: lateral size {side} must exceed the body diameter 2·{a}: body not inside the box")
        return self


class SheetGeometry(_Strict):
    """Taylor's swimming sheet of finite thickness (the reference study's Case B), one wavelength,
    between flat walls at y = ±half_height; units 1/k, in the frame moving with the wave."""

    kind: Literal["sheet"]
    amplitude: Annotated[Float, Field(ge=0)] = 0.2  # b k
    thickness: Positive = 0.02 * math.pi  # d k (the reference study's t_s)
    half_height: Positive = 2 * math.pi  # H k

    @property
    def period(self) -> float:
        return 2 * math.pi


class MeshSpec(_Strict):
    h_body: Positive = 0.05
    h_far: Positive = 1.5
    growth: Positive = 0.5
    # isoparametric P2 body surface (fem_flag.mesh.surface): Newtonian scenes only
    curved: bool = False
    # size increase per unit depth inside the body (fem_flag.mesh.gmsh_tools): the penalty body
    # needs only its rigid motion there; 0 keeps h_body throughout
    interior_growth: Annotated[Float, Field(ge=0)] = 0.0

    @model_validator(mode="after")
    def _check(self):
        if self.h_far < self.h_body:
            raise ValueError(f"mesh.h_far = {self.h_far} must be ≥ mesh.h_body = {self.h_body}")
        return self


#: Smallest penalty ε: below it the body force (1/ε)∫_B (u − u_B)·v is round-off.  Measured on the
#: coarse helix (direct solve; studies/extremes.py): the torque follows N* − cε down to 1e-10 and is
#: off by 2e-7 at 1e-11, 5e-7 at 1e-12, 1e-5 at 1e-13, 5e-3 at 1e-16 and has the wrong sign at 1e-20.
PENALTY_MIN = 1e-12

#: Scene keys added after sweeps' run directories were keyed by :meth:`Scene.hash`, each with the
#: value every scene had before the key existed: left out of the hash at that value, so a scene
#: that keeps it hashes as before.  That value is the key's default, except for
#: ``polymer.log_splitting``: the log form's default became "strang" (second order) after runs were
#: keyed with "lie", so a log-form scene that does not set it hashes anew (it is another scheme)
#: and one that sets "lie" keeps its old run directories.
LATER_KEYS = {("flow", "grad_div"): 0.0, ("polymer", "log_splitting"): "lie", ("flow", "body"): "penalty",
              ("mesh", "curved"): False, ("mesh", "interior_growth"): 0.0}


class FlowSpec(_Strict):
    # rotlet: zero-gradient plus the unbounded rotlet far field (Newtonian helix; fem_flag.fem.farfield)
    lateral_boundary: Literal["zero-gradient", "no-slip", "rotlet"] = "zero-gradient"
    # measured: ε = 1e-6 leaves the helix torque 0.1–0.2 % low, 1e-7 about 0.02 %
    penalty: Annotated[Float, Field(gt=0, lt=1)] = 1e-7
    solver: Literal["auto", "direct", "schur-cg", "minres"] = "auto"
    # g ∫ (∇·u)(∇·v): makes the particles' Taylor–Hood velocity closer to divergence-free
    # (fem_flag.fem.stokes; the measured trade in README, Results)
    grad_div: Annotated[Float, Field(ge=0)] = 0.0
    # penalty: the body's cells forced to u_B (the default, any model); surface: the body cells
    # dropped and u = u_B imposed on its surface (Newtonian; fem_flag.mesh.surface)
    body: Literal["penalty", "surface"] = "penalty"

    @model_validator(mode="after")
    def _check(self):
        if self.grad_div > 0 and self.solver == "schur-cg":
            raise ValueError(f"flow.grad_div = {self.grad_div!r}: solver 'schur-cg' cannot take it (it couples the "
                             "velocity components); use 'direct', 'minres' or 'auto'")
        if self.penalty < PENALTY_MIN:
            raise ValueError(f"flow.penalty = {self.penalty!r}: must be ≥ {PENALTY_MIN:g}: below it the penalty "
                             "force (1/ε)(u − u_B) is lost to round-off (the torque is off by 1e-5 at 1e-13 and "
                             "has the wrong sign at 1e-20)")
        return self


def _check_rules(section: str, values: dict) -> None:
    """The value rules of :func:`fem_flag.polymer.params.first_violation` on the keys of one
    table, as a one-line ``ValueError`` naming ``section.key`` (imported here: the rules live with
    the parameters they guard, and a Newtonian scene never needs them)."""
    from fem_flag.polymer.params import first_violation

    bad = first_violation(values)
    if bad is not None:
        name, rule = bad
        raise ValueError(f"{section}.{name} = {values[name]!r}: must be {rule}")


def _default_splitting(data: dict) -> str:
    """The default ``polymer.log_splitting`` of the table validated so far: "strang" for the
    Oldroyd-B log form (second order; the helix's measured dt trade in README, Performance),
    "lie" otherwise (the value scenes had before the key, so their hashes stay)."""
    return "strang" if data.get("model") == "oldroyd-b" and data.get("log_conformation") else "lie"


class PolymerSpec(_Strict):
    """``model = "none"`` builds no polymer; ``"oldroyd-b"`` solves the Oldroyd-B continuum
    (De, gamma; helix and rotating-spheroid scenes); ``"hookean"`` / ``"fene"`` add Brownian-dynamics
    dumbbells two-way coupled to the flow (helix scenes, spheroids rotating in an x-periodic box
    or translating between walls).
    Parameters in flow units (length 1/k, time 1/ω, η_s = 1): De = λ_H ω, Gd = sqrt(3 k_BT/H) in
    the scene's length unit (1/k for the helix; the major semi-axis for the spheroid, so the
    reference study's spheroid Gd, defined with the minor semi-axis a, is this Gd divided by a),
    gamma = η_p/η_s, b = H Q_m²/k_BT (FENE only).  The value rules (De > 0, b > 3, ...) are those
    of :class:`fem_flag.polymer.params.PolymerParams`, checked by :func:`_check`."""

    model: Literal["none", "oldroyd-b", "hookean", "fene", "auto"] = "none"
    De: Float | None = None
    Gd: Float | None = None
    gamma: Float = 0.05
    b: Float | None = None
    dumbbells: Int = 10_000
    seed: Int = 0
    region_radius: Float = 2.4
    iterations: Int = 1
    # equilibrium twins on the same (rotated) noise, subtracted from U, N, D (fem_flag.polymer.engine)
    control_variate: bool = False
    # each half of the dumbbells is advected by the other half's doubled flow, so no simulated
    # dumbbell feels its own (weighted) point forces (fem_flag.polymer.engine)
    self_exclusion: bool = True
    checkpoint_every: Int | None = None
    # Oldroyd-B only: carry log c (Fattal–Kupferman) instead of τ (fem_flag.polymer.oldroyd)
    log_conformation: bool = False
    # log form only: "strang" (second order, the default) or "lie" (first order) splitting of its
    # step; every other scene has "lie" (the stress form and the dumbbells take no splitting)
    log_splitting: Literal["lie", "strang"] = Field(default_factory=_default_splitting)

    @model_validator(mode="after")
    def _check(self):
        set_keys = self.model_fields_set - {"model"}
        if self.model == "auto":
            # fem_flag.auto picks the model; the keys of every candidate are allowed, checked by its rules
            if self.De is None:
                raise ValueError("polymer.De is required for polymer.model = 'auto' (it decides between the models)")
            if "log_splitting" in set_keys:
                raise ValueError("polymer.log_splitting applies to model = 'oldroyd-b' only (auto picks the form)")
            _check_rules("polymer", {k: getattr(self, k) for k in (
                "De", "Gd", "gamma", "b", "dumbbells", "seed", "region_radius", "iterations", "checkpoint_every")
                if getattr(self, k) is not None})
            if self.b is not None:
                _check_rules("polymer", {"model": "fene", "b": self.b})
            return self
        if self.model == "oldroyd-b":
            if self.De is None:
                raise ValueError("polymer.De is required for polymer.model = 'oldroyd-b'")
            extra = set_keys - {"De", "gamma", "log_conformation", "log_splitting", "checkpoint_every"}
            if extra:
                raise ValueError(f"polymer.{sorted(extra)[0]}: not a parameter of the Oldroyd-B continuum "
                                 "(it takes De, gamma, log_conformation, log_splitting and checkpoint_every)")
            if self.log_splitting != "lie" and not self.log_conformation:
                raise ValueError(f"polymer.log_splitting = {self.log_splitting!r} needs polymer.log_conformation = true "
                                 "(the stress form's order is fixed: BDF2)")
            _check_rules("polymer", {"De": self.De, "gamma": self.gamma})
            return self
        for key in ("log_conformation", "log_splitting"):
            if key in set_keys:
                raise ValueError(f"polymer.{key} applies to model = 'oldroyd-b' only")
        if self.model == "none":
            if set_keys:
                raise ValueError(f"polymer.{sorted(set_keys)[0]} given but polymer.model = 'none': a Newtonian scene builds no polymer")
            return self
        for key in ("De", "Gd"):
            if getattr(self, key) is None:
                raise ValueError(f"polymer.{key} is required for polymer.model = {self.model!r}")
        if self.model == "fene" and self.b is None:
            raise ValueError("polymer.b (FENE extensibility, > 3) is required for polymer.model = 'fene'")
        _check_rules("polymer", {k: getattr(self, k) for k in (
            "model", "De", "Gd", "gamma", "b", "dumbbells", "seed", "region_radius", "iterations",
            "checkpoint_every")})
        return self


class TimeSpec(_Strict):
    """Time stepping of polymer scenes (time unit 1/ω): dt > 0, t_end > 0, at least one step."""

    dt: Float = 0.01
    t_end: Float = 1.0

    @model_validator(mode="after")
    def _check(self):
        if self.dt > 0 and self.t_end > 0 and not math.isfinite(self.t_end / self.dt):
            # the step count t_end/dt overflows: round() of it would raise OverflowError
            raise ValueError(f"time.dt = {self.dt!r}: t_end/dt = {self.t_end!r}/{self.dt!r} steps overflow")
        _check_rules("time", {"dt": self.dt, "t_end": self.t_end})
        return self


class OutputSpec(_Strict):
    vtu: bool = True
    png: bool = True
    # dumbbell scenes: bin size (1/k) of the helical-symmetry structure maps, averaged over ~50
    # snapshots of the second half of the run (the reference study used 0.02 with 4e6 dumbbells)
    bin_size: Positive = 0.05
    # unsteady scenes: the fields every this many steps as a ParaView time series
    # (DIR/fields_series.pvd + fields_series/step_*.vtu); None (the default): not written
    fields_every: Annotated[Int, Field(ge=1)] | None = None


class RunSpec(_Strict):
    """How to run: ``accuracy`` picks measured settings for a target error (:mod:`fem_flag.presets`);
    keys the scene sets itself override the preset's."""

    accuracy: Literal["draft", "standard", "fine"] | None = None


class Scene(_Strict):
    """A validated scene.  Build with :func:`load_scene` or :func:`scene_from_dict`."""

    name: str = "scene"
    description: str = ""
    geometry: Annotated[Union[HelixGeometry, SpheroidGeometry, SheetGeometry], Field(discriminator="kind")]
    mesh: MeshSpec = MeshSpec()
    flow: FlowSpec = FlowSpec()
    polymer: PolymerSpec = PolymerSpec()
    time: TimeSpec | None = None
    output: OutputSpec = OutputSpec()
    run: RunSpec = RunSpec()

    @model_validator(mode="before")
    @classmethod
    def _preset(cls, data):
        """Fill the keys the scene does not set from its accuracy preset (:func:`fem_flag.presets.fill`)."""
        level = (data.get("run") or {}).get("accuracy") if isinstance(data, dict) and isinstance(data.get("run"), dict) else None
        if level is None or level not in ("draft", "standard", "fine"):
            return data  # no preset, or a bad value the field's own validation names
        if isinstance(data.get("polymer"), dict) and data["polymer"].get("model") == "auto":
            return data  # filled for the model fem_flag.auto chooses
        from .presets import fill

        try:
            return fill(data, level)[0]
        except KeyError as err:
            raise ValueError(err.args[0]) from None

    def with_accuracy(self, level: str) -> "Scene":
        """A copy run at accuracy ``level`` whose preset replaces this scene's own settings of the
        preset's keys (what ``--accuracy`` does; ``[run] accuracy`` in a file keeps the file's keys).
        With ``polymer.model = "auto"`` the preset's family is not known before the model is
        chosen, so the scene's own keys stay, as for ``[run] accuracy``.

        Raises
        ------
        SceneError
            Unknown level, or no measured preset for the scene's family.
        """
        from .presets import LEVELS, fill

        if level not in LEVELS:
            raise SceneError(f"accuracy = {level!r}: must be one of {', '.join(LEVELS)}")
        d = self.model_dump(mode="json", exclude_unset=True)
        model = (d.get("polymer") or {}).get("model", "none")
        if model != "auto":
            try:
                keys = fill({"geometry": d["geometry"], "polymer": {"model": model}}, level)[1]["filled"]
            except KeyError as err:
                raise SceneError(err.args[0]) from None
            for dotted in keys:
                section, key = dotted.split(".", 1)
                (d.get(section) or {}).pop(key, None)
        d["run"] = {**(d.get("run") or {}), "accuracy": level}
        return scene_from_dict(d)

    def accuracy_record(self) -> dict | None:
        """What the accuracy preset asked for, and which of it the scene kept (``filled``) or set
        itself (``overridden``), for results.json."""
        if self.run.accuracy is None:
            return None
        from .presets import fill

        d = self.to_dict()
        asked, rec = fill({"geometry": d["geometry"], "polymer": {"model": d["polymer"]["model"]}}, self.run.accuracy)
        keys, rec["filled"], rec["overridden"] = rec["filled"], [], []
        for dotted in keys:
            section, key = dotted.split(".", 1)
            same = (d.get(section) or {}).get(key) == asked[section][key]
            (rec["filled"] if same else rec["overridden"]).append(dotted)
        return rec

    @model_validator(mode="after")
    def _check(self):
        if self.mesh.h_body >= self.geometry.thickness:
            raise ValueError(
                f"mesh.h_body = {self.mesh.h_body} must be smaller than the body thickness "
                f"{self.geometry.thickness:.4g}"
            )
        for on, key in ((self.flow.body == "surface", "flow.body = 'surface'"), (self.mesh.curved, "mesh.curved")):
            if on and (self.polymer.model != "none" or self.geometry.kind == "sheet"):
                raise ValueError(f"{key}: built for Newtonian helix and spheroid scenes (polymer.model = 'none'); "
                                 "dumbbells must enter the body cells to bounce back and are located in straight cells")
        if self.polymer.model == "auto":
            if self.time is None and self.polymer.gamma > 0:
                raise ValueError("time: polymer.model = 'auto' with gamma > 0 needs [time] dt and t_end")
            return self
        if self.polymer.model == "none" and self.time is not None:
            raise ValueError("time: a Newtonian scene has no time loop; [time] needs a polymer model")
        if self.polymer.model == "none" and self.output.fields_every is not None:
            raise ValueError("output.fields_every: a Newtonian scene has no time loop to write fields from")
        if self.geometry.kind == "sheet" and self.mesh.interior_growth > 0:
            raise ValueError("mesh.interior_growth: the sheet's mapped mesh has no body interior to coarsen")
        if self.geometry.kind == "sheet":
            if self.polymer.model in ("hookean", "fene"):
                ps, g = self.polymer, self.geometry
                if ps.iterations != 1:
                    raise ValueError(f"polymer.iterations = {ps.iterations}: sheet dumbbells take 1")
                if ps.control_variate:
                    raise ValueError("polymer.control_variate: not available for sheet dumbbells")
                if self.time is None:
                    raise ValueError(f"time: polymer.model = {ps.model!r} needs [time] dt and t_end")
                if not g.amplitude + g.thickness < ps.region_radius <= g.half_height:
                    raise ValueError(f"polymer.region_radius = {ps.region_radius} must be in (b + d, half_height] "
                                     f"= ({g.amplitude + g.thickness:.4g}, {g.half_height:.4g}] (the seeded band |y| < it)")
            if "lateral_boundary" in self.flow.model_fields_set or "solver" in self.flow.model_fields_set:
                raise ValueError("flow: sheet scenes have no-slip walls moving at the force-free speed and a direct "
                                 "2-D solve; only flow.penalty applies")
            if self.flow.grad_div > 0:
                raise ValueError("flow.grad_div: not built for the 2-D sheet; only flow.penalty applies")
            if self.polymer.model == "oldroyd-b" and self.time is None:
                raise ValueError("time: polymer.model = 'oldroyd-b' needs [time] dt and t_end")
            return self._builder_rules()
        if self.flow.grad_div > 0 and self.polymer.model == "oldroyd-b":
            raise ValueError("flow.grad_div: not built for the Oldroyd-B solver (it transports no particles); "
                             "use it with polymer.model = 'none', 'hookean' or 'fene'")
        if self.flow.lateral_boundary == "rotlet" and (self.geometry.kind != "helix" or self.polymer.model != "none"):
            raise ValueError("flow.lateral_boundary = 'rotlet' is built for the Newtonian helix "
                             "(geometry.kind = 'helix', polymer.model = 'none')")
        if self.polymer.model in ("hookean", "fene") and self.geometry.kind == "spheroid":
            g = self.geometry
            if g.outer != "box":
                raise ValueError(
                    f"polymer.model = {self.polymer.model!r}: dumbbell coupling for spheroids is built for "
                    "outer = 'box' only"
                )
            if g.motion == "translation":
                if self.flow.lateral_boundary != "no-slip":
                    raise ValueError("flow.lateral_boundary: a translating spheroid with dumbbells needs "
                                     "'no-slip' walls (the body frame sees the walls move)")
                if "region_radius" in self.polymer.model_fields_set:
                    raise ValueError("polymer.region_radius: not used by a translating spheroid (the "
                                     "whole box is seeded and fed at the inflow); remove it")
            elif not g.semi_axes[1] < self.polymer.region_radius <= min(g.box[1], g.box[2]) / 2:
                raise ValueError(
                    f"polymer.region_radius = {self.polymer.region_radius} must be in (minor semi-axis, half the box side] "
                    f"= ({g.semi_axes[1]:.4g}, {min(g.box[1], g.box[2]) / 2:.4g}]"
                )
        elif self.polymer.model == "oldroyd-b":
            g = self.geometry
            if g.kind == "spheroid" and (g.motion != "rotation" or g.outer != "box"):
                raise ValueError("polymer.model = 'oldroyd-b': spheroid scenes are built for motion = 'rotation' "
                                 "in outer = 'box' (a translating body needs a stress inflow condition)")
            if g.kind == "helix" and (self.flow.lateral_boundary != "zero-gradient" or g.shift):
                raise ValueError("polymer.model = 'oldroyd-b': helix scenes need flow.lateral_boundary = "
                                 "'zero-gradient' and geometry.shift = 0 (force-free U, the helix frame)")
            if self.time is None:
                raise ValueError("time: polymer.model = 'oldroyd-b' needs [time] dt and t_end")
        elif self.polymer.model in ("hookean", "fene"):
            if self.flow.lateral_boundary != "zero-gradient":
                raise ValueError("flow.lateral_boundary must be 'zero-gradient' for dumbbell helix scenes (force-free U)")
            if self.geometry.shift:
                raise ValueError("geometry.shift must be 0 for dumbbell scenes")
            half = self.geometry.lateral_size / 2
            R = self.geometry.helix_radius + self.geometry.filament_radius
            if not R < self.polymer.region_radius <= half:
                raise ValueError(
                    f"polymer.region_radius = {self.polymer.region_radius} must be in (R_h + r_f, lateral_size/2] "
                    f"= ({R:.4g}, {half:.4g}]"
                )
        return self._builder_rules()

    def _builder_rules(self) -> "Scene":
        """The mesh builder's own rules (tube clears its next turn, h_body resolves the
        cross-section, the sheet fits between its walls, ...), checked here so they fail before
        meshing; a builder's 'name: message' becomes 'mesh.name' or 'geometry.name'."""
        from .mesh import helix as _helix, sheet as _sheet, spheroid as _spheroid

        g, m = self.geometry, self.mesh
        try:
            if g.kind == "sheet":
                _sheet.validate(g.amplitude, g.thickness, g.half_height, m.h_body, m.h_far, m.growth)
            elif g.kind == "helix":
                _helix._validate(g.pitch_angle, g.filament_radius, g.lateral_size, m.h_body, m.h_far, m.growth)
            else:
                _spheroid._validate(
                    tuple(g.semi_axes), tuple(g.box), g.outer, g.period is not None, m.h_body, m.h_far, m.growth
                )
        except ValueError as err:
            name, _, rest = str(err).partition(": ")
            section = "mesh" if name in ("h_body", "h_far", "growth") else "geometry"
            raise ValueError(f"{section}.{name}: {rest}") from None
        return self

    def to_dict(self) -> dict:
        return self.model_dump(mode="json")

    def hash(self) -> str:
        """Stable 16-hex-digit hash of the scene content.  Keys added after the first run directories
        (:data:`LATER_KEYS`) are left out while they hold the value every scene had before the key
        existed, so those directories keep their keys."""
        d = self.to_dict()
        for (section, key), default in LATER_KEYS.items():
            if isinstance(d.get(section), dict) and d[section].get(key) == default:
                del d[section][key]
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    def with_updates(self, **sections) -> "Scene":
        """A copy with some keys replaced, e.g. ``with_updates(mesh={'h_body': 0.02})``; revalidated."""
        d = self.model_dump(mode="json", exclude_unset=True)  # defaults are re-applied
        for sec, vals in sections.items():
            if isinstance(vals, dict) and sec in d and not isinstance(d[sec], dict):
                key = f"{sec}.{next(iter(vals))}" if vals else sec
                raise SceneError(f"unknown key {key!r}: {sec} is a value, not a table")
            if isinstance(vals, dict):
                d[sec] = {**d.get(sec, {}), **vals}
            else:
                d[sec] = vals
        return scene_from_dict(d)


_KINDS = ("helix", "spheroid", "sheet")


def _show(value, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a bad value may be a huge table or integer)."""
    try:
        text = repr(value)
    except ValueError:  # an integer past the int-to-str digit limit
        return "<an integer too long to show>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _one_line(err: ValidationError) -> str:
    errors = err.errors()
    # an unknown key explains the rest (a misspelt key also leaves a default in place)
    e = next((x for x in errors if x["type"] == "extra_forbidden"), errors[0])
    loc = ""
    for p in e["loc"]:  # geometry.box[0], not geometry.spheroid.box.0
        if isinstance(p, int):
            loc += f"[{p}]"
        elif p not in _KINDS:
            loc += f".{p}" if loc else str(p)
    msg = e["msg"]
    if msg.startswith("Value error, "):
        return msg[len("Value error, ") :]
    if e["type"] == "extra_forbidden":
        return f"unknown key {loc!r}"
    kinds = ", ".join(repr(k) for k in _KINDS[:-1]) + f" or {_KINDS[-1]!r}"
    if e["type"] == "literal_error":
        return f"{loc} = {_show(e.get('input'))}: {msg.lower()}"
    if e["type"] == "union_tag_not_found":
        return f"missing key '{loc}.kind' ({kinds})"
    if e["type"] == "union_tag_invalid":
        tag = e.get("ctx", {}).get("tag")
        return f"{loc}.kind = {_show(tag)}: must be {kinds}"
    if e["type"] == "missing":
        return f"missing key {loc!r}"
    return f"{loc}: {msg.lower()} (got {_show(e.get('input'))})"


def scene_from_dict(data: dict) -> Scene:
    """Validate a scene dictionary; raise :class:`SceneError` with one line."""
    try:
        return Scene.model_validate(data)
    except ValidationError as err:
        raise SceneError(_one_line(err)) from None


def embedded_scenes() -> dict[str, str]:
    """Embedded scene names -> first description line."""
    out = {}
    for f in sorted(resources.files("fem_flag.scenes").iterdir()):
        if f.name.endswith(".toml"):
            d = tomllib.loads(f.read_text())
            out[f.name[:-5]] = d.get("description", "")
    return out


def load_scene(source: str | Path) -> Scene:
    """Load a scene from a TOML path or an embedded scene name.

    Raises
    ------
    SceneError
        Missing file, bad TOML or an invalid key, with a one-line message.
    """
    p = Path(source)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise SceneError(f"scene file {str(source)!r} not found")
        try:
            text = p.read_bytes().decode("utf-8")  # TOML is UTF-8
        except (OSError, UnicodeDecodeError) as err:
            reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
            raise SceneError(f"scene {str(source)!r} cannot be read: {reason}") from None
    else:
        f = resources.files("fem_flag.scenes") / f"{source}.toml"
        if not f.is_file():
            raise SceneError(
                f"unknown scene {str(source)!r}: not a file and not an embedded scene "
                f"({', '.join(embedded_scenes())})"
            )
        text = f.read_text()
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError) as err:  # ValueError: an integer past the digit limit
        raise SceneError(f"scene {str(source)!r} is not valid TOML: {err}") from None
    except RecursionError:
        raise SceneError(f"scene {str(source)!r} is not valid TOML: arrays or tables nested too deeply") from None
    return scene_from_dict(data)
