"""Sweeps (fem_flag.sweep, ``fem-flag sweep``): validation before any work, Dask points equal to
``fem-flag run``, content-addressed reruns, resumption after a kill or from a checkpoint.

The points are coarse helix scenes (a few seconds each); every run shares one mesh cache, since
gmsh meshing is not reproducible run to run, and one numerical thread per process, so that the
points are bit-identical whichever process runs them.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fem_flag.sweep import (
    SweepError,
    combine_repeats,
    load_sweep,
    plan_cluster,
    point_state,
    run_point,
    sweep_from_dict,
)
from fem_flag.sweep.execute import THREAD_VARS
from fem_flag.sweep.report import scalar_observables

REPO = Path(__file__).resolve().parents[1]

#: A coarse helix (about 2 s a point with its mesh cached).
COARSE = {"geometry.filament_radius": 0.2, "geometry.lateral_size": 6.0, "mesh.h_body": 0.15,
          "mesh.h_far": 1.5, "output.vtu": False, "output.png": False}
PENALTIES = [1e-5, 1e-6, 1e-7]
DUMBBELLS = {"polymer.model": "hookean", "polymer.Gd": 0.55, "polymer.gamma": 0.05, "polymer.dumbbells": 200,
             "polymer.seed": 1, "polymer.checkpoint_every": 1, "time.dt": 0.02, "time.t_end": 0.1}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def write_sweep(path: Path, fixed: dict, axes: dict, scene: str = "helix-newtonian", **opts) -> Path:
    """A sweep file of ``fixed`` overrides and ``axes``."""
    lines = [f"scene = {json.dumps(scene)}", "[set]"]
    lines += [f'"{k}" = {_toml_value(v)}' for k, v in fixed.items()]
    lines += ["[axes]"] + [f'"{k}" = {_toml_value(v)}' for k, v in axes.items()]
    lines += ["[sweep]"] + [f"{k} = {_toml_value(v)}" for k, v in opts.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def env(meshes: Path) -> dict:
    """One numerical thread per process, this source tree, a shared mesh cache."""
    return {**os.environ, **{v: "1" for v in THREAD_VARS}, "PYTHONPATH": str(REPO), "FEM_FLAG_MESH_DIR": str(meshes)}


def cli(args: list[str], meshes: Path, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fem_flag.cli", *args], cwd=REPO, env=env(meshes),
                          capture_output=True, text=True, timeout=600, check=False, **kw)


def sweep_cli(file: Path, out: Path, meshes: Path, *extra: str) -> subprocess.CompletedProcess:
    res = cli(["sweep", str(file), "--out", str(out), "--meshes", str(meshes), "--threads-per-worker", "1", *extra],
              meshes)
    assert res.returncode == 0, res.stderr[-3000:]
    return res


def table(out: Path, name: str = "sweep.csv") -> list[dict]:
    """The rows of a sweep table without the wall times."""
    with open(out / name) as f:
        return [{k: v for k, v in r.items() if k != "wall_seconds"} for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def meshes(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("meshes")


@pytest.fixture(scope="module")
def newtonian(tmp_path_factory, meshes):
    """The uninterrupted three-point Newtonian sweep on two local workers."""
    root = tmp_path_factory.mktemp("newtonian")
    file = write_sweep(root / "penalty.toml", COARSE, {"flow.penalty": PENALTIES})
    res = sweep_cli(file, root / "out", meshes, "--workers", "2")
    return file, root / "out", res


# ------------------------------------------------------------------------------ validation (fast)

@pytest.mark.parametrize("axes, opts, key", [
    ({"polymer.Dee": [1.0]}, {}, "polymer.Dee"),
    ({"flow.penalty": []}, {}, "flow.penalty"),
    ({"flow.penalty": 1e-6}, {}, "flow.penalty"),
    ({"flow.penalty": ["small"]}, {}, "flow.penalty"),
    ({"mesh.h_body": [0.15, 0.5]}, {}, "mesh.h_body"),
    ({"flow.penalty": [1e-6, 1e-7], "flow.solver": ["direct", "auto", "minres"]}, {"mode": "zip"}, "flow.solver has 3"),
    ({"flow.penalty": [1e-6]}, {"mode": "diagonal"}, "sweep.mode"),
    ({"flow.penalty": [1e-6]}, {"repeats": 0}, "sweep.repeats"),
    ({"flow.penalty": [1e-6]}, {"repeats": 2}, "sweep.repeats"),
    ({"flow.penalty": [1e-6, 1e-6]}, {}, "flow.penalty = 1e-06"),
    ({"penalty": [1e-6]}, {}, "penalty"),
])
def test_bad_sweep_file_is_one_line_naming_the_key(tmp_path, axes, opts, key):
    file = write_sweep(tmp_path / "bad.toml", COARSE, axes, **opts)
    with pytest.raises(SweepError) as err:
        load_sweep(file)
    msg = str(err.value)
    assert "\n" not in msg and key in msg, msg


def test_bad_sweep_file_from_the_command_line_before_any_work(tmp_path, capsys):
    from fem_flag.cli import main

    file = write_sweep(tmp_path / "bad.toml", COARSE, {"polymer.De": [1.0, "fast"]}, scene="helix-newtonian")
    assert main(["sweep", str(file), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "polymer.De" in err, err
    assert not (tmp_path / "out").exists()


def test_grid_zip_repeats_and_scene_hashes():
    grid = sweep_from_dict({"scene": "helix-newtonian", "set": {**COARSE, **DUMBBELLS},
                            "axes": {"polymer.De": [0.5, 1.0], "polymer.region_radius": [2.0, 2.5, 3.0]},
                            "sweep": {"repeats": 2}})
    assert len(grid.points) == 12 and [p.values for p in grid.points[:3:2]] == [
        {"polymer.De": 0.5, "polymer.region_radius": 2.0}, {"polymer.De": 0.5, "polymer.region_radius": 2.5}]
    assert [p.scene.polymer.seed for p in grid.points[:2]] == [1, 2]
    assert len({p.hash for p in grid.points}) == 12
    z = sweep_from_dict({"scene": "helix-newtonian", "set": COARSE,
                         "axes": {"flow.penalty": [1e-6, 1e-7], "flow.solver": ["direct", "auto"]}, "sweep": {"mode": "zip"}})
    assert [p.values["flow.solver"] for p in z.points] == ["direct", "auto"]


def test_cluster_plan_fits_the_cores():
    assert (plan_cluster(cores=8).workers, plan_cluster(cores=8).threads) == (8, 1)
    p = plan_cluster(threads=2, cores=8, points=3)
    assert (p.workers, p.threads) == (3, 2)
    p = plan_cluster(workers=2, cores=8)
    assert (p.workers, p.threads) == (2, 4) and "2 process worker(s) × 4 thread(s)" in p.describe()
    with pytest.raises(SweepError, match="--workers"):
        plan_cluster(workers=0)


def test_observables_and_repeats_combined():
    obs = {"U": 1.0, "U_se": 0.1, "N0": 2.0, "unreliable_errors": ["U"], "averaging_window": [0.1, 0.2],
           "resistance": {"a": 3.0}, "reason": "text"}
    assert scalar_observables(obs) == {"U": (1.0, 0.1, False), "N0": (2.0, None, True),
                                       "resistance.a": (3.0, None, True)}
    sw = sweep_from_dict({"scene": "helix-newtonian", "set": {**COARSE, **DUMBBELLS},
                          "axes": {"polymer.De": [1.0]}, "sweep": {"repeats": 2}})
    rows = [{"polymer.De": 1.0, "status": "done", "wall_seconds": 1.0, "U": u, "U_se": 0.1, "U_reliable": True}
            for u in (1.0, 3.0)]
    (c,) = combine_repeats(sw, rows, ["U"])
    assert c["n"] == 2 and c["U"] == 2.0 and c["U_se"] == pytest.approx(1.0) and c["U_reliable"]


def test_a_failing_point_is_recorded_and_rerun_only_with_retry(tmp_path):
    from fem_flag.sweep.execute import _todo

    sw = sweep_from_dict({"scene": "helix-newtonian", "set": COARSE, "axes": {"flow.penalty": [1e-6]}})
    p = sw.points[0]
    blocked = tmp_path / "not-a-directory"
    blocked.write_text("")
    rec = run_point(p.scene, str(tmp_path / "points" / p.hash), str(blocked))
    assert rec["status"] == "failed" and rec["reason"] and "\n" not in rec["reason"]
    assert point_state(tmp_path / "points" / p.hash, p.hash, rec["version"]) == "failed"
    assert _todo(sw, tmp_path / "points", retry=False)[0] == []
    assert [q for q, _ in _todo(sw, tmp_path / "points", retry=True)[0]] == [p]


# ------------------------------------------------------------------------------------- running

def test_newtonian_sweep_equals_runs_and_rerun_runs_nothing(newtonian, meshes, tmp_path):
    file, out, _ = newtonian
    rows = table(out)
    assert [r["status"] for r in rows] == ["done"] * 3
    for pen, row in zip(PENALTIES, rows):
        sets = [f"--set={k}={_toml_value(v)}" for k, v in {**COARSE, "flow.penalty": pen}.items()]
        res = cli(["run", "helix-newtonian", *sets, "--out", str(tmp_path / row["scene_hash"])], meshes)
        assert res.returncode == 0, res.stderr[-2000:]
        ref = json.loads((tmp_path / row["scene_hash"] / "results.json").read_text())
        got = json.loads((out / "points" / row["scene_hash"] / "results.json").read_text())
        assert ref["provenance"]["scene_hash"] == row["scene_hash"]
        assert got["observables"] == ref["observables"]  # bit-identical
        assert float(row["torque"]) == ref["observables"]["torque"]
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["cluster"]["workers"] == 2 and doc["sweep"]["text"] == file.read_text()
    assert doc["provenance"]["versions"]["fem_flag"] and [p["scene_hash"] for p in doc["points"]] == [
        r["scene_hash"] for r in rows]
    assert (out / "sweep.png").stat().st_size > 0
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("points/*/results.json")}
    again = sweep_cli(file, out, meshes)
    assert "0 to run" in again.stderr and "local cluster" not in again.stderr
    assert {p: p.stat().st_mtime_ns for p in out.glob("points/*/results.json")} == stamps
    (out / "sweep.csv").unlink()
    sweep_cli(file, out, meshes, "--report")
    assert table(out) == rows


def test_killed_sweep_finishes_only_the_missing_points(newtonian, meshes, tmp_path):
    file, reference, _ = newtonian
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "fem_flag.cli", "sweep", str(file), "--out", str(out), "--meshes", str(meshes),
           "--workers", "2", "--threads-per-worker", "1"]
    proc = subprocess.Popen(cmd, cwd=REPO, env=env(meshes), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while not list(out.glob("points/*/results.json")) and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = {p: p.stat().st_mtime_ns for p in out.glob("points/*/results.json")}
    assert 1 <= len(finished) < 3
    res = sweep_cli(file, out, meshes, "--workers", "2")
    assert f"{3 - len(finished)} to run" in res.stderr
    assert {p: p.stat().st_mtime_ns for p in finished} == finished
    assert table(out) == table(reference)


def test_dumbbell_sweep_one_or_two_workers_bit_identical_and_resumed(tmp_path, meshes):
    file = write_sweep(tmp_path / "db.toml", {**COARSE, **DUMBBELLS}, {"polymer.De": [0.5, 1.0]})
    sweep_cli(file, tmp_path / "two", meshes, "--workers", "2")
    # point 0 of the one-worker sweep was interrupted at t = 0.06: only its checkpoint is left
    p = load_sweep(file).points[0]
    short = tmp_path / "one" / "points" / p.hash
    code = ("import sys; from fem_flag.runner import run; from fem_flag.sweep import load_sweep; "
            "p = load_sweep(sys.argv[1]).points[0]; "
            "run(p.scene.with_updates(time={'t_end': 0.06}), out=sys.argv[2], cache_dir=sys.argv[3])")
    res = subprocess.run([sys.executable, "-c", code, str(file), str(short), str(meshes)], cwd=REPO, env=env(meshes),
                         capture_output=True, text=True, timeout=600, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    (short / "results.json").unlink()
    assert point_state(short, p.hash, "0.1.0") == "interrupted"
    out = sweep_cli(file, tmp_path / "one", meshes, "--workers", "1")
    assert "1 resumed" in out.stderr
    assert json.loads((short / "point.json").read_text())["resumed"] is True
    two, one = table(tmp_path / "two"), table(tmp_path / "one")
    assert [r["status"] for r in one] == ["done", "done"] and "U_over_U0_se" in one[0]
    assert one == two
    # the report draws each unsteady point's series.png (the points ran with output.png = false)
    points = [d for d in (tmp_path / "one" / "points").iterdir() if d.is_dir()]
    assert len(points) == 2 and all((d / "series.png").stat().st_size > 10_000 for d in points)


@pytest.mark.parametrize("file", sorted((REPO / "studies" / "sweeps").glob("*.toml")), ids=lambda p: p.name)
def test_example_sweep_files_are_valid(file):
    sweep = load_sweep(file)
    assert sweep.points and len({p.hash for p in sweep.points}) == len(sweep.points)
