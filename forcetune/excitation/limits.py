"""Rig-limit check of an excitation before it goes to the hardware.

The values checked are those of the continuous signal a servo-valve's analogue input
sees: the band-limited reconstruction between samples (16x oversampled), including the
fades.  Velocity and acceleration are the exact time derivatives of that reconstruction
(spectral derivatives of the multisine times the analytic envelope and its derivatives).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from forcetune.errors import InputError
from forcetune.excitation.crest import periodic_signal
from forcetune.excitation.multisine import OVERSAMPLE, Multisine
from forcetune.rig.limits import (
    LIMIT_QUANTITIES,
    LimitExceeded,
    LimitRefusal,
    RigLimits,
    at_most,
    figure,
    largest_scale,
)


@dataclass(frozen=True)
class LimitCheck:
    """One limit compared with the signal.

    Attributes
    ----------
    quantity : str
        ``stroke``, ``velocity``, ``acceleration`` or ``force``.
    value : float
        Largest absolute value the signal reaches, in ``unit``.
    limit : float
        The rig's limit, in ``unit``.
    unit : str
    """

    quantity: str
    value: float
    limit: float
    unit: str

    @property
    def margin(self) -> float:
        """Fraction of the limit left unused (negative when exceeded)."""
        return 1.0 - self.value / self.limit

    @property
    def ok(self) -> bool:
        """True when the signal stays within the limit."""
        return self.value <= self.limit

    def describe(self) -> str:
        """One line: quantity, value, limit and margin (lengths and velocities below 1 in
        mm and mm/s, as the other limit refusals print them)."""
        return (
            f"{self.quantity} {figure(self.value, self.unit, self.limit)} vs limit"
            f" {figure(self.limit, self.unit)} (margin {100 * self.margin:+.1f} %)"
        )

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        return {
            "value": self.value,
            "limit": self.limit,
            "unit": self.unit,
            "margin": self.margin,
            "ok": self.ok,
        }


def signal_extremes(ms: Multisine) -> dict[str, float]:
    """Largest absolute value, velocity and acceleration of the continuous signal.

    Parameters
    ----------
    ms : Multisine

    Returns
    -------
    dict
        ``value`` (signal unit), ``rate`` (unit/s) and ``rate2`` (unit/s^2), maxima over
        the whole file including the fades, on a 16x oversampled reconstruction.
    """
    n_over = ms.period_samples * OVERSAMPLE
    w = 2 * np.pi * ms.frequencies_hz
    # Spectral derivatives: d/dt cos(w t + phi) = w cos(w t + phi + pi/2).
    m = [
        periodic_signal(ms.lines, ms.amplitudes * w**d, ms.phases + d * np.pi / 2, n_over)
        for d in range(3)
    ]
    extremes = {
        name: float(np.max(np.abs(x)))
        for name, x in zip(("value", "rate", "rate2"), m, strict=True)
    }
    dt = 1.0 / (ms.sample_rate_hz * OVERSAMPLE)
    fades = (
        (0, ms.fade_in_samples),
        (ms.measured_stop, ms.measured_stop + ms.fade_out_samples),
    )
    for start, stop in fades:
        j = np.arange(start * OVERSAMPLE, stop * OVERSAMPLE + 1)
        t = j * dt
        mj = [x[j % n_over] for x in m]
        env = [ms.envelope(t, d) for d in range(3)]
        series = {
            "value": env[0] * mj[0],
            "rate": env[1] * mj[0] + env[0] * mj[1],
            "rate2": env[2] * mj[0] + 2 * env[1] * mj[1] + env[0] * mj[2],
        }
        for name, x in series.items():
            extremes[name] = max(extremes[name], float(np.max(np.abs(x))))
    return extremes


def response_extremes(ms: Multisine, response: np.ndarray) -> dict[str, float]:
    """:func:`signal_extremes` of a linear system's steady response to an excitation.

    The response to the multisine is the multisine with each line scaled by
    ``|response|`` and shifted by ``angle(response)``; its fades are the excitation's
    (the system's own transient on top of them is not included).

    Parameters
    ----------
    ms : Multisine
    response : ndarray of complex, shape (K,)
        Frequency response of the system at the excited lines (output unit per signal
        unit).

    Returns
    -------
    dict
        ``value``, ``rate`` and ``rate2`` of the response, output unit (per s, per s^2).
    """
    h = np.asarray(response, dtype=complex)
    if h.shape != ms.amplitudes.shape:
        raise ValueError("one response value per excited line is needed")
    derived = replace(
        ms,
        amplitudes=ms.amplitudes * np.abs(h),
        phases=ms.phases + np.angle(h),
        kind="position",
        limits={},
    )
    return signal_extremes(derived)


def check_limits(ms: Multisine, limits: RigLimits) -> list[LimitCheck]:
    """Compare an excitation with a rig's limits.

    Parameters
    ----------
    ms : Multisine
    limits : RigLimits

    Returns
    -------
    list of LimitCheck
        One entry per limit that applies to the signal's kind.

    Raises
    ------
    InputError
        If a limit is given that does not apply to this kind of signal.
    """
    given = limits.given()
    for name in given:
        quantity = LIMIT_QUANTITIES[name]
        if ms.kind not in quantity.kinds:
            raise InputError(
                f"a {name} limit ({quantity.meaning}) does not apply to a {ms.kind} excitation"
                + (
                    "; the stroke a force test needs is checked by `forcetune tune`"
                    if ms.kind == "force"
                    else ""
                )
            )
    ext = signal_extremes(ms)
    source = {"stroke": "value", "velocity": "rate", "acceleration": "rate2", "force": "value"}
    return [
        LimitCheck(name, ext[source[name]], value, LIMIT_QUANTITIES[name].unit)
        for name, value in given.items()
    ]


def enforce_limits(ms: Multisine, limits: RigLimits) -> list[LimitCheck]:
    """Like :func:`check_limits`, but refuse a signal that exceeds any limit.

    Raises
    ------
    InputError
        Naming every limit exceeded (and only those), with its value, limit and margin,
        and the largest factor the signal could be scaled by to pass them all
        (:func:`~forcetune.rig.limits.largest_scale`: every extreme is linear in the
        amplitudes), with the peak it would then have; its ``details`` (the ``--json``
        error document's keys) are :meth:`~forcetune.rig.limits.LimitRefusal.details`.
    """
    checks = check_limits(ms, limits)
    refusal = limit_refusal(ms, checks)
    if refusal is not None:
        raise InputError(
            "excitation exceeds the rig's limits: "
            + "; ".join(c.describe() for c in sorted(checks, key=lambda c: c.margin) if not c.ok)
            + f"; {refusal.remedy()}",
            details=refusal.details(),
        )
    return checks


def limit_refusal(ms: Multisine, checks: list[LimitCheck]) -> LimitRefusal | None:
    """The refusal of an excitation over its limits (None within them): the limits
    exceeded, worst first, and the largest factor of its level (its ``--peak``) that
    passes every limit."""
    over = sorted((c for c in checks if not c.ok), key=lambda c: c.margin)
    if not over:
        return None
    factor = largest_scale((c.value, c.limit) for c in checks)
    return LimitRefusal(
        tuple(LimitExceeded(c.quantity, c.value, c.limit, c.unit) for c in over),
        factor,
        "the signal",
        ms.peak,
        ms.unit,
        "peak",
        f"--peak {at_most(factor * ms.peak):.4g}",
    )
