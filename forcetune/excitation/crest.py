"""Crest-factor minimisation of multisine phases.

The crest factor of a periodic signal is its peak divided by its RMS.  For a multisine
``x(t) = sum_k A_k cos(2 pi k t / T + phi_k)`` the RMS is fixed by the amplitudes, so
only the phases ``phi_k`` change the peak.  :func:`minimise_crest_factor` searches them
in three steps:

1. **Lp-norm continuation** (Guillaume et al., 1991): minimise ``log ||x||_p`` for a
   slowly increasing ``p`` (4 ... 1024 in steps of sqrt(2)) with L-BFGS; the gradient
   with respect to all phases costs two FFTs.  ``||x||_p`` tends to the peak as ``p``
   grows, while small ``p`` gives a smooth landscape.
2. **Successive halving** over random starts: many random phase vectors enter the
   low-``p`` stages, and after each block of ``p`` values only the better half (by crest
   factor) continues.  The Lp landscape has many local minima; this spends the effort on
   the promising basins.
3. **Minimax polish**: a sequential linear program on the phases (trust region) that
   lowers the largest peaks directly, which the Lp norm with finite ``p`` cannot quite do.

Candidates are ranked on a grid of 256 points per cycle of the highest line, so the
result holds for the continuous (inter-sample) signal, which is what a
servo-valve's analogue input sees.  Baselines for comparison: :func:`schroeder_phases`,
:func:`random_phases` and :func:`clipping_phases` (Van der Ouderaa et al., 1988).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft
from scipy.optimize import linprog, minimize

#: Lp-norm exponents of the continuation, in blocks; successive halving acts between blocks.
P_BLOCKS = (
    tuple(2 ** (i / 2) for i in range(4, 8)),
    tuple(2 ** (i / 2) for i in range(8, 12)),
    tuple(2 ** (i / 2) for i in range(12, 16)),
    tuple(2 ** (i / 2) for i in range(16, 21)),
)


def crest_factor(x: np.ndarray) -> float:
    """Peak over RMS of a signal (dimensionless)."""
    x = np.asarray(x, dtype=float)
    return float(np.max(np.abs(x)) / np.sqrt(np.mean(x**2)))


def periodic_signal(
    lines: np.ndarray, amplitudes: np.ndarray, phases: np.ndarray, n: int
) -> np.ndarray:
    """One period of ``sum_k A_k cos(2 pi k m / n + phi_k)``, ``m = 0 ... n-1``.

    Parameters
    ----------
    lines : ndarray of int, shape (K,)
        Line indices (cycles per period), all below ``n / 2``.
    amplitudes, phases : ndarray, shape (K,)
        Cosine amplitudes (signal unit) and phases (rad).
    n : int
        Number of samples in the period.

    Returns
    -------
    ndarray, shape (n,)
    """
    spec = np.zeros(n // 2 + 1, dtype=complex)
    spec[np.asarray(lines)] = np.asarray(amplitudes) * np.exp(1j * np.asarray(phases)) * (n / 2)
    return irfft(spec, n)


class _Grid:
    """Evaluation grid of ``m`` points per period with the Lp objective and its gradient."""

    def __init__(self, lines: np.ndarray, amplitudes: np.ndarray, m: int):
        self.lines = lines
        self.amplitudes = amplitudes
        self.m = m
        self._spec = np.zeros(m // 2 + 1, dtype=complex)
        self._scale = amplitudes * (m / 2)

    def signal(self, phases: np.ndarray) -> np.ndarray:
        self._spec[self.lines] = self._scale * np.exp(1j * phases)
        return irfft(self._spec, self.m)

    def crest(self, phases: np.ndarray) -> float:
        return crest_factor(self.signal(phases))

    def log_lp(self, phases: np.ndarray, p: float) -> tuple[float, np.ndarray]:
        """``log ||x||_p`` (up to a constant) and its gradient with respect to the phases."""
        e = np.exp(1j * phases)
        self._spec[self.lines] = self._scale * e
        x = irfft(self._spec, self.m)
        a = np.abs(x)
        peak = a.max()
        # Samples below peak * 1e-14**(1/p) contribute nothing at double precision.
        idx = np.flatnonzero(a > peak * 10.0 ** (-14.0 / p))
        y = a[idx] / peak
        yp = y ** (p - 1)
        s = float((yp * y).sum())
        g = np.zeros(self.m)
        g[idx] = yp * np.sign(x[idx]) / (s * peak)
        spec_g = rfft(g)
        grad = -self.amplitudes * np.imag(e * np.conj(spec_g[self.lines]))
        return np.log(s) / p + np.log(peak), grad


@dataclass(frozen=True)
class CrestResult:
    """Outcome of a crest-factor minimisation.

    Attributes
    ----------
    phases : ndarray, shape (K,)
        Optimised phases, rad, in [0, 2 pi).
    crest_factor : float
        Crest factor of the continuous signal (evaluated at 256 points per cycle of the
        highest line).
    starts : int
        Random starts that entered the search.
    evaluations : int
        Objective evaluations spent.
    """

    phases: np.ndarray
    crest_factor: float
    starts: int
    evaluations: int


def _grid_size(lines: np.ndarray, points_per_cycle: int) -> int:
    return next_fast_len(max(points_per_cycle * int(lines.max()), 64), real=True)


def minimise_crest_factor(
    lines: np.ndarray,
    amplitudes: np.ndarray,
    *,
    seed: int = 0,
    starts: int = 40,
    keep: float = 0.5,
    maxiter: int | tuple[int, ...] = (15, 30, 40, 40),
    polish_iterations: int = 4,
) -> CrestResult:
    """Find phases that minimise the crest factor of a multisine.

    Parameters
    ----------
    lines : ndarray of int, shape (K,)
        Excited line indices (cycles per period).
    amplitudes : ndarray, shape (K,)
        Line amplitudes (any unit; only their ratios matter).
    seed : int
        Seed of the random starting phases: the same seed gives the same phases.
    starts : int
        Random starts entering the first block of the Lp continuation.
    keep : float
        Fraction of candidates kept after each block (successive halving).
    maxiter : int or tuple of int
        L-BFGS iterations per value of ``p``, for all blocks or one value per block of
        :data:`P_BLOCKS`.
    polish_iterations : int
        Sequential-LP steps of the final minimax polish (0 to skip).

    Returns
    -------
    CrestResult
    """
    lines = np.asarray(lines, dtype=int)
    amplitudes = np.asarray(amplitudes, dtype=float)
    rng = np.random.default_rng(seed)
    k_count = lines.size
    candidates = [rng.uniform(0, 2 * np.pi, k_count) for _ in range(max(1, starts))]
    exact = _Grid(lines, amplitudes, _grid_size(lines, 256))
    if k_count == 1:
        return CrestResult(np.zeros(1), exact.crest(np.zeros(1)), 1, 0)
    grids = {n: _Grid(lines, amplitudes, _grid_size(lines, n)) for n in (16, 32, 64)}
    evaluations = 0
    iters = maxiter if isinstance(maxiter, tuple) else (maxiter,) * len(P_BLOCKS)
    for b, block in enumerate(P_BLOCKS):
        for i, phases in enumerate(candidates):
            for p in block:
                grid = grids[16 if p <= 64 else 32 if p <= 256 else 64]
                res = minimize(
                    grid.log_lp,
                    phases,
                    args=(p,),
                    jac=True,
                    method="L-BFGS-B",
                    options={"maxiter": iters[b]},
                )
                phases = res.x
                evaluations += res.nfev
            candidates[i] = phases
        crests = np.array([exact.crest(c) for c in candidates])
        if b < len(P_BLOCKS) - 1:
            n_keep = max(1, round(len(candidates) * keep))
            order = np.argsort(crests, kind="stable")[:n_keep]
            candidates = [candidates[i] for i in order]
    best = candidates[int(np.argmin(crests))]
    best, cf = _polish(grids[64], exact, best, polish_iterations)
    return CrestResult(np.mod(best, 2 * np.pi), cf, max(1, starts), evaluations)


def _polish(
    grid: _Grid, exact: _Grid, phases: np.ndarray, iterations: int
) -> tuple[np.ndarray, float]:
    """Lower the largest peaks by sequential linear programming on the phases.

    At each step the local maxima of ``|x|`` on ``grid`` above 95 % of the peak are
    linearised in the phases and the largest of them is minimised within a trust region;
    a step is kept only if the crest factor on the finer ``exact`` grid really falls.
    """
    x = grid.signal(phases)
    cf = exact.crest(phases)
    k_count = phases.size
    w = 2 * np.pi * grid.lines / grid.m
    delta = 0.02
    cost = np.zeros(k_count + 1)
    cost[-1] = 1.0
    for _ in range(iterations):
        a = np.abs(x)
        peaks = np.flatnonzero((a >= np.roll(a, 1)) & (a >= np.roll(a, -1)) & (a > 0.95 * a.max()))
        jac = -grid.amplitudes * np.sin(np.outer(peaks, w) + phases)
        sign = np.sign(x[peaks])[:, None]
        a_ub = np.hstack([sign * jac, -np.ones((peaks.size, 1))])
        b_ub = -sign[:, 0] * x[peaks]
        bounds = [(-delta, delta)] * k_count + [(0, None)]
        lp = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if lp.status != 0:
            delta *= 0.5
            continue
        trial = phases + lp.x[:k_count]
        cf_trial = exact.crest(trial)
        if cf_trial < cf:
            phases, x, cf = trial, grid.signal(trial), cf_trial
            delta = min(2 * delta, 0.2)
        else:
            delta *= 0.25
    return phases, cf


def schroeder_phases(amplitudes: np.ndarray) -> np.ndarray:
    """Schroeder (1970) phases for an arbitrary amplitude spectrum.

    ``phi_k = -2 pi sum_{l<k} (k - l) P_l`` with ``P_l = A_l^2 / sum A^2`` the relative
    power of line ``l`` (lines taken in order); for a flat spectrum this is
    ``-pi k (k - 1) / K``.

    Parameters
    ----------
    amplitudes : ndarray, shape (K,)

    Returns
    -------
    ndarray, shape (K,)
        Phases, rad.
    """
    a = np.asarray(amplitudes, dtype=float)
    power = a**2 / np.sum(a**2)
    k = np.arange(a.size)
    phases = np.array([-2 * np.pi * np.sum((kk - k[:kk]) * power[:kk]) for kk in k])
    return np.mod(phases, 2 * np.pi)


def random_phases(size: int, rng: np.random.Generator) -> np.ndarray:
    """Independent phases uniform on [0, 2 pi), rad."""
    return rng.uniform(0, 2 * np.pi, size)


def clipping_phases(
    lines: np.ndarray,
    amplitudes: np.ndarray,
    phases: np.ndarray,
    iterations: int = 1000,
    clip: float = 0.9,
) -> np.ndarray:
    """Van der Ouderaa, Schoukens and Renneboog (1988) clipping iteration.

    Each iteration clips the signal at ``clip`` times its current peak, takes the phases
    of the clipped signal's DFT at the excited lines and restores the amplitudes.  The
    iteration is not monotone; the best phases seen are returned.

    Parameters
    ----------
    lines, amplitudes, phases : ndarray, shape (K,)
        Grid, amplitudes and starting phases (rad).
    iterations : int
        Number of clip-and-restore iterations.
    clip : float
        Clipping level as a fraction of the current peak.

    Returns
    -------
    ndarray, shape (K,)
        Best phases seen over the iterations, rad.
    """
    grid = _Grid(np.asarray(lines), np.asarray(amplitudes, dtype=float), _grid_size(lines, 64))
    phases = np.asarray(phases, dtype=float).copy()
    best, best_cf = phases, np.inf
    for _ in range(iterations):
        x = grid.signal(phases)
        cf = crest_factor(x)
        if cf < best_cf:
            best, best_cf = phases, cf
        level = clip * np.max(np.abs(x))
        phases = np.angle(rfft(np.clip(x, -level, level))[grid.lines])
    return np.mod(best, 2 * np.pi)
