"""A record as read from its file: uniformly sampled values of one quantity, in SI.

Files give either a time column (CSV, NPZ, MAT) or a sample interval (PEER ``DT``,
an NPZ/MAT ``sample_rate_hz``).  :func:`uniform_time_base` turns a time column into a
rate, refusing what is not one uniform clock: time that goes back or repeats, a gap,
or sampling too irregular to be a clock rounded for printing.  Nothing is interpolated.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.errors import InputError

#: A step longer than this many sample intervals is a gap.
GAP_FACTOR = 1.5
#: Largest distance of a time stamp from the uniform grid, in sample intervals, that is
#: taken for rounding when the times were printed (larger: irregular sampling).
JITTER_TOLERANCE = 0.25
QUANTITIES = ("force", "acceleration")


@dataclass(frozen=True, eq=False)
class Sampled:
    """Uniformly sampled values of one quantity, as a file held them.

    Attributes
    ----------
    values : ndarray of float64, shape (n,)
        In SI (N for a force, m/s^2 for an acceleration).
    sample_rate_hz : float
    quantity : {"force", "acceleration"}
    source : str
        File name, for messages and provenance.
    format : str
        ``csv``, ``npz``, ``mat``, ``at2`` or ``bundled``.
    t0_s : float
        Time of the first sample in the file's own time base, s.
    sha256 : str, optional
        Of the file.
    unit : str
        The file's unit of the values (before conversion to SI).
    header : dict
        What the file says about itself (PEER header lines, column names).
    """

    values: np.ndarray
    sample_rate_hz: float
    quantity: str
    source: str
    format: str
    t0_s: float = 0.0
    sha256: str | None = None
    unit: str = ""
    header: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "values", np.asarray(self.values, dtype=np.float64))
        if self.quantity not in QUANTITIES:
            raise ValueError(f"unknown quantity {self.quantity!r}")
        if self.values.ndim != 1:
            raise InputError(f"{self.source}: the record must be one column of values")
        if self.values.size < 2:
            raise InputError(f"{self.source}: {self.values.size} sample(s); a record needs 2")
        bad = ~np.isfinite(self.values)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(
                f"{self.source}: sample {i} (t = {self.t0_s + i / self.sample_rate_hz:.6g} s)"
                f" is {self.values[i]!r}; a record with gaps cannot be played"
            )
        fs = self.sample_rate_hz
        if not (math.isfinite(fs) and fs > 0):
            raise InputError(f"{self.source}: sample rate {fs!r} Hz is not positive")

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.values.size)

    @property
    def duration_s(self) -> float:
        """``n / sample_rate_hz``, s."""
        return self.n / self.sample_rate_hz


def uniform_time_base(
    t: np.ndarray, source: str, where: Callable[[int], str] | None = None
) -> tuple[float, float]:
    """Sample rate and start time of a time column, if it is one uniform clock.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time of each sample, s.
    source : str
        File name, for messages.
    where : callable, optional
        ``where(i)`` names sample ``i`` in the file (``"line 14"``); default ``sample i``.

    Returns
    -------
    sample_rate_hz, t0_s : float

    Raises
    ------
    InputError
        Fewer than 2 samples; time that does not increase (naming the sample and both
        times); a gap (a step over :data:`GAP_FACTOR` intervals, with its length and
        how many samples are missing); stamps further than :data:`JITTER_TOLERANCE`
        intervals from a uniform grid.
    """
    t = np.asarray(t, dtype=float)
    name = where or (lambda i: f"sample {i}")
    if t.size < 2:
        raise InputError(f"{source}: {t.size} sample(s); a record needs 2")
    step = np.diff(t)
    back = np.flatnonzero(step <= 0)
    if back.size:
        i = int(back[0]) + 1
        what = "repeats" if step[i - 1] == 0 else "goes back"
        raise InputError(
            f"{source}: {name(i)}: time {what} (t = {t[i]:.9g} s after {t[i - 1]:.9g} s);"
            " the time column must increase"
        )
    dt = float(np.median(step))
    gaps = np.flatnonzero(step > GAP_FACTOR * dt)
    if gaps.size:
        i = int(gaps[0])
        missing = round(step[i] / dt) - 1
        raise InputError(
            f"{source}: {name(i + 1)}: a gap of {step[i]:.6g} s after t = {t[i]:.9g} s"
            f" (about {missing} sample(s) missing at {1 / dt:.6g} Hz); a record with gaps"
            " cannot be played"
        )
    dt = float((t[-1] - t[0]) / (t.size - 1))
    off = np.abs(t - (t[0] + dt * np.arange(t.size)))
    i = int(np.argmax(off))
    if off[i] > JITTER_TOLERANCE * dt:
        raise InputError(
            f"{source}: {name(i)}: t = {t[i]:.9g} s is {off[i] / dt:.2f} sample intervals off"
            f" a uniform {1 / dt:.6g} Hz clock; the record is not uniformly sampled"
        )
    return 1.0 / dt, float(t[0])
