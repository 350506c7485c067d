"""Frequency grids: which DFT lines of one period a multisine excites.

A multisine with a period of ``N`` samples at ``fs`` can only excite the lines
``k * fs / N`` (``k = 1 ... N/2 - 1``).  The grids here pick those lines inside a band.

* ``full``: every line in the band;
* ``odd``: the odd lines only (even lines stay free, so even-order nonlinear distortion
  shows up there, and odd-order distortion does not land on even lines);
* ``random-odd``: the odd lines with one of every block of three consecutive odd lines
  dropped at random, leaving odd detection lines for odd-order distortion as well;
* ``quasi-log``: lines spaced by a constant ratio (rounded to the DFT grid, with
  at most one line per bin), for wide bands where a full grid wastes energy at high
  frequency.
"""

from __future__ import annotations

import numpy as np

from forcetune.errors import InputError

GRIDS = ("full", "odd", "random-odd", "quasi-log")


def line_bins(
    sample_rate_hz: float,
    period_samples: int,
    band_hz: tuple[float, float],
    grid: str = "full",
    ratio: float = 1.1,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Return the DFT bins (line indices) excited by a multisine grid.

    Parameters
    ----------
    sample_rate_hz : float
        Sample rate, Hz.
    period_samples : int
        Samples in one period; the frequency resolution is ``sample_rate_hz / period_samples``.
    band_hz : (float, float)
        ``(f_lo, f_hi)``, Hz, inclusive.
    grid : {"full", "odd", "random-odd", "quasi-log"}
        Grid type (see the module docstring).
    ratio : float
        Ratio between successive lines of the ``quasi-log`` grid (> 1).
    rng : numpy.random.Generator, optional
        Random source for ``random-odd``; required for that grid.

    Returns
    -------
    ndarray of int, shape (K,)
        Strictly increasing line indices ``k``; the line frequencies are
        ``k * sample_rate_hz / period_samples``.

    Raises
    ------
    InputError
        For a band above Nyquist or below one line, an unknown grid or no line left.
    """
    if grid not in GRIDS:
        raise InputError(f"unknown grid {grid!r}; choose one of {', '.join(GRIDS)}")
    f_lo, f_hi = (float(b) for b in band_hz)
    if not (np.isfinite(f_lo) and np.isfinite(f_hi)) or f_lo <= 0 or f_hi < f_lo:
        raise InputError(f"band [{f_lo:g}, {f_hi:g}] Hz is not a positive, increasing band")
    nyquist = sample_rate_hz / 2
    if f_hi >= nyquist:
        raise InputError(f"band top {f_hi:g} Hz is at or above Nyquist ({nyquist:g} Hz)")
    df = sample_rate_hz / period_samples
    if f_lo < df * (1 - 1e-9):
        raise InputError(
            f"band bottom {f_lo:g} Hz is below the first line ({df:g} Hz) of a"
            f" {period_samples / sample_rate_hz:g} s period; use a longer period"
        )
    k_lo = int(np.ceil(f_lo / df - 1e-9))
    k_hi = int(np.floor(f_hi / df + 1e-9))
    k_hi = min(k_hi, (period_samples - 1) // 2)
    if k_hi < k_lo:
        raise InputError(
            f"band [{f_lo:g}, {f_hi:g}] Hz holds no line of the {df:g} Hz grid; widen it or"
            " lengthen the period"
        )
    k = np.arange(k_lo, k_hi + 1)
    if grid == "odd":
        k = k[k % 2 == 1]
    elif grid == "random-odd":
        if rng is None:
            raise ValueError("random-odd grid needs a random generator")
        k = _drop_one_in_three(k[k % 2 == 1], rng)
    elif grid == "quasi-log":
        if not ratio > 1:
            raise InputError(f"quasi-log ratio must be greater than 1, got {ratio:g}")
        k = _quasi_log(k_lo, k_hi, ratio)
    if k.size == 0:
        raise InputError(
            f"no line left in [{f_lo:g}, {f_hi:g}] Hz after the {grid} grid; widen the band"
        )
    return k.astype(int)


def _drop_one_in_three(odd: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Drop one line at random from each complete block of three consecutive odd lines."""
    keep = np.ones(odd.size, dtype=bool)
    n_blocks = odd.size // 3
    drop = rng.integers(0, 3, size=n_blocks)
    keep[3 * np.arange(n_blocks) + drop] = False
    return odd[keep]


def _quasi_log(k_lo: int, k_hi: int, ratio: float) -> np.ndarray:
    """Lines ``k_{i+1} = max(k_i + 1, round(k_i * ratio))`` from ``k_lo`` up to ``k_hi``."""
    out = [k_lo]
    while True:
        nxt = max(out[-1] + 1, round(out[-1] * ratio))
        if nxt > k_hi:
            break
        out.append(nxt)
    return np.asarray(out)


def detection_lines(lines: np.ndarray, band_bins: tuple[int, int]) -> dict[str, np.ndarray]:
    """Non-excited lines inside the excited range, sorted by what they detect.

    Parameters
    ----------
    lines : ndarray of int
        Excited lines.
    band_bins : (int, int)
        First and last bin to consider (inclusive).

    Returns
    -------
    dict
        ``"even"``: non-excited even lines (even-order nonlinear distortion of an odd
        multisine); ``"odd"``: non-excited odd lines (odd-order distortion).  For a full
        grid both are empty.
    """
    k = np.arange(band_bins[0], band_bins[1] + 1)
    free = np.setdiff1d(k, lines)
    return {"even": free[free % 2 == 0], "odd": free[free % 2 == 1]}
