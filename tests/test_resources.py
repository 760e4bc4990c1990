"""Resource guards: the direct solver's memory check and the mesh cache's integrity checks.

The memory estimate is tested against PARDISO's own report of a factorisation of the helix scene
on a coarse mesh (the smallest of the meshes the fit in :mod:`fem_flag.fem.resources` was made on);
the cache tests corrupt a tiny helix mesh (a flipped byte, a truncation) and build one key from two
processes at once.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import time
from types import SimpleNamespace

import numpy as np
import pytest

import fem_flag
import fem_flag.fem.resources as resources
import fem_flag.fem.solvers as solvers
from fem_flag.cases import case_for
from fem_flag.errors import ResourceError
from fem_flag.fem.solvers import DirectSolver, _Factor, make_solver
from fem_flag.mesh import helix_mesh
from fem_flag.mesh.loaders import load_msh

TINY_HELIX = {"pitch_angle": 0.27, "filament_radius": 0.2, "lateral_size": 4.0, "h_body": 0.12, "h_far": 1.0}
STAT_KEYS = ("cells", "nodes", "body_cells", "min_sicn", "mean_sicn")


@pytest.fixture(scope="module")
def helix_problem(tmp_path_factory):
    """The helix-newtonian operator on its coarsest fit mesh (h_body = 0.1, ~27 k unknowns)."""
    scene = fem_flag.load_scene("helix-newtonian").with_updates(mesh={"h_body": 0.1})
    case = case_for(scene)
    bm = case.build_mesh(scene, cache_dir=tmp_path_factory.mktemp("helix-fit"))
    return case.operator(scene, bm)


# ------------------------------------------------------------------ memory guard


def test_available_memory_positive():
    assert resources.available_memory() > 0


def test_estimate_grows_with_unknowns():
    e = [resources.estimate_factor_memory(n) for n in (1e4, 1e5, 1e6)]
    assert 0 < e[0] < e[1] < e[2]
    assert resources.estimate_factor_memory(0) == 0


def test_guard_refuses_oversized_quickly():
    """An operator of 1e8 unknowns is refused from its size alone, before any work."""
    big = SimpleNamespace(n_unknowns=100_000_000)
    t0 = time.perf_counter()
    with pytest.raises(ResourceError) as err:
        make_solver(big, "direct")
    assert time.perf_counter() - t0 < 1.0
    msg = str(err.value)
    assert "\n" not in msg
    assert "100000000 unknowns" in msg and "GB" in msg and "use --force to try anyway" in msg
    assert f"{err.value.needed / 1e9:.2f} GB" in msg
    assert isinstance(err.value, RuntimeError)
    assert err.value.needed > err.value.available > 0


def test_guard_small_memory_and_force(helix_problem, monkeypatch, caplog):
    """With 1 MB 'available' the fit refuses; force=True factors and solves as without a guard.

    The floor below which a shortage only warns is set to 0 here: this operator's ~160 MB is
    below the 1 GB floor, and the refusal itself is what is tested."""
    monkeypatch.setattr(resources, "available_memory", lambda: 1_000_000)
    monkeypatch.setattr(resources, "SMALL_BYTES", 0)
    with pytest.raises(ResourceError, match=r"estimated [0-9.]+ GB but 0\.00 GB is available"):
        make_solver(helix_problem, "direct")
    with caplog.at_level(logging.WARNING, logger="fem_flag.fem.resources"):
        s = make_solver(helix_problem, "direct", force=True)
    assert "forced" in caplog.text
    rhs = np.random.default_rng(1).standard_normal(helix_problem.n_unknowns)
    plain = _Factor(helix_problem.saddle_matrix(), kind="symmetric")  # phase 12, no guard
    try:
        assert np.array_equal(s.solve(rhs), plain.solve(rhs))  # bit-identical
    finally:
        plain.free()
        s._f.free()


def test_guard_analysis_stage(helix_problem, monkeypatch):
    """When the fit lets a system through, PARDISO's analysis figure can still refuse it."""
    if not solvers.has_pardiso():
        pytest.skip("needs MKL PARDISO")
    monkeypatch.setattr(solvers, "estimate_factor_memory", lambda n: 0)
    monkeypatch.setattr(resources, "available_memory", lambda: 1_000_000)
    monkeypatch.setattr(resources, "SMALL_BYTES", 0)  # ~140 MB is below the floor (see above)
    with pytest.raises(ResourceError, match="PARDISO analysis") as err:
        DirectSolver(helix_problem)
    assert err.value.needed > 50e6  # ~140 MB for this operator


