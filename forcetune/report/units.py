"""One display unit per quantity across a report.

Every number the report shows is SI underneath; what the reader sees is the same SI unit
with one engineering prefix chosen per quantity for the whole page (displacement in mm
everywhere, in the excitation section as in the time histories and the tables), so a
value read in one section can be compared with one read in another.  The prefix is
chosen once, from the largest value of that quantity the page shows
(:func:`choose_units`), so that those values read between 1 and 1000.  Quantities whose
unit is conventional in the field keep it whatever their size: time axes in s, delays in
ms, frequency in Hz, phase in degrees, mass in kg.

Every axis label and table header carries its unit through :meth:`PageUnits.label`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

#: SI unit of each quantity (the unit of the numbers the report holds).
SI = {
    "displacement": "m",
    "force": "N",
    "velocity": "m/s",
    "acceleration": "m/s²",
    "stiffness": "N/m",
    "damping": "N s/m",
    "compliance": "m/N",
    "pressure": "Pa",
    "voltage": "V",
    "mass": "kg",
    "time": "s",
    "delay": "s",
    "frequency": "Hz",
    "phase": "deg",
    "ratio": "",
}

#: Quantities with a fixed display unit: (symbol, display value per SI unit).
FIXED = {
    "mass": ("kg", 1.0),
    "time": ("s", 1.0),
    "delay": ("ms", 1e3),
    "frequency": ("Hz", 1.0),
    "phase": ("deg", 1.0),
    "ratio": ("", 1.0),
}

#: Engineering prefixes by power of ten.
PREFIXES = {-9: "n", -6: "µ", -3: "m", 0: "", 3: "k", 6: "M", 9: "G"}

#: Signal name -> quantity (the canonical signals of ``contracts.md``).
SIGNAL_QUANTITY = {
    "x_cmd": "displacement",
    "x_p": "displacement",
    "x_st": "displacement",
    "f": "force",
    "f_des": "force",
    "u": "voltage",
    "dp": "pressure",
}

#: SI unit text (as files and limit checks write it) -> quantity.
UNIT_QUANTITY = {
    "m": "displacement",
    "N": "force",
    "m/s": "velocity",
    "m/s^2": "acceleration",
    "m/s²": "acceleration",
    "N/m": "stiffness",
    "N s/m": "damping",
    "m/N": "compliance",
    "Pa": "pressure",
    "V": "voltage",
    "kg": "mass",
    "s": "time",
    "Hz": "frequency",
    "deg": "phase",
}


@dataclass(frozen=True)
class Unit:
    """A display unit.

    Attributes
    ----------
    symbol : str
        As printed (``mm``, ``kN/m``; empty for a ratio).
    scale : float
        Display value per SI value (``1e3`` for mm).
    """

    symbol: str
    scale: float


def _prefixed(si: str, power: int) -> Unit:
    """``si`` with the prefix of ``10**power`` on its first symbol (``N s/m`` -> ``kN s/m``)."""
    return Unit(PREFIXES[power] + si, 10.0 ** (-power))


def engineering_power(value: float) -> int:
    """The power of ten (a multiple of 3, -9 to 9) that puts ``|value|`` in [1, 1000)."""
    v = abs(float(value))
    if not math.isfinite(v) or v == 0:
        return 0
    p = 3 * math.floor(math.log10(v) / 3 + 1e-12)
    return max(-9, min(9, p))


@dataclass(frozen=True)
class PageUnits:
    """The display unit of every quantity of one report.

    Attributes
    ----------
    units : dict of str to Unit
        Quantity -> its unit (every key of :data:`SI`).
    """

    units: Mapping[str, Unit]

    def unit(self, quantity: str) -> Unit:
        """The unit of ``quantity`` (a key of :data:`SI`)."""
        return self.units[quantity]

    def symbol(self, quantity: str) -> str:
        """The unit's symbol."""
        return self.units[quantity].symbol

    def scale(self, quantity: str) -> float:
        """Display value per SI value."""
        return self.units[quantity].scale

    def label(self, text: str, quantity: str) -> str:
        """``text (unit)``, or ``text`` alone for a ratio."""
        s = self.symbol(quantity)
        return f"{text} ({s})" if s else text

    def signal(self, name: str) -> str:
        """Quantity of a canonical signal (``ratio`` for an unknown one)."""
        return SIGNAL_QUANTITY.get(name, "ratio")

    def of_si(self, si_unit: str | None) -> str:
        """Quantity of an SI unit text (``m``, ``m/s``, ...; ``ratio`` when unknown)."""
        return UNIT_QUANTITY.get(si_unit or "", "ratio")


def choose_units(largest: Mapping[str, Iterable[float]]) -> PageUnits:
    """The page's units from the largest value each quantity shows.

    Parameters
    ----------
    largest : mapping of str to iterable of float
        Quantity -> SI values the page shows of it (peaks of signals, parameter values);
        the largest finite magnitude sets the prefix.  Quantities not given, or with no
        finite non-zero value, keep the bare SI unit.

    Returns
    -------
    PageUnits
    """
    units: dict[str, Unit] = {}
    for quantity, si in SI.items():
        if quantity in FIXED:
            units[quantity] = Unit(*FIXED[quantity])
            continue
        values = [abs(float(v)) for v in largest.get(quantity, ()) if v is not None]
        values = [v for v in values if math.isfinite(v) and v > 0]
        power = engineering_power(max(values)) if values else 0
        units[quantity] = _prefixed(si, power)
    return PageUnits(units)


def report_units(d) -> PageUnits:
    """The units of the report of ``d`` (:class:`~forcetune.report.gather.ReportData`).

    Displacement and force from the largest sample of the logs' signals and the peaks
    of the excitations; velocity and acceleration from the excitations' limit checks;
    stiffness, damping and compliance from the model; valve command and pressure from
    the logs.
    """
    import numpy as np

    largest: dict[str, list[float]] = {q: [] for q in SI}
    for e in d.all_logs:
        for name, s in e.log.signals.items():
            q = SIGNAL_QUANTITY.get(name)
            if q is not None and s.values.size and np.any(np.isfinite(s.values)):
                largest[q].append(float(np.nanmax(np.abs(s.values))))
    for x in d.excitations:
        ms = x.excitation
        largest[SIGNAL_QUANTITY.get(ms.signal_name, "ratio")].append(ms.peak)
        for c in x.checks:
            largest[UNIT_QUANTITY.get(c.unit, "ratio")].append(c.value)
    h = getattr(d, "hybrid", None)
    if h is not None:
        largest["displacement"].append(float(np.max(np.abs(h.test))))
        largest["force"].append(float(np.max(np.abs(h.force["f"]))))
    m = d.model
    if m is not None:
        largest["stiffness"] += [m.structure.k_st, m.compliance.k_lc]
        largest["damping"].append(m.structure.c_st)
        frf = m.frf.get("structure")
        if frf is not None and frf.h.size:
            largest["compliance"].append(float(np.max(np.abs(frf.h))))
        elif m.structure.k_st > 0:
            largest["compliance"].append(1.0 / m.structure.k_st)
    return choose_units(largest)
