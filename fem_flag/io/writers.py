"""Operations that write files, attached to the driver's time loop (:mod:`fem_flag.operations`).

- :class:`CheckpointWriter`: the stepper's checkpoint payload to HDF5 every ``every`` steps and at
  the end (atomic: a temporary file renamed into place); on a blow-up it names the last good
  checkpoint in the error.
- :class:`BreakdownWriter`: on a named stop, ``breakdown.json`` with the reason, the failing step
  (1-based), the Newtonian reference and the series up to the last good step, and provenance.
"""

from __future__ import annotations

import logging
from pathlib import Path

from ..operations import Operation, Periodic
from ..provenance import provenance
from .checkpoint import write_checkpoint
from .results import write_json

logger = logging.getLogger(__name__)

__all__ = ["CheckpointWriter", "BreakdownWriter"]


class CheckpointWriter(Operation):
    """Checkpoint every ``every`` steps and at the end (steppers without a payload are skipped).

    ``existing`` is a checkpoint a restarted run continues from: it counts as the last good one
    until this run writes its own.
    """

    def __init__(self, path: Path, every: int | None, existing: Path | None = None):
        self.path = Path(path)
        self.trigger = Periodic(every) if every else _Never()
        self.every = every
        self.last: Path | None = existing
        self.last_step: int | None = None

    def _save(self, march) -> None:
        payload = march.stepper.checkpoint_payload(march.series) if hasattr(march.stepper, "checkpoint_payload") \
            else None
        if payload is None:
            return
        self.last = write_checkpoint(self.path, **payload)
        self.last_step = march.stepper.step

    def act(self, march):
        self._save(march)

    def failed(self, march, error):
        if error.checkpoint is None:
            error.checkpoint = self.last

    def finish(self, march):
        if self.last_step != march.stepper.step:
            self._save(march)


class _Never:
    def __call__(self, step: int) -> bool:
        return False


class BreakdownWriter(Operation):
    """On a named stop, keep what the run computed before it: ``breakdown.json`` (module doc)."""

    trigger = _Never()

    def __init__(self, path: Path):
        self.path = Path(path)

    def failed(self, march, error):
        ctx, d = march.context, error.details
        scene = ctx["scene"]
        data = {"scene": scene.to_dict(), "provenance": provenance(scene), "reason": d.get("cause", error.reason),
                "time": d.get("time"), "min_eigenvalue": d.get("min_eigenvalue"),
                "failed_step": d.get("failed_step", error.step + 1), "newtonian": ctx.get("newtonian", {}),
                "series": march.series}
        try:
            write_json(data, self.path)
        except OSError as err:  # the report must never hide the breakdown itself
            logger.error("breakdown.json not written: %s", err)
