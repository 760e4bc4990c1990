"""Statistics of correlated time series: integrated autocorrelation time, the mean with its
standard error, and quasi-steady means over the end of a run.

Used by both unsteady paths (dumbbells and Oldroyd-B); plain numpy, no physics.  An error that
cannot be estimated (fewer than 4 samples, non-finite values) is ``None`` with a ``se_reason``
beside it, so that results files never carry NaN.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["autocorrelation_time", "mean_and_error", "quasi_steady"]


def autocorrelation_time(x, c: float = 5.0) -> float:
    """Integrated autocorrelation time τ_int (in samples) of a series, Sokal's automatic window:
    τ(M) = 1 + 2 Σ_{k=1..M} ρ_k with the smallest M ≥ c τ(M).  τ_int = 1 for uncorrelated data,
    and the variance of the mean of n samples is τ_int var(x)/n."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 4 or not np.all(np.isfinite(x)):
        return float("nan")
    y = x - x.mean()
    v = float(y @ y)
    if v == 0.0:
        return 1.0
    f = np.fft.rfft(y, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n] / v
    tau = 1.0
    for m in range(1, n):
        tau += 2.0 * acf[m]
        if m >= c * tau:
            break
    return float(max(tau, 1.0))


def mean_and_error(x, min_eff: float = 30.0) -> dict:
    """Mean of a correlated series with its standard error from the integrated autocorrelation
    time: se = sqrt(τ_int var(x) / n).  ``n_eff = n/τ_int``; ``reliable`` is False when fewer than
    ``min_eff`` effectively independent samples lie in the series (then the se, and τ_int
    itself, are underestimates: run longer).  The estimate of τ_int is itself low on short series
    (an AR(1) series of 5 τ_int gives n_eff ≈ 16 at the median), hence the margin of 30.

    (Fixed-count batch means — ten batches over the window — are biased low when a batch is
    shorter than the correlation time, which is of order λ_H for the torque: they were used here
    before and underestimated the error several-fold.)"""
    x = np.asarray(x, dtype=float)
    if x.size < 4 or not np.all(np.isfinite(x)):
        # an error that cannot be estimated is None (null in JSON) with the reason beside it
        reason = (f"too few samples in the window ({x.size} < 4)" if x.size < 4
                  else "non-finite values in the window")
        mean = float(x.mean()) if x.size and np.all(np.isfinite(x)) else None
        return {"mean": mean, "se": None, "tau_int": None, "n_eff": 0.0, "reliable": False, "se_reason": reason}
    tau = autocorrelation_time(x)
    se = math.sqrt(tau * float(x.var(ddof=1)) / x.size)
    n_eff = x.size / tau
    return {"mean": float(x.mean()), "se": se, "tau_int": tau, "n_eff": n_eff, "reliable": bool(n_eff >= min_eff)}


def quasi_steady(series: dict, window: float = 0.5) -> dict:
    """Means and standard errors (:func:`mean_and_error`: autocorrelation-time based) over the last
    ``window`` fraction of the series; each entry also carries τ_int (steps), n_eff and
    ``reliable``."""
    t = np.asarray(series["t"])
    n0 = int(math.floor((1.0 - window) * t.size))
    out = {"window": [float(t[n0]), float(t[-1])] if t.size else None,
           "window_fraction": window, "samples": int(t.size - n0), "error_method": "autocorrelation time (Sokal)"}
    for k, v in series.items():
        if k == "t":
            continue
        out[k] = mean_and_error(np.asarray(v)[n0:])
    return out

