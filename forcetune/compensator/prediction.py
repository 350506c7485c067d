"""Predicted force tracking of a compensator on a rig, and how to score it.

With ``x_cmd = G_r f_des + G_y x_st``, ``x_p = IL x_cmd`` and ``x_st = P x_p``
(``P = k_lc S / (1 + k_lc S)``), the force through the added compliance,
``f = k_lc (x_p - x_st)``, follows the desired force as

    f / f_des = k_lc (1 - P) IL G_r / (1 - G_y P IL).

This holds for any compensator written in the contract's form, ``C2 = 1`` included
(``G_r = 1/k_lc``, ``G_y = 1``).  Evaluated with the *measured* inner-loop FRF and the
identified structure it is the prediction that the tuner optimises.

The error measure is the complex tracking error against a pure delay ``tau_d``,

    e(f) = | f/f_des (f) * exp(+j 2 pi f tau_d) - 1 |,

worst case over the band: the relative error of a sinusoidal force delivered ``tau_d``
late.  It bounds both the magnitude error (``| |f/f_des| - 1 | <= e``) and the phase error
against the delay (``|phase| <= asin e``).  The designed delay ``tau_d`` is the one that
minimises the worst case (a minimax delay fit), so the score says how close the rig comes
to "the force arrives intact, ``tau_d`` late".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar


def force_ratio(
    g_r: np.ndarray,
    g_y: np.ndarray,
    compliance: np.ndarray,
    k_lc: float | np.ndarray,
    inner_loop: np.ndarray,
) -> np.ndarray:
    """``f / f_des`` of the closed outer loop.

    Parameters
    ----------
    g_r : ndarray of complex
        ``G_r`` at the frequencies, m/N.
    g_y : ndarray of complex
        ``G_y`` at the frequencies, m/m.
    compliance : ndarray of complex
        Structure ``S = x_st / f``, m/N.
    k_lc : float or ndarray
        Added-compliance stiffness, N/m.
    inner_loop : ndarray of complex
        Inner loop ``x_p / x_cmd``.

    All arguments broadcast against each other (e.g. shape ``(draws, lines)`` for a Monte
    Carlo over rigs with one compensator of shape ``(lines,)``).

    Returns
    -------
    ndarray of complex
    """
    ks = k_lc * compliance
    p = ks / (1 + ks)
    return k_lc * (1 - p) * inner_loop * g_r / (1 - g_y * p * inner_loop)


def stroke_ratio(compliance: np.ndarray, k_lc: float, ratio: np.ndarray) -> np.ndarray:
    """Piston displacement per desired force, ``x_p / f_des = (1/k_lc + S) f/f_des``, m/N."""
    return (1.0 / k_lc + compliance) * ratio


def _worst(h: np.ndarray, w: np.ndarray, tau: float) -> float:
    return float(np.max(np.abs(h * np.exp(1j * w * tau) - 1.0)))


def ls_phase_delay(f_hz: np.ndarray, h: np.ndarray) -> float:
    """Least-squares phase-slope delay of ``h`` through the origin, s."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    ph = np.unwrap(np.angle(h))
    return float(-np.sum(w * ph) / np.sum(w * w))


def minimax_delay(f_hz: np.ndarray, h: np.ndarray) -> float:
    """The delay ``tau_d`` minimising ``max_f |h exp(j 2 pi f tau_d) - 1|``, s.

    Started from the least-squares phase slope and refined with a bounded scalar search
    within ``+-1/(8 f_max)`` of it (at most 45 degrees of phase at the top line), where the
    worst case is a convex function of ``tau_d``.
    """
    f_hz = np.asarray(f_hz, dtype=float)
    w = 2 * np.pi * f_hz
    tau0 = ls_phase_delay(f_hz, h)
    half = 1.0 / (8 * float(np.max(f_hz)))
    res = minimize_scalar(
        lambda t: _worst(h, w, t),
        bounds=(tau0 - half, tau0 + half),
        method="bounded",
        options={"xatol": 1e-10},
    )
    return float(res.x) if res.fun <= _worst(h, w, tau0) else tau0


@dataclass(frozen=True)
class TrackingError:
    """Worst-case force tracking over a band against a designed delay.

    Attributes
    ----------
    designed_delay_s : float
        ``tau_d``, s.
    error_max : float
        ``max |f/f_des exp(j w tau_d) - 1|`` (fraction).
    error_max_hz : float
        Where it occurs, Hz.
    magnitude_min, magnitude_max : float
        Extremes of ``|f/f_des|``.
    magnitude_min_hz, magnitude_max_hz : float
        Where they occur, Hz.
    phase_error_max_deg : float
        Largest ``|angle(f/f_des) + w tau_d|``, degrees.
    band_hz : (float, float)
        First and last line, Hz.
    """

    designed_delay_s: float
    error_max: float
    error_max_hz: float
    magnitude_min: float
    magnitude_min_hz: float
    magnitude_max: float
    magnitude_max_hz: float
    phase_error_max_deg: float
    band_hz: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "designed_delay_s": self.designed_delay_s,
            "error_max": self.error_max,
            "error_max_hz": self.error_max_hz,
            "magnitude_min": self.magnitude_min,
            "magnitude_min_hz": self.magnitude_min_hz,
            "magnitude_max": self.magnitude_max,
            "magnitude_max_hz": self.magnitude_max_hz,
            "phase_error_max_deg": self.phase_error_max_deg,
            "band_hz": list(self.band_hz),
        }


def tracking_error(
    f_hz: np.ndarray, ratio: np.ndarray, designed_delay_s: float | None = None
) -> TrackingError:
    """Score a predicted (or measured) ``f/f_des`` over the lines ``f_hz``.

    Parameters
    ----------
    f_hz : ndarray, shape (L,)
        Lines, Hz.
    ratio : ndarray of complex, shape (L,)
        ``f / f_des`` at the lines.
    designed_delay_s : float, optional
        ``tau_d``; default the minimax delay of ``ratio`` (:func:`minimax_delay`).
    """
    f_hz = np.asarray(f_hz, dtype=float)
    ratio = np.asarray(ratio, dtype=complex)
    tau = minimax_delay(f_hz, ratio) if designed_delay_s is None else float(designed_delay_s)
    rel = ratio * np.exp(2j * np.pi * f_hz * tau)
    err = np.abs(rel - 1.0)
    mag = np.abs(ratio)
    i_e, i_lo, i_hi = int(np.argmax(err)), int(np.argmin(mag)), int(np.argmax(mag))
    return TrackingError(
        designed_delay_s=tau,
        error_max=float(err[i_e]),
        error_max_hz=float(f_hz[i_e]),
        magnitude_min=float(mag[i_lo]),
        magnitude_min_hz=float(f_hz[i_lo]),
        magnitude_max=float(mag[i_hi]),
        magnitude_max_hz=float(f_hz[i_hi]),
        phase_error_max_deg=float(np.degrees(np.max(np.abs(np.angle(rel))))),
        band_hz=(float(f_hz[0]), float(f_hz[-1])),
    )
