"""Polynomials in ``z^-1`` and the bilinear transform, for building discrete filters.

A discrete transfer function is held as two 1-D arrays of coefficients in *ascending*
powers of ``z^-1`` (``b[0] + b[1] z^-1 + ...``), the layout of the coefficient file and of
``scipy.signal.lfilter``.  Continuous polynomials in ``s`` use numpy's layout (highest power
first).  These helpers keep lengths explicit, so a leading zero of a numerator (a pure
delay) is never lost.
"""

from __future__ import annotations

import functools
import math

import numpy as np


def padd(*polys: np.ndarray) -> np.ndarray:
    """Sum of polynomials in ``z^-1`` of any lengths."""
    n = max(np.size(p) for p in polys)
    out = np.zeros(n, dtype=np.result_type(*polys, float))
    for p in polys:
        p = np.atleast_1d(p)
        out[: p.size] += p
    return out


def pmul(*polys: np.ndarray) -> np.ndarray:
    """Product of polynomials in ``z^-1``."""
    out = np.array([1.0])
    for p in polys:
        out = np.convolve(out, np.atleast_1d(p))
    return out


def delay_poly(n: int) -> np.ndarray:
    """``z^-n`` as a polynomial in ``z^-1``."""
    if n < 0:
        raise ValueError(f"a delay cannot be negative ({n} samples)")
    out = np.zeros(n + 1)
    out[n] = 1.0
    return out


def trim(p: np.ndarray, rtol: float = 0.0) -> np.ndarray:
    """Drop trailing (highest-power) coefficients that are zero, or below ``rtol * max|p|``."""
    p = np.atleast_1d(np.asarray(p, dtype=float))
    limit = rtol * float(np.max(np.abs(p))) if p.size else 0.0
    n = p.size
    while n > 1 and abs(p[n - 1]) <= limit:
        n -= 1
    return p[:n]


def evaluate(p: np.ndarray, f_hz: np.ndarray, sample_rate_hz: float) -> np.ndarray:
    """``p(z^-1)`` on the unit circle at ``f_hz`` (Hz)."""
    zi = np.exp(-2j * np.pi * np.asarray(f_hz, dtype=float) / sample_rate_hz)
    return np.polyval(np.asarray(p)[::-1], zi)


def bilinear_constant(sample_rate_hz: float, prewarp_hz: float | None = None) -> float:
    """The constant ``K`` of ``s = K (1 - z^-1) / (1 + z^-1)``, 1/s.

    ``K = 2 fs`` (Tustin), or ``K = w_p / tan(w_p / (2 fs))`` with ``w_p = 2 pi prewarp_hz``
    so that the discrete response equals the continuous one exactly at ``prewarp_hz``.
    """
    if prewarp_hz is None:
        return 2.0 * sample_rate_hz
    if not (0 < prewarp_hz < sample_rate_hz / 2):
        raise ValueError(
            f"prewarp frequency {prewarp_hz!r} Hz must be between 0 and Nyquist"
            f" ({sample_rate_hz / 2:g} Hz)"
        )
    wp = 2 * math.pi * prewarp_hz
    return wp / math.tan(wp / (2 * sample_rate_hz))


def warped_frequency(
    f_hz: np.ndarray, sample_rate_hz: float, prewarp_hz: float | None = None
) -> np.ndarray:
    """Continuous frequency (Hz) a bilinear-transformed filter shows at ``f_hz``.

    ``H_d(exp(j w T)) = H_c(j w')`` with ``w' = K tan(w T / 2)``.
    """
    k = bilinear_constant(sample_rate_hz, prewarp_hz)
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    return k * np.tan(w / (2 * sample_rate_hz)) / (2 * np.pi)


def bilinear_polynomial(
    p_s: np.ndarray, degree: int, sample_rate_hz: float, prewarp_hz: float | None = None
) -> np.ndarray:
    """Bilinear image of a polynomial in ``s``, cleared of its denominator ``(1 + z^-1)^n``.

    ``p(K (1 - z^-1) / (1 + z^-1)) (1 + z^-1)^n``, a polynomial in ``z^-1``.  The quotient
    of two such images of the same ``n`` (at least the larger degree) is the bilinear
    transform of ``num(s) / den(s)``; because the map is a substitution, the image of a
    product is the product of the images, so filters can be assembled from the images of
    their factors and added over a common ``n``.

    Parameters
    ----------
    p_s : array_like
        Coefficients in ``s``, highest power first.
    degree : int
        ``n``, at least ``deg p``.
    sample_rate_hz : float
        Rate of the discrete filter, Hz.
    prewarp_hz : float, optional
        Frequency at which the discrete and continuous responses agree exactly, Hz.

    Returns
    -------
    ndarray, shape (degree + 1,)
        Coefficients in ascending powers of ``z^-1``.
    """
    p_s = np.trim_zeros(np.atleast_1d(np.asarray(p_s, dtype=float)), "f")
    n = int(degree)
    if p_s.size - 1 > n:
        raise ValueError(f"bilinear: a polynomial of degree {p_s.size - 1} needs n >= it, got {n}")
    k = bilinear_constant(sample_rate_hz, prewarp_hz)
    asc = p_s[::-1] * k ** np.arange(p_s.size)  # c_i K^i, ascending powers of s
    return _bilinear_basis(n)[:, : p_s.size] @ asc


