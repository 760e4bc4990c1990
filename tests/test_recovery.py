"""Nothing lost: a killed or signalled run resumes from the command line to the same numbers.

Each test runs ``fem-flag run`` in a subprocess on the coarse helix (a shared mesh cache, so
every run sees the same mesh) and compares with an uninterrupted run of the same scene:
observables, series and the polymer vertex fields must be bit-identical (the dumbbell engine is
deterministic given its checkpointed generator state, cell hints and structure sums), and so
must the ParaView time series (``[output] fields_every``, not a divisor of ``checkpoint_every``
so that a killed run usually leaves frames after its last checkpoint, which the resume drops
and writes again): the same frames at the same times with the same fields.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import meshio
import numpy as np
import pytest

SCENE = """
name = "recovery"
[geometry]
kind = "helix"
filament_radius = 0.2
lateral_size = 6.0
[mesh]
h_body = 0.1
h_far = 1.0
[polymer]
model = "hookean"
De = 1.0
Gd = 0.55
gamma = 0.05
dumbbells = 500
seed = 3
checkpoint_every = 5
[time]
dt = 0.02
t_end = 0.6
[output]
png = false
fields_every = 4
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    d = tmp_path_factory.mktemp("recovery")
    (d / "scene.toml").write_text(SCENE)
    env = dict(os.environ, FEM_FLAG_MESH_DIR=str(d / "meshes"), PYTHONUNBUFFERED="1")
    ref = d / "reference"
    done = _run(d, env, ref)
    assert done.returncode == 0, done.stderr[-2000:]
    return d, env, ref


def _cmd(d: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "fem_flag.cli", "run", str(d / "scene.toml"), "--out", str(out), *extra]


def _run(d, env, out, *extra, timeout=600):
    return subprocess.run(_cmd(d, out, *extra), env=env, capture_output=True, text=True, timeout=timeout)


