"""Sweep files: a scene, fixed overrides and one list of values per swept key, validated first.

::

    scene = "helix-newtonian"          # embedded name or a path (relative to the sweep file)
    [set]                              # fixed overrides, dotted keys as in --set
    "polymer.model" = "hookean"
    [axes]                             # one list per dotted key
    "polymer.Gd" = [0.0055, 0.055, 0.55]
    "polymer.De" = [0.5, 1.0]
    [sweep]
    mode = "grid"                      # "grid" (product, first axis slowest) or "zip"
    repeats = 1                        # replicas per point: polymer.seed, seed + 1, ...

:func:`load_sweep` checks the tables and then every point as a scene before any work; a problem
is a :class:`SweepError` (a :class:`~fem_flag.scene.SceneError`: one line naming the key).
"""

from __future__ import annotations

import itertools
import json
import logging
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..scene import (
    HelixGeometry,
    Scene,
    SceneError,
    SheetGeometry,
    SpheroidGeometry,
    TimeSpec,
    load_scene,
)

logger = logging.getLogger(__name__)

__all__ = ["Point", "Sweep", "SweepError", "load_sweep", "mesh_key", "sweep_from_dict"]

#: Top-level keys of a sweep file and the keys of its [sweep] table.
FILE_KEYS = ("scene", "set", "axes", "sweep")
SWEEP_KEYS = ("mode", "repeats")


class SweepError(SceneError):
    """A sweep file that cannot be run; the message is one line naming the key."""


@dataclass(frozen=True)
class Point:
    """One run of a sweep: the axis values, the replica index and the validated scene."""

    index: int
    values: dict
    repeat: int
    scene: Scene

    @property
    def hash(self) -> str:
        """The scene hash, also the name of the point's directory."""
        return self.scene.hash()


@dataclass
class Sweep:
    """A validated sweep file (:func:`load_sweep`)."""

    scene: str
    fixed: dict
    axes: dict
    mode: str
    repeats: int
    points: list[Point]
    path: Path | None = None
    text: str = ""

    def to_dict(self) -> dict:
        """The sweep as recorded in sweep.json."""
        return {"file": str(self.path) if self.path else None, "text": self.text, "scene": self.scene,
                "set": self.fixed, "axes": self.axes, "mode": self.mode, "repeats": self.repeats}


def _split_key(key: str, where: str) -> tuple[str, str]:
    """``section.key`` of a dotted key, checked against the scene's sections and their keys."""
    sec, dot, name = key.partition(".")
    if not dot or not name or "." in name:
        raise SweepError(f"{where}.{key!r}: expected a dotted key section.key (as in --set)")
    fields = Scene.model_fields
    if sec not in fields or sec in ("name", "description"):
        raise SweepError(f"{where}.{key!r}: unknown section {sec!r} (allowed: geometry, mesh, flow, polymer, "
                         "time, output)")
    if sec == "geometry":
        known = set().union(*(m.model_fields for m in (HelixGeometry, SpheroidGeometry, SheetGeometry)))
    else:
        model = TimeSpec if sec == "time" else fields[sec].annotation
        known = set(model.model_fields)
    if name not in known:
        raise SweepError(f"{where}.{key!r}: unknown key {name!r} of [{sec}]")
    return sec, name


def _nest(flat: dict) -> dict:
    """``{"a.b": v}`` -> ``{"a": {"b": v}}``."""
    out: dict = {}
    for key, value in flat.items():
        sec, name = key.split(".", 1)
        out.setdefault(sec, {})[name] = value
    return out


def _combinations(axes: dict, mode: str) -> list[dict]:
    """The axis values of each point, first axis slowest (grid) or side by side (zip)."""
    keys = list(axes)
    if not keys:
        return [{}]
    if mode == "zip":
        return [dict(zip(keys, vals)) for vals in zip(*axes.values())]
    return [dict(zip(keys, vals)) for vals in itertools.product(*axes.values())]


