"""Time-domain force tracking: the RTHS benchmark's delay, RMS and peak indices.

For a measured force ``f`` following a desired force ``f_des`` (both sampled at ``fs``),
the real-time hybrid simulation benchmark (Silva et al., "Benchmark control problem for
real-time hybrid simulation", Mechanical Systems and Signal Processing 135, 2020) scores
tracking with

* ``J1``: the delay ``tau`` that maximises the cross-correlation of ``f`` and ``f_des``;
* ``J2``: the normalised RMS error ``RMS(f - f_des) / RMS(f_des)``;
* ``J3``: the normalised peak error ``max |f - f_des| / max |f_des|``.

``J2`` and ``J3`` include the delay: a force that arrives intact but ``tau`` late still
scores ``J2 ~ 2 pi f tau`` at frequency ``f``.  Added compliance with a Smith predictor
leaves the inner loop's delay in the force on purpose, so :func:`tracking_indices` also
gives both after ``f_des`` is delayed by ``J1`` (what a pure delay cannot explain).

The segment is taken to hold a whole number of periods of a periodic steady state (the
measured periods of a multisine-type history), so correlations and delays are circular
and exact: no window, no edge effect.  ``J1`` is refined below one sample by maximising
the band-limited (DFT-interpolated) cross-correlation.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.fft import irfft, rfft
from scipy.optimize import minimize_scalar

from forcetune.errors import InputError


@dataclass(frozen=True)
class TrackingIndices:
    """J1-J3 of one force history.

    Attributes
    ----------
    delay_ms : float
        J1: lag of ``f`` behind ``f_des`` maximising their cross-correlation, ms.
    nrms_error : float
        J2: ``RMS(f - f_des) / RMS(f_des)``.
    peak_error : float
        J3: ``max |f - f_des| / max |f_des|``.
    nrms_error_aligned, peak_error_aligned : float
        J2 and J3 against ``f_des`` delayed by ``delay_ms``.
    rms_desired, peak_desired : float
        RMS and peak of ``f_des`` over the segment, N.
    samples : int
        Samples in the segment.
    """

    delay_ms: float
    nrms_error: float
    peak_error: float
    nrms_error_aligned: float
    peak_error_aligned: float
    rms_desired: float
    peak_desired: float
    samples: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)


def _shift(spec: np.ndarray, n: int, delay_samples: float) -> np.ndarray:
    """The periodic signal of ``rfft`` spectrum ``spec`` delayed by ``delay_samples``."""
    k = np.arange(spec.size)
    return irfft(spec * np.exp(-2j * np.pi * k * delay_samples / n), n)


def correlation_delay(f: np.ndarray, f_des: np.ndarray, sample_rate_hz: float) -> float:
    """Lag of ``f`` behind ``f_des`` that maximises their circular cross-correlation, s.

    The integer-lag maximum of ``r[m] = sum_n f[n] f_des[n - m]`` (means removed) is
    refined by maximising its DFT interpolation
    ``r(tau) = sum_k w_k Re(F_k conj(D_k) exp(j 2 pi k tau / N))`` within one sample.

    Parameters
    ----------
    f, f_des : ndarray, shape (n,)
        A whole number of periods of the measured and desired force.
    sample_rate_hz : float

    Returns
    -------
    float
        Delay, s (positive: ``f`` lags).
    """
    n = f.size
    spec_f = rfft(f - f.mean())
    spec_d = rfft(f_des - f_des.mean())
    cross = spec_f * np.conj(spec_d)
    r = irfft(cross, n)
    m = int(np.argmax(r))
    if m > n // 2:
        m -= n
    k = np.arange(cross.size)
    weight = np.full(cross.size, 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0

    def neg(tau: float) -> float:
        return -float(np.sum(weight * (cross * np.exp(2j * np.pi * k * tau / n)).real))

    res = minimize_scalar(neg, bounds=(m - 1.0, m + 1.0), method="bounded", options={"xatol": 1e-6})
    tau = float(res.x) if res.fun <= neg(m) else float(m)
    return tau / sample_rate_hz


def tracking_indices(f: np.ndarray, f_des: np.ndarray, sample_rate_hz: float) -> TrackingIndices:
    """J1, J2 and J3 (and J2, J3 after the J1 delay) of a force history.

    Parameters
    ----------
    f, f_des : ndarray, shape (n,)
        Measured and desired force over a whole number of periods of a periodic steady
        state, N.
    sample_rate_hz : float

    Returns
    -------
    TrackingIndices

    Raises
    ------
    InputError
        Arrays of different lengths, fewer than 4 samples, non-finite values or a zero
        desired force.
    """
    f = np.asarray(f, dtype=float)
    f_des = np.asarray(f_des, dtype=float)
    if f.shape != f_des.shape or f.ndim != 1 or f.size < 4:
        raise InputError("f and f_des must be 1-D arrays of the same length (at least 4)")
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(f_des))):
        raise InputError("f and f_des must be finite")
    rms_d = float(np.sqrt(np.mean(f_des**2)))
    peak_d = float(np.max(np.abs(f_des)))
    if peak_d == 0:
        raise InputError("the desired force is zero over the segment")
    tau = correlation_delay(f, f_des, sample_rate_hz)
    e = f - f_des
    aligned = f - _shift(rfft(f_des), f.size, tau * sample_rate_hz)
    return TrackingIndices(
        delay_ms=1e3 * tau,
        nrms_error=float(np.sqrt(np.mean(e**2)) / rms_d),
        peak_error=float(np.max(np.abs(e)) / peak_d),
        nrms_error_aligned=float(np.sqrt(np.mean(aligned**2)) / rms_d),
        peak_error_aligned=float(np.max(np.abs(aligned)) / peak_d),
        rms_desired=rms_d,
        peak_desired=peak_d,
        samples=int(f.size),
    )
