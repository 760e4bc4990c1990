"""results.json, VTU fields and provenance.  File I/O lives here, not in the numerical core."""

from __future__ import annotations

import datetime as _dt
import json
import logging
import os
import platform
import subprocess
import tempfile
from importlib import metadata
from pathlib import Path

import numpy as np

logger = logging.getLogger(__name__)

_PACKAGES = ("fem_flag", "numpy", "scipy", "scikit-fem", "gmsh", "meshio", "numba", "pypardiso", "pyamg", "pyvista")


def package_versions() -> dict:
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_revision() -> str | None:
    """Revision of the source tree the package runs from ('+dirty' if modified), or None."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=here, capture_output=True, text=True, timeout=5
        ).stdout.strip()
        return rev + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def provenance(scene) -> dict:
    return {
        "versions": package_versions(),
        "git_revision": git_revision(),
        "scene_hash": scene.hash(),
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")


def write_json(data: dict, path: Path) -> Path:
    """Write JSON atomically (temp file + rename): a crash never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2, default=_default)
        f.write("\n")
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)
    return path


def vertex_fields(result) -> dict:
    """P2 velocity and P1 pressure at the mesh vertices (scikit-fem numbers vertex dofs first)."""
    nv = result.body_mesh.mesh.p.shape[1]
    u, p = result.fields["u"], result.fields["p"]
    out = {"velocity": np.ascontiguousarray(u[:, :nv].T), "pressure": np.asarray(p[:nv])}
    for k in POLYMER_VERTEX_FIELDS:  # dumbbell scenes: time-averaged structure on the vertices
        if k in result.fields:
            out[k] = np.asarray(result.fields[k])
    return out


POLYMER_VERTEX_FIELDS = ("polymer_density", "tau_p", "tau_p_trace", "tau_p_n1")


def write_vtu(result, path: Path) -> Path:
    import meshio

    m = result.body_mesh.mesh
    body = np.zeros(m.t.shape[1], dtype=np.int8)
    body[m.subdomains["body"]] = 1
    cell = "tetra" if m.dim() == 3 else "triangle"
    points = m.p.T if m.dim() == 3 else np.column_stack([m.p.T, np.zeros(m.p.shape[1])])  # VTU points are 3-D
    mesh = meshio.Mesh(points, [(cell, m.t.T)], point_data=vertex_fields(result), cell_data={"body": [body]})
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.write(path)
    return path


def write_outputs(result, out: Path) -> dict:
    """Write results.json, fields.vtu and the cross-section PNG into ``out``.

    results.json is written first so a failing plot loses nothing; a failing
    PNG is logged, not raised.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {"results": write_json(result.to_dict(), out / "results.json")}
    if result.scene.output.vtu:
        files["vtu"] = write_vtu(result, out / "fields.vtu")
    if result.structure is not None:
        files["structure"] = write_structure(result.structure, out / "structure.h5")
    if result.scene.output.png:
        try:
            from ..viz.export import binned_png, cross_section_png, triangle_png

            if result.body_mesh.mesh.dim() == 2:  # the swimming sheet
                g = result.scene.geometry
                window = 3 * (g.amplitude + g.thickness) + 1.0
                files["png"] = triangle_png(result, out / "cross_section.png", window=window)
                if "tau_p_trace" in result.fields:
                    files["png_tau_p_trace"] = triangle_png(result, out / "tau_p_trace.png", scalar="tau_p_trace",
                                                            label="tr(tau_p)/(eta_p omega) at t_end", window=window)
                return files
            files["png"] = cross_section_png(result, out / "cross_section.png")
            if "tau_p_trace" in result.fields:
                continuum = (result.polymer or {}).get("model") == "oldroyd-b"
                files["png_tau_p_trace"] = cross_section_png(
                    result, out / "tau_p_trace.png", scalar="tau_p_trace",
                    label="tr(tau_p)/(eta_p omega) " + ("at t_end (Oldroyd-B)" if continuum
                                                        else "time-averaged, projected on the mesh"))
            if result.structure is not None:
                st = result.structure
                labels = {"trace": "tr(tau_p)", "n1": "tau_tt - tau_rr", "density": "n / n_p"}
                for key, label in labels.items():
                    files[f"png_{key}"] = binned_png(
                        st["edges"], st[key], out / f"structure_{key}.png",
                        title=(f"{result.scene.name}: {label}, mean of {st['snapshots']} snapshots, "
                               f"t = {st['window'][0]:.3g}-{st['window'][1]:.3g} (helical symmetry)"),
                        label=label,
                    )
        except Exception as err:  # a plot must never cost the numbers
            logger.warning("PNG not written: %s", err)
    return files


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
