"""Running a sweep's points as Dask tasks, each in its own content-addressed directory.

Each point runs in ``DIR/points/<scene hash>/`` (the directory of ``fem-flag run``: results.json,
checkpoint.h5, ...) and leaves ``point.json``, the sweep's record of it (status, reason, wall
seconds, package version).  :func:`point_state` reads a directory back: a rerun skips finished
points of the same scene hash and package version, resumes points that left a checkpoint.h5 and
reruns failed ones only when asked.  Meshes go into one cache shared by all points
(``DIR/meshes``), built by one task per distinct mesh before the points that need it start
(gmsh meshing is not reproducible run to run: points must share the file).

Workers are process workers running one point at a time with ``threads`` numerical threads
(numba, MKL, OpenMP, set in their environment before they start): workers × threads ≤ cores.
"""

from __future__ import annotations

import json
import logging
import os
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from .spec import Point, Sweep, SweepError, mesh_key

logger = logging.getLogger(__name__)

__all__ = [
    "ClusterPlan",
    "Progress",
    "build_mesh",
    "package_version",
    "plan_cluster",
    "point_state",
    "run_point",
    "run_sweep",
    "thread_env",
]

#: Environment variables that set the thread count of the numerical libraries of a worker.
THREAD_VARS = ("NUMBA_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")


