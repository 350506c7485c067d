"""Numbers in user text, parsed strictly.

A cell of a CSV file or a value of a PEER record is a decimal number in ASCII: an
optional sign, digits with at most one point (digits on at least one side of it) and an
optional exponent (``e`` or ``E``, optional sign, digits).  Nothing else is a number:
not ``1_000`` (Python's ``float`` accepts it), not ``nan`` or ``inf``, not a digit of
another script (``float("١٢")`` is 12.0), not a thousands separator, not a decimal comma,
not an embedded space.  A value too large for a double (``1e999``) is refused as well.
Surrounding blanks (ASCII space and tab) are allowed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence

import numpy as np

from forcetune.errors import InputError

#: The grammar (ASCII only: ``[0-9]`` never matches another script's digits).
DECIMAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
#: A whole number (counts such as a PEER record's ``NPTS``).
COUNT = re.compile(r"[0-9]+")
_BLANKS = " \t"


def parse_number(text: str, where: str) -> float:
    """One decimal number of user text.

    Parameters
    ----------
    text : str
        The cell or token.
    where : str
        Where it was found, for the message (``"data.csv: line 12, column 'f_des_N'"``).

    Returns
    -------
    float
        A finite value.

    Raises
    ------
    InputError
        ``<where>: <text!r> is not a number`` (or not a finite one).
    """
    token = text.strip(_BLANKS)
    if not DECIMAL.fullmatch(token):
        raise InputError(f"{where}: {text!r} is not a number")
    value = float(token)
    if not math.isfinite(value):
        raise InputError(f"{where}: {text!r} is out of the range of a double")
    return value


def parse_count(text: str, where: str) -> int:
    """A non-negative whole number of user text (digits only)."""
    token = text.strip(_BLANKS)
    if not COUNT.fullmatch(token):
        raise InputError(f"{where}: {text!r} is not a whole number")
    return int(token)


def parse_numbers(cells: Sequence[str], where: Callable[[int], str]) -> np.ndarray:
    """Many decimal numbers; ``where(i)`` names cell ``i`` for the message.

    Returns
    -------
    ndarray of float64, shape (len(cells),)
    """
    out = np.empty(len(cells))
    match = DECIMAL.fullmatch
    for i, cell in enumerate(cells):
        token = cell.strip(_BLANKS)
        if not match(token):
            raise InputError(f"{where(i)}: {cell!r} is not a number")
        out[i] = float(token)
    bad = ~np.isfinite(out)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{where(i)}: {cells[i]!r} is out of the range of a double")
    return out
