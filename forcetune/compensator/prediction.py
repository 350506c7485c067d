"""Predicted force tracking of a compensator on a rig, and how to score it.

With ``x_cmd = G_r f_des + G_y x_st (+ G_f f)``, ``x_p = IL x_cmd`` and ``x_st = P x_p``
(``P = k_lc S / (1 + k_lc S)``), the force through the added compliance,
``f = k_lc (x_p - x_st)``, follows the desired force as

    f / f_des = k_lc (1 - P) IL G_r / (1 - G_y P IL - G_f k_lc (1 - P) IL).

This holds for any compensator written in the contract's form, ``C2 = 1`` included
(``G_r = 1/k_lc``, ``G_y = 1``, no ``G_f``).  Evaluated with the *measured* inner-loop FRF and the
identified structure it is the prediction that the tuner optimises.

Two error measures, both against a pure delay ``tau_d`` (the designed delay: the force
should arrive intact, ``tau_d`` late):

``spec`` (default)
    The fraction of a tracking spec used: ``max_f max(| |f/f_des| - 1 | / tol_mag,
    |angle(f/f_des exp(+j w tau_d))| / tol_phase)`` with ``tau_d`` the minimax fit of the
    phase.  At most 1 means the spec is met; the default spec is issue 6's case-1 target,
    +-2 % and +-3 degrees.  Weighing magnitude and phase as the acceptance test does matters:
    the phase residual of an inner loop that is not quite a delay (about 0.5 degree on the
    paper rig) cannot be tuned away, the magnitude error at the structure's resonance can.
``complex``
    ``max_f | f/f_des exp(+j w tau_d) - 1 |`` with ``tau_d`` its own minimax delay: the
    relative error of a sinusoidal force delivered ``tau_d`` late.  It bounds the magnitude
    error and the phase error (``|phase| <= asin e``) at once, weighing 1 % like 0.57 degree.

Both are reported for every prediction (:class:`TrackingError`).  As an objective
(:meth:`TrackingError.score`) each is the worst case plus ``TIE_BREAK`` times its mean over
the lines: where the worst case is set by something the compensator cannot change (the
inner loop's own magnitude ripple at high frequency, say), the mean still prefers the
design that tracks better everywhere else, instead of an arbitrary point of a flat floor.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from forcetune.errors import InputError


def force_ratio(
    g_r: np.ndarray,
    g_y: np.ndarray,
    compliance: np.ndarray,
    k_lc: float | np.ndarray,
    inner_loop: np.ndarray,
    g_f: np.ndarray | float = 0.0,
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
    g_f : ndarray of complex, optional
        ``G_f`` (force feedback) at the frequencies, m/N (default none).

    All arguments broadcast against each other (e.g. shape ``(draws, lines)`` for a Monte
    Carlo over rigs with one compensator of shape ``(lines,)``).

    Returns
    -------
    ndarray of complex
    """
    ks = k_lc * compliance
    p = ks / (1 + ks)
    h_f = k_lc * (1 - p) * inner_loop
    return h_f * g_r / (1 - g_y * p * inner_loop - g_f * h_f)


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


@dataclass(frozen=True)
class Spec:
    """A force-tracking spec over a band.

    Attributes
    ----------
    magnitude : float
        Allowed ``| |f/f_des| - 1 |`` (fraction).
    phase_deg : float
        Allowed phase error against the designed delay, degrees.
    """

    magnitude: float = 0.02
    phase_deg: float = 3.0

    def __post_init__(self) -> None:
        for name in ("magnitude", "phase_deg"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"spec {name} must be positive, got {v!r}")


NOMINAL_OBJECTIVES = ("spec", "complex")
#: Weight of the mean over the lines in :meth:`TrackingError.score`.
TIE_BREAK = 0.05


