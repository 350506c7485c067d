"""Amplitude spectra of a multisine: the relative amplitude of each excited line.

For a position signal the named shapes keep one quantity's amplitude constant per line:
``flat`` (or ``displacement``) constant displacement, ``velocity`` constant velocity
(amplitude proportional to 1/f), ``acceleration`` constant acceleration (1/f^2).  For a
force signal the same power laws apply to the force amplitude.  A user array gives one
amplitude per line, or a table of (frequency, amplitude) interpolated at the lines.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from forcetune.errors import InputError
from forcetune.number_text import parse_number

if TYPE_CHECKING:
    from forcetune.excitation.multisine import Multisine

SHAPES = {"flat": 0, "displacement": 0, "velocity": 1, "acceleration": 2}

#: Lowest level a drawn amplitude spectrum shows, relative to the weakest excited line
#: (``excite --plot`` and the report).  The other bins of a periodic signal are rounding
#: noise (1e-13 to 1e-16 of the peak): drawn at their true level they would stretch a log
#: axis over 16 decades and flatten the lines.
SPECTRUM_FLOOR = 1e-3


@dataclass(frozen=True)
class PeriodSpectrum:
    """The amplitude spectrum of one measured period, as it is drawn.

    Attributes
    ----------
    f_hz : ndarray, shape (n,)
        Bins above 0 Hz up to 2.5 times the highest line (or Nyquist), Hz.
    amplitude : ndarray, shape (n,)
        Amplitude of each bin in the signal's unit, raised to ``floor`` where below it.
    excited : ndarray of bool, shape (n,)
        The excited lines.
    floor : float
        :data:`SPECTRUM_FLOOR` times the weakest excited line.
    """

    f_hz: np.ndarray
    amplitude: np.ndarray
    excited: np.ndarray
    floor: float

    #: Legend text of the bins that are not excited.
    OTHER_LABEL = f"other bins (drawn at {SPECTRUM_FLOOR:g} of the weakest line where below)"


def period_spectrum(ms: Multisine) -> PeriodSpectrum:
    """The amplitude spectrum of one measured period of ``ms``, floored for drawing."""
    one = ms.signal()[ms.measured_start : ms.measured_start + ms.period_samples]
    spec = np.abs(np.fft.rfft(one)) * 2 / ms.period_samples
    f = np.arange(spec.size) * ms.frequency_resolution_hz
    keep = (f > 0) & (f <= min(f[-1], 2.5 * ms.frequencies_hz[-1]))
    lines = spec[ms.lines]
    weakest = float(np.min(lines[lines > 0])) if np.any(lines > 0) else float(spec.max())
    floor = SPECTRUM_FLOOR * weakest
    excited = np.zeros(spec.size, dtype=bool)
    excited[ms.lines] = True
    return PeriodSpectrum(f[keep], np.maximum(spec[keep], floor), excited[keep], floor)


def relative_amplitudes(frequencies_hz: np.ndarray, shape: str | np.ndarray = "flat") -> np.ndarray:
    """Relative line amplitudes for a named shape or a user array.

    Parameters
    ----------
    frequencies_hz : ndarray, shape (K,)
        Line frequencies, Hz.
    shape : str or array_like
        A name from :data:`SHAPES`; or an array of shape (K,) with one amplitude per line;
        or an array of shape (M, 2) of (frequency in Hz, amplitude) rows, interpolated
        linearly at the lines (which must lie inside the table's frequency range).

    Returns
    -------
    ndarray, shape (K,)
        Non-negative amplitudes normalised to a maximum of 1 (their scale is set later by
        the peak or RMS target).

    Raises
    ------
    InputError
        Unknown shape name, wrong length, lines outside the table, negative or non-finite
        amplitudes, or all amplitudes zero.
    """
    f = np.asarray(frequencies_hz, dtype=float)
    if isinstance(shape, str):
        if shape not in SHAPES:
            choices = ", ".join(SHAPES)
            raise InputError(f"unknown amplitude shape {shape!r}; choose one of {choices}")
        a = f ** (-SHAPES[shape])
    else:
        table = np.asarray(shape, dtype=float)
        if table.ndim == 1:
            if table.size != f.size:
                raise InputError(
                    f"amplitude array has {table.size} values but the grid has {f.size} lines"
                )
            a = table
        elif table.ndim == 2 and table.shape[1] == 2:
            order = np.argsort(table[:, 0])
            tf, ta = table[order, 0], table[order, 1]
            if not np.all(np.isfinite(table)):
                raise InputError("amplitude table has non-finite values")
            if f.min() < tf[0] * (1 - 1e-12) or f.max() > tf[-1] * (1 + 1e-12):
                raise InputError(
                    f"amplitude table covers {tf[0]:g}-{tf[-1]:g} Hz but the lines span"
                    f" {f.min():g}-{f.max():g} Hz"
                )
            a = np.interp(f, tf, ta)
        else:
            raise InputError("amplitudes must be one value per line or (frequency, amplitude) rows")
    if not np.all(np.isfinite(a)):
        raise InputError("amplitudes must be finite")
    if np.any(a < 0):
        raise InputError(f"amplitudes must not be negative (found {a.min():g})")
    if not np.any(a > 0):
        raise InputError("all amplitudes are zero")
    return a / a.max()


def load_amplitudes(path) -> np.ndarray:
    """Read a user amplitude spectrum from a text file.

    The file holds one amplitude per line (one per excited line, in order), or two
    columns ``frequency_hz, amplitude``; commas or white space separate columns and a
    non-numeric first row is taken as a header.

    Returns
    -------
    ndarray, shape (K,) or (M, 2)

    Raises
    ------
    InputError
        If the file is missing or a cell is not a number (the message names the line).
    """

    from forcetune.fileio import regular_file

    p = regular_file(path, "amplitude file")
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"amplitude file {p} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"amplitude file {p} is not readable ({exc})") from None
    rows = []
    for i, line in enumerate(text.splitlines(), start=1):
        cells = line.replace(",", " ").split()
        if not cells or cells[0].startswith("#"):
            continue
        try:
            rows.append([parse_number(c) for c in cells])
        except ValueError:
            if not rows and i == 1:
                continue
            raise InputError(f"{p}, line {i}: not a number: {line.strip()!r}") from None
    if not rows:
        raise InputError(f"amplitude file {p} holds no values")
    widths = {len(r) for r in rows}
    if len(widths) != 1 or widths.pop() not in (1, 2):
        raise InputError(
            f"{p}: every row must have 1 value (amplitude) or 2 (frequency, amplitude)"
        )
    a = np.asarray(rows)
    return a[:, 0] if a.shape[1] == 1 else a
