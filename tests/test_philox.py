"""The counter-based Gaussian generator of the dumbbell step (fem_flag.kernels.philox).

Philox-4x32-10 itself is pinned by the Random123 known-answer vectors; the Gaussian transform and
the counter layout by moments, a Kolmogorov–Smirnov and a chi-square test of a few million draws,
and by the correlations of neighbouring streams (dumbbell i and i + 1, step n and n + 1, the six
components of one dumbbell, two seeds).  Every tolerance is a multiple of the sampling error of the
statistic under the null hypothesis (a correct generator), stated where it is used; the draws are
seeded, so each check is deterministic and fails for a broken generator with overwhelming
probability (a wrong Box–Muller constant or a reused counter moves the statistic by far more).
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
from scipy import stats

from fem_flag.kernels import philox as P

M = 0xFFFFFFFF
#: Random123 kat_vectors for philox4x32_10: (counter, key, output)
KAT = [((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
       ((M, M, M, M), (M, M), (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
       ((0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344), (0xA4093822, 0x299F31D0),
        (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1))]

N = 1_000_000  # dumbbells: 6e6 normals per step
#: 5 standard errors: a correct generator fails one such check with probability 6e-7
Z = 5.0


def _draw(seed: int, step: int, n: int = N, first: int = 0, stream: int = 0) -> np.ndarray:
    out = np.empty((n, 6))
    k0, k1 = P.seed_key(seed)
    P.normals(k0, k1, step, stream, first, out)
    return out


@pytest.mark.parametrize("ctr,key,want", KAT)
def test_philox_known_answers(ctr, key, want):
    u = np.uint64
    got = P.philox4x32(*(u(c) for c in ctr), *(u(k) for k in key))
    assert tuple(int(w) for w in got) == want


def test_moments_of_a_few_million_draws():
    z = _draw(11, 3).ravel()
    n = z.size
    # mean: se 1/sqrt(n); variance: se sqrt(2/n); E z^3 = 0, se sqrt(15/n); E z^4 = 3, se sqrt(96/n)
    assert abs(z.mean()) < Z / np.sqrt(n)
    assert abs(z.var() - 1.0) < Z * np.sqrt(2.0 / n)
    assert abs(np.mean(z**3)) < Z * np.sqrt(15.0 / n)
    assert abs(np.mean(z**4) - 3.0) < Z * np.sqrt(96.0 / n)
    # the 53-bit uniforms keep every draw finite, below sqrt(-2 ln 2^-105) = 12.07 (module doc)
    assert np.all(np.isfinite(z)) and np.abs(z).max() < 12.1


def test_distribution_ks_and_chi_square():
    z = _draw(12, 0, n=500_000).ravel()  # 3e6 draws
    # KS and chi-square p-values are uniform on (0, 1) for a correct generator: p < 1e-6 happens
    # with probability 1e-6 (a deterministic draw, so the check does not flicker)
    assert stats.kstest(z, "norm").pvalue > 1e-6
    edges = stats.norm.ppf(np.linspace(0.0, 1.0, 201))  # 200 equiprobable bins, tails included
    counts = np.histogram(z, bins=edges)[0]
    assert stats.chisquare(counts).pvalue > 1e-6
    # each component separately (six 5e5-draw samples, the same bound)
    for j in range(6):
        col = z.reshape(-1, 6)[:, j]
        assert stats.kstest(col, "norm").pvalue > 1e-6, j


def test_neighbouring_streams_are_uncorrelated():
    a = _draw(13, 7)
    # Pearson r of independent standard normals has se 1/sqrt(n); Z se bounds each of the checks
    lim = Z / np.sqrt(N)
    b = _draw(13, 8)                         # the next step of the same dumbbells
    c = _draw(14, 7)                         # another seed
    d = _draw(13, 7, stream=1)               # another stream of the same counter
    for other in (b, c, d):
        r = np.mean(a * other, axis=0)       # component by component
        assert np.all(np.abs(r) < lim), r
    r = np.mean(a[:-1] * a[1:], axis=0)      # dumbbell i and i + 1, same step
    assert np.all(np.abs(r) < Z / np.sqrt(N - 1)), r
    C = a.T @ a / N                          # the six components of one dumbbell
    off = C[~np.eye(6, dtype=bool)]
    assert np.all(np.abs(off) < lim), off
    # squares too (a dependence that leaves r = 0: the two normals of a polar Box–Muller pair share one radius), se sqrt(2)/sqrt(n)
    sq = (a**2 - 1.0) / np.sqrt(2.0)
    Cs = sq.T @ sq / N
    assert np.all(np.abs(Cs[~np.eye(6, dtype=bool)]) < lim)


def test_a_particle_sees_the_same_numbers_wherever_it_is_drawn():
    # counter-based: rows first..first+m of a big draw equal a draw starting at `first`
    big = _draw(15, 4, n=1001)
    part = _draw(15, 4, n=300, first=500)
    assert np.array_equal(big[500:800], part)


def test_bit_identical_for_any_thread_count():
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 numba threads")
    old = numba.get_num_threads()
    try:
        out = []
        for th in (1, 2):
            numba.set_num_threads(th)
            out.append(_draw(16, 2, n=100_003))
    finally:
        numba.set_num_threads(old)
    assert np.array_equal(out[0], out[1])


def test_the_fused_step_kernels_draw_the_counter_normals():
    # the twins' kernel with Q = 0, no rotation and dτ = 1/4 returns √dτ ξ_Q = ξ_Q/2 exactly: its noise
    # is normals() of the same (seed, dumbbell first + i, step), whichever kernel computes it
    from fem_flag.kernels import coupled as KC

    m, first, step = 1000, 100, 7
    k0, k1 = P.seed_key(5)
    ref = np.empty((m, 6))
    P.normals(k0, k1, step, P.STREAM_STEP, first, ref)
    rc = np.zeros((m, 3))
    rc[:, 1] = 1.0  # azimuth 0, equal to theta_main: no rotation
    rco, Qo = np.empty((m, 3)), np.empty((m, 3))
    KC.twin_advance(rc, np.zeros((m, 3)), np.zeros(m), first, k0, k1, step, 0.25, np.inf, 1, 1.0, rco, Qo)
    assert np.array_equal(Qo, 0.5 * ref[:, :3])
    assert np.allclose(rco - rc, ref[:, 3:], rtol=0, atol=1e-15)  # rc + ξ_c, rounded once
