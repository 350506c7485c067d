"""How hard a force test may drive the rig: the peak force from the rig's limits.

A force test with perfect tracking moves the piston by ``x_p = (1/k_LC + S) f``; on a
lightly damped structure the resonance dominates (``S`` peaks at ``1 / (c_st w_n)``).
What the test really needs is computed from the rig's exact linear force-mode response
with the compensator in the loop (:func:`forcetune.simulator.force_frf`): for an
excitation scaled to a peak force of 1 N, the peaks of

* ``stroke``: ``x_p`` and ``x_cmd`` against ``limits.stroke``;
* ``velocity`` and ``acceleration``: ``dx_p/dt`` and ``d2x_p/dt2`` against theirs;
* ``force``: ``f`` against ``limits.force``;
* ``valve`` and ``spool``: ``u`` against ``limits.valve``, ``K_v u`` against
  ``servovalve.spool_limit``;
* ``adc_x_p``, ``adc_x_st``, ``adc_f``: the measured channels against their ADC ranges

(peaks of the 16x oversampled steady response with the fades,
:func:`~forcetune.excitation.response_extremes`).  Everything is linear in the force, so
the largest peak force keeping every quantity within ``fraction`` of its limit, on every
rig and compensator the test will run, follows directly.  The default fraction, one
half, leaves room for the noise, the start-up transient and the nonlinear rig.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from forcetune.compensator import Coefficients
from forcetune.errors import InputError
from forcetune.excitation import Multisine, response_extremes
from forcetune.rig import Rig
from forcetune.rig.limits import LimitExceeded, LimitRefusal, at_most, largest_scale
from forcetune.simulator import force_frf

#: Fraction of each limit a planned test may use.
LIMIT_FRACTION = 0.5

_CHANNELS = ("x_p", "x_cmd", "x_st", "f", "u")

#: How a test engineer reads each quantity: its name, and the unit it is printed in with
#: the factor from the SI value (the JSON keeps the quantity's key and SI unit).
SHOWN: dict[str, tuple[str, str, float]] = {
    "stroke": ("stroke", "mm", 1e3),
    "velocity": ("piston velocity", "mm/s", 1e3),
    "acceleration": ("piston acceleration", "m/s^2", 1.0),
    "force": ("force", "N", 1.0),
    "valve": ("valve command", "V", 1.0),
    "spool": ("spool travel", "% (of full opening)", 100.0),
    "adc_x_p": ("piston displacement ADC input", "mm", 1e3),
    "adc_x_st": ("structure displacement ADC input", "mm", 1e3),
    "adc_f": ("load cell ADC input", "N", 1.0),
}


@dataclass(frozen=True)
class LimitUse:
    """What a test needs of one limit, per newton of peak force.

    Attributes
    ----------
    quantity : str
        ``stroke``, ``velocity``, ``acceleration``, ``force``, ``valve``, ``spool``,
        ``adc_x_p``, ``adc_x_st`` or ``adc_f``.
    per_newton : float
        Peak of the quantity for a test scaled to 1 N peak force (its unit per N).
    limit : float
        The limit, in the quantity's unit.
    unit : str
    rig : str
    compensator : str
        ``compensated`` or ``baseline``.
    """

    quantity: str
    per_newton: float
    limit: float
    unit: str
    rig: str
    compensator: str

    @property
    def name(self) -> str:
        """The quantity in words (``piston velocity``), for messages."""
        return SHOWN.get(self.quantity, (self.quantity, "", 1.0))[0]

    def show(self, value: float) -> str:
        """``value`` (SI) in the unit a test engineer reads (``70 mm``), for messages."""
        _, unit, factor = SHOWN.get(self.quantity, ("", self.unit, 1.0))
        return f"{value * factor:.4g} {unit}"

    @property
    def where(self) -> str:
        """``rig, compensated`` or ``rig, C2 = 1``, for messages."""
        return f"{self.rig}, {'C2 = 1' if self.compensator == 'baseline' else 'compensated'}"

    def peak_force(self, fraction: float = LIMIT_FRACTION) -> float:
        """Largest peak force using at most ``fraction`` of the limit, N."""
        return fraction * self.limit / self.per_newton if self.per_newton > 0 else np.inf

    def used(self, peak_force: float) -> float:
        """Fraction of the limit used at ``peak_force``."""
        return self.per_newton * peak_force / self.limit


def limit_uses(
    rig: Rig, coefficients: Coefficients, excitation: Multisine, compensator: str
) -> list[LimitUse]:
    """What ``excitation``, scaled to 1 N peak, needs of each of ``rig``'s limits.

    Parameters
    ----------
    rig : Rig
    coefficients : Coefficients
        The compensator in the loop.
    excitation : Multisine
        A force excitation (any peak: the result is per newton of its sample peak).
    compensator : str
        Label recorded in the result.
    """
    scale = 1.0 / excitation.peak
    h = force_frf(rig, coefficients, excitation.frequencies_hz, _CHANNELS)
    ext = {c: response_extremes(excitation, h[c] * scale) for c in _CHANNELS}
    lim, sensors = rig.limits, rig.sensors
    candidates = [
        ("stroke", max(ext["x_p"]["value"], ext["x_cmd"]["value"]), lim.stroke, "m"),
        ("velocity", ext["x_p"]["rate"], lim.velocity, "m/s"),
        ("acceleration", ext["x_p"]["rate2"], lim.acceleration, "m/s^2"),
        ("force", ext["f"]["value"], lim.force, "N"),
        ("valve", ext["u"]["value"], lim.valve, "V"),
        ("spool", rig.servovalve.k_v * ext["u"]["value"], rig.servovalve.spool_limit, "1"),
        ("adc_x_p", ext["x_p"]["value"], sensors.x_p.adc_range, "m"),
        ("adc_x_st", ext["x_st"]["value"], sensors.x_st.adc_range, "m"),
        ("adc_f", ext["f"]["value"], sensors.f.adc_range, "N"),
    ]
    return [
        LimitUse(q, float(v), float(limit), unit, rig.name, compensator)
        for q, v, limit, unit in candidates
        if limit is not None
    ]


@dataclass(frozen=True)
class ForcePlan:
    """The peak force of a test and the limit that sets it.

    Attributes
    ----------
    peak_force : float
        Peak of ``f_des`` (largest sample), N.
    planned : bool
        True when chosen from the limits, False when given.
    fraction : float
        Fraction of the limits a planned test may use.
    binding : LimitUse
        The use that sets (or, for a given force, comes closest to) the limit.
    uses : list of LimitUse
        Every use considered.
    """

    peak_force: float
    planned: bool
    fraction: float
    binding: LimitUse
    uses: tuple[LimitUse, ...]

    def describe(self) -> str:
        """One line: the force and what limits it."""
        b = self.binding
        how = "planned from" if self.planned else "given; closest to"
        return (
            f"peak {self.peak_force:.4g} N ({how} the {b.name} limit of {b.show(b.limit)}"
            f" on {b.where}: {100 * b.used(self.peak_force):.0f} % of it)"
        )

    def to_dict(self) -> dict:
        """JSON-ready form: the force, and the worst use of each quantity."""
        worst: dict[str, LimitUse] = {}
        for u in self.uses:
            if u.quantity not in worst or u.used(1.0) > worst[u.quantity].used(1.0):
                worst[u.quantity] = u
        return {
            "peak_force_n": self.peak_force,
            "planned": self.planned,
            "fraction": self.fraction,
            "binding": self.binding.quantity,
            "limits": {
                q: {
                    "used": u.used(self.peak_force),
                    "peak": u.per_newton * self.peak_force,
                    "limit": u.limit,
                    "unit": u.unit,
                    "rig": u.rig,
                    "compensator": u.compensator,
                }
                for q, u in worst.items()
            },
        }


def plan_force(
    uses: Sequence[LimitUse],
    peak_force: float | None = None,
    fraction: float = LIMIT_FRACTION,
    what: str = "the force test",
) -> ForcePlan:
    """Choose (or check) the peak force of a test from what it needs of the limits.

    Parameters
    ----------
    uses : sequence of LimitUse
        From :func:`limit_uses` on every rig and compensator the test will run; the
        uses of the first rig are checked strictly (see Raises).
    peak_force : float, optional
        The peak force asked for, N; default the largest within ``fraction`` of every
        limit.
    fraction : float
    what : str
        Name of the test in messages.

    Raises
    ------
    InputError
        A non-positive ``peak_force``, or one that exceeds a limit of the first rig: the
        message names every limit it exceeds there (and only those) with the value, the
        limit and the margin, and the largest peak force that meets them all; its
        ``details`` are :meth:`~forcetune.rig.limits.LimitRefusal.details`.
    """
    uses = tuple(uses)
    if peak_force is None:
        binding = min(uses, key=lambda u: u.peak_force(fraction))
        return ForcePlan(binding.peak_force(fraction), True, fraction, binding, uses)
    if not (np.isfinite(peak_force) and peak_force > 0):
        raise InputError(f"peak force must be positive, got {peak_force!r} N")
    binding = max(uses, key=lambda u: u.used(peak_force))
    nominal = uses[0].rig
    strict = [u for u in uses if u.rig == nominal]
    over = sorted((u for u in strict if u.used(peak_force) > 1.0), key=lambda u: -u.used(peak_force))
    if over:
        factor = largest_scale((u.used(peak_force), 1.0) for u in strict)
        refusal = LimitRefusal(
            tuple(
                LimitExceeded(u.quantity, u.per_newton * peak_force, u.limit, u.unit,
                              {"rig": u.rig, "compensator": u.compensator})
                for u in over
            ),
            factor, "the test's force", float(peak_force), "N", "peak force",
            f"--peak-force {at_most(factor * peak_force):.4g}",
        )
        named = "; ".join(
            f"{u.show(u.per_newton * peak_force)} of {u.name} on rig {u.where}"
            f" against its limit {u.show(u.limit)} (margin {100 * (1 - u.used(peak_force)):+.1f} %)"
            for u in over
        )
        raise InputError(
            f"--peak-force {peak_force:g} N: {what} would need {named}; {refusal.remedy()}",
            details=refusal.details(),
        )
    return ForcePlan(float(peak_force), False, fraction, binding, uses)
