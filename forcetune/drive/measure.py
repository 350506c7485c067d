"""A run of a drive, measured from its log.

The log (any layout :func:`forcetune.logs.open_log` reads) must hold the drive as it was
played (``x_cmd`` for a position drive, ``f_des`` for a force drive) and the load cell
``f``, on one clock at the drive's rate.  The drive is found in the played signal by
cross-correlation (the log may start before it); it is the drive if the correlation is
at least :data:`MIN_CORRELATION` and its amplitude within :data:`GAIN_TOLERANCE` of the
drive's, and the log must hold all of it without a gap.  Anything else means the log is
not of this drive, and is refused.

The load cell's noise is estimated from the measured force above the drive's roll-off,
where the drive has no content (white noise assumed): its RMS gives the noise floors of
the error (:mod:`forcetune.drive.force_error`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft, rfftfreq

from forcetune.drive.drive import Drive
from forcetune.drive.force_error import ForceError, force_error
from forcetune.errors import InputError
from forcetune.logs import Log

#: Smallest normalised correlation of the played signal with the drive.
MIN_CORRELATION = 0.999
#: Largest relative difference of the played amplitude from the drive's.
GAIN_TOLERANCE = 0.01
#: Top of the band the noise is estimated over, as a fraction of the sample rate.
NOISE_TOP_FRACTION = 0.45


@dataclass(frozen=True, eq=False)
class DriveRun:
    """What one run of a drive did.

    Attributes
    ----------
    force : ndarray, shape (samples,)
        Measured force over the drive, N.
    played : ndarray, shape (samples,)
        The drive as logged.
    start_index : int
        Log sample where the drive starts.
    correlation : float
        Normalised correlation of ``played`` with the drive.
    amplitude : float
        Least-squares scale of ``played`` over the drive (1: as written).
    noise_rms : float
        Estimated RMS of the load cell's noise, N.
    error : ForceError
        Over the record, with the noise floors.
    source : str
        The log's name.
    sha256 : str, optional
    """

    force: np.ndarray
    played: np.ndarray
    start_index: int
    correlation: float
    amplitude: float
    noise_rms: float
    error: ForceError
    source: str
    sha256: str | None = None

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "log": {"file": self.source, "sha256": self.sha256},
            "start_index": self.start_index,
            "correlation": self.correlation,
            "amplitude": self.amplitude,
            "noise_rms_N": self.noise_rms,
            **self.error.to_dict(),
        }


def locate(
    played: np.ndarray, drive: np.ndarray, source: str, name: str
) -> tuple[int, float, float]:
    """Where ``drive`` starts in ``played``, the correlation there and the amplitude.

    Raises
    ------
    InputError
        A log shorter than the drive, or no place where it matches (see the module
        docstring).
    """
    n, m = drive.size, played.size
    if m < n:
        raise InputError(
            f"{source}: {name} holds {m} samples but the drive has {n}: the log does not"
            " contain the whole drive"
        )
    bad = ~np.isfinite(played)
    if bad.any():
        played = np.where(bad, 0.0, played)
    size = next_fast_len(m + n, real=True)
    cross = irfft(rfft(played, size) * np.conj(rfft(drive, size)), size)[: m - n + 1]
    energy = np.concatenate([[0.0], np.cumsum(played**2)])
    window = energy[n:] - energy[: m - n + 1]
    norm = math.sqrt(float(np.sum(drive**2))) * np.sqrt(np.maximum(window, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = np.where(norm > 0, cross / norm, 0.0)
    k = int(np.argmax(corr))
    rho = float(corr[k])
    if rho < MIN_CORRELATION:
        raise InputError(
            f"{source}: the log does not contain the drive: its {name} matches the drive at"
            f" best with correlation {rho:.4f} (sample {k}; {MIN_CORRELATION} needed)"
        )
    amplitude = float(cross[k] / np.sum(drive**2))
    if abs(amplitude - 1) > GAIN_TOLERANCE:
        raise InputError(
            f"{source}: the drive was played at {amplitude:.4g} times its amplitude (the log"
            " is of a scaled drive, not of this one)"
        )
    if bad[k : k + n].any():
        i = int(np.flatnonzero(bad[k : k + n])[0])
        raise InputError(
            f"{source}: {name} has missing samples during the drive (from sample {k + i})"
        )
    return k, rho, amplitude


def noise_rms(force: np.ndarray, sample_rate_hz: float, above_hz: float) -> float:
    """RMS of white noise in ``force`` estimated from its spectrum above ``above_hz``, N."""
    n = force.size
    spec = rfft(force - np.mean(force))
    f = rfftfreq(n, 1.0 / sample_rate_hz)
    sel = (f > above_hz) & (f <= NOISE_TOP_FRACTION * sample_rate_hz)
    if not sel.any():
        return float("nan")
    return math.sqrt(float(np.mean(np.abs(spec[sel]) ** 2)) / n)


def measure_run(log: Log, drive: Drive) -> DriveRun:
    """Measure a logged run of ``drive`` (see the module docstring).

    Raises
    ------
    InputError
        A log of another mode or rate, without the signals, not containing the drive,
        or with gaps in the force during it.
    """
    name = drive.signal_name
    src = log.name
    mode = log.mode
    if mode is not None and mode != drive.kind:
        raise InputError(
            f"{src}: a {mode}-mode log, but the drive is a {drive.kind} drive ({name});"
            f" play it in {drive.kind} mode"
        )
    fs, _, (played, f) = log.aligned([name, "f"])
    if abs(fs - drive.sample_rate_hz) > 1e-6 * drive.sample_rate_hz:
        raise InputError(
            f"{src}: logged at {fs:g} Hz but the drive is sampled at {drive.sample_rate_hz:g} Hz"
            " (a rate mismatch)"
        )
    k, rho, amp = locate(played, drive.signal, src, name)
    n = drive.layout.samples
    force = f[k : k + n]
    if not np.all(np.isfinite(force)):
        i = int(np.flatnonzero(~np.isfinite(force))[0])
        raise InputError(
            f"{src}: f has missing samples during the drive (at {i / fs:.3f} s of the drive);"
            " a run with gaps cannot be scored"
        )
    sigma = noise_rms(force, fs, drive.band.rolloff_end_hz)
    rec = drive.layout.record_slice
    err = force_error(force[rec], drive.record, fs, drive.band.f_hi_hz,
                      sigma if math.isfinite(sigma) else None, source=src)  # fmt: skip
    return DriveRun(force, played[k : k + n], k, rho, amp, sigma, err, src, log.sha256)
