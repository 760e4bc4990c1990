"""Observed order and Richardson extrapolation of a sequence of results."""

from __future__ import annotations

import math

import numpy as np


def observed_order(values: np.ndarray, ratio: float) -> np.ndarray:
    """Observed order p_i from three consecutive values (refinement ratio ``ratio``).

    p_i = log(|v_{i-1} − v_{i-2}| / |v_i − v_{i-1}|) / log(ratio); NaN for the first two
    entries and where the differences vanish or change sign (non-monotone).
    """
    v = np.asarray(values, float)
    p = np.full(v.size, np.nan)
    for i in range(2, v.size):
        d1, d2 = v[i - 1] - v[i - 2], v[i] - v[i - 1]
        if d1 != 0 and d2 != 0 and np.sign(d1) == np.sign(d2):
            p[i] = math.log(abs(d1) / abs(d2)) / math.log(ratio)
    return p


def order_note(values: np.ndarray) -> str | None:
    """Why the observed order (and so the Richardson estimate) of the last level is undefined,
    or None when it is defined: the reason written beside a ``null`` in a results file."""
    v = np.asarray(values, float)
    if v.size < 3:
        return f"needs three levels, have {v.size}"
    d1, d2 = v[-2] - v[-3], v[-1] - v[-2]
    if d1 == 0 or d2 == 0:
        return "two successive levels are equal: no observed order"
    if np.sign(d1) != np.sign(d2):
        return (f"changes alternate in sign ({d1:+.3g}, {d2:+.3g}): not in the asymptotic range, "
                "no observed order or Richardson estimate")
    if abs(d2) >= abs(d1):
        return (f"changes do not shrink (|{d1:.3g}| then |{d2:.3g}|): observed order <= 0, "
                "no Richardson estimate")
    return None


def richardson(values: np.ndarray, ratio: float, order: float | None = None) -> np.ndarray:
    """Richardson estimate v_i + (v_i − v_{i-1}) / (ratio^p − 1) at each level.

    ``order`` fixes p; otherwise the observed order of the last three levels is
    used (NaN before three levels or where it is undefined).
    """
    v = np.asarray(values, float)
    p_obs = observed_order(v, ratio)
    est = np.full(v.size, np.nan)
    for i in range(1, v.size):
        p = order if order is not None else p_obs[i]
        if p is not None and np.isfinite(p) and p > 0:
            est[i] = v[i] + (v[i] - v[i - 1]) / (ratio**p - 1)
    return est


def richardson_graded(hs: list[float], vals: list[float]) -> dict | None:
    """Extrapolate the three finest levels of a ladder with any ratios h1 > h2 > h3 (unlike
    :func:`richardson`'s one ratio) with the observed order.

    Solves (v1 − v2)/(v2 − v3) = (h1^p − h2^p)/(h2^p − h3^p) for p by bisection on (0.1, 12);
    None when the differences change sign (no asymptotic range) or no p fits.

    Returns
    -------
    dict with ``value`` (v3 − (v2 − v3)/((h2/h3)^p − 1)), ``order`` p and the ``h`` used.
    """
    if len(vals) < 3:
        return None
    (h1, h2, h3), (v1, v2, v3) = hs[-3:], vals[-3:]
    d1, d2 = v1 - v2, v2 - v3
    if d1 == 0 or d2 == 0 or (d1 > 0) != (d2 > 0):
        return None
    f = lambda p: (h1**p - h2**p) / (h2**p - h3**p) - d1 / d2  # noqa: E731 (increasing in p)
    lo, hi = 0.1, 12.0
    if f(lo) > 0 or f(hi) < 0:
        return None
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    p = 0.5 * (lo + hi)
    return {"value": v3 - d2 / ((h2 / h3) ** p - 1), "order": p, "h": [h1, h2, h3]}


def flatten_observables(obs: dict, prefix: str = "") -> dict:
    """Scalar observables only, nested dicts flattened as ``a.b``."""
    out = {}
    for k, v in obs.items():
        if isinstance(v, dict):
            out.update(flatten_observables(v, prefix + k + "."))
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[prefix + k] = float(v)
    return out
