"""HDF5 checkpoints of an unsteady run (dumbbells or Oldroyd-B; h5py), written atomically and
checked on reading.

Layout of one file::

    /state/<name>      the model's state: arrays (float64 / int64 / …, stored exactly) and scalars
                       (0-d datasets)
    /series/<name>     the time series recorded so far (1-D float64)
    attrs: format, step, t (1/ω), rng_state (JSON of ``rng.bit_generator.state``, ``null`` for
           a deterministic model; for dumbbells it drives only fresh inflow dumbbells, the step
           noise being a function of (seed, step)), meta (JSON), sha256

Integrity: ``sha256`` is the SHA-256 digest of a canonical byte stream, :func:`_digest`:
the attributes ``format``, ``step``, ``t`` (``repr`` of the float, exact), ``rng_state`` and
``meta`` (their JSON text), then, group by group and name by name in sorted order, each
dataset's path, dtype, shape and raw C-order bytes.  :func:`read_checkpoint` recomputes it from
what it read, so a flipped byte in any dataset or attribute is caught; a truncated or otherwise
unreadable file fails inside HDF5 and is reported the same way, as a one-line
:class:`CheckpointError` naming the file.

The generator state is stored as JSON: PCG64's 128-bit integers survive ``json`` exactly (Python
ints), so ``np.random.Generator(PCG64()); bit_generator.state = json.loads(...)`` continues the
stream bit-identically.  A file is first written to ``<path>.tmp`` in the same directory, flushed
to disk (fsync) and then ``os.replace``d onto ``path`` (atomic on POSIX), and the directory is
synced: a crash or an error while writing leaves the previous checkpoint intact (the partial
temporary file is removed when the error is a Python exception).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["FORMAT", "CheckpointError", "read_checkpoint", "restore_generator", "write_checkpoint"]

#: Layout version: 2 added scalar state entries, ``rng_state = null`` and the sha256 attribute; 3: the
#: dumbbell step noise is the counter-based stream of (seed, dumbbell, step) (the datasets are those of
#: 2, but a format-2 file's ``rng_state`` was the step noise's sequential stream, so continuing it with
#: the counter-based noise would match neither an uninterrupted old run nor a new one: refused).
FORMAT = "fem_flag.coupled/3"

_GROUPS = ("series", "state")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: missing, truncated, corrupt, not HDF5, another format
    or a checksum mismatch.  The message is one line and names the file."""


def _digest(attrs: dict, groups: dict) -> str:
    """SHA-256 (hex) of the attributes and datasets (module doc: the canonical stream).

    Parameters
    ----------
    attrs : dict
        ``format`` (str), ``step`` (int), ``t`` (float), ``rng_state`` and ``meta`` (JSON text).
    groups : dict
        Group name -> {dataset name -> numpy array as stored}.
    """
    h = hashlib.sha256()
    for key in ("format", "step", "t", "rng_state", "meta"):
        value = attrs[key]
        h.update(f"attr {key}={value!r}\n".encode())
    for group in _GROUPS:
        for name in sorted(groups[group]):
            a = np.ascontiguousarray(groups[group][name])
            h.update(f"dataset {group}/{name} {a.dtype.str} {a.shape}\n".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def _fsync_dir(directory: Path) -> None:
    """Make a rename in ``directory`` durable (POSIX; a no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _write_file(tmp: Path, attrs: dict, state: dict, series: dict) -> None:
    """Write the HDF5 file ``tmp`` (not yet in place) with its checksum."""
    import h5py

    stored: dict = {g: {} for g in _GROUPS}
    with h5py.File(tmp, "w") as f:
        for key, value in attrs.items():
            f.attrs[key] = value
        g = f.create_group("state")
        for k, v in state.items():
            if v is not None:
                a = np.asarray(v)
                ds = g.create_dataset(k, data=a)
                stored["state"][k] = np.asarray(a, dtype=ds.dtype)
        s = f.create_group("series")
        for k, v in series.items():
            a = np.asarray(v, dtype=np.float64)
            s.create_dataset(k, data=a)
            stored["series"][k] = a
        f.attrs["sha256"] = _digest(attrs, stored)
        f.flush()
    with open(tmp, "rb") as fh:
        os.fsync(fh.fileno())


def write_checkpoint(path, *, step: int, t: float, state: dict, series: dict, rng_state: dict | None = None,
                     meta: dict | None = None) -> Path:
    """Write a checkpoint atomically (module doc); returns the path.

    Parameters
    ----------
    path : path of the checkpoint (its directory is created).
    step : steps done.
    t : time reached (1/ω).
    state : name -> array or scalar (None entries are skipped).
    series : name -> 1-D sequence of floats.
    rng_state : ``bit_generator.state`` of the run's generator, or None (deterministic model).
    meta : JSON-serialisable facts the continuing run must share (parameters, model name …).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    attrs = {"format": FORMAT, "step": int(step), "t": float(t), "rng_state": json.dumps(rng_state),
             "meta": json.dumps(meta or {})}
    try:
        _write_file(tmp, attrs, state, series)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)
    return path


