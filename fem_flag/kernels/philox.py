"""Counter-based Gaussian random numbers for numba kernels (Philox-4x32-10 + Box–Muller).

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

Counter layout (:func:`gauss_pair`): ``c0, c1`` = low and high 32 bits of the particle index,
``c2, c3`` = low and high 32 bits of ``step · 16 + 4 · stream + pair``; key = the low and high 32
bits of the seed.  ``pair`` 0..3 selects two normals (components 2·pair and 2·pair + 1);
``stream`` 0..3 separates independent uses of the same (particle, step).  One Philox call gives
four 32-bit words: the radius uniform of Box–Muller takes 53 bits of words 0–1, the angle uniform
53 bits of words 2–3, both as ``(k + 1/2) 2⁻⁵³`` in (0, 1), so the radius is finite (at most
sqrt(2 ln 2⁵⁴) ≈ 8.7) and the pair is exactly Gaussian up to that 53-bit quantisation.

Every kernel here writes each output row from its own counter only, so results are bit-identical
for any numba thread count.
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
_TWO_M53 = 2.0**-53
_TWO_PI = 2.0 * math.pi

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
    (module doc: counter layout).  ``index``, ``step`` non-negative int64; returns two float64."""
    i = np.uint64(index)
    c = np.uint64(step) * np.uint64(16) + np.uint64(4 * stream + pair)
    w0, w1, w2, w3 = philox4x32(i & _MASK, i >> _S32, c & _MASK, c >> _S32, k0, k1)
    a = ((w0 << _S21) | (w1 >> _S11)) & np.uint64(0x1FFFFFFFFFFFFF)
    b = ((w2 << _S21) | (w3 >> _S11)) & np.uint64(0x1FFFFFFFFFFFFF)
    u1 = (float(np.int64(a)) + 0.5) * _TWO_M53
    u2 = (float(np.int64(b)) + 0.5) * _TWO_M53
    r = math.sqrt(-2.0 * math.log(u1))
    t = _TWO_PI * u2
    return r * math.cos(t), r * math.sin(t)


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
