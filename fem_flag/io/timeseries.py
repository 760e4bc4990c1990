"""The fields of an unsteady run as a ParaView time series: ``fields_series.pvd`` + one VTU per frame.

:class:`FieldSeriesWriter` is an operation on a :class:`~fem_flag.operations.Periodic` trigger
(``[output] fields_every`` steps), attached to the time loop by :func:`fem_flag.runner.run`.  On
each of its steps it asks the model's stepper for ``field_frame()`` (plain arrays: the mesh, the
body's cells, the time and the fields in the model's own form, as for ``fields.vtu``), writes
``fields_series/step_<step>.vtu`` (velocity, pressure and the polymer vertex fields of
:func:`fem_flag.io.results.vertex_fields`) and rewrites the collection ``fields_series.pvd``
(the VTU files with their time values), each atomically.  ParaView opens the .pvd and animates
it; ``meshio.read`` reads every VTU; :func:`read_pvd` lists the frames.

Why PVD + VTU rather than one XDMF/HDF5 file: each frame is a complete file the moment it is
written, so a run killed at any point keeps every frame written so far and a readable
collection (an XDMF file is only valid once its writer has closed it).

Resume: a resumed run starts from its checkpoint's step k; the writer then keeps the frames of
steps ≤ k and deletes the later ones (written after that checkpoint by the run that was
killed), and continues: the resumed series equals an uninterrupted run's.  A fresh run (k = 0)
so starts from an empty series.  On a signal the frame of the current step is written if it is
due (the checkpoint writer checkpoints that step).
"""

from __future__ import annotations

import logging
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from ..errors import Interrupted
from ..operations import Operation, Periodic
from .results import vertex_fields, write_vtu

logger = logging.getLogger(__name__)

__all__ = ["FRAMES_DIR", "PVD_NAME", "FieldSeriesWriter", "read_pvd"]

PVD_NAME = "fields_series.pvd"
FRAMES_DIR = "fields_series"
_STEP = re.compile(r"step_(\d+)\.vtu$")


def read_pvd(path: Path) -> list[dict]:
    """The frames of a PVD collection: a list of ``{"t", "step", "file"}`` (``file`` absolute;
    ``step`` parsed from the file name, None if it has none), in time order."""
    path = Path(path)
    root = ET.parse(path).getroot()
    frames = []
    for ds in root.iter("DataSet"):
        f = ds.get("file")
        m = _STEP.search(f)
        frames.append({"t": float(ds.get("timestep")), "step": int(m.group(1)) if m else None,
                       "file": (path.parent / f).resolve()})
    return sorted(frames, key=lambda fr: fr["t"])


def _write_pvd(path: Path, frames: list[dict]) -> Path:
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for fr in frames:
        ET.SubElement(coll, "DataSet", timestep=repr(float(fr["t"])), group="", part="0",
                      file=os.path.relpath(fr["file"], path.parent))
    ET.indent(root)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "wb") as f:
        ET.ElementTree(root).write(f, xml_declaration=True, encoding="utf-8")
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)
    return path


class FieldSeriesWriter(Operation):
    """Write the stepper's fields every ``every`` steps into ``out`` (module doc).

    Parameters
    ----------
    out : the run's output directory (``fields_series.pvd`` and ``fields_series/`` go there).
    every : steps between frames (>= 1).
    """

    def __init__(self, out: Path, every: int):
        self.out = Path(out)
        self.pvd = self.out / PVD_NAME
        self.dir = self.out / FRAMES_DIR
        self.trigger = Periodic(every)
        self.frames: list[dict] = []
        self.active = True

    def start(self, march):
        if not hasattr(march.stepper, "field_frame"):
            logger.warning("output.fields_every: this model's stepper provides no fields; no time series written")
            self.active = False
            return
        k = march.stepper.step
        old = read_pvd(self.pvd) if self.pvd.exists() else []
        self.frames = [fr for fr in old if fr["step"] is not None and fr["step"] <= k and fr["file"].exists()]
        keep = {fr["file"].name for fr in self.frames}
        if self.dir.exists():
            for f in self.dir.glob("step_*.vtu"):
                if f.name not in keep:
                    f.unlink()
        if old and len(self.frames) < len(old):
            logger.info("fields series: %d frames after step %d removed (the run continues from there)",
                        len(old) - len(self.frames), k)
        self.dir.mkdir(parents=True, exist_ok=True)
        _write_pvd(self.pvd, self.frames)

    def _write(self, march) -> None:
        step = march.stepper.step
        if not self.active or (self.frames and self.frames[-1]["step"] == step):
            return
        fr = march.stepper.field_frame()
        points = fr["points"]
        data = vertex_fields(points.shape[0], fr["fields"])
        path = write_vtu(points, fr["cells"], data, self.dir / f"step_{step:07d}.vtu", body_cells=fr.get("body_cells"))
        self.frames.append({"t": float(fr["t"]), "step": step, "file": path.resolve()})
        _write_pvd(self.pvd, self.frames)

    def act(self, march):
        self._write(march)

    def failed(self, march, error):
        if isinstance(error, Interrupted) and self.trigger(march.stepper.step):  # a complete step
            self._write(march)
