"""The ``fem-flag`` command line.

    fem-flag scenes                         list the embedded scenes
    fem-flag run [SCENE] [--out DIR]        run a scene (default: helix-newtonian)
                 [--resume] [--force]      continue a checkpointed run / overwrite an earlier one
    fem-flag study refine SCENE --levels N  mesh-refinement table (h_body halved per level)
    fem-flag study penalty SCENE --eps ...  penalty (ε) study with extrapolation
    fem-flag rheology --model M --wi WI     dumbbells in homogeneous shear/extension (no mesh)

User errors (bad scene, bad option, an output directory that holds a run or cannot be written)
print one line and exit with status 2; a named numerical stop exits with 3; SIGINT/SIGTERM during
a time loop write a final checkpoint and exit with 130/143.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

from .scene import SceneError, embedded_scenes, load_scene

DEFAULT_SCENE = "helix-newtonian"
logger = logging.getLogger("fem_flag")


def _parse_set(items: list[str]) -> dict:
    """``section.key=value`` overrides, as ``{section: {key: value}}``.

    Parameters
    ----------
    items : list of str
        ``section.key=value``; spaces round the section and key are dropped.  The value is read
        as one TOML value (``0.1``, ``"direct"``, ``[1, 2]``, ``nan``); text that is not exactly
        one TOML value (``direct``, ``"abc``, ``1\\nx = 2``) is taken as a string, which the scene
        schema then accepts or refuses by key.

    Raises
    ------
    SceneError
        An item without ``=``, or without a section and a key before it.
    """
    import tomllib

    out: dict = {}
    for item in items or []:
        key, eq, value = item.partition("=")
        sec, dot, name = key.partition(".")
        sec, name = sec.strip(), name.strip()
        if not (eq and dot and sec and name):
            raise SceneError(f"--set {item!r}: expected section.key=value")
        try:
            parsed = tomllib.loads(f"v = {value}")
        except (tomllib.TOMLDecodeError, ValueError, RecursionError):  # ValueError: the int digit limit
            parsed = {}
        out.setdefault(sec, {})[name] = parsed["v"] if parsed.keys() == {"v"} else value
    return out


def _scene(args):
    scene = load_scene(args.scene)
    overrides = _parse_set(getattr(args, "set", None))
    level = getattr(args, "accuracy", None)
    if level:  # --accuracy overrides the scene file's own settings of the preset's keys; --set both
        scene = scene.with_accuracy(level)
    return scene.with_updates(**overrides) if overrides else scene


def _resume_hint(args) -> str:
    """The command that continues an interrupted ``run``."""
    words = ["fem-flag", "run", str(getattr(args, "scene", DEFAULT_SCENE))]
    words += [f"--set {item}" for item in (getattr(args, "set", None) or [])]
    out = getattr(args, "out_dir", None) or getattr(args, "out", None)
    if out:
        words += ["--out", str(out)]
    return " ".join(words + ["--resume"])


def _mesh_keys(args) -> str:
    """`` (scene: geometry.… = …, mesh.h_body = …)`` for a mesh failure's message, or ''."""
    try:
        scene = _scene(args)
    except (SceneError, AttributeError):
        return ""
    g = {k: v for k, v in scene.geometry.model_dump().items() if k != "kind"}
    keys = [f"geometry.{k} = {v}" for k, v in g.items()] + [f"mesh.h_body = {scene.mesh.h_body}"]
    return f" (scene: {', '.join(keys)})"


def cmd_scenes(args) -> int:
    for name, desc in embedded_scenes().items():
        mark = " (default)" if name == DEFAULT_SCENE else ""
        print(f"{name}{mark}: {desc}")
    return 0


def cmd_run(args) -> int:
    from .runner import run

    scene = _scene(args)
    out = Path(args.out) if args.out else Path("results") / scene.name
    args.out_dir = out
    res = run(scene, out=out, resume=args.resume, overwrite=args.force, force_memory=args.force,
              announce=lambda text: print(text, file=sys.stderr, flush=True))
    print(json.dumps({"observables": res.observables, "mesh": res.mesh_info, "timings": res.timings}, indent=2))
    print(f"results written to {out}/results.json", file=sys.stderr)
    return 0


def cmd_plan(args) -> int:
    from .driver import Driver
    from .plan import format_plan, plan

    driver = Driver(_scene(args))  # resolves polymer.model = "auto" (its reasons are logged)
    try:
        p = plan(driver.scene)
    except ValueError as err:
        raise SceneError(str(err)) from None
    print(format_plan(p))
    if not p.fits_memory:
        print("plan: the factorisation does not fit in the available memory: `fem-flag run` refuses it "
              "before meshing (--force tries anyway)")
    return 0


def cmd_study(args) -> int:
    scene = _scene(args)
    out = Path(args.out) if args.out else Path("results") / f"{scene.name}-{args.study}"
    if args.study == "tradeoff":
        from .studies.tradeoff import tradeoff_study, write_tradeoff

        if args.budget is not None and not (args.budget > 0 and math.isfinite(args.budget)):
            raise SceneError("--budget must be a positive number of seconds")
        table = tradeoff_study(scene, out, budget=args.budget)
        files = write_tradeoff(table, out)
        print(json.dumps({"family": table["family"], "reference": table["reference"], "pareto": table["pareto"],
                          "skipped": table["skipped"]}, indent=2))
        print("written: " + ", ".join(str(f) for f in files.values()), file=sys.stderr)
        return 0
    if args.study == "refine":
        from .studies.refine import refinement_study, write_refinement

        if args.levels < 1:
            raise SceneError("--levels must be ≥ 1")
        if not args.ratio > 1:
            raise SceneError(f"--ratio must be > 1, got {args.ratio}")
        table = refinement_study(scene, levels=args.levels, progress=True, out=out, refine=args.refine,
                                 ratio=args.ratio)
        files = write_refinement(table, out)
    else:
        from .studies.penalty import penalty_study, write_penalty

        eps = [float(e) for e in args.eps]
        if any(e <= 0 or e >= 1 for e in eps) or len(eps) < 2:
            raise SceneError("--eps: give at least two values in (0, 1)")
        table = penalty_study(scene, eps, progress=True)
        files = write_penalty(table, out)
    print(json.dumps(table["summary"], indent=2))
    print("written: " + ", ".join(str(f) for f in files.values()), file=sys.stderr)
    return 0


def cmd_rheology(args) -> int:
    import csv

    import numpy as np

    from .polymer.rheology import run_homogeneous

    if args.model == "fene" and args.b is None:
        raise SceneError("--b is required for --model fene (extensibility b = H Q_m²/k_BT)")
    if args.dumbbells < 2 or args.dt <= 0 or args.wi < 0:
        raise SceneError("--dumbbells must be ≥ 2, --dt > 0 and --wi ≥ 0")
    try:
        res = run_homogeneous(
            model=args.model, b=args.b, wi=args.wi, flow=args.flow, dumbbells=args.dumbbells,
            dt=args.dt, t_end=args.t_end, seed=args.seed,
        )
    except ValueError as err:
        raise SceneError(str(err)) from None
    steady, se = res.steady, res.steady_se
    report = {
        "params": res.params,
        "steady": {k: v for k, v in steady.items() if np.isfinite(v)},
        "standard_error": {k: v for k, v in se.items() if np.isfinite(v)},
        "normalisation": "eta_p/(n kT lambda_H), Psi/(2 n kT lambda_H^2) (paper Eqs. 15-16)",
        "wall_seconds": res.wall_time,
    }
    if args.startup:
        path = Path(args.startup)
        path.parent.mkdir(parents=True, exist_ok=True)
        names = sorted(res.startup)
        nan = np.full(len(res.t), np.nan)
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["t"] + [c for n in names for c in (n, n + "_se")])
            for i, t in enumerate(res.t):
                w.writerow([t] + [x for n in names for x in (res.startup[n][i], res.startup_se.get(n, nan)[i])])
        report["startup_file"] = str(path)
    print(json.dumps(report, indent=2, default=float))
    return 0


