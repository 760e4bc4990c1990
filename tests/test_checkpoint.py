"""Checkpoint/restart of the Oldroyd-B model and the integrity of the checkpoint file.

1. Resumed = uninterrupted: a run of N steps writes the stepper's payload through
   :func:`~fem_flag.io.checkpoint.write_checkpoint` at step k (or a run crashes after its
   :class:`~fem_flag.io.writers.CheckpointWriter` wrote step k); the checkpoint is read back and a
   new solver, built from the same scene, continues to N.  Series, fields and solver counters must
   be bit-identical, for the log form (coarse helix), the 3-D stress form (coarse helix: BDF2
   history and GMRES preconditioned by a lagged LU that the restore re-factors) and the swimming
   sheet (2-D stress form, force-free).  Measured spread of uninterrupted runs, the reason for the
   zero tolerance: the log form and the sheet were bit-identical in and across processes; the
   3-D stress form's torque varied by up to 1.1e-13 relative (in one process and between fresh
   ones) while the lagged LU's back-solve ran on several MKL threads, and is bit-identical (two runs
   in one process, two fresh processes, resumed vs uninterrupted) since it runs on one.
2. Damaged checkpoints (truncated, a flipped byte in a dataset, an edited attribute, not HDF5,
   missing) are refused with a one-line :class:`~fem_flag.io.checkpoint.CheckpointError` naming
   the file.
3. A write that fails part-way leaves the previous checkpoint valid and no temporary file behind.
"""

from __future__ import annotations

import json
import tomllib
from importlib import resources
from pathlib import Path

import h5py
import numpy as np
import pytest
from regression.cases import CASES, unpack_meshes

from fem_flag.driver import Driver
from fem_flag.io.checkpoint import CheckpointError, read_checkpoint, restore_generator, write_checkpoint
from fem_flag.io.writers import CheckpointWriter
from fem_flag.operations import Operation
from fem_flag.scene import scene_from_dict


@pytest.fixture(scope="module")
def meshes(tmp_path_factory):
    """The stored regression meshes (a fresh gmsh build of the 3-D helix is not reproducible)."""
    return unpack_meshes(tmp_path_factory.mktemp("checkpoint-meshes"))


def _scene(name: str, **sections):
    """The scene of regression case ``name`` with more section overrides."""
    src, over, _ = CASES[name]
    if isinstance(src, str):
        base = tomllib.loads((resources.files("fem_flag") / "scenes" / f"{src}.toml").read_text())
    else:
        base = json.loads(json.dumps(src))
    for section, values in [*over.items(), *sections.items()]:
        base.setdefault(section, {}).update(values)
    return scene_from_dict(base)


class SaveAt(Operation):
    """Write the stepper's checkpoint payload to ``path`` after step ``k`` only."""

    def __init__(self, path: Path, k: int):
        self.path, self.k = path, k
        self.trigger = lambda step: step == k

    def act(self, march):
        write_checkpoint(self.path, **march.stepper.checkpoint_payload(march.series))


class Crash(Exception):
    """Stands for the end of a process."""


class CrashAfter(Operation):
    def __init__(self, k: int):
        self.trigger = lambda step: step == k

    def act(self, march):
        raise Crash


def _assert_identical(full, rest):
    assert set(full.series) == set(rest.series)
    for k, v in full.series.items():
        assert np.array_equal(v, rest.series[k]), (k, np.max(np.abs(np.asarray(v) - rest.series[k])))
    for k, v in full.fields.items():
        assert np.array_equal(v, rest.fields[k]), k
    for k in ("steps", "stress_factorizations", "gmres_iterations"):
        assert full.polymer["solver"][k] == rest.polymer["solver"][k], k


def _read(path: Path, step: int) -> dict:
    ck = read_checkpoint(path)
    ck["path"] = path
    assert ck["step"] == step and ck["rng_state"] is None and ck["meta"]["model"] == "oldroyd-b"
    assert len(ck["series"]["t"]) == step
    return ck


# ------------------------------------------------------------------------------ resume = uninterrupted
@pytest.mark.parametrize("name, time, k", [
    pytest.param("helix-oldroyd-log", {}, 2, marks=pytest.mark.slow),  # 5 Lie steps, resumed after 2
    ("helix-oldroyd-strang", {}, 2),                 # the same with the Strang step's history (u, G, dt)
    ("helix-oldroyd-stress", {"t_end": 0.15}, 2),    # 3 steps: BDF1, BDF2 (new LU), BDF2 by GMRES
])
def test_helix_resumes_bit_identically(meshes, tmp_path, name, time, k):
    scene = _scene(name, time=time)
    ck = tmp_path / "ck.h5"
    full = Driver(scene, cache_dir=meshes).run(operations=[SaveAt(ck, k)])
    c = _read(ck, k)
    assert ("psi_r" in c["state"]) == scene.polymer.log_conformation
    assert isinstance(c["state"]["time"], np.floating) and c["state"]["time"] == full.series["t"][k - 1]
    rest = Driver(scene, cache_dir=meshes).run(restart=c)
    _assert_identical(full, rest)


