"""Dumbbell parameters, state and integrator drivers for homogeneous flows (no mesh, no I/O).

Units: time λ_H = ζ/4H, length sqrt(k_BT/H) (so ⟨Q²⟩_0 = 3 for Hookean), stress n_p k_BT.
Connector SDE (paper Eq. 8 for both beads, subtracted)::

    dQ = [κ·Q − ½ F(Q)] dt + dW,     κ = (∇v)ᵀ, i.e. κ_ij = ∂v_i/∂x_j,

Hookean F = Q; FENE F = Q/(1 − Q²/b). Polymer stress (paper Eq. 11): τ_p/(n_p k_BT) = ⟨Q F⟩ − δ.

Schemes
-------
``'em'``      Euler–Maruyama (Hookean only), weak order 1.
``'exact'``   Hookean, exact in distribution for constant κ: Q ← e^{M dt} Q + L ξ, M = κ − ½δ,
              L Lᵀ = ∫_0^dt e^{Ms} e^{Mᵀs} ds (Van Loan). No time-step bias at all.
``'semi_implicit'``  FENE, Öttinger's predictor–corrector (explicit predictor, trapezoidal corrector
              implicit in the spring force; |Q| < sqrt(b) always). Deterministic part of order 2; for
              additive noise with Gaussian increments it is weak order 2 as well (measured, see
              :func:`fem_flag.polymer.rheology.weak_order_study`).

Random numbers: a single ``numpy.random.Generator`` per run; per step exactly one
``standard_normal((N, 3))`` draw (into a reused buffer) is passed to the kernels, so trajectories are
independent of the numba thread count.

Memory: the state is Q (24 B/dumbbell); the integrator adds the ξ buffer (24 B) and, when requested,
a force buffer (24 B): 72 B per dumbbell in total.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from fem_flag.analytic.rheology import velocity_gradient  # noqa: F401 (part of this module's API)
from fem_flag.kernels import dumbbells as K

__all__ = [
    "DumbbellModel",
    "DumbbellState",
    "HomogeneousIntegrator",
    "velocity_gradient",
    "equilibrium_sample",
    "paper_initial",
    "spring_forces",
    "qf_moments",
    "block_edges",
    "numba_threads",
    "PARALLEL_MIN_DUMBBELLS",
]

PARALLEL_MIN_DUMBBELLS = 100_000
"""Below this ensemble size the drivers run the kernels on one numba thread by default: a parallel
region costs a fork/join per call, and on a shared, oversubscribed machine a descheduled worker stalls
the whole region (measured here: 2 threads 2.5× *slower* than 1 at N = 2·10⁴). Results do not depend
on the thread count either way (element-wise kernels)."""


@contextlib.contextmanager
def numba_threads(threads: int | None, n: int):
    """Temporarily set the numba thread count (None → 1 if n < PARALLEL_MIN_DUMBBELLS else unchanged);
    the previous value is restored on exit."""
    import numba

    old = numba.get_num_threads()
    if threads is None:
        threads = 1 if n < PARALLEL_MIN_DUMBBELLS else old
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(old)


@dataclass(frozen=True)
class DumbbellModel:
    """Spring law. ``model='hookean'`` (b ignored, must be None) or ``'fene'`` with finite b > 0."""

    model: str = "hookean"
    b: float | None = None

    def __post_init__(self):
        if self.model not in ("hookean", "fene"):
            raise ValueError(f"model must be 'hookean' or 'fene', got {self.model!r}")
        if self.model == "fene":
            if self.b is None or not np.isfinite(self.b) or self.b <= 0:
                raise ValueError(f"FENE needs a finite b > 0, got b={self.b!r}")
        elif self.b is not None:
            raise ValueError("Hookean springs take no b (use model='fene' for finite extensibility)")

    @property
    def b_kernel(self) -> float:
        """b as the kernels take it: inf for Hookean."""
        return np.inf if self.model == "hookean" else float(self.b)

    @property
    def q2_eq(self) -> float:
        """Equilibrium ⟨Q²⟩: 3 (Hookean), 3b/(b+5) (FENE)."""
        return 3.0 if self.model == "hookean" else 3.0 * self.b / (self.b + 5.0)

    @property
    def default_scheme(self) -> str:
        return "em" if self.model == "hookean" else "semi_implicit"


@dataclass
class DumbbellState:
    """Connector vectors Q (N, 3) float64 C-contiguous, current time t and step counter."""

    Q: np.ndarray
    t: float = 0.0
    step: int = 0

    def __post_init__(self):
        self.Q = np.ascontiguousarray(self.Q, dtype=np.float64)
        if self.Q.ndim != 2 or self.Q.shape[1] != 3:
            raise ValueError(f"Q must have shape (N, 3), got {self.Q.shape}")

    @property
    def n(self) -> int:
        return self.Q.shape[0]


def _random_directions(n: int, rng: np.random.Generator) -> np.ndarray:
    g = rng.standard_normal((n, 3))
    r = np.sqrt(np.einsum("ij,ij->i", g, g))
    r[r == 0.0] = 1.0
    return g / r[:, None]


def equilibrium_sample(n: int, model: DumbbellModel, rng: np.random.Generator) -> np.ndarray:
    """Exact equilibrium sample.

    Hookean: Q_i ~ N(0, 1) (variance k_BT/H per component, as the paper).
    FENE: ψ_eq ∝ (1 − Q²/b)^{b/2}; with u = Q²/b the radial law is u^{1/2}(1 − u)^{b/2} du, i.e.
    u ~ Beta(3/2, b/2 + 1) exactly, direction uniform (⟨Q²⟩ = 3b/(b+5)).
    """
    if model.model == "hookean":
        return np.ascontiguousarray(rng.standard_normal((n, 3)))
    b = float(model.b)
    u = rng.beta(1.5, 0.5 * b + 1.0, size=n)
    u = np.minimum(u, np.nextafter(1.0, 0.0))
    return np.ascontiguousarray(_random_directions(n, rng) * np.sqrt(b * u)[:, None])


def paper_initial(n: int, model: DumbbellModel, rng: np.random.Generator) -> np.ndarray:
    """The paper's FENE start: |Q| = sqrt(3 k_BT/H) with uniform direction (not an equilibrium state;
    equilibrate for a few λ_H before applying flow). For Hookean: the Gaussian, as the paper."""
    if model.model == "hookean":
        return equilibrium_sample(n, model, rng)
    if model.b <= 3.0:
        raise ValueError("paper start |Q| = sqrt(3) needs b > 3")
    return np.ascontiguousarray(_random_directions(n, rng) * np.sqrt(3.0))


def spring_forces(Q: np.ndarray, model: DumbbellModel, out: np.ndarray | None = None) -> np.ndarray:
    """Per-dumbbell spring force F(Q), (N, 3), in units sqrt(H k_BT). Force on bead 2 is −F, on bead 1 +F
    (Q = r2 − r1)."""
    if out is None:
        out = np.empty_like(Q)
    K.spring_forces(Q, model.b_kernel, out)
    return out


def block_edges(n: int, n_batches: int = 1, block: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """Fixed partition of n dumbbells into n_batches contiguous ensemble batches, each cut into blocks
    of ≤ ``block``. Returns (edges of blocks, index of the first block of each batch, + sentinel)."""
    if not 1 <= n_batches <= n:
        raise ValueError(f"need 1 <= n_batches <= N, got {n_batches} for N={n}")
    batch = np.linspace(0, n, n_batches + 1).round().astype(np.int64)
    edges = [0]
    first = [0]
    for a, c in zip(batch[:-1], batch[1:]):
        nb = max(1, -(-(c - a) // block))
        e = np.linspace(a, c, nb + 1).round().astype(np.int64)[1:]
        edges.extend(e.tolist())
        first.append(len(edges) - 1)
    return np.asarray(edges, dtype=np.int64), np.asarray(first, dtype=np.int64)


def qf_moments(Q: np.ndarray, model: DumbbellModel, edges: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Per-batch sums (n_batches, 9) of Q F moments (columns as ``kernels.dumbbells.N_QF``).
    Deterministic: block sums in numba, then a fixed-order numpy ``add.reduceat``."""
    out = np.empty((edges.shape[0] - 1, K.N_QF))
    K.qf_block_sums(Q, model.b_kernel, edges, out)
    return np.add.reduceat(out, first[:-1], axis=0)