def minimax_phase_delay(f_hz: np.ndarray, h: np.ndarray) -> float:
    """The delay ``tau_d`` minimising ``max_f |angle(h) + 2 pi f tau_d|`` (unwrapped), s.

    The worst case is convex in ``tau_d``; searched within ``+-1/(8 f_max)`` of the
    least-squares slope.
    """
    f_hz = np.asarray(f_hz, dtype=float)
    w = 2 * np.pi * f_hz
    ph = np.unwrap(np.angle(h))
    tau0 = ls_phase_delay(f_hz, h)
    half = 1.0 / (8 * float(np.max(f_hz)))
    res = minimize_scalar(
        lambda t: float(np.max(np.abs(ph + w * t))),
        bounds=(tau0 - half, tau0 + half),
        method="bounded",
        options={"xatol": 1e-11},
    )
    return float(res.x)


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
    spec_ratio : float
        Fraction of ``spec`` used (at most 1: met).
    spec : Spec
    error_mean, spec_ratio_mean : float
        Means over the lines of the complex error and of the fraction of the spec used.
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
    spec_ratio: float = float("nan")
    spec: Spec = Spec()
    error_mean: float = float("nan")
    spec_ratio_mean: float = float("nan")

    def score(self, objective: str) -> float:
        """Objective value: worst case plus ``TIE_BREAK`` times the mean over the lines."""
        if objective == "spec":
            return self.spec_ratio + TIE_BREAK * self.spec_ratio_mean
        return self.error_max + TIE_BREAK * self.error_mean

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
            "spec_ratio": self.spec_ratio,
            "spec": {"magnitude": self.spec.magnitude, "phase_deg": self.spec.phase_deg},
        }


def spec_use(
    f_hz: np.ndarray, ratio: np.ndarray, designed_delay_s: float, spec: Spec
) -> np.ndarray:
    """Fraction of ``spec`` used at each line (broadcasts over leading axes of ``ratio``).

    ``max(| |ratio| - 1 | / spec.magnitude, |angle(ratio exp(j w tau_d))| / spec.phase_deg)``.
    """
    rel = ratio * np.exp(2j * np.pi * np.asarray(f_hz, dtype=float) * designed_delay_s)
    return np.maximum(
        np.abs(np.abs(ratio) - 1.0) / spec.magnitude,
        np.degrees(np.abs(np.angle(rel))) / spec.phase_deg,
    )


def tracking_error(
    f_hz: np.ndarray,
    ratio: np.ndarray,
    designed_delay_s: float | None = None,
    spec: Spec | None = None,
    objective: str = "spec",
) -> TrackingError:
    """Score a predicted (or measured) ``f/f_des`` over the lines ``f_hz``.

    Parameters
    ----------
    f_hz : ndarray, shape (L,)
        Lines, Hz.
    ratio : ndarray of complex, shape (L,)
        ``f / f_des`` at the lines.
    designed_delay_s : float, optional
        ``tau_d``; default the delay the objective fits: the minimax phase delay
        (:func:`minimax_phase_delay`) for ``spec``, the minimax complex delay
        (:func:`minimax_delay`) for ``complex``.
    spec : Spec, optional
        Spec of :attr:`TrackingError.spec_ratio` (default +-2 %, +-3 degrees).
    objective : {"spec", "complex"}
        Which fit gives the default ``tau_d``.
    """
    if objective not in NOMINAL_OBJECTIVES:
        raise InputError(f"unknown objective {objective!r}; choose {', '.join(NOMINAL_OBJECTIVES)}")
    spec = spec or Spec()
    f_hz = np.asarray(f_hz, dtype=float)
    ratio = np.asarray(ratio, dtype=complex)
    if designed_delay_s is not None:
        tau = float(designed_delay_s)
    elif objective == "spec":
        tau = minimax_phase_delay(f_hz, ratio)
    else:
        tau = minimax_delay(f_hz, ratio)
    rel = ratio * np.exp(2j * np.pi * f_hz * tau)
    err = np.abs(rel - 1.0)
    mag = np.abs(ratio)
    phase = np.degrees(np.abs(np.angle(rel)))
    ratio_spec = spec_use(f_hz, ratio, tau, spec)
    i_e, i_lo, i_hi = int(np.argmax(err)), int(np.argmin(mag)), int(np.argmax(mag))
    return TrackingError(
        designed_delay_s=tau,
        error_max=float(err[i_e]),
        error_max_hz=float(f_hz[i_e]),
        magnitude_min=float(mag[i_lo]),
        magnitude_min_hz=float(f_hz[i_lo]),
        magnitude_max=float(mag[i_hi]),
        magnitude_max_hz=float(f_hz[i_hi]),
        phase_error_max_deg=float(np.max(phase)),
        band_hz=(float(f_hz[0]), float(f_hz[-1])),
        spec_ratio=float(np.max(ratio_spec)),
        spec=spec,
        error_mean=float(np.mean(err)),
        spec_ratio_mean=float(np.mean(ratio_spec)),
    )
