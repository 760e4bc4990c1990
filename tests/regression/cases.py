"""Regression cases: the numbers the package produced before its code was reorganised.

Each case is a scene run through the public API only (``fem_flag.run``), so the same file
records a baseline from one version of the code and checks another.  ``record`` returns
every scalar observable (flattened to dotted keys) and every series as plain lists; the
baseline ``baseline.json`` beside this file was written by::

    python -m tests.regression.cases --write     # from the repository root

and :mod:`tests.test_regression` compares a fresh run with it.  Every case runs in a process of
its own (:func:`record_fresh`) on the stored meshes of ``meshes/`` (:func:`unpack_meshes`): gmsh's
parallel 3-D meshing is not reproducible run to run (two fresh builds of the coarse spheroid differ
in the fourth digit of its torque), and PARDISO's threaded factorisation depends in its last bits
on what the process factored before (4e-15 in the sheet's U_N), which the Oldroyd-B solver's
GMRES tolerance and factor-reuse test turn into 3e-8 after five steps.  A fresh process on a stored
mesh is bit-reproducible (measured: three runs of every case alike).  Newtonian cases must agree
to 1e-10 relative (one factorisation, one solve, the same arithmetic); the seeded
dumbbell and Oldroyd-B runs must be bit-identical unless a stated change of summation order
makes them differ in round-off (then 1e-12, and the change is named in the test).
"""

from __future__ import annotations

import gzip
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib
from importlib import resources
from pathlib import Path

HERE = Path(__file__).parent
BASELINE = HERE / "baseline.json"

COARSE_HELIX = {"geometry": {"kind": "helix", "filament_radius": 0.2, "lateral_size": 6.0},
                "mesh": {"h_body": 0.1, "h_far": 1.0}}
COARSE_SPHEROID = {"geometry": {"kind": "spheroid", "semi_axes": [1.0, 0.35], "box": [4.0, 6.0, 6.0],
                                "motion": "rotation"},
                   "mesh": {"h_body": 0.15, "h_far": 1.2}}

# name -> (scene source, overrides, slow?)
CASES: dict[str, tuple[str | dict, dict, bool]] = {
    # Newtonian: coarse meshes in the fast selection, the embedded scenes in the slow one
    "helix-coarse": (COARSE_HELIX, {}, False),
    "helix-coarse-noslip": (COARSE_HELIX, {"flow": {"lateral_boundary": "no-slip"}}, False),
    "spheroid-coarse": (COARSE_SPHEROID, {}, False),
    "sheet-newtonian": ("sheet-oldroyd", {"polymer": None, "time": None}, False),
    "helix-newtonian": ("helix-newtonian", {}, True),
    "spheroid-rotation": ("spheroid-rotation", {}, True),
    "spheroid-translation": ("spheroid-translation", {}, True),
    # seeded dumbbells (a few steps, self-exclusion and twins at their defaults)
    "helix-hookean": (COARSE_HELIX, {"polymer": {"model": "hookean", "De": 1.0, "Gd": 0.55, "gamma": 0.05,
                                                 "dumbbells": 500, "seed": 1, "control_variate": True},
                                     "time": {"dt": 0.02, "t_end": 0.2}}, False),
    "helix-fene": (COARSE_HELIX, {"polymer": {"model": "fene", "b": 40.0, "De": 1.0, "Gd": 0.55, "gamma": 0.05,
                                              "dumbbells": 500, "seed": 2, "iterations": 2},
                                  "time": {"dt": 0.02, "t_end": 0.12}}, False),
    "spheroid-hookean": (COARSE_SPHEROID, {"polymer": {"model": "hookean", "De": 0.5, "Gd": 0.3,
                                                       "gamma": 0.05, "dumbbells": 500, "seed": 3},
                                           "time": {"dt": 0.02, "t_end": 0.1}}, False),
    # Oldroyd-B, both forms, a few steps
    "helix-oldroyd-stress": (COARSE_HELIX, {"polymer": {"model": "oldroyd-b", "De": 0.5, "gamma": 0.05},
                                            "time": {"dt": 0.05, "t_end": 0.25}}, False),
    # the log form's first-order step (the default before "strang"; recorded with the key unset;
    # slow: the default selection keeps the default step's case)
    "helix-oldroyd-log": (COARSE_HELIX, {"polymer": {"model": "oldroyd-b", "De": 1.0, "gamma": 0.05,
                                                     "log_conformation": True, "log_splitting": "lie"},
                                         "time": {"dt": 0.05, "t_end": 0.25}}, True),
    # the log form's default, the second-order Strang step (recorded when it became the default)
    "helix-oldroyd-strang": (COARSE_HELIX, {"polymer": {"model": "oldroyd-b", "De": 1.0, "gamma": 0.05,
                                                        "log_conformation": True},
                                            "time": {"dt": 0.05, "t_end": 0.25}}, False),
    "sheet-oldroyd": ("sheet-oldroyd", {"time": {"dt": 0.05, "t_end": 0.25}}, False),
}


