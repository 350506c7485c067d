"""Time-domain force tracking: the RTHS benchmark's delay, RMS and peak indices.

For a measured force ``f`` following a desired force ``f_des`` (both sampled at ``fs``),
the real-time hybrid simulation benchmark (Silva et al., "Benchmark control problem for
real-time hybrid simulation", Mechanical Systems and Signal Processing 135, 2020) scores
tracking with

* ``J1``: the delay ``tau`` that maximises the cross-correlation of ``f`` and ``f_des``;
* ``J2``: the normalised RMS error ``RMS(f - f_des) / RMS(f_des)``;
* ``J3``: the normalised peak error ``max |f - f_des| / max |f_des|``.

``J2`` and ``J3`` include the delay: a force that arrives intact but ``tau`` late still
scores ``J2 ~ 2 pi f tau`` at frequency ``f`` (a 6 ms delay is about 19 % at 5 Hz), which
is the error a test specimen sees.  Added compliance with a Smith predictor leaves the
inner loop's delay in the force on purpose, so :func:`tracking_indices` also gives both
after ``f_des`` is delayed by ``J1`` (what a pure delay cannot explain).

Two kinds of segment:

* ``periodic=True`` (verify's tests): the segment holds a whole number of periods of a
  periodic steady state, so correlations and delays are circular and exact (no window, no
  edge effect), and ``J1`` is refined below one sample by maximising the band-limited
  (DFT-interpolated) cross-correlation;
* ``periodic=False`` (any logged force run): linear cross-correlation over lags up to
  :data:`MAX_LAG_S`, refined by a parabola through the peak and its neighbours; samples
  where either signal is NaN (a gap) are left out of ``J2``/``J3`` and zeroed for ``J1``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft
from scipy.optimize import minimize_scalar

from forcetune.errors import InputError

#: Largest lag searched for J1 on a non-periodic segment, s: well beyond any inner-loop
#: delay (a few ms) and short enough not to lock onto the periodicity of a multisine.
MAX_LAG_S = 0.1


@dataclass(frozen=True)
class TrackingIndices:
    """J1-J3 of one force history.

    Attributes
    ----------
    delay_ms : float
        J1: lag of ``f`` behind ``f_des`` maximising their cross-correlation, ms
        (positive when ``f`` is late).
    nrms_error : float
        J2: ``RMS(f - f_des) / RMS(f_des)``.
    peak_error : float
        J3: ``max |f - f_des| / max |f_des|``.
    nrms_error_aligned, peak_error_aligned : float
        J2 and J3 against ``f_des`` delayed by ``delay_ms``.
    correlation : float
        Normalised cross-correlation at the J1 lag (1: ``f`` is a delayed, scaled copy).
    rms_desired, peak_desired : float
        RMS and peak of ``f_des`` over the segment, N.
    samples : int
        Samples used.
    """

    delay_ms: float
    nrms_error: float
    peak_error: float
    nrms_error_aligned: float
    peak_error_aligned: float
    correlation: float
    rms_desired: float
    peak_desired: float
    samples: int

    @property
    def delay_s(self) -> float:
        """J1 in s."""
        return 1e-3 * self.delay_ms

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


def _linear_delay(
    x: np.ndarray, y: np.ndarray, sample_rate_hz: float, max_lag_s: float
) -> tuple[float, float]:
    """Lag (s) of ``y`` behind ``x`` maximising their linear cross-correlation, and its
    normalised value; parabolic refinement between samples."""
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
    return float((lags[i] + shift) / sample_rate_hz), rho


def tracking_indices(
    f: np.ndarray,
    f_des: np.ndarray,
    sample_rate_hz: float,
    *,
    periodic: bool = True,
    max_lag_s: float = MAX_LAG_S,
    source: str = "log",
) -> TrackingIndices:
    """J1, J2 and J3 (and J2, J3 after the J1 delay) of a force history.

    Parameters
    ----------
    f, f_des : ndarray, shape (n,)
        Measured and desired force on one time base, N.
    sample_rate_hz : float
    periodic : bool
        The segment is a whole number of periods of a periodic steady state (exact,
        circular indices); otherwise any stretch of a log (see the module docstring).
    max_lag_s : float
        Largest lag searched for J1 when not periodic, s.
    source : str
        Name used in messages.

    Returns
    -------
    TrackingIndices

    Raises
    ------
    InputError
        Arrays of different lengths, too few finite samples, non-finite values in a
        periodic segment, or a zero desired force.
    """
    f = np.asarray(f, dtype=float)
    f_des = np.asarray(f_des, dtype=float)
    if f.shape != f_des.shape or f.ndim != 1:
        raise InputError(f"{source}: f and f_des must be one-dimensional and of one length")
    ok = np.isfinite(f) & np.isfinite(f_des)
    if periodic and not np.all(ok):
        raise InputError(f"{source}: f and f_des must be finite over a periodic segment")
    n_ok = int(np.count_nonzero(ok))
    if n_ok < 8:
        raise InputError(f"{source}: {n_ok} samples where both f and f_des are finite; need 8")
    d, a = f_des[ok], f[ok]
    rms_d, peak_d = float(np.sqrt(np.mean(d**2))), float(np.max(np.abs(d)))
    if peak_d == 0:
        raise InputError(f"{source}: f_des is zero throughout; no tracking to score")
    if periodic:
        tau = correlation_delay(f, f_des, sample_rate_hz)
        shifted = _shift(rfft(f_des), f.size, tau * sample_rate_hz)
        x, y = f_des - f_des.mean(), f - f.mean()
        r = np.sum(_shift(rfft(x), x.size, tau * sample_rate_hz) * y)
        rho = float(r / np.sqrt(np.sum(x**2) * np.sum(y**2)))
    else:
        x = np.where(ok, f_des - d.mean(), 0.0)
        y = np.where(ok, f - a.mean(), 0.0)
        tau, rho = _linear_delay(x, y, sample_rate_hz, max_lag_s)
        t = np.arange(f.size) / sample_rate_hz
        shifted = np.interp(t - tau, t, np.where(ok, f_des, 0.0))  # edges: nearest sample
    e = a - d
    e_aligned = (f - shifted)[ok]
    return TrackingIndices(
        delay_ms=1e3 * tau,
        nrms_error=float(np.sqrt(np.mean(e**2)) / rms_d),
        peak_error=float(np.max(np.abs(e)) / peak_d),
        nrms_error_aligned=float(np.sqrt(np.mean(e_aligned**2)) / rms_d),
        peak_error_aligned=float(np.max(np.abs(e_aligned)) / peak_d),
        correlation=rho,
        rms_desired=rms_d,
        peak_desired=peak_d,
        samples=n_ok,
    )
