"""How far a force is from the desired one over the record.

The RTHS benchmark's indices (:mod:`forcetune.verify.tracking`, as ``verify`` scores its
random force): ``J1`` the delay maximising the cross-correlation, ``J2`` the RMS error
and ``J3`` the peak error, both normalised by the desired force.  ``J2`` is split by
Parseval's theorem over the record (no window) into the error in the band (from DC to the
band's top, what a drive controls) and outside it, ``J2^2 = in_band^2 + out_of_band^2``.

Against a measured force the error includes the load cell's noise: ``noise_floor`` is
the ``J2`` a force with no other error would score (the noise's RMS over the desired
force's), and ``noise_floor_in_band`` its share in the band.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from forcetune.verify.tracking import TrackingIndices, tracking_indices


@dataclass(frozen=True)
class ForceError:
    """Force tracking over a record.

    Attributes
    ----------
    indices : TrackingIndices
        J1 (``delay_ms``), J2 (``nrms_error``), J3 (``peak_error``) and their aligned
        versions.
    in_band, out_of_band : float
        The parts of J2 from DC to the band's top and above it.
    band_top_hz : float
    noise_floor, noise_floor_in_band : float, optional
        J2 of the sensor noise alone, over all frequencies and within the band.
    """

    indices: TrackingIndices
    in_band: float
    out_of_band: float
    band_top_hz: float
    noise_floor: float | None = None
    noise_floor_in_band: float | None = None

    @property
    def j2(self) -> float:
        """J2."""
        return self.indices.nrms_error

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the indices flattened, J1-J3 named)."""
        i = self.indices
        return {
            "J1_delay_ms": i.delay_ms,
            "J2_nrms_error": i.nrms_error,
            "J3_peak_error": i.peak_error,
            "J2_in_band": self.in_band,
            "J2_out_of_band": self.out_of_band,
            "band_top_hz": self.band_top_hz,
            "noise_floor": self.noise_floor,
            "noise_floor_in_band": self.noise_floor_in_band,
            "J2_aligned": i.nrms_error_aligned,
            "J3_aligned": i.peak_error_aligned,
            "correlation": i.correlation,
            "rms_desired_N": i.rms_desired,
            "peak_desired_N": i.peak_desired,
        }


def band_split(
    error: np.ndarray, reference_rms: float, fs: float, band_top_hz: float
) -> tuple[float, float]:
    """RMS of ``error`` from DC to ``band_top_hz`` and above it, over ``reference_rms``.

    Exact by Parseval over the record (the two add in quadrature to the whole RMS).
    """
    n = error.size
    spec = np.fft.rfft(error)
    power = np.abs(spec) ** 2
    weight = np.full(spec.size, 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    f = np.fft.rfftfreq(n, 1.0 / fs)
    total = weight * power / n**2  # mean square contributions
    inside = f <= band_top_hz
    return (
        math.sqrt(float(np.sum(total[inside]))) / reference_rms,
        math.sqrt(float(np.sum(total[~inside]))) / reference_rms,
    )


def force_error(
    f: np.ndarray,
    f_des: np.ndarray,
    sample_rate_hz: float,
    band_top_hz: float,
    noise_rms: float | None = None,
    source: str = "force",
) -> ForceError:
    """Tracking of ``f`` against ``f_des`` over a record (see the module docstring).

    Parameters
    ----------
    f, f_des : ndarray, shape (n,)
        Force and desired force over the record, N.
    sample_rate_hz : float
    band_top_hz : float
    noise_rms : float, optional
        RMS of the sensor noise in ``f`` (white), N; gives the noise floors.
    source : str
        For messages.
    """
    idx = tracking_indices(f, f_des, sample_rate_hz, periodic=False, source=source)
    rms = idx.rms_desired
    inside, outside = band_split(
        np.asarray(f) - np.asarray(f_des), rms, sample_rate_hz, band_top_hz
    )
    floor = floor_in = None
    if noise_rms is not None:
        floor = noise_rms / rms
        floor_in = floor * math.sqrt(min(1.0, 2.0 * band_top_hz / sample_rate_hz))
    return ForceError(idx, inside, outside, float(band_top_hz), floor, floor_in)
