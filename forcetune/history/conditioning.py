"""Preparing a record for the rig: baseline correction, resampling, taper.

Each step is explicit (an option with a default) and returns a :class:`Step` saying what
it did, so the drive file can report it:

* :func:`remove_baseline`: the least-squares polynomial of order 0 (``mean``), 1
  (``linear``) or 2 (``quadratic``) in time subtracted; a ground-motion record's usual
  correction (a constant or drifting offset of the accelerometer);
* :func:`resample`: to the rig's outer rate, band-limited (by the FFT of the zero-padded
  record);
* :func:`taper`: raised-cosine ends (``0.5 (1 - cos(pi t / T))`` over ``T`` at each
  end), so that the record starts and ends at zero with zero slope, as a drive must.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from forcetune.errors import InputError

BASELINES = {"none": None, "mean": 0, "linear": 1, "quadratic": 2}
#: Largest denominator of the rate ratio (the padded record is a multiple of it).
MAX_RATIO_TERM = 100_000
#: Zeros added at each end before resampling, s.
RESAMPLE_PAD_S = 1.0


@dataclass(frozen=True)
class Step:
    """One conditioning step.

    Attributes
    ----------
    name : str
        ``baseline``, ``resample``, ``taper``, ``scale`` or ``effective_force``.
    description : str
        One line for people.
    change : float
        RMS of what the step changed over the RMS of its input (0 for resampling and
        scaling, whose change is not an error).
    params : dict
    """

    name: str
    description: str
    change: float = 0.0
    params: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"name": self.name, "description": self.description, "change": self.change,
                **self.params}  # fmt: skip


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _relative(delta: np.ndarray, ref: np.ndarray) -> float:
    r = _rms(ref)
    return _rms(delta) / r if r > 0 else 0.0


def remove_baseline(
    values: np.ndarray, sample_rate_hz: float, kind: str, unit: str
) -> tuple[np.ndarray, Step]:
    """Subtract the least-squares polynomial baseline ``kind`` (see :data:`BASELINES`).

    Returns
    -------
    values : ndarray
    step : Step
        With the polynomial's coefficients (``unit``, ``unit/s``, ``unit/s^2``, lowest
        order first, time from the first sample).
    """
    if kind not in BASELINES:
        raise InputError(f"unknown baseline correction {kind!r}; choose {', '.join(BASELINES)}")
    order = BASELINES[kind]
    if order is None:
        return values, Step("baseline", "no baseline correction", 0.0, {"kind": kind})
    t = np.arange(values.size) / sample_rate_hz
    coef = np.polynomial.polynomial.polyfit(t, values, order)
    base = np.polynomial.polynomial.polyval(t, coef)
    units = [unit, f"{unit}/s", f"{unit}/s^2"][: order + 1]
    text = ", ".join(f"{c:.4g} {u}" for c, u in zip(coef, units, strict=True))
    return values - base, Step(
        "baseline",
        f"{kind} baseline removed ({text})",
        _relative(base, values),
        {"kind": kind, "coefficients": coef.tolist(), "units": units},
    )


def resample(values: np.ndarray, rate_in_hz: float, rate_out_hz: float) -> tuple[np.ndarray, Step]:
    """Resample from ``rate_in_hz`` to ``rate_out_hz`` (band-limited, by the FFT).

    The record is padded with :data:`RESAMPLE_PAD_S` of zeros at each end (to a length
    whose duration is a whole number of samples at both rates, the rate ratio taken as
    the nearest fraction with a denominator up to :data:`MAX_RATIO_TERM`), transformed,
    its spectrum cut or zero-padded to the new rate's Nyquist frequency, transformed
    back and cut to ``round(n * rate_out / rate_in)`` samples, the first at the input's
    first sample time.  Exact band-limited interpolation when upsampling; an ideal
    low-pass at the new Nyquist frequency when downsampling.
    """
    if rate_in_hz == rate_out_hz:
        return values, Step("resample", f"already at {rate_out_hz:g} Hz", 0.0,
                            {"from_hz": rate_in_hz, "to_hz": rate_out_hz, "method": "none"})  # fmt: skip
    from scipy.fft import irfft, rfft

    n_out = round(values.size * rate_out_hz / rate_in_hz)
    if n_out < 2:
        raise InputError(f"resampled to {rate_out_hz:g} Hz the record has {n_out} sample(s)")
    ratio = Fraction(rate_out_hz / rate_in_hz).limit_denominator(MAX_RATIO_TERM)
    p, q = ratio.numerator, ratio.denominator
    pad = math.ceil(RESAMPLE_PAD_S * rate_in_hz)
    n_pad = math.ceil((values.size + 2 * pad) / q) * q
    m_pad = n_pad * p // q
    x = np.zeros(n_pad)
    x[pad : pad + values.size] = values
    spec = rfft(x)
    k_out = m_pad // 2 + 1
    out_spec = np.zeros(k_out, dtype=complex)
    k = min(spec.size, k_out)
    out_spec[:k] = spec[:k]
    if n_pad % 2 == 0 and m_pad > n_pad:  # the input's Nyquist line: half of it on each side
        out_spec[spec.size - 1] *= 0.5
    y = irfft(out_spec, m_pad) * (m_pad / n_pad)
    start = pad * p // q if (pad * p) % q == 0 else None
    if start is None:  # the pad is not a whole number of output samples: shift by phase
        shift = pad * p / q
        f = np.arange(k_out) / m_pad
        y = irfft(out_spec * np.exp(2j * np.pi * f * (shift - math.floor(shift))), m_pad) * (
            m_pad / n_pad
        )
        start = math.floor(shift)
    out = y[start : start + n_out]
    used = rate_in_hz * p / q
    method = f"FFT (band-limited), ratio {p}/{q}"
    if abs(used - rate_out_hz) > 1e-9 * rate_out_hz:
        method += f" (rate ratio approximated: {used:.12g} Hz)"
    return out, Step(
        "resample",
        f"resampled {rate_in_hz:.6g} Hz -> {rate_out_hz:g} Hz, {method}",
        0.0,
        {"from_hz": rate_in_hz, "to_hz": rate_out_hz, "method": method},
    )


def taper(values: np.ndarray, sample_rate_hz: float, taper_s: float) -> tuple[np.ndarray, Step]:
    """Raised-cosine ends of ``taper_s`` seconds (0: none).

    Raises
    ------
    InputError
        A negative taper, or one longer than half the record.
    """
    if not (math.isfinite(taper_s) and taper_s >= 0):
        raise InputError(f"taper must be a non-negative time, got {taper_s!r} s")
    n_t = round(taper_s * sample_rate_hz)
    if n_t == 0:
        return values, Step("taper", "no taper", 0.0, {"taper_s": 0.0})
    if 2 * n_t > values.size:
        raise InputError(
            f"a taper of {taper_s:g} s at each end is longer than half the record"
            f" ({values.size / sample_rate_hz:g} s)"
        )
    w = np.ones(values.size)
    ramp = 0.5 * (1 - np.cos(np.pi * np.arange(n_t) / n_t))
    w[:n_t] = ramp
    w[values.size - n_t :] = ramp[::-1]
    out = values * w
    return out, Step(
        "taper",
        f"raised-cosine taper over {n_t / sample_rate_hz:g} s at each end",
        _relative(out - values, values),
        {"taper_s": n_t / sample_rate_hz},
    )
