"""The force histories of a verification: a multisine over the band and a random force.

Both are :class:`~forcetune.excitation.Multisine` definitions of kind ``force``, so the
simulator attaches them to their logs and the FRF estimator finds them there:

* :func:`force_multisine`: a multisine with a flat amplitude spectrum on every DFT line
  of the band (the identification grid, so ``f/f_des`` is measured exactly as
  identification measures FRFs), Schroeder phases by default: what limits a force test
  is not the force's own peak but the piston's velocity, acceleration and stroke, whose
  crest factors a search minimising the force's crest factor does not lower.  On the
  paper rig Schroeder phases allow about as much force RMS within those limits as the
  optimised ones (82 against 73 N RMS in case 1, 83 against 107 N in case 2, at 100 % of
  the limits) without the search's second or two;
* :func:`random_force`: one realisation of band-limited Gaussian noise, a record of
  ``period_s`` whose DFT lines in the band carry independent complex Gaussian amplitudes
  (Rayleigh magnitudes, uniform phases).  Played after transient periods it is a
  periodic steady state, so the time-domain indices of :mod:`forcetune.verify.tracking`
  need no window.  Its crest factor is that of Gaussian noise (3-4), unlike the
  multisine's (about 1.4), which is what the peak error J3 should see.

Both are designed at a peak of 1 N; :func:`scaled` sets the force.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from forcetune.excitation import Multisine, design_multisine, line_bins

#: Random starts of the crest-factor search (each takes ~1 s for 157 lines; the best
#: of two is within a few percent of forty).
PHASE_STARTS = 2


def force_multisine(
    sample_rate_hz: float,
    band_hz: tuple[float, float],
    *,
    period_s: float = 8.0,
    periods: int = 4,
    transient_periods: int = 2,
    seed: int = 0,
    phase_method: str = "schroeder",
) -> Multisine:
    """A flat force multisine over ``band_hz`` with a peak of 1 N.

    Parameters
    ----------
    sample_rate_hz : float
        The rig's outer rate, Hz.
    band_hz : (float, float)
        Band, Hz; every DFT line of the period inside it is excited.
    period_s : float
        Period, s (line spacing ``1 / period_s``).
    periods, transient_periods : int
        Measured periods and periods before them (the first carries the fade-in).
    seed : int
        Seed of the phase search.
    phase_method : {"schroeder", "optimised", "random"}
    """
    return design_multisine(
        sample_rate_hz=sample_rate_hz,
        period_s=period_s,
        band_hz=band_hz,
        kind="force",
        peak=1.0,
        periods=periods,
        transient_periods=transient_periods,
        fade_s=_fade(period_s, transient_periods),
        seed=seed,
        phase_method=phase_method,
        starts=PHASE_STARTS,
    )


def random_force(
    sample_rate_hz: float,
    band_hz: tuple[float, float],
    *,
    period_s: float = 16.0,
    transient_periods: int = 1,
    seed: int = 0,
) -> Multisine:
    """One period of band-limited Gaussian noise over ``band_hz``, peak 1 N.

    Parameters
    ----------
    sample_rate_hz : float
    band_hz : (float, float)
    period_s : float
        Length of the record that is analysed, s.
    transient_periods : int
        Copies played before it.
    seed : int
        Seed of the amplitudes and phases.
    """
    n = round(period_s * sample_rate_hz)
    lines = line_bins(sample_rate_hz, n, band_hz)
    rng = np.random.default_rng([seed, 1])
    # |complex Gaussian| is Rayleigh distributed; the phases are drawn by the design.
    amplitudes = rng.rayleigh(size=lines.size)
    return design_multisine(
        sample_rate_hz=sample_rate_hz,
        period_samples=n,
        band_hz=band_hz,
        shape=amplitudes,
        kind="force",
        peak=1.0,
        periods=1,
        transient_periods=transient_periods,
        fade_s=_fade(period_s, transient_periods),
        seed=seed,
        phase_method="random",
    )


def scaled(excitation: Multisine, peak_force: float) -> Multisine:
    """The excitation with its largest sample scaled to ``peak_force`` (N)."""
    factor = peak_force / excitation.peak
    return dataclasses.replace(excitation, amplitudes=excitation.amplitudes * factor)


def _fade(period_s: float, transient_periods: int) -> float:
    # The default 2 s fade, shortened to fit the transient periods of a short test.
    return min(2.0, 0.5 * period_s * transient_periods)
