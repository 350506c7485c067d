"""The band a drive controls, and the roll-off of the command above it.

Below the band's top the drive makes the predicted force equal the desired one; above it
the command is rolled off to zero by a zero-phase raised cosine between the top ``f_hi``
and ``f_end`` (twice the top by default), so that no model is inverted where nothing was
measured and the command stays smooth.  Zero phase: the roll-off adds no delay (the drive
is computed offline), at the price of a response that starts before the record (the lead
holds it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from forcetune.errors import InputError

#: Default end of the roll-off, as a multiple of the band's top.
ROLLOFF_FACTOR = 2.0
#: Highest roll-off end, as a fraction of the sample rate.
MAX_ROLLOFF_FRACTION = 0.45


@dataclass(frozen=True)
class DriveBand:
    """The controlled band.

    Attributes
    ----------
    f_lo_hz, f_hi_hz : float
        Band of the model the drive relies on, Hz (from the measured inner-loop FRF);
        the drive is computed from DC, the inner loop being a position loop whose
        gain at DC the model holds.
    rolloff_end_hz : float
        Where the command's roll-off reaches zero, Hz.
    """

    f_lo_hz: float
    f_hi_hz: float
    rolloff_end_hz: float

    def rolloff(self, f_hz: np.ndarray) -> np.ndarray:
        """``R(f)``: 1 up to the band's top, raised cosine to 0 at ``rolloff_end_hz``."""
        f = np.asarray(f_hz, dtype=float)
        x = np.clip((f - self.f_hi_hz) / (self.rolloff_end_hz - self.f_hi_hz), 0.0, 1.0)
        return 0.5 * (1 + np.cos(np.pi * x))

    def to_dict(self) -> dict[str, float]:
        """JSON-ready form."""
        return {"band_hz": [self.f_lo_hz, self.f_hi_hz], "rolloff_end_hz": self.rolloff_end_hz}


def drive_band(
    model_band_hz: tuple[float, float],
    sample_rate_hz: float,
    band_hz: tuple[float, float] | None = None,
    rolloff_end_hz: float | None = None,
) -> DriveBand:
    """The band of a drive: the model's, or a part of it.

    Raises
    ------
    InputError
        A band outside the model's, not increasing, or a roll-off end not between the
        band's top and :data:`MAX_ROLLOFF_FRACTION` of the rate.
    """
    lo_m, hi_m = (float(v) for v in model_band_hz)
    lo, hi = (lo_m, hi_m) if band_hz is None else (float(v) for v in band_hz)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
        raise InputError(f"band {lo:g}-{hi:g} Hz is not an increasing pair of frequencies")
    tol = 1e-9 * max(hi_m, 1.0)
    if lo < lo_m - tol or hi > hi_m + tol:
        raise InputError(f"band {lo:g}-{hi:g} Hz is outside the model's band {lo_m:g}-{hi_m:g} Hz")
    top = MAX_ROLLOFF_FRACTION * sample_rate_hz
    end = min(ROLLOFF_FACTOR * hi, top) if rolloff_end_hz is None else float(rolloff_end_hz)
    if not (math.isfinite(end) and hi < end <= top + 1e-9):
        raise InputError(
            f"the roll-off end {end:g} Hz must lie above the band's top {hi:g} Hz and at most"
            f" {top:g} Hz ({MAX_ROLLOFF_FRACTION:g} of the rate)"
        )
    return DriveBand(lo, hi, end)