def _hookean_exact_matrices(kappa: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """P = e^{M dt}, L = chol(∫_0^dt e^{Ms}e^{Mᵀs} ds) for M = κ − ½δ (Van Loan 1978)."""
    M = kappa - 0.5 * np.eye(3)
    C = np.zeros((6, 6))
    C[:3, :3] = -M
    C[:3, 3:] = np.eye(3)
    C[3:, 3:] = M.T
    E = scipy.linalg.expm(C * dt)
    P = E[3:, 3:].T
    S = P @ E[:3, 3:]
    S = 0.5 * (S + S.T)
    return np.ascontiguousarray(P), np.ascontiguousarray(np.linalg.cholesky(S))


@dataclass
class HomogeneousIntegrator:
    """Advance a :class:`DumbbellState` in a constant homogeneous gradient κ.

    Order of operations in :meth:`step`: (1) draw ξ ~ N(0, 1)^{N×3} from ``rng`` into the reused buffer;
    (2) one kernel call updating Q in place; (3) t += dt.
    """

    model: DumbbellModel
    kappa: np.ndarray
    dt: float
    rng: np.random.Generator
    scheme: str | None = None
    _xi: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        self.kappa = np.ascontiguousarray(self.kappa, dtype=np.float64)
        if self.kappa.shape != (3, 3):
            raise ValueError("kappa must be 3×3")
        if not (self.dt > 0 and np.isfinite(self.dt)):
            raise ValueError(f"dt must be > 0, got {self.dt}")
        if self.scheme is None:
            self.scheme = self.model.default_scheme
        allowed = {"hookean": ("em", "exact"), "fene": ("semi_implicit",)}[self.model.model]
        if self.scheme not in allowed:
            raise ValueError(f"scheme for {self.model.model} must be one of {allowed}, got {self.scheme!r}")
        if self.scheme == "exact":
            self._P, self._L = _hookean_exact_matrices(self.kappa, self.dt)
        self._sqrt_dt = float(np.sqrt(self.dt))

    def step(self, state: DumbbellState) -> None:
        Q = state.Q
        if self._xi is None or self._xi.shape != Q.shape:
            self._xi = np.empty_like(Q)
        self.rng.standard_normal(out=self._xi)
        if self.scheme == "em":
            K.euler_maruyama_step(Q, self.kappa, self.dt, np.inf, self._xi, self._sqrt_dt)
        elif self.scheme == "exact":
            K.linear_gaussian_step(Q, self._P, self._L, self._xi)
        else:
            K.fene_semi_implicit_step(Q, self.kappa, self.dt, float(self.model.b), self._xi, self._sqrt_dt)
        state.step += 1
        state.t += self.dt

    def run(self, state: DumbbellState, n_steps: int) -> None:
        for _ in range(int(n_steps)):
            self.step(state)