@dataclass
class ClusterPlan:
    """How the points are run: ``workers`` processes of ``threads`` numerical threads each
    (numba, MKL, OpenMP), or an existing scheduler at ``address``."""

    workers: int | None
    threads: int | None
    cores: int
    address: str | None = None

    def describe(self) -> str:
        if self.address:
            return f"scheduler {self.address}" + (f", {self.threads} thread(s) per point" if self.threads else "")
        return (f"local cluster: {self.workers} process worker(s) × {self.threads} thread(s) "
                f"(numba, MKL, OpenMP) on {self.cores} core(s)")

    def to_dict(self) -> dict:
        return {"address": self.address, "workers": self.workers, "threads_per_worker": self.threads,
                "cores": self.cores}


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def plan_cluster(workers: int | None = None, threads: int | None = None, address: str | None = None,
                 points: int | None = None, cores: int | None = None) -> ClusterPlan:
    """Size a local cluster so that workers × threads ≤ cores (no more workers than points).

    Defaults: one thread per worker and one worker per core; ``threads`` alone gives
    ``cores // threads`` workers, ``workers`` alone ``cores // workers`` threads.

    Raises
    ------
    SweepError
        ``workers`` or ``threads`` below 1.
    """
    cores = cores or _cores()
    for name, v in (("--workers", workers), ("--threads-per-worker", threads)):
        if v is not None and v < 1:
            raise SweepError(f"{name} = {v}: must be ≥ 1")
    if address:
        return ClusterPlan(workers=workers, threads=threads, cores=cores, address=address)
    if workers is None and threads is None:
        threads = 1
    if workers is None:
        workers = max(1, cores // threads)
        if points:
            workers = min(workers, points)
    if threads is None:
        threads = max(1, cores // workers)
    if workers * threads > cores:
        logger.warning("%d workers × %d threads exceed the %d cores: the points will compete", workers, threads, cores)
    return ClusterPlan(workers=workers, threads=threads, cores=cores)


def thread_env(threads: int) -> dict:
    """Environment of a worker process with ``threads`` numerical threads (and no progress bars:
    the workers share the terminal of the sweep)."""
    return {**{v: str(threads) for v in THREAD_VARS}, "TQDM_DISABLE": "1"}


def _client(plan: ClusterPlan):
    """A Dask client of the plan (a new LocalCluster of process workers, or a connection)."""
    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.WARNING)
    if plan.address:
        return Client(plan.address), None
    cluster = LocalCluster(n_workers=plan.workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, env=thread_env(plan.threads), silence_logs=logging.WARNING)
    return Client(cluster), cluster


def package_version() -> str:
    """The installed fem_flag version (recorded with every point)."""
    from ..provenance import package_versions

    return package_versions()["fem_flag"] or "unknown"


def point_state(point_dir: Path, scene_hash: str, version: str) -> str:
    """What a rerun does with a point directory.

    Returns
    -------
    str
        ``"done"`` (results.json of this scene hash and package version: skip), ``"failed"``
        (point.json records a failure: rerun only with retry), ``"interrupted"`` (a
        checkpoint.h5 without results: resume), ``"todo"`` (nothing usable: run).
    """
    point_dir = Path(point_dir)
    res = point_dir / "results.json"
    if res.is_file():
        try:
            prov = json.loads(res.read_text()).get("provenance", {})
        except (OSError, ValueError):
            prov = {}
        if prov.get("scene_hash") == scene_hash and prov.get("versions", {}).get("fem_flag") == version:
            return "done"
        return "todo"
    rec = point_dir / "point.json"
    if rec.is_file():
        try:
            if json.loads(rec.read_text()).get("status") == "failed":
                return "failed"
        except (OSError, ValueError):
            pass
    if (point_dir / "checkpoint.h5").is_file():
        return "interrupted"
    return "todo"


def _set_threads(threads: int | None) -> None:
    """Hold numba to ``threads`` in this process (the worker's environment sets MKL's)."""
    if not threads:
        return
    try:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except (ImportError, ValueError):  # pragma: no cover - numba is a dependency
        pass


def build_mesh(scene, cache_dir: str) -> str:
    """Build (or find) the mesh of a :class:`~fem_flag.scene.Scene` in ``cache_dir``; a Dask
    task.  Returns the mesh file name."""
    from ..cases import case_for

    bm = case_for(scene).build_mesh(scene, cache_dir=Path(cache_dir))
    return str(bm.stats.get("mesh_file", mesh_key(scene)))


def failure_record(scene_hash: str, reason: str, wall: float | None, version: str, **extra) -> dict:
    """point.json of a point that failed."""
    return {"status": "failed", "reason": reason, "wall_seconds": wall, "scene_hash": scene_hash,
            "version": version, **extra}


def run_point(scene, out: str, cache_dir: str, resume: bool = False, threads: int | None = None,
              mesh: str | None = None) -> dict:
    """Run one point (a :class:`~fem_flag.scene.Scene`) into ``out`` and write its point.json.

    A Dask task: ``mesh`` (the result of the point's mesh task) only orders it after that task.
    A failure is recorded with its reason (one line; the traceback in ``out/error.txt``) and
    returned, not raised, so that the other points run on.

    Returns
    -------
    dict
        The point record: ``status`` ("done", "failed" or "interrupted"), ``reason``,
        ``wall_seconds`` (s), ``resumed``, ``scene_hash``, ``version``.
    """
    from ..errors import Interrupted
    from ..io.results import write_json
    from ..runner import OutputError, run

    _set_threads(threads)
    out_dir, version, t0 = Path(out), package_version(), time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    record = {"scene_hash": scene.hash(), "version": version, "resumed": False, "worker_pid": os.getpid()}
    try:
        try:
            run(scene, out=out_dir, cache_dir=Path(cache_dir), resume=resume, overwrite=True)
            record["resumed"] = resume
        except OutputError as err:
            if not resume:
                raise
            logger.warning("point %s: cannot resume (%s): running it again", record["scene_hash"], err)
            (out_dir / "checkpoint.h5").unlink(missing_ok=True)
            run(scene, out=out_dir, cache_dir=Path(cache_dir), resume=False, overwrite=True)
        record.update(status="done", reason=None)
    except Interrupted as err:  # the checkpoint is kept: the next run resumes it
        record.update(status="interrupted", reason=str(err))
        return {**record, "wall_seconds": time.perf_counter() - t0}
    except Exception as err:  # noqa: BLE001 - a failing point must not stop the sweep
        record.update(status="failed", reason=f"{type(err).__name__}: {' '.join(str(err).split())}")
        (out_dir / "error.txt").write_text(traceback.format_exc())
    record["wall_seconds"] = time.perf_counter() - t0
    write_json(record, out_dir / "point.json")
    return record


class Progress:
    """Points done / running / failed / skipped of one invocation, and an ETA.

    The ETA is the mean wall time of the points finished in this invocation times the points
    still to finish, divided by the number of workers (s).
    """

    def __init__(self, total: int, skipped: int, workers: int):
        self.total, self.skipped, self.workers = total, skipped, max(1, workers)
        self.done = self.failed = self.interrupted = 0
        self.walls: list[float] = []
        self.t0 = time.perf_counter()

    @property
    def remaining(self) -> int:
        return self.total - self.skipped - self.done - self.failed - self.interrupted

    def finished(self, record: dict) -> None:
        status = record.get("status")
        if status == "done":
            self.done += 1
        elif status == "interrupted":
            self.interrupted += 1
        else:
            self.failed += 1
        if record.get("wall_seconds") is not None:
            self.walls.append(float(record["wall_seconds"]))

    def eta(self) -> float | None:
        if not self.walls:
            return None
        return sum(self.walls) / len(self.walls) * self.remaining / self.workers

    def line(self) -> str:
        eta = self.eta()
        eta_s = "?" if eta is None else time.strftime("%H:%M:%S", time.gmtime(round(eta)))
        return (f"sweep: {self.done} done, {min(self.workers, self.remaining)} running, {self.failed} failed, "
                f"{self.skipped} skipped of {self.total}; ETA {eta_s}")

    def to_dict(self) -> dict:
        return {"total": self.total, "ran": self.done + self.failed + self.interrupted, "done": self.done,
                "failed": self.failed, "interrupted": self.interrupted, "skipped": self.skipped,
                "wall_seconds": time.perf_counter() - self.t0}


def _todo(sweep: Sweep, points_dir: Path, retry: bool) -> tuple[list[tuple[Point, bool]], dict]:
    """The points to run (with whether to resume) and the state of every point on disk."""
    version = package_version()
    states = {p.hash: point_state(points_dir / p.hash, p.hash, version) for p in sweep.points}
    todo = [(p, states[p.hash] == "interrupted") for p in sweep.points
            if states[p.hash] in ("todo", "interrupted") or (retry and states[p.hash] == "failed")]
    return todo, states


def _submit(client, todo, points_dir: Path, mesh_dir: Path, threads: int | None) -> dict:
    """One mesh task per distinct mesh, then the point tasks, each after its mesh (futures -> points)."""
    import hashlib

    meshes: dict = {}
    futures: dict = {}
    for p, resume in todo:
        key = mesh_key(p.scene)
        if key not in meshes:
            name = "mesh-" + hashlib.sha256(key.encode()).hexdigest()[:16]
            meshes[key] = client.submit(build_mesh, p.scene, str(mesh_dir), key=name, pure=False)
        fut = client.submit(run_point, p.scene, str(points_dir / p.hash), str(mesh_dir), resume=resume,
                            threads=threads, mesh=meshes[key], key=f"point-{p.hash}", pure=False)
        futures[fut] = p
    logger.info("sweep: %d point(s) on %d mesh(es)", len(futures), len(meshes))
    return futures


def run_sweep(sweep: Sweep, out: str | Path, plan: ClusterPlan, retry: bool = False,
              mesh_dir: str | Path | None = None, report=None) -> dict:
    """Run the points of ``sweep`` that are not finished on disk; returns the invocation's counts.

    Parameters
    ----------
    sweep : a validated :class:`~fem_flag.sweep.spec.Sweep`.
    out : the sweep directory (points in ``out/points/<scene hash>/``).
    plan : the cluster (:func:`plan_cluster`); its ``workers`` is filled in from a scheduler.
    retry : rerun points whose point.json records a failure.
    mesh_dir : the mesh cache shared by all points (default ``out/meshes``).
    report : ``report(line)`` after every finished point (default: log it).

    A failing point is recorded in its point.json (status "failed", reason) and the others run on.
    """
    from distributed import as_completed

    from ..io.results import write_json

    out = Path(out)
    points_dir = out / "points"
    mesh_dir = Path(mesh_dir) if mesh_dir else out / "meshes"
    report = report or logger.info
    todo, states = _todo(sweep, points_dir, retry)
    n_failed = sum(1 for s in states.values() if s == "failed")
    prog = Progress(len(sweep.points), len(sweep.points) - len(todo), plan.workers or 1)
    report(f"sweep: {len(sweep.points)} point(s): {len(todo)} to run "
           f"({sum(r for _, r in todo)} resumed from checkpoints), {prog.skipped} finished or failed "
           f"before{' (--retry reruns the failed)' if n_failed and not retry else ''}")
    if not todo:
        return prog.to_dict()
    points_dir.mkdir(parents=True, exist_ok=True)
    mesh_dir.mkdir(parents=True, exist_ok=True)
    client, cluster = _client(plan)
    try:
        if plan.address:
            info = client.scheduler_info()["workers"]
            plan.workers = len(info)
            prog.workers = max(1, sum(w.get("nthreads", 1) for w in info.values()))
        report(plan.describe())
        futures = _submit(client, todo, points_dir, mesh_dir, plan.threads)
        for fut in as_completed(futures):
            p = futures[fut]
            try:
                rec = fut.result()
            except Exception as err:  # noqa: BLE001 - a mesh that failed, a worker that died
                rec = failure_record(p.hash, f"{type(err).__name__}: {' '.join(str(err).split())}", None,
                                     package_version())
                write_json(rec, points_dir / p.hash / "point.json")
            prog.finished(rec)
            if rec["status"] != "done":
                report(f"sweep: point {p.index} repeat {p.repeat} ({p.hash}) {rec['status']}: {rec['reason']}")
            report(prog.line())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return prog.to_dict()
