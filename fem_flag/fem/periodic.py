"""Periodic degree-of-freedom merging for x-periodic boxes.

scikit-fem has no periodic tetrahedral mesh class.  A mesh whose two x faces
carry matching nodes is made periodic by merging each degree of freedom on the
``x = x_min + period`` face into its partner on the ``x = x_min`` face.  The
merge is a sparse 0/1 matrix ``P`` (full -> reduced), so a periodic operator is
``P.T @ A @ P`` and a periodic field expands as ``P @ u_reduced``.

The pairing of the two faces' points, :func:`match_x_faces`, is also what
:func:`fem_flag.mesh.periodic_node_pairs` uses to check a mesh's periodicity.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

logger = logging.getLogger(__name__)


def match_x_faces(
    points: np.ndarray, period: float, tol: float, match_tol: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Pair the points of the face ``x = min(x)`` with their translates on ``x = min(x) + period``.

    Parameters
    ----------
    points : (dim, n) array
        Point coordinates (length units 1/k), ``dim >= 2``; row 0 is x.
    period : float
        Period along x (1/k).
    tol : float
        A point is on a face when its x is within ``tol`` (1/k) of the face.
    match_tol : float, optional
        Largest distance (1/k) in the remaining coordinates (y, z) between
        twins; default ``tol``.

    Returns
    -------
    (i_low, i_high) : tuple of ndarray of int
        Indices of the points on ``x = min(x)``, increasing, and of their
        twins on ``x = min(x) + period``.

    Raises
    ------
    ValueError
        When the two faces do not hold the same number of points, hold none,
        or some point has no twin (or two points share one).  The message
        says which, without a prefix: callers put their own in front.
    """
    match_tol = tol if match_tol is None else match_tol
    x = points[0]
    x0 = x.min()
    x1 = x0 + period
    i_low = np.flatnonzero(np.abs(x - x0) <= tol)
    i_high = np.flatnonzero(np.abs(x - x1) <= tol)
    if i_low.size != i_high.size:
        raise ValueError(f"{i_low.size} points on x={x0:.6g}, {i_high.size} on x={x1:.6g}")
    if i_low.size == 0:
        raise ValueError("no points on the x faces")
    tree = cKDTree(points[1:, i_high].T)
    dist, j = tree.query(points[1:, i_low].T)
    if dist.max() > match_tol or np.unique(j).size != j.size:
        n_bad = int((dist > match_tol).sum())
        raise ValueError(
            f"{n_bad} of {i_low.size} points have no twin "
            f"(max (y,z) mismatch {dist.max():.3g} > tol {match_tol:.3g})"
        )
    return i_low, i_high[j]


def periodic_projection(
    doflocs: np.ndarray, period: float | None, tol: float | None = None
) -> sp.csr_matrix:
    """Return the merge matrix ``P`` of shape (n_full, n_reduced).

    Parameters
    ----------
    doflocs : (dim, n_full) array
        Locations of the scalar degrees of freedom (length units 1/k).
    period : float or None
        Period along x (1/k).  ``None`` gives the identity.
    tol : float, optional
        Tolerance (1/k) on x for a degree of freedom to lie on an x face;
        default ``1e-6 * period``.  Twins may differ by up to ``1e3 * tol``
        in (y, z).

    Raises
    ------
    ValueError
        When the two x faces do not carry matching degrees of freedom.
    """
    n = doflocs.shape[1]
    if period is None:
        return sp.identity(n, format="csr")
    tol = 1e-6 * period if tol is None else tol
    try:
        low, high = match_x_faces(doflocs, period, tol, match_tol=1e3 * tol)
    except ValueError as exc:
        raise ValueError(f"mesh is not periodic in x: {exc}") from None
    target = np.arange(n)
    target[high] = low
    keep = np.setdiff1d(np.arange(n), high)
    new_index = np.full(n, -1)
    new_index[keep] = np.arange(keep.size)
    cols = new_index[target]
    logger.debug("periodic merge: %d of %d dofs merged", high.size, n)
    return sp.csr_matrix((np.ones(n), (np.arange(n), cols)), shape=(n, keep.size))
