"""Named stops of a run (importable without the numerical stack)."""

from __future__ import annotations

import signal
from pathlib import Path


class RunStopped(RuntimeError):
    """A named stop of a run: the state became invalid (CLI exit status 3) or a signal asked the
    run to stop (:class:`Interrupted`).

    Attributes
    ----------
    step : int
        Index of the step that failed (0-based: the steps before it are good).
    reason : str
        What went wrong, one line.
    checkpoint : Path or None
        The last good checkpoint, when the run wrote one (set by the checkpoint writer).
    details : dict
        More facts for the breakdown report: ``time`` (1/ω) at which the bad state was found,
        ``cause`` (the short reason), ``min_eigenvalue`` of the conformation (Oldroyd-B).
    """

    def __init__(self, step: int, reason: str, checkpoint: Path | None = None, details: dict | None = None):
        self.step = int(step)
        self.reason = str(reason)
        self.checkpoint = checkpoint
        self.details = dict(details or {})
        super().__init__(self.reason)

    def __str__(self) -> str:
        msg = f"stopped at step {self.step}: {self.reason}"
        if self.checkpoint is not None:
            msg += f" (last good checkpoint: {self.checkpoint})"
        return msg


class PolymerBlowUp(RunStopped):
    """The polymer state became invalid (non-finite, a connector beyond the period, a runaway
    observable, lost positive definiteness of the conformation)."""

    def __str__(self) -> str:
        return "polymer blow-up" + super().__str__()[len("stopped"):]


class NonFiniteResult(RunStopped):
    """A solve produced a non-finite observable (a Newtonian scene: step 0)."""


class Interrupted(RunStopped):
    """The run was stopped by a signal (SIGINT, SIGTERM) after a complete step: a final checkpoint
    and the partial results are written and the run can be resumed.  ``signum`` is the signal;
    the CLI exits with 128 + signum (130, 143)."""

    def __init__(self, step: int, signum: int, checkpoint: Path | None = None):
        self.signum = int(signum)
        name = signal.Signals(self.signum).name
        super().__init__(step, f"interrupted by {name}", checkpoint=checkpoint)

    def __str__(self) -> str:
        msg = f"{self.reason} after step {self.step}"
        if self.checkpoint is not None:
            msg += f" (checkpoint: {self.checkpoint})"
        return msg


class ResourceError(RuntimeError):
    """A run would need more of a resource (memory) than the machine has: refused before trying.

    The message is one line with the estimate, what is available and how to override
    (``force=True``, ``--force`` on the command line).

    Attributes
    ----------
    needed : int
        Estimated requirement, bytes.
    available : int
        What is available, bytes.
    """

    def __init__(self, message: str, needed: int = 0, available: int = 0):
        self.needed = int(needed)
        self.available = int(available)
        super().__init__(message)


class MeshError(RuntimeError):
    """The mesh generator could not mesh a valid scene (gmsh's own failure, after its fallback).

    The message is one line; the command line adds the scene's geometry and mesh keys and exits
    with status 2 (change ``mesh.h_body``/``mesh.growth`` or the geometry)."""


class RestartMismatch(ValueError):
    """A checkpoint that cannot continue this run: written on another mesh (a rebuilt mesh need not
    be the same: gmsh's output can differ between builds of one cache key).  The message is one line
    naming both meshes; the command line exits with status 2."""