def scene_for(name: str):
    """The scene of case ``name``."""
    from fem_flag.scene import scene_from_dict

    src, over, _ = CASES[name]
    if isinstance(src, str):  # an embedded scene, as written (to_dict() adds defaults some kinds refuse)
        base = tomllib.loads((resources.files("fem_flag") / "scenes" / f"{src}.toml").read_text())
    else:
        base = json.loads(json.dumps(src))
    for section, values in over.items():
        if values is None:
            base.pop(section, None)
        else:
            base.setdefault(section, {}).update(values)
    return scene_from_dict(base)


def _flatten(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        elif isinstance(v, bool) or v is None or isinstance(v, str):
            continue
        elif isinstance(v, (int, float)):
            out[key] = float(v)
    return out


def record(name: str, cache_dir: Path | None = None) -> dict:
    """Run case ``name``; its scalar observables and series as JSON-ready lists."""
    import numpy as np

    from fem_flag import run

    res = run(scene_for(name), cache_dir=cache_dir)
    obs = {k: v for k, v in _flatten(res.observables).items() if math.isfinite(v)}
    series = {}
    for k, v in (res.series or {}).items():
        a = np.asarray(v, dtype=float).ravel()
        series[k] = [float(x) for x in a]
    fields = {}
    for k in ("u", "p"):
        if k in res.fields:
            a = np.asarray(res.fields[k], dtype=float)
            fields[k] = {"sum": float(a.sum()), "abs_sum": float(np.abs(a).sum()), "size": int(a.size)}
    return {"observables": obs, "series": series, "fields": fields}


def unpack_meshes(dest: Path) -> Path:
    """Copy the stored meshes (``meshes/*.msh.gz`` and their sidecars) into the mesh cache ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    for gz in (HERE / "meshes").glob("*.msh.gz"):
        with gzip.open(gz) as src, open(dest / gz.name[:-3], "wb") as dst:
            shutil.copyfileobj(src, dst)
        shutil.copy(gz.with_name(gz.name[:-7] + ".json"), dest)
    return dest


def record_fresh(name: str, cache_dir: Path) -> dict:
    """:func:`record` in a new Python process (module doc: why)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(HERE.parent), os.environ.get("PYTHONPATH", "")]))
    code = ("import json, sys; from pathlib import Path; from regression.cases import record; "
            f"print('@@' + json.dumps(record({name!r}, Path({str(cache_dir)!r}))))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    if done.returncode:
        raise RuntimeError(f"regression case {name} failed:\n{done.stderr[-3000:]}")
    line = [ln for ln in done.stdout.splitlines() if ln.startswith("@@")][-1]
    return json.loads(line[2:])


def main(argv: list[str]) -> None:
    names = [a for a in argv if not a.startswith("--")] or list(CASES)
    data = json.loads(BASELINE.read_text()) if BASELINE.exists() else {}
    with tempfile.TemporaryDirectory() as tmp:
        meshes = unpack_meshes(Path(tmp))
        for n in names:
            print(f"recording {n} ...", flush=True)
            data[n] = record_fresh(n, meshes)
            if "--write" in argv:
                BASELINE.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
