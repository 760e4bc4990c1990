"""The on-disk mesh cache: one ``<builder>-<key>.msh`` file per parameter set.

A built mesh is stored as ``<builder>-<key>.msh`` (gmsh MSH 4.1, binary) with a
``<builder>-<key>.json`` sidecar holding the builder, its version, the key, the
parameters (rounded to 12 significant digits) and the build statistics.  The
key (:func:`cache_key`) is the first 16 hex characters of a sha256 over the
builder name and version, the rounded parameters and the gmsh version, so a
changed parameter or a gmsh upgrade gives a new file.  Both files are written
to temporary names and renamed into place (the sidecar last), so an interrupted
build leaves no usable entry behind.  Where the cache lives: :func:`default_cache_dir`.

Integrity: a new sidecar records ``sha256``, the hash of the ``.msh`` bytes.  On
lookup a mismatch, an unreadable file or a ``.msh`` that does not start with
``$MeshFormat`` and end with a ``$End…`` line (a truncated write) is logged as one
warning naming the file and the entry is rebuilt.  Sidecars written before the
checksum existed are accepted after the structural check alone.

Concurrency: builds of one key are serialised by an advisory ``flock`` on a
hidden ``.<builder>-<key>.lock`` file, held from the re-check of the entry to the
sidecar's rename and removed afterwards.  gmsh's parallel meshing is not
reproducible run to run, so without it two builders could leave one's ``.msh``
next to the other's sidecar; with it the second builder finds the first's entry
and uses it.  Lookups of a good entry take no lock.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)

#: Environment variable overriding the default mesh cache directory.
CACHE_ENV = "FEM_FLAG_MESH_DIR"


def default_cache_dir() -> Path:
    """The default mesh cache directory.

    Order: ``$FEM_FLAG_MESH_DIR`` if set; ``./meshes`` when the working
    directory is the repository root (it holds ``meshes/README.md``); the
    ``meshes/`` folder next to the package (editable install);
    ``~/.cache/fem_flag`` otherwise.

    Returns
    -------
    pathlib.Path
    """
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    here = Path.cwd() / "meshes"
    if (here / "README.md").is_file():  # running from the repository root
        return here
    # this file is <repository>/fem_flag/mesh/cache.py; found from here rather than by
    # importing the package root, which imports this package (through the scenes)
    repo = Path(__file__).resolve().parents[2] / "meshes"
    if repo.is_dir():  # an editable install
        return repo
    return Path("~/.cache/fem_flag").expanduser()


def _round_sig(value: Any, digits: int = 12) -> Any:
    """Round floats (recursively in lists/tuples/dicts) to ``digits`` significant digits."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(f"{float(value):.{digits}g}")
    if isinstance(value, Mapping):
        return {str(k): _round_sig(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_round_sig(v, digits) for v in value]
    raise TypeError(f"cannot hash parameter of type {type(value).__name__}")


def cache_key(builder: str, version: int, params: Mapping[str, Any]) -> str:
    """Cache key of a mesh: first 16 hex chars of a sha256.

    The hashed JSON contains the builder name and version, all parameters
    (floats rounded to 12 significant digits) and the gmsh version.

    Parameters
    ----------
    builder : str
        Builder name (e.g. ``'helix'``); also the file-name prefix.
    version : int
        Builder version; bump it whenever the generated mesh changes.
    params : mapping
        All parameters that influence the mesh.

    Returns
    -------
    str
    """
    import gmsh

    payload = {
        "builder": builder,
        "version": int(version),
        "params": _round_sig(dict(params)),
        "gmsh": gmsh.__version__,
    }
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename.

    Readers see either the old file or the complete new one, never a partial write.
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _sha256(path: Path) -> str:
    """Hex sha256 of a file's bytes, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _msh_problem(path: Path) -> str | None:
    """Why a ``.msh`` file cannot be a complete gmsh file, or None when it may be.

    Checks that it starts with ``$MeshFormat`` and that its last line starts with
    ``$End`` (every gmsh section closes with one, ASCII and binary alike), which a
    truncated write almost never satisfies.
    """
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(16)
            fh.seek(max(0, size - 64))
            tail = fh.read()
    except OSError as exc:
        return f"unreadable ({exc.strerror or exc})"
    if not head.startswith(b"$MeshFormat"):
        return "no $MeshFormat header"
    last = tail.rstrip().rsplit(b"\n", 1)[-1]
    if not last.startswith(b"$End"):
        return f"truncated ({size} bytes, no closing $End line)"
    return None


def _lookup(msh: Path, side: Path, key: str, warn: bool) -> dict | None:
    """The stats of a good cache entry, or None (with one warning when ``warn``)."""
    if not (msh.is_file() and side.is_file()):
        return None
    try:
        meta = json.loads(side.read_text())
        stats = dict(meta["stats"])
    except (ValueError, KeyError, TypeError, OSError) as exc:
        problem = f"unreadable sidecar {side.name} ({exc})"
    else:
        problem = _msh_problem(msh)
        if problem is None and meta.get("sha256") is not None:
            try:
                if _sha256(msh) != meta["sha256"]:
                    problem = "sha256 does not match its sidecar"
            except OSError as exc:
                problem = f"unreadable ({exc.strerror or exc})"
        if problem is None:
            stats.update(cached=True, key=key)
            logger.info("mesh cache hit %s", msh)
            return stats
    if warn:
        logger.warning("mesh cache entry %s is corrupt: %s; rebuilding", msh.name, problem)
    return None


@contextlib.contextmanager
def _entry_lock(lock: Path):
    """Hold an exclusive advisory lock on ``lock`` (created, then removed on release).

    After ``flock`` returns, the path must still name the locked file: a holder
    removes it on release, and a waiter that locked the removed file retries on the
    new one.  Where ``fcntl`` is missing (Windows) builds are not serialised.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on POSIX
        yield
        return
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(lock))
            except FileNotFoundError:
                same = False
        except BaseException:
            os.close(fd)
            raise
        if same:
            break
        os.close(fd)
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lock)
        os.close(fd)