def cmd_sweep(args) -> int:
    """``fem-flag sweep FILE --out DIR``: validate every point, run the unfinished ones on a Dask
    cluster, write the tables and the plot (``--report``: only the tables and the plot)."""
    from .sweep import load_sweep, plan_cluster, run_sweep, write_report

    sweep = load_sweep(args.file)
    out = Path(args.out) if args.out else Path("results") / Path(args.file).stem
    cluster = invocation = None
    if not args.report:
        plan = plan_cluster(args.workers, args.threads_per_worker, args.scheduler, points=len(sweep.points))

        def say(line: str) -> None:
            print(line, file=sys.stderr, flush=True)

        try:
            invocation = run_sweep(sweep, out, plan, retry=args.retry, mesh_dir=args.meshes, report=say)
        finally:  # the tables show what is on disk, also after Ctrl-C
            cluster = plan.to_dict()
            files = write_report(sweep, out, cluster=cluster, invocation=invocation)
    else:
        files = write_report(sweep, out)
    print(json.dumps({"status": json.loads(files["json"].read_text())["status"],
                      "files": {k: str(v) for k, v in files.items()}}, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fem-flag", description=__doc__.splitlines()[0])
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("scenes", help="list embedded scenes")
    s.set_defaults(func=cmd_scenes)

    r = sub.add_parser("run", help="run a scene")
    r.add_argument("scene", nargs="?", default=DEFAULT_SCENE, help="TOML path or embedded scene name")
    r.add_argument("--out", help="output directory (default results/<scene name>)")
    r.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a scene key")
    r.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its checkpoint.h5 (only time.t_end and [output] may change)")
    r.add_argument("--force", action="store_true",
                   help="overwrite an earlier run in --out, and factorise even above the memory estimate")
    r.add_argument("--accuracy", choices=["draft", "standard", "fine"],
                   help="measured settings for 2 %%, 0.5 %% or 0.1 %% in the headline observable (README, Accuracy presets)")
    r.set_defaults(func=cmd_run)

    pl = sub.add_parser("plan", help="estimate a run's cells, unknowns, memory and time (no meshing)")
    pl.add_argument("scene", nargs="?", default=DEFAULT_SCENE, help="TOML path or embedded scene name")
    pl.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a scene key")
    pl.add_argument("--accuracy", choices=["draft", "standard", "fine"], help="as for run")
    pl.set_defaults(func=cmd_plan)

    st = sub.add_parser("study", help="refinement, penalty or speed-accuracy (tradeoff) study")
    st.add_argument("study", choices=["refine", "penalty", "tradeoff"])
    st.add_argument("scene", help="TOML path or embedded scene name")
    st.add_argument("--levels", type=int, default=3, help="refinement levels (h_body divided by --ratio each)")
    st.add_argument("--refine", choices=["body", "all"], default="body",
                    help="divide h_body only (default) or h_body, h_far and growth (uniform refinement)")
    st.add_argument("--ratio", type=float, default=2.0, help="refinement ratio per level (> 1; default 2)")
    st.add_argument("--eps", nargs="+", default=["1e-4", "1e-5", "1e-6", "1e-7"], help="penalty values")
    st.add_argument("--budget", type=float, default=None,
                    help="tradeoff: seconds of runs after which no new configuration starts (resumable)")
    st.add_argument("--out", help="output directory")
    st.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", help="override a scene key")
    st.set_defaults(func=cmd_study)

    rh = sub.add_parser("rheology", help="dumbbells in a homogeneous flow (no mesh)")
    rh.add_argument("--model", choices=["hookean", "fene"], default="hookean")
    rh.add_argument("--b", type=float, default=None, help="FENE extensibility b")
    rh.add_argument("--wi", type=float, default=1.0, help="Weissenberg number λ_H γ̇ (or λ_H ε̇)")
    rh.add_argument("--flow", choices=["shear", "extension"], default="shear")
    rh.add_argument("--dumbbells", type=int, default=10000)
    rh.add_argument("--dt", type=float, default=0.01, help="time step (λ_H)")
    rh.add_argument("--t-end", type=float, default=None, help="end time (λ_H)")
    rh.add_argument("--seed", type=int, default=0)
    rh.add_argument("--startup", help="CSV file for the start-up curves")
    rh.set_defaults(func=cmd_rheology)

    sw = sub.add_parser("sweep", help="run a sweep file's points on a Dask cluster (resumable)")
    sw.add_argument("file", help="sweep TOML file")
    sw.add_argument("--out", help="sweep directory (default results/<file stem>)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask scheduler (e.g. tcp://host:8786)")
    sw.add_argument("--workers", type=int, help="local process workers (default: cores / threads)")
    sw.add_argument("--threads-per-worker", type=int,
                    help="numba/MKL/OpenMP threads per worker (default 1; workers x threads <= cores)")
    sw.add_argument("--retry", action="store_true", help="rerun the points that failed before")
    sw.add_argument("--meshes", metavar="DIR", help="mesh cache shared by the points (default DIR/meshes)")
    sw.add_argument("--report", action="store_true", help="rebuild the tables and plot from disk; run nothing")
    sw.set_defaults(func=cmd_sweep)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )
    from .errors import (
        Interrupted,
        MeshError,
        ResourceError,
        RestartMismatch,
        RunStopped,
    )
    from .runner import OutputError

    try:
        return args.func(args)
    except (SceneError, OutputError, ResourceError, RestartMismatch) as err:
        print(f"fem-flag: error: {err}", file=sys.stderr)
        return 2
    except MeshError as err:  # a valid scene gmsh cannot mesh: the keys that decide the mesh
        print(f"fem-flag: error: mesh: {err}; change mesh.h_body or mesh.growth{_mesh_keys(args)}", file=sys.stderr)
        return 2
    except Interrupted as err:  # a signal: the state after the last complete step is kept
        print(f"fem-flag: {err}; resume with: {_resume_hint(args)}", file=sys.stderr)
        return 128 + err.signum
    except RunStopped as err:  # a named physical/numerical stop, not a crash
        print(f"fem-flag: stopped: {err}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:  # Ctrl-C outside a time loop (meshing, a Newtonian solve): nothing to keep
        print("fem-flag: interrupted", file=sys.stderr)
        return 130
    except OSError as err:  # an output that cannot be written (disk full, permissions): one line
        print(f"fem-flag: error: cannot write {err.filename or 'an output file'}: {err.strerror or err}",
              file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