def test_small_estimate_only_warns_when_the_machine_is_short_now(monkeypatch, caplog):
    """A momentary shortage (other jobs) does not refuse a factorisation below the 1 GB floor;
    one just above it is refused, and a huge one is refused whatever the floor."""
    monkeypatch.setattr(resources, "available_memory", lambda: 200_000_000)  # 0.2 GB free now
    with caplog.at_level(logging.WARNING, logger="fem_flag.fem.resources"):
        resources.check_memory(320_000_000, 30_000)  # the coarse helix's ~0.32 GB
    assert "trying anyway" in caplog.text and "0.32 GB" in caplog.text
    with pytest.raises(ResourceError, match="1.10 GB but 0.20 GB"):
        resources.check_memory(resources.SMALL_BYTES + 100_000_000, 150_000)
    monkeypatch.setattr(resources, "available_memory", lambda: 8 * 10**9)
    resources.check_memory(resources.SMALL_BYTES + 100_000_000, 150_000)  # fits: silent


def test_estimate_within_margin_of_measured(helix_problem):
    """The fit's estimate is above MKL's reported peak, by at most its margin (plus the fit's scatter)."""
    if not solvers.has_pardiso():
        pytest.skip("needs MKL PARDISO")
    s = DirectSolver(helix_problem)
    try:
        ip = s._f.iparm
        measured = 1024 * max(int(ip[14]), int(ip[15]) + int(ip[16]))  # KB -> bytes
        est = s.info["memory_estimate"]
        assert est == resources.estimate_factor_memory(helix_problem.n_unknowns)
        # margin 1.25 on a fit with +-1.5 % scatter: 1.25/1.03 <= est/measured <= 1.25*1.03
        assert resources.FIT_MARGIN / 1.03 <= est / measured <= resources.FIT_MARGIN * 1.03, (est, measured)
        assert s.info["memory_analysis"] >= measured
    finally:
        s._f.free()


# ------------------------------------------------------------------ mesh cache integrity


def _stats(bm) -> dict:
    return {k: bm.stats[k] for k in STAT_KEYS}


def _sidecar(bm):
    return bm.path.with_suffix(".json")


def test_sidecar_records_checksum(tmp_path):
    import hashlib

    bm = helix_mesh(**TINY_HELIX, cache_dir=tmp_path)
    meta = json.loads(_sidecar(bm).read_text())
    assert meta["sha256"] == hashlib.sha256(bm.path.read_bytes()).hexdigest()


@pytest.mark.parametrize("damage", ["flip", "truncate", "truncate-old-sidecar", "empty"])
def test_corrupt_cache_rebuilt(damage, tmp_path, caplog):
    clean = helix_mesh(**TINY_HELIX, cache_dir=tmp_path)
    data = bytearray(clean.path.read_bytes())
    if damage == "flip":
        data[len(data) // 2] ^= 0x01
    elif damage == "empty":
        data = bytearray()
    else:
        data = data[: len(data) // 2]
    if damage.endswith("old-sidecar"):  # a sidecar from before the checksum: truncation still caught
        meta = json.loads(_sidecar(clean).read_text())
        del meta["sha256"]
        _sidecar(clean).write_text(json.dumps(meta))
    clean.path.write_bytes(bytes(data))
    with caplog.at_level(logging.WARNING, logger="fem_flag.mesh.cache"):
        again = helix_mesh(**TINY_HELIX, cache_dir=tmp_path)
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and clean.path.name in warnings[0].getMessage()
    assert again.stats["cached"] is False
    assert again.path == clean.path
    assert _stats(again) == _stats(clean)
    third = helix_mesh(**TINY_HELIX, cache_dir=tmp_path)
    assert third.stats["cached"] is True and _stats(third) == _stats(clean)


def test_old_sidecar_without_checksum_accepted(tmp_path, caplog):
    clean = helix_mesh(**TINY_HELIX, cache_dir=tmp_path)
    meta = json.loads(_sidecar(clean).read_text())
    del meta["sha256"]
    _sidecar(clean).write_text(json.dumps(meta))
    with caplog.at_level(logging.WARNING, logger="fem_flag.mesh.cache"):
        again = helix_mesh(**TINY_HELIX, cache_dir=tmp_path)
    assert again.stats["cached"] is True
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


def _build_tiny(cache_dir: str, results) -> None:
    """Build the tiny helix into ``cache_dir`` (a spawned child); put True when this process built it."""
    results.put(not helix_mesh(**TINY_HELIX, cache_dir=cache_dir).stats["cached"])


def test_concurrent_builds_leave_loadable_entry(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    results = ctx.Queue()
    procs = [ctx.Process(target=_build_tiny, args=(str(tmp_path), results)) for _ in range(2)]
    for p in procs:
        p.start()
    built = [results.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(timeout=30)
        assert p.exitcode == 0
    assert sum(built) == 1  # the later builder waited for the first and used its entry
    assert not list(tmp_path.glob(".*"))  # no temporary or lock files left behind
    bm = helix_mesh(**TINY_HELIX, cache_dir=tmp_path)
    assert bm.stats["cached"] is True
    mesh = load_msh(bm.path)
    assert mesh.t.shape[1] == bm.stats["cells"]
