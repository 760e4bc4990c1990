"""Counter-based Gaussian random numbers for numba kernels (Philox-4x32-10 + polar Box–Muller).

Why counter-based: the coupled dumbbell step needs six standard normals per dumbbell and step.
Drawing them from one sequential generator (numpy) is single-threaded and ties the numbers to
the order of the draw.  A counter-based generator is a keyed bijection of a counter: the numbers
of dumbbell ``i`` at step ``n`` are a pure function of ``(seed, i, n, component)``, so any kernel,
on any number of threads and in any order, can compute them where it needs them, and a run
resumed at step ``n`` needs no generator state beyond ``(seed, n)``.

Generator: Philox-4x32-10 (Salmon, Moraes, Dror & Shaw, "Parallel random numbers: as easy as
1, 2, 3", SC'11), the bijection of a 128-bit counter ``(c0, c1, c2, c3)`` under a 64-bit key
``(k0, k1)`` by ten rounds of two 32 × 32 → 64-bit multiplications; it passes TestU01's BigCrush
for any counter/key pattern (loc. cit.).  Checked against the Random123 known-answer vectors
(tests/test_philox.py).  32-bit words are held in uint64 so that the products are exact.

Counter layout (:func:`gauss_pair`): ``c0`` = the low 32 bits of the particle index, ``c1`` = its
next 16 bits and, above them, the attempt number of the rejection below; ``c2, c3`` = low and high
32 bits of ``step · 16 + 4 · stream + pair``; key = the low and high 32 bits of the seed.  ``pair``
0..3 selects two normals (components 2·pair and 2·pair + 1); ``stream`` 0..3 separates independent
uses of the same (particle, step).  Gaussian transform: Marsaglia's polar form of Box–Muller (no
trigonometric functions; measured 1.6× faster than the sin/cos form here).  One Philox call gives
four 32-bit words, i.e. two 53-bit uniforms u, v = (k + 1/2) 2⁻⁵² − 1 in (−1, 1); the point is
accepted if 0 < s = u² + v² < 1 (probability π/4, else the next attempt's counter is used) and
gives the independent normals u·f, v·f with f = sqrt(−2 ln s / s).  Their magnitude is below
sqrt(−2 ln s_min) ≈ 12.1 (s ≥ 2⁻¹⁰⁵ at 53 bits), and the pair is exactly Gaussian up to that
53-bit quantisation.

Every kernel here writes each output row from its own counter only, so results are bit-identical
for any numba thread count.

Caching caveat: numba's on-disk cache (``cache=True``) of a kernel in another module that inlines
:func:`gauss_pair` (``fem_flag.kernels.coupled``) is keyed by that module's source only; after an
edit of this module, delete that module's ``__pycache__/*.nbi|nbc`` files (else the old transform
is still used there; ``tests/test_philox.py`` checks that the fused kernels draw these normals).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["STREAM_STEP", "gauss_pair", "normals", "philox4x32", "seed_key"]

_M0 = np.uint64(0xD2511F53)
_M1 = np.uint64(0xCD9E8D57)
_W0 = np.uint64(0x9E3779B9)
_W1 = np.uint64(0xBB67AE85)
_MASK = np.uint64(0xFFFFFFFF)
_S11 = np.uint64(11)
_S21 = np.uint64(21)
_S32 = np.uint64(32)
_S16 = np.uint64(16)
_M53 = np.uint64(0x1FFFFFFFFFFFFF)
_TWO_M52 = 2.0**-52

#: Streams of :func:`gauss_pair` (the ``stream`` argument); one per independent use per step.
STREAM_STEP = 0


def seed_key(seed: int) -> tuple[int, int]:
    """The Philox key (k0, k1) of a non-negative integer seed (its low 64 bits, as two words)."""
    s = int(seed) & 0xFFFF_FFFF_FFFF_FFFF
    return s & 0xFFFFFFFF, s >> 32


@numba.njit(cache=True, inline="always")
def philox4x32(c0, c1, c2, c3, k0, k1):
    """Philox-4x32-10 of the counter (c0..c3) under the key (k0, k1); all uint64 holding 32-bit
    words.  Returns the four 32-bit output words (uint64)."""
    for _ in range(10):
        p0 = _M0 * c0
        p1 = _M1 * c2
        n0 = ((p1 >> _S32) ^ c1 ^ k0) & _MASK
        n2 = ((p0 >> _S32) ^ c3 ^ k1) & _MASK
        c1 = p1 & _MASK
        c3 = p0 & _MASK
        c0 = n0
        c2 = n2
        k0 = (k0 + _W0) & _MASK
        k1 = (k1 + _W1) & _MASK
    return c0, c1, c2, c3


@numba.njit(cache=True, inline="always")
def gauss_pair(k0, k1, index, step, stream, pair):
    """Two independent standard normals of (key, particle ``index``, ``step``, ``stream``, ``pair``)
    (module doc: counter layout; Marsaglia's polar form of Box–Muller).  ``index`` in [0, 2⁴⁸),
    ``step`` non-negative int64; returns two float64."""
    i = np.uint64(index)
    c = np.uint64(step) * np.uint64(16) + np.uint64(4 * stream + pair)
    hi = i >> _S32
    att = np.uint64(0)
    while True:
        w0, w1, w2, w3 = philox4x32(i & _MASK, hi | (att << _S16), c & _MASK, c >> _S32, k0, k1)
        a = np.int64(((w0 << _S21) | (w1 >> _S11)) & _M53)
        b = np.int64(((w2 << _S21) | (w3 >> _S11)) & _M53)
        u = (float(a) + 0.5) * _TWO_M52 - 1.0
        v = (float(b) + 0.5) * _TWO_M52 - 1.0
        s = u * u + v * v
        if s < 1.0 and s > 0.0:
            f = math.sqrt(-2.0 * math.log(s) / s)
            return u * f, v * f
        att += np.uint64(1)


@numba.njit(cache=True, parallel=True)
def normals(k0, k1, step, stream, first, out):
    """out[i, :] ← the standard normals of particle ``first + i`` at ``step`` (``out`` (m, ncol),
    ncol ≤ 8 even): components 2p, 2p + 1 from pair p of :func:`gauss_pair`."""
    m, ncol = out.shape
    ka = np.uint64(k0)
    kb = np.uint64(k1)
    for i in numba.prange(m):
        for p in range(ncol // 2):
            z0, z1 = gauss_pair(ka, kb, first + i, step, stream, p)
            out[i, 2 * p] = z0
            out[i, 2 * p + 1] = z1