def _read_file(path: Path) -> dict:
    """The file's contents and its stored checksum, without checking (h5py errors propagate)."""
    import h5py

    with h5py.File(path, "r") as f:
        fmt = f.attrs.get("format")
        if isinstance(fmt, bytes):
            fmt = fmt.decode(errors="replace")
        if fmt != FORMAT:
            raise CheckpointError(f"checkpoint {path} is not a {FORMAT} checkpoint (format={fmt!r})")
        if "sha256" not in f.attrs:
            raise CheckpointError(f"checkpoint {path} has no checksum")
        attrs = {"format": fmt, "step": int(f.attrs["step"]), "t": float(f.attrs["t"]),
                 "rng_state": str(f.attrs["rng_state"]), "meta": str(f.attrs["meta"])}
        groups = {g: {k: f[g][k][()] for k in f[g]} for g in _GROUPS}
        return {"attrs": attrs, "groups": groups, "sha256": str(f.attrs["sha256"])}


def read_checkpoint(path) -> dict:
    """Read and verify a checkpoint.

    Returns
    -------
    dict
        ``step``, ``t`` (1/ω), ``state`` (name -> array, 0-d entries as numpy scalars),
        ``series`` (name -> 1-D array), ``rng_state`` (dict or None), ``meta`` (dict).

    Raises
    ------
    CheckpointError
        Missing, truncated, corrupt or non-HDF5 file, another format, or a checksum mismatch
        (one line, naming the file).
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        raw = _read_file(path)
    except CheckpointError:
        raise
    except Exception as err:  # h5py raises OSError, KeyError, ValueError … for damaged files
        reason = " ".join(str(err).split()) or type(err).__name__
        raise CheckpointError(f"checkpoint {path} is unreadable (truncated, corrupt or not HDF5): "
                              f"{type(err).__name__}: {reason[:200]}") from None
    attrs, groups = raw["attrs"], raw["groups"]
    if _digest(attrs, groups) != raw["sha256"]:
        raise CheckpointError(f"checkpoint {path} is corrupt: its sha256 checksum does not match its contents")
    try:
        rng_state, meta = json.loads(attrs["rng_state"]), json.loads(attrs["meta"])
    except ValueError as err:  # pragma: no cover - the checksum would have caught it
        raise CheckpointError(f"checkpoint {path} is corrupt: {err}") from None
    return {"step": attrs["step"], "t": attrs["t"], "rng_state": rng_state, "meta": meta,
            "state": groups["state"], "series": groups["series"]}


def restore_generator(rng_state: dict) -> np.random.Generator:
    """A numpy Generator continuing exactly from a stored ``bit_generator.state``."""
    bg = getattr(np.random, rng_state["bit_generator"])()
    bg.state = rng_state
    return np.random.Generator(bg)
