"""Memory estimates for the direct factorisation, and the memory the machine has free.

Two estimates of the memory a symmetric-indefinite PARDISO factorisation of the
Taylor–Hood saddle system needs:

:func:`estimate_factor_memory`
    A fit to measured factorisations, from the number of unknowns alone: cheap
    enough for a plan printed before meshing (the unknowns come from the mesh
    size) and the first check in :func:`fem_flag.fem.solvers.make_solver`.
:func:`pardiso_analysis_memory`
    PARDISO's own figure after its analysis phase (phase 11, reordering and
    symbolic factorisation): ``max(iparm(15), iparm(16) + iparm(17))`` KB in MKL's
    1-based numbering (peak of the analysis; its permanent memory plus the
    memory of the numerical factorisation).  The direct solver runs the analysis
    separately from the factorisation (phase 11, then 22, instead of 12): the
    same work in the same order, bit-identical factors and solutions (checked),
    so the check costs nothing extra.

Measurements (helix-newtonian scene with ``h_body`` varied, MKL PARDISO
``mtype=-2`` on 2 cores; *MKL peak* is ``max(iparm(15), iparm(16) + iparm(17))``
after the factorisation, *analysis* the same after phase 11 alone, *RSS* the
growth of the process's peak resident set over analysis and factorisation):

======  ========  ==========  ===========  ==========  ========  ========  =====
h_body  unknowns  factor nnz  analysis, s  factor, s   analysis  MKL peak  RSS
                                                       MB        MB        MB
======  ========  ==========  ===========  ==========  ========  ========  =====
0.10    27 379    10.9 M      0.47         0.71        144.8     127.7     103.4
0.07    48 219    25.2 M      0.85         1.63        286.4     269.0     218.7
0.05    90 700    58.6 M      1.71         4.81        608.1     590.0     487.4
0.04    143 547   109.1 M     2.97         10.56       1080.2    1061.2    894.3
======  ========  ==========  ===========  ==========  ========  ========  =====

Fit (least squares in log-log over the four meshes) of the MKL peak:
``bytes ≈ 286 · n^1.274`` with ``n`` the unknowns; scatter ±1.5 % (largest
deviation of a measurement from the fit).  The RSS growth is 81–84 % of the MKL
figure; the analysis figure is 2–13 % above it.  The analysis takes 22–40 % of
analysis plus factorisation (40 % on the smallest mesh, 22 % on the largest).

Margins: :func:`estimate_factor_memory` returns the fit times
:data:`FIT_MARGIN` = 1.25, i.e. 25 % above MKL's own peak and about 50 % above
the measured RSS growth in the measured range.  The margin also covers
extrapolation: at 1.5 M unknowns (ten times the largest mesh) the fit gives
21.1 GB, the nested-dissection law ``n^(4/3)`` fitted to the same points
25.5 GB, the estimate 26.4 GB.  The analysis figure is multiplied by
:data:`ANALYSIS_MARGIN` = 1.1 for what the solver holds besides the factors
(the matrix and its upper triangle, ~0.8 kB per unknown against 7.4 kB per
unknown of factors at 0.14 M unknowns).  Other geometries may fill more than the
helix: the analysis check catches what the fit misses.

Available memory: ``MemAvailable`` of ``/proc/meminfo`` (Linux), else
``os.sysconf`` (free physical pages times the page size).  It is a reading of one
instant: other jobs on a shared machine move it by gigabytes within seconds.  An
estimate at or below :data:`SMALL_BYTES` (1 GB: the default helix's factorisation
is 1.3 GB estimated) is therefore never refused for a momentary shortage, only
warned about; the guard exists to stop runs that cannot fit, not small ones started
while the machine was busy.
"""

from __future__ import annotations

import contextlib
import contextvars
import logging
import os

logger = logging.getLogger(__name__)

#: Fit of MKL PARDISO's peak memory (bytes) for the saddle system: ``FIT_C · n^FIT_A``.
FIT_C = 286.0
#: Exponent of the fit (module doc: the measurements).
FIT_A = 1.274
#: Factor applied to the fit: 25 % above the measured MKL peak (module doc).
FIT_MARGIN = 1.25
#: Factor applied to PARDISO's own analysis figure (the matrix copies the solver holds).
ANALYSIS_MARGIN = 1.1

