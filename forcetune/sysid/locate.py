"""Where a multisine definition is in a recorded command, and which measured periods a log holds.

A log may start before the excitation file does (rest, mid-stroke offset), after it (a
logger started late), and end before the file does (a run stopped early, a truncated or
damaged file).  :func:`locate_excitation` correlates the recorded command with the
definition at every lag at which they overlap by at least the periods analysis needs --
lag 0 and lags that leave part of the file outside the log included -- and then counts
the measured periods that lie wholly inside the log.

A multisine is periodic, so the definition also matches the command a whole number of
periods away from where it was played; only the file's fades (and the rest around it)
tell the right lag from those.  Where they do not (a log that holds neither the start nor
the end of the file, or fades too short to stand out of the command's noise), the match is
ambiguous and refused: analysing the transient period as a measured one is the error this
module exists to rule out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft

from forcetune.errors import InputError
from forcetune.excitation import Multisine

#: Correlation between the command channel and the definition below which the excitation
#: is "not found": the command is a recorded copy of the file, so anything but a near-exact
#: match means the wrong file or a corrupted command channel.
MIN_CORRELATION = 0.95

#: Whole measured periods a log must hold (the noise is estimated from their scatter).
MIN_PERIODS = 2

#: A lag a whole number of periods from the best one whose misfit ``1 - rho^2`` is within
#: this factor of the best one's makes the location ambiguous.  A recorded command differs
#: from its file by rounding or noise, the same at every lag to about 1 % (the overlaps
#: hold >= 16 k samples), so a factor of 2 is far outside chance and still lets a fade of
#: a few samples decide.
AMBIGUITY_RATIO = 2.0

#: Misfit below which two lags are not told apart whatever their ratio (rounding).
MISFIT_FLOOR = 1e-12


@dataclass(frozen=True)
class ExcitationMatch:
    """Where a multisine definition was found in a command channel.

    Attributes
    ----------
    start : int
        Index, in the searched array, of the excitation file's first sample (negative
        if the array begins after it).
    correlation : float
        Normalised correlation of the array with the definition over their overlap.
    scale : float
        Least-squares gain from the definition to the recorded command (1 when the rig
        played the file as written).
    first_period : int
        Index, among the definition's measured periods, of the first one wholly inside
        the array.
    periods : int
        Measured periods wholly inside the array, from ``first_period`` on (the
        definition's ``periods`` when the log holds them all).
    missing_start : int
        Samples of the file up to the end of its measured periods that precede the array
        (the log started late), samples.
    missing_end : int
        Samples of the measured periods after the array's end (the log stopped early).
    """

    start: int
    correlation: float
    scale: float
    first_period: int = 0
    periods: int = 0
    missing_start: int = 0
    missing_end: int = 0

    def to_dict(self, sample_rate_hz: float) -> dict[str, float]:
        """JSON-ready form with the start (and what the log misses) also in seconds."""
        return {
            "start_sample": self.start,
            "start_s": self.start / sample_rate_hz,
            "correlation": self.correlation,
            "scale": self.scale,
            "first_whole_period": self.first_period,
            "whole_periods": self.periods,
            "missing_start_s": self.missing_start / sample_rate_hz,
            "missing_end_s": self.missing_end / sample_rate_hz,
        }

    def describe_missing(self, excitation: Multisine) -> str:
        """What of the excitation the log does not hold, in words ('' if nothing)."""
        fs = excitation.sample_rate_hz
        parts = []
        if self.missing_start:
            late = self.missing_start - excitation.measured_start
            parts.append(
                f"it starts {self.missing_start / fs:.3f} s into the excitation"
                + (f", {late / fs:.3f} s after its measured periods begin" if late > 0 else "")
            )
        if self.missing_end:
            end = excitation.measured_stop - self.missing_end
            parts.append(
                f"it ends {end / fs:.3f} s into the excitation, {self.missing_end / fs:.3f} s"
                " before its measured periods do"
            )
        return "; ".join(parts)


def _misfit(rho: np.ndarray) -> np.ndarray:
    """``1 - rho^2`` for a non-negative correlation, 1 for a negative one."""
    r = np.clip(rho, 0.0, 1.0)
    return 1.0 - r * r


def locate_excitation(
    command: np.ndarray,
    excitation: Multisine,
    *,
    min_correlation: float = MIN_CORRELATION,
    min_periods: int | None = None,
    source: str = "log",
) -> ExcitationMatch:
    """Find the excitation file in a recorded command channel.

    The array is correlated (by FFT) with the definition's signal at every lag at which
    at least ``min_periods`` periods of the file overlap the array, lag 0 included; each
    lag's correlation is the correlation coefficient of the overlapping parts (their
    means removed: the command's constant offset is the rig's mid-stroke position), so a
    log may start before or after the file does and end before it does.  The measured
    periods that lie wholly inside the array are then counted.

    Parameters
    ----------
    command : ndarray, shape (n,)
        The recorded command (``x_cmd`` for position runs, ``f_des`` for force runs).
    excitation : Multisine
    min_correlation : float
        Smallest normalised correlation accepted.
    min_periods : int, optional
        Whole measured periods the array must hold (default :data:`MIN_PERIODS`, or all
        of them for an excitation with fewer, such as one random-force record).
    source : str
        Name used in messages (the log file).

    Returns
    -------
    ExcitationMatch

    Raises
    ------
    InputError
        If the array is shorter than ``min_periods`` periods, no lag reaches
        ``min_correlation``, a lag a whole number of periods away fits about as well
        (the log does not show where the excitation starts), or fewer than
        ``min_periods`` measured periods lie wholly inside the array (the message says
        how much of the excitation is missing).
    """
    raw = np.asarray(command, dtype=float)
    ref = excitation.signal()
    fs = excitation.sample_rate_hz
    name = excitation.signal_name
    n_per = excitation.period_samples
    if min_periods is None:
        min_periods = min(MIN_PERIODS, excitation.periods)
    need = min_periods * n_per
    if raw.size < need:
        raise InputError(
            f"{source}: {name} is {raw.size / fs:.3f} s long: {min_periods} whole measured"
            f" periods of excitation {excitation.id} ({need / fs:g} s) are needed, of its"
            f" {excitation.periods} ({excitation.periods * n_per / fs:g} s)"
        )
    # Gaps (NaN, see Log.aligned) do not correlate; the measured periods are checked later.
    finite = np.isfinite(raw)
    x = raw - (np.median(raw[finite]) if finite.any() else 0.0)
    x[~finite] = 0.0
    n_x, n_r = x.size, ref.size
    # Lags (start of the file in the array) at which >= `need` samples of each overlap.
    lags = np.arange(need - n_r, n_x - need + 1)
    n_fft = next_fast_len(n_x + n_r, real=True)
    s_xr = irfft(rfft(x, n_fft) * np.conj(rfft(ref, n_fft)), n_fft)[lags % n_fft]
    # Sums and energies of the overlapping parts, from cumulative sums: the correlation
    # coefficient of each overlap, with its own offset removed (the command's offset is
    # the rig's mid-stroke position; the median above only keeps the sums well scaled).
    r_lo = np.maximum(0, -lags)
    r_hi = np.minimum(n_r, n_x - lags)
    n_ov = r_hi - r_lo

    def over(values: np.ndarray, shift: np.ndarray | int) -> np.ndarray:
        c = np.concatenate([[0.0], np.cumsum(values)])
        return c[r_hi + shift] - c[r_lo + shift]

    s_x, s_r = over(x, lags), over(ref, 0)
    cov = s_xr - s_x * s_r / n_ov
    var_x = over(x * x, lags) - s_x**2 / n_ov
    var_r = over(ref * ref, 0) - s_r**2 / n_ov
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.where((var_x > 0) & (var_r > 0), cov / np.sqrt(var_x * var_r), 0.0)
    best = int(np.argmax(rho))
    lag, r = int(lags[best]), float(rho[best])
    if not r >= min_correlation:
        raise InputError(
            f"{source}: excitation {excitation.id} not found in {name}: best correlation"
            f" {r:.3f} at t = {lag / fs:.3f} s (need >= {min_correlation:g}); wrong"
            " excitation file? (--excitation)"
        )
    # The same file whole periods earlier or later: only fades and rest tell them apart.
    misfit = _misfit(rho)
    others = np.arange(best % n_per, lags.size, n_per)
    others = others[others != best]
    close = others[misfit[others] <= AMBIGUITY_RATIO * misfit[best] + MISFIT_FLOOR]
    if close.size:
        alt = close[np.argmin(misfit[close])]
        k = abs(int(lags[alt]) - lag) // n_per
        raise InputError(
            f"{source}: where excitation {excitation.id} starts cannot be told from {name}:"
            f" it fits as well at t = {lag / fs:.3f} s as {k} whole period(s)"
            f" {'later' if lags[alt] > lag else 'earlier'} (misfit 1 - rho^2"
            f" {misfit[best]:.2g} and {misfit[alt]:.2g}); the log holds neither the start"
            " nor the end of the excitation, so its measured periods cannot be told from"
            " its transient ones"
        )
    m0 = lag + excitation.measured_start  # first measured sample in the array
    first = max(0, math.ceil(-m0 / n_per))
    stop = min(excitation.periods, (n_x - m0) // n_per)
    periods = max(0, stop - first)
    match = ExcitationMatch(
        lag,
        r,
        float(cov[best] / var_r[best]),
        first_period=first if periods else 0,
        periods=periods,
        missing_start=min(max(0, -lag), excitation.measured_stop),
        missing_end=max(0, lag + excitation.measured_stop - n_x),
    )
    if periods < min_periods:
        raise InputError(
            f"{source}: the log holds {periods} whole measured period(s) of excitation"
            f" {excitation.id}, at least {min_periods} are needed:"
            f" {match.describe_missing(excitation)}"
        )
    return match