def _build_entry(builder: str, version: int, params: Mapping[str, Any], key: str,
                 build: Callable[[Path], dict], msh: Path, side: Path) -> dict:
    """Build into a temporary file, then rename the ``.msh`` and its sidecar into place."""
    fd, tmp_name = tempfile.mkstemp(dir=msh.parent, prefix=f".{builder}-{key}.", suffix=".msh")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        logger.info("building %s mesh %s", builder, key)
        stats = dict(build(tmp))
        digest = _sha256(tmp)
        os.replace(tmp, msh)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    meta = {
        "builder": builder,
        "version": version,
        "key": key,
        "params": _round_sig(dict(params)),
        "sha256": digest,
        "stats": stats,
    }
    _atomic_write_text(side, json.dumps(meta, indent=2, sort_keys=True) + "\n")
    stats.update(cached=False, key=key)
    return stats


def cached_build(
    builder: str,
    version: int,
    params: Mapping[str, Any],
    build: Callable[[Path], dict],
    cache_dir: Path | str | None = None,
    refresh: bool = False,
) -> tuple[Path, dict]:
    """Return the cached mesh file for ``params``, building it if needed.

    Parameters
    ----------
    builder, version, params
        See :func:`cache_key`.
    build : callable
        ``build(tmp_msh_path) -> stats``: writes the ``.msh`` file to the
        given temporary path and returns a JSON-serialisable stats dict.
    cache_dir : path, optional
        Cache directory (default :func:`default_cache_dir`); created if
        missing.
    refresh : bool
        Rebuild even if a cached file exists.

    Returns
    -------
    (path, stats)
        ``stats`` gets ``'cached'`` (bool) and ``'key'`` entries.

    Notes
    -----
    The mesh is written to a temporary file in the cache directory and
    renamed into place, then the ``.json`` sidecar (with the mesh's sha256)
    likewise; a cache entry counts only if both exist and agree, so an
    interrupted build leaves nothing usable behind.  A corrupt entry (module
    doc) is logged and rebuilt.  Concurrent builds of the same key are
    serialised by a per-key lock; the later one uses the earlier one's entry.
    """
    cache_dir = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    cache_dir.mkdir(parents=True, exist_ok=True)
    key = cache_key(builder, version, params)
    msh = cache_dir / f"{builder}-{key}.msh"
    side = msh.with_suffix(".json")
    if not refresh:
        # no lock: a half-replaced entry fails the checks quietly and is re-read under the lock
        stats = _lookup(msh, side, key, warn=False)
        if stats is not None:
            return msh, stats
    with _entry_lock(cache_dir / f".{builder}-{key}.lock"):
        if not refresh:
            stats = _lookup(msh, side, key, warn=True)
            if stats is not None:
                return msh, stats
        stats = _build_entry(builder, version, params, key, build, msh, side)
    return msh, stats
