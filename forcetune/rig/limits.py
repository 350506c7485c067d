"""What a rig's limits bound: stroke, velocity, acceleration and force.

Plain data with no numerical dependencies, so that reading a rig file (and the command
line that lists rigs) does not import the excitation design.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

from forcetune.errors import InputError


@dataclass(frozen=True)
class LimitQuantity:
    """One quantity a rig limit bounds.

    Attributes
    ----------
    unit : str
        SI unit of the limit.
    derivative : int
        Which time derivative of the signal it bounds (0: the signal itself).
    kinds : tuple of str
        Excitation kinds it applies to (``position``, ``force``).
    meaning : str
        What it bounds, in words.
    """

    unit: str
    derivative: int
    kinds: tuple[str, ...]
    meaning: str


#: The limits an excitation or a drive is checked against, by name.
LIMIT_QUANTITIES: dict[str, LimitQuantity] = {
    "stroke": LimitQuantity("m", 0, ("position",), "displacement from mid-stroke"),
    "velocity": LimitQuantity("m/s", 1, ("position",), "piston velocity"),
    "acceleration": LimitQuantity("m/s^2", 2, ("position",), "piston acceleration"),
    "force": LimitQuantity("N", 0, ("force",), "force"),
}


@dataclass(frozen=True)
class RigLimits:
    """Limits of a rig that an excitation must respect (``None``: not checked).

    Attributes
    ----------
    stroke : float, optional
        Largest displacement from mid-stroke, m (half the total stroke).
    velocity : float, optional
        Largest piston velocity, m/s.
    acceleration : float, optional
        Largest piston acceleration, m/s^2.
    force : float, optional
        Largest force, N.
    """

    stroke: float | None = None
    velocity: float | None = None
    acceleration: float | None = None
    force: float | None = None

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if value is not None and not (math.isfinite(value) and value > 0):
                raise InputError(f"{name} limit must be positive, got {value!r}")

    def given(self) -> dict[str, float]:
        """The limits that are set, by name."""
        return {k: v for k, v in asdict(self).items() if v is not None}


def largest_scale(uses: Iterable[tuple[float, float]]) -> float:
    """The largest factor a signal can be scaled by with every limit still met.

    Every quantity a limit bounds (a peak of the signal, of its derivatives, of a linear
    response to it) scales with the signal, so the factor is the smallest
    ``limit / value`` over the limits.

    Parameters
    ----------
    uses : iterable of (float, float)
        ``(value, limit)`` of each limit: the signal's peak and its limit.

    Returns
    -------
    float
        ``min(limit / value)``; infinity when no value is positive.
    """
    return min((limit / value for value, limit in uses if value > 0), default=math.inf)


#: Significant figures of a limit refusal's "at most" figures.
PASSING_DIGITS = 4


def at_most(value: float, digits: int = PASSING_DIGITS) -> float:
    """``value`` rounded *down* to ``digits`` significant figures, strictly below it: the
    figure a refusal offers as passing, so that the value printed (``:.4g``) and given
    back passes too (rounded to nearest, 35.0958 N printed as 35.1 N was refused again;
    a limit met exactly, 500 N, may be missed by the last bit, so 499.9 N is offered)."""
    if not (math.isfinite(value) and value > 0):
        return value
    below = value * (1 - 1e-9)
    step = 10.0 ** (math.floor(math.log10(below)) - digits + 1)
    return float(f"{math.floor(below / step) * step:.{digits}g}")


def figure(value: float, unit: str, reference: float | None = None) -> str:
    """A limit figure as a test engineer reads it: ``m`` and ``m/s`` below 1 in mm and
    mm/s, a fraction (unit ``1``) without a unit.

    ``reference`` (e.g. the limit a value is compared with) chooses the unit instead of
    the value, so that a value and its limit are in the same unit."""
    if unit in ("m", "m/s") and abs(value if reference is None else reference) < 1.0:
        return f"{1e3 * value:.4g} m{unit}"
    return f"{value:.4g}" + ("" if unit in ("", "1") else f" {unit}")


@dataclass(frozen=True)
class LimitExceeded:
    """One limit a signal exceeds: what, how much, against what.

    Attributes
    ----------
    quantity : str
        ``stroke``, ``velocity``, ``acceleration``, ``force`` (and, for ``verify``,
        ``valve``, ``spool``, ``adc_x_p``, ...).
    value : float
        What the signal needs of it, in ``unit``.
    limit : float
        The limit, in ``unit``.
    unit : str
    where : dict
        Where it happens, JSON-ready (``signal``, ``time_s``, ``rig``, ``frequency_hz``...).
    """

    quantity: str
    value: float
    limit: float
    unit: str
    where: dict[str, Any] = field(default_factory=dict)

    @property
    def margin(self) -> float:
        """Fraction of the limit left unused (negative: exceeded)."""
        return 1.0 - self.value / self.limit

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: ``quantity``, ``value``, ``limit``, ``unit``, ``margin`` and
        the ``where`` keys."""
        return {"quantity": self.quantity, "value": self.value, "limit": self.limit,
                "unit": self.unit, "margin": self.margin, **self.where}  # fmt: skip