def _start(d, env, out):
    return subprocess.Popen(_cmd(d, out), env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_step(out: Path, proc, step: int, timeout: float = 300) -> int:
    """Wait until results.partial.json reports at least ``step``; return the step it reports."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        p = out / "results.partial.json"
        if p.exists():
            try:
                s = json.loads(p.read_text())["step"]
            except (ValueError, KeyError):
                s = -1
            if s >= step:
                return s
        assert proc.poll() is None, proc.stderr.read()[-2000:]
        time.sleep(0.05)
    raise AssertionError("no checkpoint reached")


def _same_results(a: Path, b: Path) -> None:
    ra, rb = (json.loads((x / "results.json").read_text()) for x in (a, b))
    assert ra["observables"] == rb["observables"]
    assert ra["series"] == rb["series"]
    va, vb = (meshio.read(x / "fields.vtu") for x in (a, b))
    for k in ("velocity", "tau_p", "polymer_density"):
        assert np.array_equal(va.point_data[k], vb.point_data[k], equal_nan=True), k
    _same_frames(a, b, ("velocity", "tau_p", "polymer_density"))


def _same_frames(a: Path, b: Path, keys) -> None:
    """The two runs' time series: the same steps and times, bit-identical fields, no stray file."""
    from fem_flag.io.timeseries import read_pvd

    fa, fb = (read_pvd(x / "fields_series.pvd") for x in (a, b))
    assert [(f["t"], f["step"]) for f in fa] == [(f["t"], f["step"]) for f in fb] and fa
    assert sorted(p.name for p in (b / "fields_series").iterdir()) == [f["file"].name for f in fb]
    for x, y in zip(fa, fb):
        pa, pb = meshio.read(x["file"]).point_data, meshio.read(y["file"]).point_data
        for k in keys:
            assert np.array_equal(pa[k], pb[k], equal_nan=True), (x["step"], k)


def test_sigkill_between_checkpoints_then_resume_is_bit_identical(setup):
    d, env, ref = setup
    out = d / "killed"
    proc = _start(d, env, out)
    reached = _wait_for_step(out, proc, 10)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (out / "results.json").exists()
    partial = json.loads((out / "results.partial.json").read_text())
    assert partial["step"] >= reached and len(partial["series"]["t"]) == partial["step"]
    # a plain rerun refuses (it would overwrite the checkpoint) and says how to resume or force
    again = _run(d, env, out)
    assert again.returncode == 2 and "--resume" in again.stderr and "--force" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1
    resumed = _run(d, env, out, "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    _same_results(ref, out)
    assert not (out / "results.partial.json").exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_cleanly_with_a_checkpoint_and_resumes(setup, sig):
    d, env, ref = setup
    out = d / f"signalled-{sig.name}"
    proc = _start(d, env, out)
    _wait_for_step(out, proc, 5)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, err[-2000:]
    last = err.strip().splitlines()[-1]
    assert sig.name in last and "--resume" in last
    partial = json.loads((out / "results.partial.json").read_text())
    assert partial["step"] >= 5 and len(partial["series"]["t"]) == partial["step"]
    resumed = _run(d, env, out, "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    _same_results(ref, out)


def test_resume_refuses_a_different_scene(setup):
    d, env, ref = setup
    done = d / "finished"
    shutil.copytree(ref, done)
    changed = _run(d, env, done, "--resume", "--set", "polymer.seed=4")
    assert changed.returncode == 2 and "polymer.seed" in changed.stderr, changed.stderr
    assert len(changed.stderr.strip().splitlines()) == 1
    # t_end may change: a finished run continues to a later end time
    longer = _run(d, env, done, "--resume", "--set", "time.t_end=0.7", "--set", "output.vtu=false")
    assert longer.returncode == 0, longer.stderr[-2000:]
    r = json.loads((done / "results.json").read_text())
    assert len(r["series"]["t"]) == 35


def test_unwritable_output_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    done = subprocess.run([sys.executable, "-m", "fem_flag.cli", "run", "helix-newtonian", "--out",
                           str(blocker / "out")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "cannot write" in done.stderr


def test_memory_guard_refuses_from_the_command_line_and_force_overrides(tmp_path, monkeypatch, capsys):
    # available memory pretended to be 1 MB: the coarse helix's estimated factor (~130 MB) is
    # refused with one error line after the plan's lines, before meshing (no mesh in the cache);
    # --force runs it anyway (the 1 GB floor under which a shortage only warns is set to 0: the
    # coarse helix is below it)
    import fem_flag.fem.resources as R
    from fem_flag.cli import main

    monkeypatch.setattr(R, "available_memory", lambda: 1 << 20)
    monkeypatch.setattr(R, "SMALL_BYTES", 0)
    monkeypatch.setenv("FEM_FLAG_MESH_DIR", str(tmp_path / "meshes"))
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE.split("[polymer]")[0] + "[output]\npng = false\n")
    assert main(["run", str(scene), "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("fem-flag: error")]
    assert len(errors) == 1 and errors[0] == err[-1], err
    assert "GB" in err[-1] and "--force" in err[-1] and "before meshing" in err[-1], err
    assert all(line.startswith("plan: ") for line in err[:-1]), err
    assert not list((tmp_path / "meshes").glob("*.msh")), "refused after meshing"
    assert main(["run", str(scene), "--out", str(tmp_path / "b"), "--force"]) == 0


OLDROYD = SCENE.split("[polymer]")[0] + """[polymer]
model = "oldroyd-b"
De = 1.0
gamma = 0.05
log_conformation = true
checkpoint_every = 3
[time]
dt = 0.05
t_end = 0.6
[output]
png = false
fields_every = 2
"""


def test_oldroyd_sigkill_then_resume_is_bit_identical(tmp_path):
    # the log form (bit-reproducible): a run killed after its first checkpoints resumes from the
    # command line to the uninterrupted run's observables, series and stress field
    (tmp_path / "scene.toml").write_text(OLDROYD)
    env = dict(os.environ, FEM_FLAG_MESH_DIR=str(tmp_path / "meshes"), PYTHONUNBUFFERED="1")
    ref = tmp_path / "reference"
    done = _run(tmp_path, env, ref)
    assert done.returncode == 0, done.stderr[-2000:]
    out = tmp_path / "killed"
    proc = _start(tmp_path, env, out)
    _wait_for_step(out, proc, 6)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    resumed = _run(tmp_path, env, out, "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    ra, rb = (json.loads((x / "results.json").read_text()) for x in (ref, out))
    assert ra["observables"] == rb["observables"] and ra["series"] == rb["series"]
    va, vb = (meshio.read(x / "fields.vtu") for x in (ref, out))
    assert np.array_equal(va.point_data["tau_p"], vb.point_data["tau_p"])
    _same_frames(ref, out, ("velocity", "pressure", "tau_p", "conformation"))


def test_prepare_output_refuses_resumes_and_overwrites(tmp_path):
    from fem_flag.runner import OutputError, prepare_output

    out = tmp_path / "run"
    prepare_output(out, resume=False, force=False)  # a new directory is created and writable
    (out / "results.json").write_text("{}")
    (out / "checkpoint.h5").write_bytes(b"old")
    with pytest.raises(OutputError, match="--resume continues it, --force overwrites it"):
        prepare_output(out, resume=False, force=False)
    prepare_output(out, resume=True, force=False)  # resuming keeps everything
    assert (out / "checkpoint.h5").exists()
    prepare_output(out, resume=False, force=True)  # overwriting leaves nothing of the earlier run
    assert not (out / "checkpoint.h5").exists() and not (out / "results.json").exists()
    with pytest.raises(OutputError, match="holds no checkpoint"):
        prepare_output(out, resume=True, force=False)