GB = 1e9
#: Estimates at or below this (bytes) only warn when the available memory is short (module doc).
SMALL_BYTES = 1 * 10**9


def estimate_factor_memory(n_unknowns: int) -> int:
    """Conservative estimate of the memory a direct factorisation needs.

    Parameters
    ----------
    n_unknowns : int
        Unknowns of the saddle system (velocity components plus pressure).

    Returns
    -------
    int
        Bytes: the fit ``FIT_C · n^FIT_A`` times ``FIT_MARGIN`` (module doc).
    """
    n = max(int(n_unknowns), 0)
    return int(FIT_MARGIN * FIT_C * float(n) ** FIT_A)


def pardiso_analysis_memory(iparm) -> int:
    """PARDISO's memory figure after its analysis phase, with :data:`ANALYSIS_MARGIN`.

    Parameters
    ----------
    iparm : sequence of int
        PARDISO's 64-entry ``iparm`` array (0-based, as pypardiso holds it) after
        phase 11.

    Returns
    -------
    int
        Bytes: ``ANALYSIS_MARGIN · 1024 · max(iparm(15), iparm(16) + iparm(17))``
        (MKL's 1-based numbering; the entries are in KB).
    """
    kb = max(int(iparm[14]), int(iparm[15]) + int(iparm[16]))
    return int(ANALYSIS_MARGIN * 1024 * kb)


def available_memory() -> int:
    """Memory available to a new allocation without swapping.

    Returns
    -------
    int
        Bytes: ``MemAvailable`` of ``/proc/meminfo``, else free physical pages times
        the page size (``os.sysconf``), else 0 when neither can be read.
    """
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024  # the file reports kB
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        logger.warning("cannot read the available memory; memory guard disabled")
        return 0


def memory_message(needed: int, available: int, n_unknowns: int, what: str = "direct factorisation") -> str:
    """The one-line refusal: estimate, available memory (GB) and the unknowns.

    Parameters
    ----------
    needed, available : int
        Bytes.
    n_unknowns : int
        Unknowns of the system.
    what : str
        What needs the memory.

    Returns
    -------
    str
    """
    return (
        f"{what} of {n_unknowns} unknowns needs an estimated {needed / GB:.2f} GB "
        f"but {available / GB:.2f} GB is available; use --force to try anyway"
    )


#: Set (``with forced_memory(): ...``) by a caller that was told to try anyway (``--force``): every
#: memory check inside only warns.
_FORCED: contextvars.ContextVar[bool] = contextvars.ContextVar("fem_flag_forced_memory", default=False)


@contextlib.contextmanager
def forced_memory(on: bool = True):
    """Within the block, memory checks warn instead of refusing (when ``on``)."""
    token = _FORCED.set(bool(on) or _FORCED.get())
    try:
        yield
    finally:
        _FORCED.reset(token)


def check_memory(needed: int, n_unknowns: int, force: bool = False, what: str = "direct factorisation") -> None:
    """Refuse (raise) when ``needed`` exceeds the available memory, unless ``force``.

    Parameters
    ----------
    needed : int
        Estimated requirement, bytes.
    n_unknowns : int
        Unknowns of the system (for the message).
    force : bool
        Only log a warning instead of raising.
    what : str
        What needs the memory (for the message).

    Raises
    ------
    fem_flag.errors.ResourceError
        If ``needed`` exceeds :func:`available_memory` and :data:`SMALL_BYTES`, and
        not ``force``.  An unreadable available memory (0) never refuses.
    """
    from fem_flag.errors import ResourceError

    force = force or _FORCED.get()
    available = available_memory()
    if available <= 0 or needed <= available:
        logger.info("%s: estimated %.2f GB of %.2f GB available", what, needed / GB, available / GB)
        return
    if force or needed <= SMALL_BYTES:
        logger.warning("%s of %d unknowns: estimated %.2f GB exceeds the %.2f GB available now; %s",
                       what, n_unknowns, needed / GB, available / GB,
                       "forced" if force else "trying anyway (small; the machine may be busy)")
        return
    raise ResourceError(memory_message(needed, available, n_unknowns, what), needed=needed, available=available)
