"""Discrete delays of a non-integer number of samples.

A delay of ``d = tau * fs`` samples is realised as ``z^-n F(z)``: a whole number ``n`` of
unit delays times a fractional-delay element ``F`` of order ``N`` whose own delay
``d_f = d - n`` sits where that element is most accurate.  Three elements:

``thiran`` (default)
    Thiran all-pass (Thiran 1971; Valimaki & Laakso 2000): ``|F| = 1`` exactly, group delay
    maximally flat at DC, stable for ``d_f > N - 1``; ``d_f`` is put in ``[N - 0.5, N + 0.5)``.
``lagrange``
    Lagrange-interpolation FIR: phase *and* magnitude maximally flat at DC, always stable
    (no poles); ``d_f`` in ``[N/2 - 0.5, N/2 + 0.5)``, the centre of the interpolation span.
``pade``
    ``[N/N]`` Pade approximant of ``exp(-s d_f / fs)`` mapped with the bilinear transform:
    all-pass like Thiran (the two coincide for ``N = 1``); ``d_f`` in ``[0.5, 1.5)``.

Order 0 of any method rounds the delay to whole samples.  :meth:`FractionalDelay.error`
gives magnitude, phase and group-delay errors against the ideal ``exp(-j w d / fs)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import signal

from forcetune.compensator.zpoly import bilinear, delay_poly, evaluate, pmul
from forcetune.errors import InputError

METHODS = ("thiran", "lagrange", "pade")


def thiran(delay: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Thiran all-pass of ``order`` N approximating ``z^-delay``.

    ``a_k = (-1)^k C(N, k) prod_{i=0}^{N} (D - N + i) / (D - N + k + i)``,
    ``F(z) = z^-N A(1/z) / A(z)``.

    Returns
    -------
    num, den : ndarray, shape (N + 1,)
        In ascending powers of ``z^-1``; ``den[0] == 1``.
    """
    n = int(order)
    if n == 0:
        return np.array([1.0]), np.array([1.0])
    if delay <= n - 1:
        raise ValueError(f"Thiran filter of order {n} is unstable for a delay of {delay} samples")
    a = np.ones(n + 1)
    for k in range(1, n + 1):  # a_0 = 1 (the formula is 0/0 there when D = N)
        prod = 1.0
        for i in range(n + 1):
            prod *= (delay - n + i) / (delay - n + k + i)
        a[k] = (-1) ** k * math.comb(n, k) * prod
    return a[::-1].copy(), a


