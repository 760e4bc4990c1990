"""Operations that write files, attached to the driver's time loop (:mod:`fem_flag.operations`).

- :class:`CheckpointWriter`: the stepper's checkpoint payload to HDF5 every ``every`` steps, at
  the end and on an interruption (atomic: a temporary file renamed into place), with
  ``results.partial.json`` beside it; on a blow-up it names the last good checkpoint in the error.
- :class:`BreakdownWriter`: on a named stop, ``breakdown.json`` with the reason, the failing step
  (1-based), the Newtonian reference and the series up to the last good step, and provenance.
"""

from __future__ import annotations

import logging
from pathlib import Path

from ..errors import Interrupted
from ..operations import Operation, Periodic
from ..provenance import provenance
from .checkpoint import write_checkpoint
from .results import write_json

logger = logging.getLogger(__name__)

__all__ = ["CheckpointWriter", "BreakdownWriter"]


class CheckpointWriter(Operation):
    """Checkpoint every ``every`` steps and at the end, and on an interruption (a signal) after
    the step in progress; steppers without a payload are skipped.

    ``existing`` is a checkpoint a restarted run continues from: it counts as the last good one
    until this run writes its own.  ``scene`` (a dict) is stored in the checkpoint's meta, so a
    resume can refuse a different scene.  ``partial``: a path for ``results.partial.json`` (the
    series so far, with the scene and provenance), rewritten with every checkpoint.  ``at_end``:
    also checkpoint when the run finishes (a finished run can then be continued to a later t_end).
    """

    def __init__(self, path: Path, every: int | None, existing: Path | None = None, scene=None,
                 partial: Path | None = None, at_end: bool = True):
        self.path = Path(path)
        self.trigger = Periodic(every) if every else _Never()
        self.every = every
        self.last: Path | None = existing
        self.last_step: int | None = None
        self.scene, self.partial, self.at_end = scene, partial, at_end

    def _save(self, march) -> None:
        payload = march.stepper.checkpoint_payload(march.series) if hasattr(march.stepper, "checkpoint_payload") \
            else None
        if payload is None:
            return
        if self.scene is not None:
            payload["meta"] = {**payload.get("meta", {}), "scene": self.scene.to_dict()}
        for op in march.operations:  # operations that accumulate (structure maps) keep their sums too
            if hasattr(op, "checkpoint_state"):
                payload["state"] = {**payload["state"],
                                    **{f"{op.state_name}.{k}": v for k, v in op.checkpoint_state().items()}}
        self.last = write_checkpoint(self.path, **payload)
        self.last_step = march.stepper.step
        if self.partial is not None and self.scene is not None:
            write_json({"scene": self.scene.to_dict(), "provenance": provenance(self.scene), "partial": True,
                        "step": payload["step"], "t": payload["t"], "checkpoint": self.path.name,
                        "newtonian": march.context.get("newtonian", {}), "series": march.series}, self.partial)

    def act(self, march):
        self._save(march)

    def failed(self, march, error):
        if isinstance(error, Interrupted):  # a complete step: the state is good
            self._save(march)
        if error.checkpoint is None:
            error.checkpoint = self.last

    def finish(self, march):
        if self.at_end and self.last_step != march.stepper.step:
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
        if isinstance(error, Interrupted):  # not a breakdown: the checkpoint writer keeps the state
            return
        ctx, d = march.context, error.details
        scene = ctx.get("scene")  # a prepared set-up run from Python (simulate_coupled) has none
        data = {"scene": scene.to_dict() if scene is not None else None,
                "provenance": provenance(scene) if scene is not None else None,
                "reason": d.get("cause", error.reason),
                "time": d.get("time"), "min_eigenvalue": d.get("min_eigenvalue"),
                "failed_step": d.get("failed_step", error.step + 1), "newtonian": ctx.get("newtonian", {}),
                "series": march.series}
        try:
            write_json(data, self.path)
        except OSError as err:  # the report must never hide the breakdown itself
            logger.error("breakdown.json not written: %s", err)
