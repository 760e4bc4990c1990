"""Read a run's output directory back for a notebook: :func:`read_results`.

Everything comes from the files :func:`fem_flag.runner.run` wrote (no rerun): ``results.json``
(or ``results.partial.json`` of an interrupted run), ``fields.vtu``, ``structure.h5`` and the
time series ``fields_series.pvd``.  Arrays are numpy; the mesh is a pyvista ``UnstructuredGrid``
(read on first use), so ``r.mesh.plot(scalars="tau_p_trace")`` works in a notebook.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..driver import summary
from .timeseries import PVD_NAME, read_pvd

logger = logging.getLogger(__name__)

__all__ = ["RunFiles", "read_results"]


@dataclass
class RunFiles:
    """What a run directory holds (module doc).

    Attributes
    ----------
    path : the directory.
    scene, observables, polymer, mesh_info, timings, provenance : tables of results.json.
    series : name -> numpy array per step (``t`` in 1/ω), empty for a Newtonian run.
    fields : name -> numpy array of the vertex fields of fields.vtu (``velocity`` (n, 3) …).
    points, cells : the vertex coordinates (n, 3) (1/k) and cells of fields.vtu.
    structure : the binned maps of structure.h5 (dumbbell helix runs), or None.
    frames : the time series' frames, each ``{"t", "step", "file"}`` (:func:`read_frame` reads one).
    partial : True when only results.partial.json exists (an interrupted run).
    """

    path: Path
    scene: dict
    observables: dict
    series: dict
    polymer: dict | None = None
    mesh_info: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    fields: dict = field(default_factory=dict, repr=False)
    points: np.ndarray | None = field(default=None, repr=False)
    cells: np.ndarray | None = field(default=None, repr=False)
    structure: dict | None = field(default=None, repr=False)
    frames: list = field(default_factory=list, repr=False)
    partial: bool = False
    _mesh: object = field(default=None, repr=False)

    @property
    def mesh(self):
        """fields.vtu as a pyvista UnstructuredGrid with its point data (None without fields.vtu)."""
        if self._mesh is None and (self.path / "fields.vtu").exists():
            import pyvista as pv

            self._mesh = pv.read(self.path / "fields.vtu")
        return self._mesh

    def read_frame(self, i: int) -> dict:
        """Frame ``i`` of the time series: ``{"t", "step", "fields"}`` (vertex arrays by name)."""
        import meshio

        fr = self.frames[i]
        m = meshio.read(fr["file"])
        return {"t": fr["t"], "step": fr["step"], "fields": {k: np.asarray(v) for k, v in m.point_data.items()}}

    def __str__(self) -> str:
        files = sorted(p.name for p in self.path.iterdir() if p.is_file())
        kind = "RunFiles (interrupted: results.partial.json)" if self.partial else "RunFiles"
        text = summary(kind, self.scene, self.observables, self.mesh_info, self.series, self.timings, files)
        if self.frames:
            text += f"\n  time series: {len(self.frames)} frames, t = {self.frames[0]['t']:.4g} .. {self.frames[-1]['t']:.4g}"
        return text

    def __repr__(self) -> str:
        return self.__str__()


def read_results(path: str | Path) -> RunFiles:
    """Read the output directory ``path`` of :func:`fem_flag.run` / ``fem-flag run --out``.

    Raises
    ------
    FileNotFoundError
        ``path`` holds neither results.json nor results.partial.json.
    """
    path = Path(path)
    done, partial = path / "results.json", path / "results.partial.json"
    if not done.exists() and not partial.exists():
        raise FileNotFoundError(f"{path} holds no results.json (nor results.partial.json): not a run directory")
    data = json.loads((done if done.exists() else partial).read_text())
    series = {k: np.asarray(v, dtype=float) for k, v in (data.get("series") or {}).items()}
    out = RunFiles(path=path, scene=data.get("scene", {}), observables=data.get("observables", {}), series=series,
                   polymer=data.get("polymer"), mesh_info=data.get("mesh", {}), timings=data.get("timings", {}),
                   provenance=data.get("provenance", {}), partial=not done.exists())
    if (path / "fields.vtu").exists():
        import meshio

        m = meshio.read(path / "fields.vtu")
        out.points, out.cells = m.points, m.cells[0].data
        out.fields = {k: np.asarray(v) for k, v in m.point_data.items()}
    if (path / "structure.h5").exists():
        import h5py

        with h5py.File(path / "structure.h5", "r") as f:
            out.structure = {k: np.asarray(f[k]) for k in f}
    if (path / PVD_NAME).exists():
        out.frames = read_pvd(path / PVD_NAME)
    return out