def test_sheet_resumes_bit_identically_after_a_crash(meshes, tmp_path):
    scene = _scene("sheet-oldroyd")  # 5 steps, stress form, force-free sheet
    full = Driver(scene, cache_dir=meshes).run()
    ck = tmp_path / "checkpoint.h5"
    with pytest.raises(Crash):
        Driver(scene, cache_dir=meshes).run(operations=[CheckpointWriter(ck, 3), CrashAfter(3)])
    c = _read(ck, 3)
    assert {"tau_prev", "u_prev", "G_prev", "free_velocity", "linear_A_data"} <= set(c["state"])
    rest = Driver(scene, cache_dir=meshes).run(restart=c)
    _assert_identical(full, rest)
    # a checkpoint of other parameters is refused before any step
    with pytest.raises(ValueError, match="different parameters"):
        Driver(_scene("sheet-oldroyd", polymer={"De": 0.5}), cache_dir=meshes).run(restart=c)


# ------------------------------------------------------------------------------ file integrity
def _payload(step: int = 4) -> dict:
    rng = np.random.Generator(np.random.PCG64(5))
    rng.random(3)
    return dict(step=step, t=step * 0.05,
                state={"tau_r": np.arange(12.0).reshape(3, 4) / 7, "cells": np.arange(5, dtype=np.int64),
                       "time": step * 0.05, "steps": step, "skip": None},
                series={"t": [0.05 * i for i in range(1, step + 1)], "U": [1.0 / i for i in range(1, step + 1)]},
                rng_state=rng.bit_generator.state, meta={"model": "test", "params": {"De": 1.0}})


def test_round_trip_keeps_arrays_scalars_and_generator(tmp_path):
    p = _payload()
    ck = read_checkpoint(write_checkpoint(tmp_path / "ck.h5", **p))
    assert ck["step"] == 4 and ck["t"] == p["t"] and ck["meta"] == p["meta"]
    assert np.array_equal(ck["state"]["tau_r"], p["state"]["tau_r"]) and ck["state"]["cells"].dtype == np.int64
    assert ck["state"]["time"] == p["t"] and ck["state"]["steps"] == 4 and "skip" not in ck["state"]
    assert np.array_equal(ck["series"]["U"], p["series"]["U"])
    rng = np.random.Generator(np.random.PCG64(5))
    rng.random(3)
    assert np.array_equal(restore_generator(ck["rng_state"]).random(4), rng.random(4))
    p.update(rng_state=None)
    assert read_checkpoint(write_checkpoint(tmp_path / "ck.h5", **p))["rng_state"] is None


def _refused(path: Path) -> str:
    with pytest.raises(CheckpointError) as e:
        read_checkpoint(path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg, msg
    assert e.value.__cause__ is None and (e.value.__suppress_context__ or e.value.__context__ is None)
    return msg


def _flip(path: Path, offset: int) -> None:
    with open(path, "r+b") as f:
        f.seek(offset)
        b = f.read(1)
        f.seek(offset)
        f.write(bytes([b[0] ^ 0x40]))


def test_damaged_checkpoints_are_refused_in_one_line(tmp_path):
    good = write_checkpoint(tmp_path / "good.h5", **_payload())
    data = good.read_bytes()
    # truncated
    trunc = tmp_path / "truncated.h5"
    trunc.write_bytes(data[: len(data) // 2])
    assert "unreadable" in _refused(trunc)
    # one flipped byte in a dataset (raw data: HDF5 itself does not notice)
    flipped = tmp_path / "flipped.h5"
    flipped.write_bytes(data)
    with h5py.File(flipped, "r") as f:
        offset = f["state/tau_r"].id.get_offset() + 13
    _flip(flipped, offset)
    assert "checksum" in _refused(flipped)
    # an attribute edited after writing
    edited = tmp_path / "edited.h5"
    edited.write_bytes(data)
    with h5py.File(edited, "r+") as f:
        f.attrs["step"] = 5
    assert "checksum" in _refused(edited)
    # a checkpoint of the previous layout (format 2: the dumbbell step noise was a sequential numpy
    # stream, continued from rng_state; format 3 derives it from (seed, step)) is refused by name
    older = tmp_path / "format2.h5"
    older.write_bytes(data)
    with h5py.File(older, "r+") as f:
        f.attrs["format"] = "fem_flag.coupled/2"
    assert "format='fem_flag.coupled/2'" in _refused(older)
    # not HDF5, missing
    text = tmp_path / "text.h5"
    text.write_text("step = 4\n")
    assert "unreadable" in _refused(text)
    assert "does not exist" in _refused(tmp_path / "missing.h5")
    assert isinstance(CheckpointError("x"), ValueError)


def test_interrupted_write_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "checkpoint.h5"
    write_checkpoint(path, **_payload(step=4))
    calls = []
    original = h5py.Group.create_dataset

    def failing(self, *args, **kwargs):
        calls.append(args[0])
        if len(calls) == 3:
            raise OSError("disk full")
        return original(self, *args, **kwargs)

    monkeypatch.setattr(h5py.Group, "create_dataset", failing)
    with pytest.raises(OSError, match="disk full"):
        write_checkpoint(path, **_payload(step=6))
    monkeypatch.undo()
    assert len(calls) == 3  # two datasets of the new checkpoint were written before the failure
    ck = read_checkpoint(path)
    assert ck["step"] == 4 and len(ck["series"]["t"]) == 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.h5"]
