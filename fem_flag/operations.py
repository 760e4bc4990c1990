"""The one time loop of every unsteady model, and the operations attached to it.

In the manner of HOOMD-blue's writers and updaters: an :class:`Operation` carries a
:class:`Trigger` (which steps it acts on) and is attached to a :class:`March`, the loop that
advances a *stepper* (an object with ``done()``, ``advance() -> (t, observables)``, ``step`` and
``n_steps``; the dumbbell engine and the Oldroyd-B solver each have one in
:mod:`fem_flag.models`).  The loop records every step's observables in ``series`` and then fires
the operations whose trigger is true; on a :class:`~fem_flag.errors.RunStopped` (a blow-up or a signal) it lets every
operation see the failure (a breakdown report, the last checkpoint's name) before re-raising.
Progress bars, checkpoints, structure sampling and breakdown reports are operations; the
numerical core never writes a file or draws anything.
"""

from __future__ import annotations

import logging
import signal
import sys
import threading

from .errors import Interrupted, RunStopped

logger = logging.getLogger(__name__)

__all__ = ["Trigger", "Periodic", "Window", "Operation", "ProgressBar", "SignalStop", "March"]


class Trigger:
    """Which steps an operation acts on: ``trigger(step) -> bool`` (``step`` = steps done)."""

    def __call__(self, step: int) -> bool:  # pragma: no cover - subclasses decide
        raise NotImplementedError


class Periodic(Trigger):
    """Every ``period`` steps (step % period == phase)."""

    def __init__(self, period: int, phase: int = 0):
        if period < 1:
            raise ValueError(f"Periodic: period must be >= 1, got {period}")
        self.period, self.phase = int(period), int(phase)

    def __call__(self, step: int) -> bool:
        return step % self.period == self.phase


class Window(Trigger):
    """Every ``every`` steps after ``start`` (start < step, (step − start) % every == 0)."""

    def __init__(self, start: int, every: int):
        self.start, self.every = int(start), max(1, int(every))

    def __call__(self, step: int) -> bool:
        return step > self.start and (step - self.start) % self.every == 0


class Operation:
    """Something done alongside the time loop; override the hooks you need."""

    trigger: Trigger = Periodic(1)

    def start(self, march: "March") -> None:
        """Before the first step of this march."""

    def act(self, march: "March") -> None:
        """After a step on which ``trigger`` is true."""

    def failed(self, march: "March", error: RunStopped) -> None:
        """The run stopped with ``error`` (a named reason); keep what can be kept."""

    def close(self, march: "March") -> None:
        """After the loop, whether it finished or failed (release resources)."""

    def finish(self, march: "March") -> None:
        """After the loop finished normally."""


class ProgressBar(Operation):
    """A tqdm bar on stderr with rate and ETA, updated every step."""

    def __init__(self, desc: str):
        self.desc = desc
        self.bar = None

    def start(self, march):
        from tqdm import tqdm

        self.bar = tqdm(total=march.stepper.n_steps, initial=march.stepper.step, file=sys.stderr,
                        desc=self.desc, unit="step", mininterval=1.0)

    def act(self, march):
        self.bar.update(1)

    def close(self, march):
        if self.bar is not None:
            self.bar.close()


class SignalStop(Operation):
    """Turn SIGINT and SIGTERM into a clean stop after the current step.

    While the loop runs, the handlers only record the signal; after the step in progress has
    finished (the state is consistent) :class:`~fem_flag.errors.Interrupted` is raised, so the
    other operations' ``failed`` hooks write a final checkpoint and the partial results.  A second
    signal while stopping is ignored.  Outside the main thread nothing is installed.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received: int | None = None
        self._previous: dict = {}

    def _handle(self, signum, frame):
        if self.received is None:
            logger.warning("%s received: stopping after this step", signal.Signals(signum).name)
            self.received = signum

    def start(self, march):
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self._previous[s] = signal.signal(s, self._handle)

    def act(self, march):
        if self.received is not None:
            raise Interrupted(march.stepper.step, self.received)

    def close(self, march):
        for s, h in self._previous.items():
            signal.signal(s, h)
        self._previous.clear()


class March:
    """Advance ``stepper`` until it is done, recording ``series`` and firing ``operations``.

    Parameters
    ----------
    stepper : the model's stepper (module doc).
    series : dict of lists, ``'t'`` and one list per observable; may hold a restarted run's series.
    operations : attached operations, fired in order after every step whose trigger is true.
    context : read-only facts the operations may need (scene, Newtonian reference, dt …).
    """

    def __init__(self, stepper, series: dict | None = None, operations=(), context: dict | None = None):
        self.stepper = stepper
        self.series = series if series is not None else {"t": []}
        self.series.setdefault("t", [])
        self.operations = list(operations)
        self.context = dict(context or {})

    @property
    def step(self) -> int:
        return self.stepper.step

    def run(self) -> dict:
        """Run to the end; return ``series``.  A :class:`RunStopped` is re-raised after every
        operation's ``failed`` hook."""
        ops = self.operations
        for op in ops:
            op.start(self)
        try:
            while not self.stepper.done():
                t, obs = self.stepper.advance()
                self.series["t"].append(t)
                for k, v in obs.items():
                    self.series.setdefault(k, []).append(v)
                for op in ops:
                    if op.trigger(self.stepper.step):
                        op.act(self)
        except RunStopped as err:
            for op in ops:
                op.failed(self, err)
            raise
        finally:
            for op in ops:
                op.close(self)
        for op in ops:
            op.finish(self)
        return self.series