@functools.lru_cache(maxsize=64)
def _bilinear_basis(n: int) -> np.ndarray:
    """Columns ``(1 - z^-1)^i (1 + z^-1)^(n - i)``, ``i = 0 ... n`` (read-only)."""
    minus = [np.array([1.0])]
    plus = [np.array([1.0])]
    for _ in range(n):
        minus.append(np.convolve(minus[-1], [1.0, -1.0]))
        plus.append(np.convolve(plus[-1], [1.0, 1.0]))
    basis = np.column_stack([np.convolve(minus[i], plus[n - i]) for i in range(n + 1)])
    basis.setflags(write=False)
    return basis


def bilinear(
    num_s: np.ndarray,
    den_s: np.ndarray,
    sample_rate_hz: float,
    prewarp_hz: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear transform of ``num(s) / den(s)`` (numpy layout, highest power first).

    Parameters
    ----------
    num_s, den_s : array_like
        Continuous polynomials; ``deg num <= deg den``.
    sample_rate_hz : float
        Rate of the discrete filter, Hz.
    prewarp_hz : float, optional
        Frequency at which the discrete and continuous responses agree exactly.

    Returns
    -------
    num, den : ndarray
        Coefficients in ascending powers of ``z^-1``, of equal length ``deg den + 1``,
        with ``den[0] == 1``.
    """
    num_s = np.trim_zeros(np.atleast_1d(np.asarray(num_s, dtype=float)), "f")
    den_s = np.trim_zeros(np.atleast_1d(np.asarray(den_s, dtype=float)), "f")
    if num_s.size > den_s.size:
        raise ValueError("bilinear: improper transfer function (deg num > deg den)")
    if den_s.size == 1:
        return np.array([num_s[-1] / den_s[0] if num_s.size else 0.0]), np.array([1.0])
    n = den_s.size - 1
    b = bilinear_polynomial(num_s, n, sample_rate_hz, prewarp_hz)
    a = bilinear_polynomial(den_s, n, sample_rate_hz, prewarp_hz)
    return b / a[0], a / a[0]


def cancel_common_roots(
    num: np.ndarray, den: np.ndarray, tol: float = 1e-9
) -> tuple[np.ndarray, np.ndarray, int]:
    """Remove pole-zero pairs closer than ``tol * max(1, |p|)``.

    The polynomials are rebuilt from their roots only when something cancels (rebuilding
    loses a little accuracy for clustered roots); otherwise they come back unchanged.

    Returns
    -------
    num, den : ndarray
        In ascending powers of ``z^-1``, ``den[0] == 1``.
    cancelled : int
        Number of pole-zero pairs removed.
    """
    num = trim(num)
    den = trim(den)
    lead = int(np.argmax(num != 0)) if np.any(num) else 0  # pure delay z^-lead
    core = num[lead:]
    if core.size < 2 or den.size < 2:
        return num, den / den[0], 0
    # Roots in z of b0 + b1 z^-1 + ... are the roots of the polynomial b0 z^M + ... + bM.
    zeros = list(np.roots(core))
    poles = list(np.roots(den))
    kept_poles = []
    cancelled = 0
    for p in poles:
        dist = [abs(p - z) for z in zeros]
        if dist and min(dist) <= tol * max(1.0, abs(p)):
            zeros.pop(int(np.argmin(dist)))
            cancelled += 1
        else:
            kept_poles.append(p)
    if not cancelled:
        return num, den / den[0], 0
    new_num = core[0] * np.real_if_close(np.poly(zeros)) if zeros else core[:1]
    new_den = np.real_if_close(np.poly(kept_poles)) if kept_poles else np.array([1.0])
    new_num = np.concatenate([np.zeros(lead), np.real(new_num)]) / den[0]
    return new_num, np.real(new_den), cancelled