def _check_table(data: dict) -> tuple[dict, dict, str, int]:
    """The [set], [axes] and [sweep] tables, checked for shape (not yet as scenes)."""
    unknown = [k for k in data if k not in FILE_KEYS]
    if unknown:
        raise SweepError(f"unknown key {unknown[0]!r} in the sweep file (allowed: {', '.join(FILE_KEYS)})")
    if not isinstance(data.get("scene"), str):
        raise SweepError("scene: required, an embedded scene name or a path (a string)")
    fixed, axes, opts = (data.get(k, {}) for k in ("set", "axes", "sweep"))
    for name, table in (("set", fixed), ("axes", axes), ("sweep", opts)):
        if not isinstance(table, dict):
            raise SweepError(f"{name}: must be a table [{name}]")
    for key in fixed:
        _split_key(key, "set")
    for key, values in axes.items():
        _split_key(key, "axes")
        if not isinstance(values, list):
            raise SweepError(f"axes.{key!r}: must be a list of values (got {values!r})")
        if not values:
            raise SweepError(f"axes.{key!r}: empty list (give at least one value)")
        if key in fixed:
            raise SweepError(f"axes.{key!r}: also in [set]; a key is either fixed or swept")
    bad = [k for k in opts if k not in SWEEP_KEYS]
    if bad:
        raise SweepError(f"sweep.{bad[0]}: unknown key (allowed: {', '.join(SWEEP_KEYS)})")
    mode, repeats = opts.get("mode", "grid"), opts.get("repeats", 1)
    if mode not in ("grid", "zip"):
        raise SweepError(f"sweep.mode = {mode!r}: must be 'grid' or 'zip'")
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise SweepError(f"sweep.repeats = {repeats!r}: must be an integer ≥ 1")
    if mode == "zip" and len({len(v) for v in axes.values()}) > 1:
        lengths = ", ".join(f"{k} has {len(v)}" for k, v in axes.items())
        raise SweepError(f"axes: mode = 'zip' needs lists of one length ({lengths})")
    return fixed, axes, mode, repeats


def sweep_from_dict(data: dict, base_dir: Path | None = None, text: str = "", path: Path | None = None) -> Sweep:
    """Validate a sweep dictionary and every point as a scene.

    Parameters
    ----------
    data : the parsed sweep file.
    base_dir : directory a relative ``scene`` path is taken from (the sweep file's).

    Raises
    ------
    SweepError
        One line naming the key: a bad table, an unknown or repeated key, an empty list, zip
        axes of different lengths, or a point that is not a valid scene (with its axis values).
    """
    fixed, axes, mode, repeats = _check_table(data)
    source = data["scene"]
    if base_dir is not None and source.endswith(".toml") and not Path(source).is_absolute():
        source = str(Path(base_dir) / source)
    try:
        base = load_scene(source)
    except SceneError as err:
        raise SweepError(f"scene: {err}") from None
    if repeats > 1 and "polymer.seed" in axes:
        raise SweepError("axes.'polymer.seed': sweep.repeats sets the seeds; sweep the seed or repeat, not both")
    points: list[Point] = []
    seen: dict[str, int] = {}
    for i, values in enumerate(_combinations(axes, mode)):
        label = ", ".join(f"{k} = {v!r}" for k, v in values.items())
        where = f"axes: point {i} ({label})" if label else "set"
        try:
            scene = base.with_updates(**_nest({**fixed, **values})) if fixed or values else base
        except SceneError as err:
            raise SweepError(f"{where}: {err}") from None
        if repeats > 1 and scene.polymer.model not in ("hookean", "fene"):
            raise SweepError(f"sweep.repeats = {repeats}: replicas differ by polymer.seed, which only dumbbell "
                             "scenes have (a deterministic scene needs repeats = 1)")
        for r in range(repeats):
            sc = scene.with_updates(polymer={"seed": scene.polymer.seed + r}) if repeats > 1 else scene
            p = Point(index=i, values=values, repeat=r, scene=sc)
            if p.hash in seen:
                raise SweepError(f"{where} is the same scene as point {seen[p.hash]}: repeated values")
            seen[p.hash] = i
            points.append(p)
    return Sweep(scene=data["scene"], fixed=fixed, axes=axes, mode=mode, repeats=repeats, points=points,
                 path=path, text=text)


def load_sweep(path: str | Path) -> Sweep:
    """Load and validate a sweep file (every point as a scene) before any work.

    Raises
    ------
    SweepError
        A missing file, bad TOML, or any check of :func:`sweep_from_dict` (one line).
    """
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file {str(path)!r} not found")
    text = path.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"sweep file {str(path)!r} is not valid TOML: {err}") from None
    return sweep_from_dict(data, base_dir=path.parent, text=text, path=path)


def mesh_key(scene: Scene) -> str:
    """What decides a scene's mesh: its [geometry] and [mesh] tables (points sharing them share
    one mesh file)."""
    d = scene.to_dict()
    return json.dumps({"geometry": d["geometry"], "mesh": d["mesh"]}, sort_keys=True)
