"""Crest-factor minimisation of multisine phases.

The crest factor of a periodic signal is its peak divided by its RMS.  For a multisine
``x(t) = sum_k A_k cos(2 pi k t / T + phi_k)`` the RMS is fixed by the amplitudes, so
only the phases ``phi_k`` change the peak.  :func:`minimise_crest_factor` searches them
in three steps:

1. **Lp-norm continuation** (Guillaume et al., 1991): minimise ``log ||x||_p`` for a
   slowly increasing ``p`` (4 ... 1024 in steps of sqrt(2)) with L-BFGS; the gradient
   with respect to all phases costs two FFTs.  ``||x||_p`` tends to the peak as ``p``
   grows, while small ``p`` gives a smooth landscape.  All candidates are optimised as
   one batch (:func:`_lbfgs`), so each step is one FFT over all of them rather than one
   small call per candidate.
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
from scipy.optimize import linprog

#: Lp-norm exponents of the continuation, in blocks; successive halving acts between blocks.
P_BLOCKS = (
    tuple(2 ** (i / 2) for i in range(4, 8)),
    tuple(2 ** (i / 2) for i in range(8, 12)),
    tuple(2 ** (i / 2) for i in range(12, 16)),
    tuple(2 ** (i / 2) for i in range(16, 21)),
)
#: Peaks the minimax polish linearises at most (the largest; 172 above 95 % of the peak on
#: the 157-line reference grid).  Its LP grows with them: on a 625-line grid (32 s period)
#: the ~600 peaks made the polish take 20 s.
POLISH_PEAKS = 256
#: Evaluation grid of the Lp objective, points per cycle of the highest line, by the
#: largest ``p`` it serves: ``|x|^p`` has ``p`` times the bandwidth of ``x``, but its sum
#: is dominated by the few samples near the peaks, which a coarse grid already resolves
#: at small ``p``.
GRID_POINTS = ((16.0, 8), (64.0, 16), (256.0, 32), (float("inf"), 64))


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
    """Evaluation grid of ``m`` points per period with the Lp objective and its gradient.

    The objective works on a batch of phase vectors at once (one row per candidate): the
    FFTs and the elementwise work of many small problems are then one call each.  Its
    arrays are kept between calls (:meth:`_work`): allocating a fresh megabyte-sized array
    for every step costs its page faults each time, which made a first design in a new
    process take twice as long as the next one.
    """

    def __init__(self, lines: np.ndarray, amplitudes: np.ndarray, m: int):
        self.lines = lines
        self.amplitudes = amplitudes
        self.m = m
        self._scale = amplitudes * (m / 2)
        self._buffers: dict[str, np.ndarray] = {}

    def _work(self, rows: int) -> dict[str, np.ndarray]:
        """Work arrays for ``rows`` candidates (views of arrays kept for the largest batch)."""
        if not self._buffers or rows > self._buffers["x"].shape[0]:
            h = self.m // 2 + 1
            self._buffers = {
                "spec": np.zeros((rows, h), dtype=complex),
                "spec_g": np.empty((rows, h), dtype=complex),
                **{k: np.empty((rows, self.m)) for k in ("x", "a", "y")},
            }
        return {k: v[:rows] for k, v in self._buffers.items()}

    def signals(self, phases: np.ndarray) -> np.ndarray:
        """One period of each row's multisine, shape ``(B, m)``, from phases ``(B, K)``."""
        spec = np.zeros((phases.shape[0], self.m // 2 + 1), dtype=complex)
        spec[:, self.lines] = self._scale * np.exp(1j * phases)
        return irfft(spec, self.m, axis=-1)

    def signal(self, phases: np.ndarray) -> np.ndarray:
        return self.signals(phases[None, :])[0]

    def crest(self, phases: np.ndarray) -> float:
        return crest_factor(self.signal(phases))

    def log_lp(self, phases: np.ndarray, p: float) -> tuple[np.ndarray, np.ndarray]:
        """``log ||x||_p`` (up to a constant) of each row and its gradient, ``(B,)`` and ``(B, K)``.

        Samples are floored at ``peak * 1e-14**(1/p)``: below that they contribute nothing
        at double precision, and the floor keeps ``y**(p-1)`` out of the subnormal range.
        """
        w = self._work(phases.shape[0])
        e = np.exp(1j * phases)
        w["spec"][:, self.lines] = self._scale * e  # the other bins stay zero
        x = np.fft.irfft(w["spec"], self.m, axis=-1, out=w["x"])
        a = np.abs(x, out=w["a"])
        peak = a.max(axis=-1, keepdims=True)
        y = np.divide(a, peak, out=w["y"])
        np.maximum(y, 10.0 ** (-14.0 / p), out=y)
        yp = np.power(y, p - 1, out=w["a"])
        s = np.einsum("ij,ij->i", yp, y)[:, None]
        g = np.copysign(yp, x, out=w["y"])
        g /= s * peak
        spec_g = np.fft.rfft(g, axis=-1, out=w["spec_g"])
        grad = -self.amplitudes * np.imag(e * np.conj(spec_g[:, self.lines]))
        return np.log(s[:, 0]) / p + np.log(peak[:, 0]), grad


def _lbfgs(fun, x0: np.ndarray, iterations: int, memory: int = 10) -> tuple[np.ndarray, int]:
    """Minimise each row of ``x0`` with limited-memory BFGS, all rows in one batch.

    The usual two-loop recursion (Nocedal and Wright, 2006, alg. 7.4) and a backtracking
    line search with the Armijo condition, both vectorised over the rows; a row stops
    when its relative decrease falls below ``2.2e-9`` or its gradient below ``1e-5``
    (the default tolerances of SciPy's L-BFGS-B), or after ``iterations`` steps.  Curvature
    pairs with ``s.y <= 0`` are not stored, so the search direction stays a descent one.

    Parameters
    ----------
    fun : callable
        ``fun(x)`` with ``x`` of shape ``(b, K)`` returns ``(f, grad)``, ``(b,)`` and ``(b, K)``.
    x0 : ndarray, shape (B, K)
    iterations : int
    memory : int
        Curvature pairs kept.

    Returns
    -------
    x : ndarray, shape (B, K)
    evaluations : int
        Rows evaluated (one per row and call of ``fun``).
    """
    x = np.array(x0, dtype=float)
    rows, k_count = x.shape
    f, g = fun(x)
    evaluations = rows
    s_hist = np.zeros((memory, rows, k_count))
    y_hist = np.zeros((memory, rows, k_count))
    rho = np.zeros((memory, rows))
    gamma = 1.0 / np.maximum(np.sqrt((g * g).sum(axis=-1)), 1e-300)
    active = np.abs(g).max(axis=-1) > 1e-5
    for it in range(iterations):
        if not active.any():
            break
        slots = [(it - 1 - j) % memory for j in range(min(it, memory))]
        q = g.copy()
        alpha = np.zeros((memory, rows))
        for j in slots:
            alpha[j] = rho[j] * (s_hist[j] * q).sum(axis=-1)
            q -= alpha[j][:, None] * y_hist[j]
        d = gamma[:, None] * q
        for j in reversed(slots):
            beta = rho[j] * (y_hist[j] * d).sum(axis=-1)
            d += s_hist[j] * (alpha[j] - beta)[:, None]
        d = -d
        slope = (g * d).sum(axis=-1)
        uphill = slope >= 0
        d[uphill] = -g[uphill] * gamma[uphill, None]
        slope[uphill] = -(g[uphill] ** 2).sum(axis=-1) * gamma[uphill]
        step = np.ones(rows)
        pending = active.copy()
        x_new, f_new, g_new = x.copy(), f.copy(), g.copy()
        for _ in range(30):
            idx = np.flatnonzero(pending)
            if idx.size == 0:
                break
            trial = x[idx] + step[idx, None] * d[idx]
            ft, gt = fun(trial)
            evaluations += idx.size
            ok = ft <= f[idx] + 1e-4 * step[idx] * slope[idx]
            acc = idx[ok]
            x_new[acc], f_new[acc], g_new[acc] = trial[ok], ft[ok], gt[ok]
            pending[acc] = False
            step[idx[~ok]] *= 0.5
        moved = active & ~pending
        active &= ~pending
        s_new, y_new = x_new - x, g_new - g
        sy = (s_new * y_new).sum(axis=-1)
        yy = (y_new * y_new).sum(axis=-1)
        store = moved & (sy > 1e-10 * yy)
        slot = it % memory
        s_hist[slot], y_hist[slot], rho[slot] = 0.0, 0.0, 0.0
        s_hist[slot, store], y_hist[slot, store] = s_new[store], y_new[store]
        rho[slot, store] = 1.0 / sy[store]
        gamma[store] = sy[store] / yy[store]
        decrease = (f - f_new) / np.maximum(np.maximum(np.abs(f), np.abs(f_new)), 1.0)
        x, f, g = x_new, f_new, g_new
        active &= (decrease > 2.2e-9) & (np.abs(g).max(axis=-1) > 1e-5)
    return x, evaluations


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
    grids = {n: _Grid(lines, amplitudes, _grid_size(lines, n)) for _, n in GRID_POINTS}
    evaluations = 0
    iters = maxiter if isinstance(maxiter, tuple) else (maxiter,) * len(P_BLOCKS)
    candidates = np.array(candidates)
    for b, block in enumerate(P_BLOCKS):
        for p in block:
            grid = grids[next(n for p_max, n in GRID_POINTS if p <= p_max)]
            candidates, n_eval = _lbfgs(
                lambda ph, g=grid, p=p: g.log_lp(ph, p), candidates, iters[b]
            )
            evaluations += n_eval
        crests = np.array([exact.crest(c) for c in candidates])
        if b < len(P_BLOCKS) - 1:
            n_keep = max(1, round(len(candidates) * keep))
            candidates = candidates[np.argsort(crests, kind="stable")[:n_keep]]
    best = candidates[int(np.argmin(crests))]
    best, cf = _polish(grids[GRID_POINTS[-1][1]], exact, best, polish_iterations)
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
        if peaks.size > POLISH_PEAKS:  # the largest ones: the LP's cost grows with its rows
            peaks = np.sort(peaks[np.argsort(-a[peaks], kind="stable")[:POLISH_PEAKS]])
        jac = -grid.amplitudes * np.sin(np.outer(peaks, w) + phases)
        sign = np.sign(x[peaks])[:, None]
        a_ub = np.hstack([sign * jac, -np.ones((peaks.size, 1))])
        b_ub = -sign[:, 0] * x[peaks]
        bounds = [(-delta, delta)] * k_count + [(0, None)]
        lp = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs-ipm")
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