@dataclass(frozen=True)
class LimitRefusal:
    """What every limit refusal states (``excite``, ``tune``, ``drive``, ``iterate``,
    ``verify``, ``hybrid``): the limits exceeded and only those, and the largest factor
    the same signal could be multiplied by to pass every limit checked, with its peak then.

    Every figure a limit bounds is linear in the signal, so the factor is
    :func:`largest_scale` over every limit checked (not only those exceeded).

    Attributes
    ----------
    exceeded : tuple of LimitExceeded
        Worst first.
    scale_factor : float
        Largest factor to multiply the signal by with every limit met (below 1).
    scaled : str
        What the factor multiplies, in words (``the signal``, ``the record``...).
    peak : float or None
        The signal's peak now, in ``peak_unit``.
    peak_unit : str
    peak_name : str
        What the peak is called (``peak``, ``peak force``).
    option : str or None
        How to ask for the scaled signal, in words (``--scale multiplies the record``).
    """

    exceeded: tuple[LimitExceeded, ...]
    scale_factor: float
    scaled: str
    peak: float | None = None
    peak_unit: str = ""
    peak_name: str = "peak"
    option: str | None = None

    #: The factor before rounding (the peak is computed from it).
    exact_scale_factor: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # What is offered as passing is rounded down (at_most), so that it passes as given:
        # the factor, and the peak computed from the exact factor.
        object.__setattr__(self, "exact_scale_factor", self.scale_factor)
        object.__setattr__(self, "scale_factor", at_most(self.scale_factor))

    @property
    def largest_passing_peak(self) -> float | None:
        """The peak of the same signal scaled by the largest factor that passes, rounded
        down (:func:`at_most`), as the option the refusal names gives it."""
        if self.peak is None:
            return None
        return at_most(self.exact_scale_factor * self.peak)

    def remedy(self) -> str:
        """The end of the refusal's line: ``scale <what> by at most K (<peak name> P) to
        pass every limit (<option>)``."""
        text = f"scale {self.scaled} by at most {self.scale_factor:.4g}"
        if self.largest_passing_peak is not None:
            text += f" ({self.peak_name} {figure(self.largest_passing_peak, self.peak_unit)})"
        text += " to pass every limit"
        return text + (f" ({self.option})" if self.option else "")

    def details(self) -> dict[str, Any]:
        """The keys the refusal adds to the ``--json`` error document: ``limits_exceeded``
        (each :meth:`LimitExceeded.to_dict`), ``scale_factor``, ``scaled`` and, with a
        peak, ``peak``, ``largest_passing_peak`` and ``peak_unit``."""
        d: dict[str, Any] = {
            "limits_exceeded": [e.to_dict() for e in self.exceeded],
            "scale_factor": self.scale_factor,
            "scaled": self.scaled,
        }
        if self.peak is not None:
            d |= {"peak": self.peak, "largest_passing_peak": self.largest_passing_peak,
                  "peak_unit": self.peak_unit}  # fmt: skip
        return d
