"""Benchmark: the cost of running a sweep's points as Dask tasks, and the speed-up of two workers.

Run on demand (not a test)::

    python benchmarks/sweep.py [--points 8] [--h-body 0.1]

A sweep of ``--points`` coarse Newtonian helix points (flow.penalty from 1e-4 to 1e-7, one mesh,
built before anything is timed) is run four ways, each in a fresh process:

* ``serial, 1 thread``: a plain loop of :func:`fem_flag.runner.run` (no Dask), one numerical thread;
* ``serial, 2 threads``: the same loop with two numerical threads (numba, MKL, OpenMP);
* ``sweep, 1 worker``: ``fem-flag sweep --workers 1 --threads-per-worker 1``;
* ``sweep, 2 workers``: ``fem-flag sweep --workers 2 --threads-per-worker 1``.

Printed: the wall time of each (s, including process start and, for the sweeps, the cluster's
start, the workers' imports and the tables), the mean wall time of a point inside the sweeps,
the overhead per point of the sweep machinery ((sweep, 1 worker − serial, 1 thread) / points,
fixed costs included), the speed-up of two workers over one worker and over the serial loops,
and the load average before and after (other jobs on the machine take cores from the workers).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
THREAD_VARS = ("NUMBA_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")

SERIAL = r"""
import sys, tempfile
from pathlib import Path
from fem_flag.runner import run
from fem_flag.sweep import load_sweep
sweep, meshes = load_sweep(sys.argv[1]), Path(sys.argv[2])
with tempfile.TemporaryDirectory() as d:
    for p in sweep.points:
        run(p.scene, out=Path(d) / p.hash, cache_dir=meshes)
"""

MESH = """
import sys
from fem_flag.sweep import load_sweep
from fem_flag.sweep.execute import build_mesh
build_mesh(load_sweep(sys.argv[1]).points[0].scene, sys.argv[2])
"""


def sweep_file(path: Path, points: int, h_body: float) -> Path:
    penalties = [10 ** (-4 - 3 * i / max(1, points - 1)) for i in range(points)]
    path.write_text(f"""scene = "helix-newtonian"
[set]
"geometry.filament_radius" = 0.2
"geometry.lateral_size" = 6.0
"mesh.h_body" = {h_body}
"mesh.h_far" = 1.0
"output.vtu" = false
"output.png" = false
[axes]
"flow.penalty" = [{", ".join(f"{p:.4g}" for p in penalties)}]
""")
    return path


def timed(cmd: list[str], threads: int, meshes: Path) -> float:
    env = {**os.environ, **{v: str(threads) for v in THREAD_VARS}, "PYTHONPATH": str(REPO),
           "FEM_FLAG_MESH_DIR": str(meshes)}
    t0 = time.perf_counter()
    res = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if res.returncode:
        sys.exit(f"failed: {' '.join(cmd)}\n{res.stderr[-3000:]}")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--h-body", type=float, default=0.1)
    args = ap.parse_args()
    py = sys.executable
    load0 = os.getloadavg()[0]  # other jobs on the machine make the speed-up smaller than it can be
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        file, meshes = sweep_file(tmp / "bench.toml", args.points, args.h_body), tmp / "meshes"
        # the mesh, once, outside every timing
        timed([py, "-c", MESH, str(file), str(meshes)], 1, meshes)
        walls = {
            "serial, 1 thread": timed([py, "-c", SERIAL, str(file), str(meshes)], 1, meshes),
            "serial, 2 threads": timed([py, "-c", SERIAL, str(file), str(meshes)], 2, meshes),
        }
        point_walls = {}
        for w in (1, 2):
            out, name = tmp / f"sweep-{w}", f"sweep, {w} worker{'s' if w > 1 else ''}"
            walls[name] = timed([py, "-m", "fem_flag.cli", "sweep", str(file), "--out", str(out), "--meshes",
                                 str(meshes), "--workers", str(w), "--threads-per-worker", "1"], 1, meshes)
            rows = json.loads((out / "sweep.json").read_text())["rows"]
            point_walls[name] = round(sum(r["wall_seconds"] for r in rows) / len(rows), 2)
    n = args.points
    report = {
        "points": n,
        "wall_seconds": {k: round(v, 2) for k, v in walls.items()},
        "seconds_per_point": {k: round(v / n, 2) for k, v in walls.items()},
        "mean_point_wall_in_sweep_s": point_walls,
        "load_average_1min_before_after": [round(load0, 2), round(os.getloadavg()[0], 2)],
        "overhead_per_point_s": round((walls["sweep, 1 worker"] - walls["serial, 1 thread"]) / n, 2),
        "speedup_2_workers_vs_1_worker": round(walls["sweep, 1 worker"] / walls["sweep, 2 workers"], 2),
        "speedup_2_workers_vs_serial_1_thread": round(walls["serial, 1 thread"] / walls["sweep, 2 workers"], 2),
        "speedup_2_workers_vs_serial_2_threads": round(walls["serial, 2 threads"] / walls["sweep, 2 workers"], 2),
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
