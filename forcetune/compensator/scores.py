"""Time-domain force-tracking scores J1, J2, J3 of a force-control run.

The normalised criteria of the RTHS benchmark problems, computed from the recorded
desired force ``f_des`` and the achieved force ``f`` (the load cell):

``J1`` (delay)
    the lag of ``f`` behind ``f_des`` that maximises their cross-correlation, s
    (refined between samples by a parabola through the peak and its neighbours);
``J2`` (normalised RMS error)
    ``RMS(f - f_des) / RMS(f_des)``;
``J3`` (normalised peak error)
    ``max |f - f_des| / max |f_des|``.

J2 and J3 compare the signals sample by sample, without removing the delay: a force that
arrives intact but ``tau`` late has ``J2 ~ 2 pi f tau`` at frequency ``f`` (a 6 ms delay is
about 19 % at 5 Hz), which is the error a test specimen sees.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft

from forcetune.errors import InputError

#: Largest lag searched by J1, s: well beyond any inner-loop delay (a few ms) and short
#: enough not to lock onto the periodicity of a multisine.
MAX_LAG_S = 0.1


@dataclass(frozen=True)
class TrackingScores:
    """J1, J2 and J3 of one run.

    Attributes
    ----------
    delay_s : float
        J1: lag of ``f`` behind ``f_des`` maximising the cross-correlation, s (positive
        when ``f`` is late).
    nrms_error : float
        J2: ``RMS(f - f_des) / RMS(f_des)``.
    peak_error : float
        J3: ``max |f - f_des| / max |f_des|``.
    correlation : float
        Normalised cross-correlation at the J1 lag (1: ``f`` is a delayed, scaled copy).
    samples : int
        Samples used (both signals finite).
    """

    delay_s: float
    nrms_error: float
    peak_error: float
    correlation: float
    samples: int

    @property
    def delay_ms(self) -> float:
        """J1 in ms."""
        return 1e3 * self.delay_s

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the keys ``forcetune verify`` uses, plus ``correlation``)."""
        return {
            "delay_ms": self.delay_ms,
            "nrms_error": self.nrms_error,
            "peak_error": self.peak_error,
            "correlation": self.correlation,
            "samples": self.samples,
        }


def tracking_scores(
    f_des: np.ndarray,
    f: np.ndarray,
    sample_rate_hz: float,
    *,
    max_lag_s: float = MAX_LAG_S,
    source: str = "log",
) -> TrackingScores:
    """J1, J2 and J3 from the desired and the achieved force.

    Parameters
    ----------
    f_des, f : ndarray, shape (n,)
        Desired and measured force on one time base, N.  Samples where either is NaN (a
        gap) are left out of J2 and J3 and set to zero for J1.
    sample_rate_hz : float
    max_lag_s : float
        Largest lag (either sign) searched for J1, s.
    source : str
        Name used in messages.

    Returns
    -------
    TrackingScores

    Raises
    ------
    InputError
        If the arrays differ in length, hold fewer than 8 common finite samples, or the
        desired force is identically zero.
    """
    f_des = np.asarray(f_des, dtype=float)
    f = np.asarray(f, dtype=float)
    if f_des.shape != f.shape or f.ndim != 1:
        raise InputError(f"{source}: f and f_des must be one-dimensional and of one length")
    ok = np.isfinite(f_des) & np.isfinite(f)
    n_ok = int(np.count_nonzero(ok))
    if n_ok < 8:
        raise InputError(f"{source}: {n_ok} samples where both f and f_des are finite; need 8")
    d, a = f_des[ok], f[ok]
    rms_des, peak_des = float(np.sqrt(np.mean(d**2))), float(np.max(np.abs(d)))
    if peak_des == 0:
        raise InputError(f"{source}: f_des is zero throughout; no tracking to score")
    err = a - d
    nrms = float(np.sqrt(np.mean(err**2))) / rms_des
    peak = float(np.max(np.abs(err))) / peak_des

    x = np.where(ok, f_des - d.mean(), 0.0)
    y = np.where(ok, f - a.mean(), 0.0)
    n = x.size
    n_fft = next_fast_len(2 * n, real=True)
    cc = irfft(np.conj(rfft(x, n_fft)) * rfft(y, n_fft), n_fft)  # cc[k] = sum x[i] y[i + k]
    max_lag = max(1, min(round(max_lag_s * sample_rate_hz), n - 2))
    lags = np.arange(-max_lag, max_lag + 1)
    c = cc[lags % n_fft]
    i = int(np.argmax(c))
    shift = 0.0
    if 0 < i < c.size - 1:
        den = c[i - 1] - 2 * c[i] + c[i + 1]
        if den < 0:
            shift = 0.5 * (c[i - 1] - c[i + 1]) / den
    norm = float(np.sqrt(np.sum(x**2) * np.sum(y**2)))
    rho = float(c[i] / norm) if norm > 0 else 0.0
    return TrackingScores(
        delay_s=float((lags[i] + shift) / sample_rate_hz),
        nrms_error=nrms,
        peak_error=peak,
        correlation=rho,
        samples=n_ok,
    )
