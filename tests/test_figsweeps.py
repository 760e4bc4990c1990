"""The helpers of the figure scripts' sweeps (fem_flag.studies.figsweeps)."""

import numpy as np
import pytest

from fem_flag.studies.figsweeps import extrapolate_in_inverse_n


def test_inverse_n_extrapolation_recovers_the_limit_and_its_error():
    rng = np.random.default_rng(1)
    sizes = [10_000, 40_000, 160_000]
    se = np.array([4e-4, 2e-4, 1e-4])
    limits, z = [], []
    for _ in range(400):  # noisy runs of v(N) = 1.04 − 100/N
        v = 1.04 - 100 / np.array(sizes) + rng.normal(0, se)
        e = extrapolate_in_inverse_n(list(zip(sizes, v, se)))
        limits.append(e["value"])
        z.append((e["value"] - 1.04) / e["se"])
    assert e["dof"] == 1 and e["N"] == sizes
    # unbiased, and its standard error is the scatter's: 400 samples, so the mean of z within 4/sqrt(400)
    # and the spread within 10 % (the sampling error of a standard deviation from 400 is 3.5 %)
    assert abs(np.mean(z)) < 4 / 20 and abs(np.std(z) - 1) < 0.1


def test_inverse_n_extrapolation_is_exact_on_two_noise_free_sizes():
    e = extrapolate_in_inverse_n([(10_000, 1.03, 1e-3), (40_000, 1.0375, 1e-3)])
    assert e["value"] == pytest.approx(1.04, abs=1e-12) and e["slope"] == pytest.approx(-100, rel=1e-9)
    assert e["dof"] == 0 and e["chi2"] == pytest.approx(0, abs=1e-12)


def test_inverse_n_extrapolation_needs_two_sizes():
    assert extrapolate_in_inverse_n([(10_000, 1.03, 1e-3)]) is None
    assert extrapolate_in_inverse_n([(10_000, 1.03, 1e-3), (10_000, 1.031, 1e-3)]) is None
    assert extrapolate_in_inverse_n([(10_000, 1.03, 1e-3), (40_000, 1.04, float("nan"))]) is None
