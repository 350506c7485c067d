"""A drive checked against every limit of the rig before it is written.

The values checked are those of the continuous, band-limited signals the rig would see:
each signal's spectrum on the drive's FFT grid, zero-padded :data:`OVERSAMPLE` times
(the band-limited interpolation between samples), with velocity and acceleration as
exact spectral derivatives (``j w``, ``-w^2``).  Checked, where the rig file sets the
limit:

* the command the rig plays and the piston's predicted motion: stroke (displacement
  from mid-stroke), velocity and acceleration;
* the predicted force, and the force demand of a force drive: the force limit.

A drive over any limit is refused with the quantity, the time it happens, the value and
by how much it is over (one line).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.fft import irfft

from forcetune.errors import InputError
from forcetune.rig.limits import (
    LIMIT_QUANTITIES,
    LimitExceeded,
    LimitRefusal,
    at_most,
    largest_scale,
)

#: Oversampling of the band-limited reconstruction.  The drive is rolled off far below
#: Nyquist (40 Hz against 512 Hz by default), so between samples the peaks rise by at
#: most ``1 - cos(pi f_end / fs)`` (0.8 %) without it and 0.05 % with 4.
OVERSAMPLE = 4


@dataclass(frozen=True)
class LimitPeak:
    """The largest value of one signal's quantity over the drive.

    Attributes
    ----------
    quantity : {"stroke", "velocity", "acceleration", "force"}
    signal : str
        ``x_cmd``, ``x_p``, ``f`` or ``f_des``.
    value : float
        Largest absolute value, SI.
    limit : float
    unit : str
    time_s : float
        When it is reached, s from the drive's start.
    record_start_s : float
        Start of the record in the drive, s (for messages).
    predicted : bool
        A prediction from the models (else the drive signal itself).
    """

    quantity: str
    signal: str
    value: float
    limit: float
    unit: str
    time_s: float
    record_start_s: float
    predicted: bool

    @property
    def ok(self) -> bool:
        """Within the limit."""
        return self.value <= self.limit

    @property
    def margin(self) -> float:
        """Fraction of the limit unused (negative when over)."""
        return 1.0 - self.value / self.limit

    def describe(self) -> str:
        """One line: what, when, how much, against which limit."""
        scale, u = (1e3, "m" + self.unit) if self.unit.startswith("m") else (1.0, self.unit)
        what = ("predicted " if self.predicted else "") + f"{self.signal} {self.quantity}"
        text = (
            f"{what} {scale * self.value:.4g} {u} at t = {self.time_s:.3f} s of the drive"
            f" ({self.time_s - self.record_start_s:+.3f} s from the record's start), limit"
            f" {scale * self.limit:.4g} {u}"
        )
        if not self.ok:
            over = self.value - self.limit
            text += (
                f": over by {scale * over:.4g} {u} ({100 * over / self.limit:.3g} %,"
                f" margin {100 * self.margin:+.1f} %)"
            )
        return text

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "quantity": self.quantity,
            "signal": self.signal,
            "value": self.value,
            "limit": self.limit,
            "unit": self.unit,
            "time_s": self.time_s,
            "margin": self.margin,
            "ok": self.ok,
            "predicted": self.predicted,
        }


def _units(quantity: str, signal: str) -> str:
    if quantity == "force":
        return "N"
    return {"stroke": "m", "velocity": "m/s", "acceleration": "m/s^2"}[quantity]


def peak(
    spectrum: np.ndarray, n_fft: int, samples: int, fs: float, order: int
) -> tuple[float, float]:
    """Largest ``|d^order x / dt^order|`` of a band-limited signal over its first samples.

    Parameters
    ----------
    spectrum : ndarray of complex, shape (n_fft // 2 + 1,)
        ``rfft`` of the signal over ``n_fft`` samples.
    n_fft, samples : int
        FFT length, and the span searched (from the start), samples.
    fs : float
        Sample rate, Hz.
    order : int
        0, 1 or 2.

    Returns
    -------
    value : float
        SI unit of the signal per ``s^order``.
    time_s : float
        Where it is reached.
    """
    w = 2 * np.pi * np.arange(spectrum.size) * fs / n_fft
    x = irfft(spectrum * (1j * w) ** order, n_fft * OVERSAMPLE) * OVERSAMPLE
    span = np.abs(x[: samples * OVERSAMPLE])
    i = int(np.argmax(span))
    return float(span[i]), i / (fs * OVERSAMPLE)


def limit_peaks(
    signals: dict[str, tuple[np.ndarray, bool]],
    limits: dict[str, float],
    n_fft: int,
    samples: int,
    fs: float,
    record_start_s: float,
) -> list[LimitPeak]:
    """Every limit that applies to every signal.

    Parameters
    ----------
    signals : dict
        ``name -> (rfft spectrum, predicted)``; ``f`` and ``f_des`` are forces, the
        others displacements.
    limits : dict
        The rig's ``stroke``, ``velocity``, ``acceleration`` and ``force`` limits that
        are set.
    """
    out = []
    for name, (spec, predicted) in signals.items():
        quantities = (
            ("force",) if name in ("f", "f_des") else ("stroke", "velocity", "acceleration")
        )
        for q in quantities:
            if q not in limits:
                continue
            value, t = peak(spec, n_fft, samples, fs, LIMIT_QUANTITIES[q].derivative)
            out.append(LimitPeak(q, name, value, float(limits[q]), _units(q, name), t,
                                 record_start_s, predicted))  # fmt: skip
    return out


def limit_refusal(
    peaks: list[LimitPeak],
    *,
    peak: float | None = None,
    peak_unit: str = "N",
    peak_name: str = "peak force",
    scale: float = 1.0,
    scaled: str = "the history",
) -> LimitRefusal | None:
    """The refusal of a drive (or a record) over any limit, None within them all.

    Every peak is linear in the drive (the prediction too: the models are linear), so
    the factor is :func:`~forcetune.rig.limits.largest_scale` over every limit checked.

    Parameters
    ----------
    peaks : list of LimitPeak
    peak : float, optional
        The record's peak (the drive's desired force), in ``peak_unit``.
    peak_unit, peak_name : str
    scaled : str
        What the factor multiplies, in words (``the history``; ``the record`` of a hybrid
        test's ground motion).
    scale : float
        The ``--scale`` the record was loaded with: the ``--scale`` that passes is this
        times the factor.
    """
    over = sorted((p for p in peaks if not p.ok), key=lambda p: p.margin)
    if not over:
        return None
    factor = largest_scale((p.value, p.limit) for p in peaks)
    return LimitRefusal(
        tuple(
            LimitExceeded(p.quantity, p.value, p.limit, p.unit,
                          {"signal": p.signal, "time_s": p.time_s,
                           "time_from_record_start_s": p.time_s - p.record_start_s,
                           "predicted": p.predicted})
            for p in over
        ),
        factor,
        scaled,
        peak,
        peak_unit,
        peak_name,
        f"--scale {at_most(scale * factor):.4g} multiplies the file's values by that",
    )


def refuse_over_limits(
    peaks: list[LimitPeak],
    what: str = "the drive",
    *,
    peak: float | None = None,
    peak_unit: str = "N",
    peak_name: str = "peak force",
    scale: float = 1.0,
    scaled: str = "the history",
) -> None:
    """Raise for a drive over any limit, naming every limit exceeded (worst first) and
    the largest factor the record could be multiplied by to pass them all
    (:func:`limit_refusal`; the other parameters are its).

    Raises
    ------
    InputError
        ``<what> exceeds the rig's limits: <each exceeded>; scale the history by at
        most K (peak force P) to pass every limit (--scale S multiplies the file's values
        by that)``, with the refusal's
        :meth:`~forcetune.rig.limits.LimitRefusal.details`.
    """
    refusal = limit_refusal(peaks, peak=peak, peak_unit=peak_unit, peak_name=peak_name,
                            scale=scale, scaled=scaled)  # fmt: skip
    if refusal is not None:
        over = sorted((p for p in peaks if not p.ok), key=lambda p: p.margin)
        raise InputError(
            f"{what} exceeds the rig's limits: {'; '.join(p.describe() for p in over)};"
            f" {refusal.remedy()}",
            details=refusal.details(),
        )
