"""Physical ranges of the numbers forcetune reads, from files and from the command line.

A number where a physical quantity belongs (a mass in a model file, a stiffness in a rig
file, a sample rate on the command line) must be finite and within the range a
servo-hydraulic test can have: wide enough for a bench-top actuator on a gram-scale
specimen and for a building-scale rig, narrow enough that a typo or an edit such as
``m_st = 1e300`` is refused where it is read (one line naming the file or option, the
value and the range, exit status 2) instead of overflowing a design later.

Each range is checked where the number is parsed: rig files (:mod:`forcetune.rig.file`),
model files (:meth:`forcetune.sysid.model.IdentifiedModel.validate`), coefficient and
excitation files, and every number option of the command line
(:func:`forcetune.cli.strict.within`).  The README lists them in one table
(:data:`RANGES`).  numpy-free, so that ``forcetune rigs`` starts without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from forcetune.errors import InputError


@dataclass(frozen=True)
class PhysicalRange:
    """The finite interval a quantity must lie in.

    Attributes
    ----------
    quantity : str
        What the number is (``mass``, ``sample rate``), for messages.
    unit : str
        SI unit (``"1"`` for a ratio).
    lo, hi : float
        Bounds, in ``unit``.
    lo_open : bool
        ``lo`` itself is excluded (a mass of 0 is not one).
    """

    quantity: str
    unit: str
    lo: float
    hi: float
    lo_open: bool = False

    def contains(self, value: float) -> bool:
        """Whether ``value`` is a finite number within the range."""
        if not math.isfinite(value):
            return False
        above = value > self.lo if self.lo_open else value >= self.lo
        return above and value <= self.hi

    def describe(self) -> str:
        """``mass from 0.001 to 1e+07 kg``; ``length above 0 and up to 10 m`` where the
        lower bound is excluded."""
        unit = "" if self.unit == "1" else f" {self.unit}"
        if self.lo_open:
            return f"{self.quantity} above {self.lo:g} and up to {self.hi:g}{unit}"
        return f"{self.quantity} from {self.lo:g} to {self.hi:g}{unit}"

    def check(self, value: float, where: str) -> float:
        """``value`` as a float, or :class:`~forcetune.errors.InputError`.

        Parameters
        ----------
        value : float
        where : str
            The key or option, for the message (``model.json: structure.m_st``).

        Raises
        ------
        InputError
            ``<where> = <value>: must be a <quantity> from <lo> to <hi> <unit>``.
        """
        x = float(value)
        if not self.contains(x):
            raise InputError(f"{where} = {value!r}: must be a {self.describe()}")
        return x


# The ranges.  Sizes: a gram-scale specimen to a 10,000 t storey, a micro-actuator to a
# 100 MN press; rates: a slow creep test to the fastest real-time controllers.
MASS = PhysicalRange("mass", "kg", 1e-3, 1e7)
STIFFNESS = PhysicalRange("stiffness", "N/m", 1.0, 1e11)
DAMPING = PhysicalRange("viscous damping", "N s/m", 0.0, 1e9)
DAMPING_RATIO = PhysicalRange("damping ratio", "1", 0.0, 10.0)
FORCE = PhysicalRange("force", "N", 0.0, 1e9, lo_open=True)
LENGTH = PhysicalRange("length", "m", 0.0, 10.0, lo_open=True)
VELOCITY = PhysicalRange("velocity", "m/s", 0.0, 100.0, lo_open=True)
ACCELERATION = PhysicalRange("acceleration", "m/s^2", 0.0, 1e5, lo_open=True)
AREA = PhysicalRange("area", "m^2", 0.0, 10.0, lo_open=True)
PRESSURE = PhysicalRange("pressure", "Pa", 0.0, 1e10, lo_open=True)
FLOW = PhysicalRange("flow", "m^3/s", 0.0, 10.0, lo_open=True)
LEAKAGE = PhysicalRange("leakage coefficient", "m^3/(s Pa)", 0.0, 1e-6)
VOLTAGE = PhysicalRange("voltage", "V", 0.0, 1e3, lo_open=True)
SAMPLE_RATE = PhysicalRange("sample rate", "Hz", 1.0, 1e5)
FREQUENCY = PhysicalRange("frequency", "Hz", 0.0, 1e5, lo_open=True)
DELAY = PhysicalRange("delay", "s", 0.0, 1.0)
DURATION = PhysicalRange("duration", "s", 0.0, 1e8)
FRACTION = PhysicalRange("fraction", "1", 0.0, 1.0)
PHASE = PhysicalRange("phase", "deg", 0.0, 180.0, lo_open=True)
#: A gain of a loop or a filter (x_p/x_cmd, the command-gain limit, a scale factor).
GAIN = PhysicalRange("gain", "1", 0.0, 1e3, lo_open=True)
#: The order of a filter given on the command line (an equaliser's roll-off).
ORDER = PhysicalRange("filter order", "1", 0.0, 16.0)
#: A factor applied to a record's values (may flip its sign).
SCALE = PhysicalRange("scale factor", "1", -1e3, 1e3)
#: The level of an excitation in its signal's unit (m for position, N for force); each
#: line's amplitude is checked against :data:`LENGTH` or :data:`FORCE` by kind.
LEVEL = PhysicalRange("signal level", "m or N", 0.0, 1e9, lo_open=True)
#: A controller gain in V per unit of its input (kp V/m, ki V/(m s), kd V s/m, K_v 1/V).
CONTROLLER_GAIN = PhysicalRange("controller gain", "V per input unit", 0.0, 1e9)
#: A modulus margin: the least distance of a loop to -1 asked of a design.
MODULUS_MARGIN = PhysicalRange("modulus margin", "1", 0.0, 1.0, lo_open=True)
#: How many times its drift ranges a design must stay stable on.
STABILITY_FACTOR = PhysicalRange("stability factor", "1", 1.0, 5.0)
#: A rate: an actuator's velocity-loop gain, a leakage rate (the actuator model's).
RATE = PhysicalRange("rate", "1/s", 0.0, 1e7)

#: Every range, for the README's table and the tests.
RANGES: dict[str, PhysicalRange] = {
    name: value for name, value in globals().items() if isinstance(value, PhysicalRange)
}
