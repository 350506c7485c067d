"""The robust design: filter families for a rig, and the search over the designed delay.

:func:`controller_bases` chooses the families of :mod:`forcetune.compensator.synthesis`
from the identified rig:

* ``G_r = N_r / (M(z) B(z))``: the identified structure's poles ``M`` (a force command
  that tracks through a lightly damped structure must hold its resonance; the measured
  ``x_st`` path need not) and a second-order Butterworth roll-off ``B`` at four times the
  band's top; the FIR numerator long enough to hold the designed delay and 24 taps more;
* ``G_y = N_y / B(z)``: the ``x_st`` path, a FIR predictor rolled off like ``G_r``, as long
  as the inner loop's low-frequency delay and 16 taps more;
* ``G_f = N_f / (M(z) B(z))`` when the measured force is fed back: its gain concentrated at
  the structure's resonance, where the spring makes the force least sensitive to the
  command (``physics.md`` section 6).

:func:`search_designed_delay` designs for a few designed delays from the inner loop's
low-frequency delay up (each started from the last one's loop) and keeps the shortest that
tracks within a few per cent of the best.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from forcetune.compensator.filter_basis import FilterBasis
from forcetune.compensator.plant_set import PlantSet
from forcetune.compensator.synthesis import (
    ControllerBases,
    Requirements,
    Synthesis,
    synthesise,
)
from forcetune.compensator.zpoly import bilinear
from forcetune.sysid.model import InnerLoopModel, StructureModel

#: Roll-off of every filter: a second-order Butterworth at this multiple of the band's top
#: (below 0.4 times the rate).
ROLLOFF_FACTOR = 4.0
#: FIR taps beyond the designed delay (G_r) and the inner loop's delay (G_y, G_f).
EXTRA_TAPS_R = 24
EXTRA_TAPS_FEEDBACK = 16
#: Most FIR taps of the feedback filters (a predictor longer than this gains nothing the
#: orthonormal basis can use, and each tap costs every program of the synthesis).
MAX_TAPS_FEEDBACK = 32
#: Designed delays tried, in steps above the inner loop's low-frequency delay (the second
#: only when the first misses the nominal or the robust spec).
DELAY_STEPS = (1.0, 3.0)
#: A longer designed delay is kept only if it tracks this much better.
DELAY_PREFERENCE = 0.05


#: The FIR taps are at most this many band tops apart in frequency (a tap every
#: ``fs / (TAP_BANDS f_top)`` samples, at least every sample).
TAP_BANDS = 40.0


def tap_spacing(sample_rate_hz: float, band_top_hz: float) -> int:
    """Samples between FIR taps: 1 at 1 kHz on a 20 Hz band, 5 at 4096 Hz."""
    return max(1, int(sample_rate_hz / (TAP_BANDS * band_top_hz)))


def low_frequency_delay(inner_loop: InnerLoopModel) -> float:
    """Group delay of an inner-loop model at low frequency (0.05-0.1 Hz), s."""
    f = np.array([0.05, 0.1])
    phase = np.unwrap(np.angle(inner_loop.response(f)))
    return float(max(-(phase[1] - phase[0]) / (2 * np.pi * (f[1] - f[0])), 0.0))


def _butterworth(corner_hz: float, sample_rate_hz: float) -> np.ndarray:
    from scipy.signal import butter

    _, den = butter(2, corner_hz / (sample_rate_hz / 2))
    return np.asarray(den, dtype=float)


def controller_bases(
    structure: StructureModel,
    plants: PlantSet,
    designed_delay_s: float,
    inner_loop_delay_s: float,
    force_feedback: bool,
) -> ControllerBases:
    """The filter families for a designed delay (see the module docstring)."""
    grid = plants.grid
    fs, f = grid.sample_rate_hz, grid.f_hz
    rolloff = _butterworth(min(ROLLOFF_FACTOR * grid.band_hz[1], 0.4 * fs), fs)
    _, m_den = bilinear([1.0], [structure.m_st, structure.c_st, structure.k_st], fs)
    resonant = np.convolve(np.asarray(m_den) / m_den[0], rolloff)
    hx, hf = np.abs(plants.x_st_per_x_cmd[0]), np.abs(plants.force_per_x_cmd[0])
    spacing = tap_spacing(fs, grid.band_hz[1])
    taps_r = math.ceil(max(designed_delay_s, 0.0) * fs / spacing) + EXTRA_TAPS_R
    taps_fb = min(
        math.ceil(max(inner_loop_delay_s, 0.0) * fs / spacing) + EXTRA_TAPS_FEEDBACK,
        MAX_TAPS_FEEDBACK,
    )
    return ControllerBases(
        g_r=FilterBasis.build(resonant, taps_r, f, hf, fs, "m/N", spacing),
        g_y=FilterBasis.build(rolloff, taps_fb, f, hx, fs, "m/m", spacing),
        g_f=FilterBasis.build(resonant, taps_fb, f, hf, fs, "m/N", spacing)
        if force_feedback
        else None,
    )


@dataclass(frozen=True, eq=False)
class DesignedDelaySearch:
    """The designs of a designed-delay search and the one kept.

    Attributes
    ----------
    chosen : Synthesis
    tried : list of Synthesis
        In the order tried (increasing delay).
    inner_loop_delay_s : float
        The inner loop's low-frequency delay the search started from, s.
    """

    chosen: Synthesis
    tried: list[Synthesis]
    inner_loop_delay_s: float


def search_designed_delay(
    structure: StructureModel,
    plants: PlantSet,
    requirements: Requirements,
    inner_loop_delay_s: float,
    force_feedback: bool,
    steps: tuple[float, ...] = DELAY_STEPS,
    stop_if_not_robust: bool = False,
) -> DesignedDelaySearch:
    """Robust designs for a few designed delays; the shortest within reach of the best.

    The delays are ``tau_lf + k * max(1 ms, tau_lf / 10)`` for ``k`` in ``steps``; a
    longer one is tried only while the last misses the nominal or the robust spec.
    ``stop_if_not_robust``: give up on the family as soon as a design ends its first
    phase outside the robust spec (see :func:`~forcetune.compensator.synthesis.synthesise`).
    """
    step = max(1e-3, 0.1 * inner_loop_delay_s)
    tried: list[Synthesis] = []
    start = None
    for k in steps:
        tau_d = inner_loop_delay_s + k * step
        bases = controller_bases(structure, plants, tau_d, inner_loop_delay_s, force_feedback)
        s = synthesise(
            plants, bases, requirements, tau_d, start=start, stop_if_not_robust=stop_if_not_robust
        )
        tried.append(s)
        start = s
        if s.nominal_fraction <= 1.0 and s.robust_fraction <= 1.0:
            break
        if stop_if_not_robust and s.robust_fraction > 1.0:
            break
    best = min(tried, key=lambda s: s.score())
    _, r_best, n_best = best.score()
    chosen = next(
        s
        for s in tried
        if s.score()[0] == best.score()[0]
        and s.score()[1] <= r_best * (1 + DELAY_PREFERENCE)
        and s.score()[2] <= max(n_best * (1 + DELAY_PREFERENCE), n_best + 0.02)
    )
    return DesignedDelaySearch(chosen, tried, inner_loop_delay_s)