def lagrange(delay: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Lagrange-interpolation FIR of ``order`` N: ``h[k] = prod_{i != k} (D - i) / (k - i)``.

    Returns
    -------
    num, den : ndarray
        ``num`` of shape (N + 1,), ``den = [1.0]``.
    """
    n = int(order)
    h = np.ones(n + 1)
    for k in range(n + 1):
        for i in range(n + 1):
            if i != k:
                h[k] *= (delay - i) / (k - i)
    return h, np.array([1.0])


def pade(delay: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """``[N/N]`` Pade approximant of ``exp(-s delay)`` (delay in samples, ``fs = 1``), bilinear.

    Returns
    -------
    num, den : ndarray, shape (N + 1,)
        In ascending powers of ``z^-1``; ``den[0] == 1``.
    """
    n = int(order)
    if n == 0 or delay == 0:
        return np.array([1.0]), np.array([1.0])
    import control  # deferred: python-control takes a second to import

    num_s, den_s = control.pade(delay, n)
    return bilinear(num_s, den_s, 1.0)


_ELEMENTS = {"thiran": thiran, "lagrange": lagrange, "pade": pade}


def _split(delay: float, method: str, order: int) -> tuple[int, float]:
    """Whole samples ``n`` and element delay ``d_f`` for a total of ``delay`` samples."""
    if order == 0:
        n = math.floor(delay + 0.5)
        return n, 0.0
    centre = {"thiran": float(order), "lagrange": order / 2, "pade": 1.0}[method]
    n = max(0, math.floor(delay - centre + 0.5))
    return n, delay - n


@dataclass(frozen=True, eq=False)
class FractionalDelay:
    """``z^-n F(z)``, a discrete approximation of a delay of ``delay_samples``.

    Attributes
    ----------
    delay_samples : float
        Delay approximated, samples (``tau * fs``).
    method : {"thiran", "lagrange", "pade"}
    order : int
        Order of the fractional element (0: rounded to whole samples).
    integer_samples : int
        Whole unit delays ``n``.
    element_delay_samples : float
        Delay assigned to the fractional element, samples.
    num, den : ndarray
        The whole delay ``z^-n F`` in ascending powers of ``z^-1`` (``den[0] == 1``).
    """

    delay_samples: float
    method: str
    order: int
    integer_samples: int
    element_delay_samples: float
    num: np.ndarray
    den: np.ndarray

    def response(self, f_hz: np.ndarray, sample_rate_hz: float) -> np.ndarray:
        """Complex response at ``f_hz`` (Hz) for a filter running at ``sample_rate_hz``."""
        return evaluate(self.num, f_hz, sample_rate_hz) / evaluate(self.den, f_hz, sample_rate_hz)

    def relative_error(self, f_hz: np.ndarray, sample_rate_hz: float) -> np.ndarray:
        """``F(e^{jw}) exp(+j w d) - 1``: the complex relative error against the ideal delay."""
        w = 2 * np.pi * np.asarray(f_hz, dtype=float) / sample_rate_hz
        return self.response(f_hz, sample_rate_hz) * np.exp(1j * w * self.delay_samples) - 1.0

    def error(self, f_hz: np.ndarray, sample_rate_hz: float) -> dict[str, Any]:
        """Worst errors over ``f_hz`` against ``exp(-j w d)``.

        Returns
        -------
        dict
            ``magnitude_error_max`` (fraction), ``phase_error_max_deg``,
            ``group_delay_error_max_samples``, ``relative_error_max`` (complex, fraction)
            and the band ``f_lo_hz``, ``f_hi_hz``.
        """
        f_hz = np.asarray(f_hz, dtype=float)
        e = self.relative_error(f_hz, sample_rate_hz) + 1.0
        w = 2 * np.pi * f_hz / sample_rate_hz
        _, gd = signal.group_delay((self.num, self.den), w=w)
        return {
            "f_lo_hz": float(f_hz.min()),
            "f_hi_hz": float(f_hz.max()),
            "magnitude_error_max": float(np.max(np.abs(np.abs(e) - 1.0))),
            "phase_error_max_deg": float(np.degrees(np.max(np.abs(np.angle(e))))),
            "group_delay_error_max_samples": float(np.max(np.abs(gd - self.delay_samples))),
            "relative_error_max": float(np.max(np.abs(e - 1.0))),
        }

    def to_dict(self) -> dict[str, Any]:
        """The ``delay`` section of the coefficient file (method and order first)."""
        return {
            "method": self.method,
            "order": self.order,
            "delay_samples": self.delay_samples,
            "integer_samples": self.integer_samples,
            "element_delay_samples": self.element_delay_samples,
        }


def fractional_delay(
    delay_samples: float, method: str = "thiran", order: int = 3
) -> FractionalDelay:
    """Discrete approximation ``z^-n F(z)`` of a delay of ``delay_samples``.

    Parameters
    ----------
    delay_samples : float
        Delay, samples (non-negative).
    method : {"thiran", "lagrange", "pade"}
    order : int
        Order ``N`` of the fractional element.  Where the delay is too short for it
        (``delay_samples < N - 0.5`` for Thiran, ``< N/2 - 0.5`` for Lagrange, ``< 0.5`` for
        Pade) the order is lowered until it fits; :attr:`FractionalDelay.order` is the one used.

    Returns
    -------
    FractionalDelay

    Raises
    ------
    InputError
        Unknown method, negative order or delay.
    """
    if method not in METHODS:
        raise InputError(f"unknown delay method {method!r}; choose {', '.join(METHODS)}")
    if int(order) != order or order < 0:
        raise InputError(f"delay order must be a non-negative integer, got {order!r}")
    if not (math.isfinite(delay_samples) and delay_samples >= 0):
        raise InputError(f"delay must be non-negative, got {delay_samples!r} samples")
    order = int(order)
    while True:
        n, d_f = _split(delay_samples, method, order)
        fits = {
            "thiran": d_f > order - 1 + 1e-9,
            "lagrange": d_f >= 0,
            "pade": d_f >= 0,
        }[method]
        if order == 0 or fits:
            break
        order -= 1
    num_f, den_f = _ELEMENTS[method](d_f, order) if order else (np.array([1.0]), np.array([1.0]))
    return FractionalDelay(
        delay_samples=float(delay_samples),
        method=method,
        order=order,
        integer_samples=n,
        element_delay_samples=float(d_f),
        num=pmul(delay_poly(n), num_f),
        den=np.asarray(den_f, dtype=float),
    )
