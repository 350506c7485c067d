"""Units of the quantities a history file may hold, and their factors to SI.

A column or array name may carry its unit in brackets or parentheses at its end
(``accel [g]``, ``a (m/s^2)``) or, for time and force, after its last underscore as the
contracts' names do (``time_s``, ``f_des_N``, ``f_des_kN``); :func:`unit_from_name` reads
it.  An acceleration's unit is never guessed from an underscore (``a_g`` is the ground
acceleration, not a value in g).
"""

from __future__ import annotations

import re

from forcetune.errors import InputError

#: Standard gravity, m/s^2 (a record "in g" is in units of it).
STANDARD_GRAVITY = 9.80665

#: Factor to SI of each unit, by quantity.
UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3},
    "force": {"N": 1.0, "kN": 1e3},
    "acceleration": {
        "g": STANDARD_GRAVITY,
        "m/s^2": 1.0,
        "m/s2": 1.0,
        "m_s2": 1.0,
        "cm/s^2": 1e-2,
        "gal": 1e-2,
    },
}
#: The SI unit of each quantity.
SI = {"time": "s", "force": "N", "acceleration": "m/s^2"}


def to_si(quantity: str, unit: str, source: str) -> float:
    """Factor that brings ``unit`` of ``quantity`` to SI.

    Raises
    ------
    InputError
        An unknown unit (listing the known ones).
    """
    table = UNITS[quantity]
    if unit not in table:
        raise InputError(
            f"{source}: unknown {quantity} unit {unit!r}; use one of {', '.join(table)}"
        )
    return table[unit]


_BRACKETED = re.compile(r".*?[\[(]\s*([^\[\]()]+?)\s*[\])]\s*")


def unit_from_name(name: str, quantity: str) -> str | None:
    """The unit a column name states (see the module docstring), or None.

    A bracketed unit that is not one of :data:`UNITS` is returned as written (so that the
    caller reports it as unknown rather than ignoring it).
    """
    m = _BRACKETED.fullmatch(name)
    if m:
        return m.group(1)
    if quantity == "acceleration":
        return None
    table = UNITS[quantity]
    for unit in sorted(table, key=len, reverse=True):
        if name.endswith("_" + unit):
            return unit
    return None
