"""results.json, VTU fields and binned structure: plain arrays in, files out (written atomically).

File I/O lives here, not in the numerical core; nothing here knows the physics.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from pathlib import Path

import numpy as np

from ..numbers import finite

logger = logging.getLogger(__name__)


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")


def write_json(data: dict, path: Path) -> Path:
    """Write strict JSON atomically (temp file, fsync, rename): a crash never leaves half a file,
    and no NaN or Infinity is ever written — a non-finite number becomes ``null`` (logged; the
    producers put the reason beside the quantities they cannot estimate)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    replaced: list = []
    data = finite(data, "", replaced)
    if replaced:
        logger.warning("%s: non-finite values written as null: %s", path.name, ", ".join(replaced[:10])
                       + (f" (+{len(replaced) - 10} more)" if len(replaced) > 10 else ""))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2, default=_default, allow_nan=False)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)
    return path


#: Polymer fields the models put at the mesh vertices (written to fields.vtu as they are).
POLYMER_VERTEX_FIELDS = ("polymer_density", "tau_p", "tau_p_trace", "tau_p_n1", "conformation")


def vertex_fields(n_vertices: int, fields: dict) -> dict:
    """P2 velocity and P1 pressure at the mesh vertices (scikit-fem numbers vertex dofs first),
    plus the polymer vertex fields present in ``fields``."""
    u, p = fields["u"], fields["p"]
    out = {"velocity": np.ascontiguousarray(u[:, :n_vertices].T), "pressure": np.asarray(p[:n_vertices])}
    for k in POLYMER_VERTEX_FIELDS:
        if k in fields:
            out[k] = np.asarray(fields[k])
    return out


def write_vtu(points: np.ndarray, cells: np.ndarray, point_data: dict, path: Path,
              body_cells: np.ndarray | None = None) -> Path:
    """A triangle (2-D points) or tetrahedron mesh with vertex fields and a ``body`` cell flag."""
    import meshio

    points, cells = np.asarray(points), np.asarray(cells)
    body = np.zeros(cells.shape[0], dtype=np.int8)
    if body_cells is not None:
        body[np.asarray(body_cells)] = 1
    cell = "tetra" if cells.shape[1] == 4 else "triangle"
    if points.shape[1] == 2:  # VTU points are 3-D
        points = np.column_stack([points, np.zeros(points.shape[0])])
    mesh = meshio.Mesh(points, [(cell, cells)], point_data=point_data, cell_data={"body": [body]})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".vtu")
    os.close(fd)
    mesh.write(tmp)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)
    return path


def write_structure(structure: dict, path: Path) -> Path:
    """Binned dumbbell structure (edges, count, density, trace, n1, tau) to HDF5, atomically."""
    import h5py

    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    os.close(fd)
    with h5py.File(tmp, "w") as f:
        for k, v in structure.items():
            f.create_dataset(k, data=np.asarray(v))
        f.attrs["units"] = "length 1/k; stress / (eta_p omega); density / n_p"
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)
    return path
