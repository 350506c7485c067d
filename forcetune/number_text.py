"""Numbers written as text: one strict grammar, for every file a user gives forcetune.

Python's ``float()`` reads far more than a logger or an editor writes: ``1_000`` (1000),
``١`` (an Arabic-Indic digit one), ``nan``, ``infinity``, surrounding Unicode blanks.
A damaged or foreign file can therefore pass as data with numbers nobody wrote.  Text
that should be a number is read here instead, by this grammar only::

    number  = [sign] (digits [mark [digits]] | mark digits) [exponent]
    sign    = "+" | "-"
    digits  = one or more of the ASCII digits 0-9
    mark    = the decimal mark: "." (or "," where a file declares a decimal comma)
    exponent = ("e" | "E") [sign] digits

(``1``, ``-0.25``, ``+3.``, ``.5``, ``1e-3``, ``6.02E+23``; not ``1_000``, ``1,000.5``,
``0x10``, ``nan``, ``inf``, ``١``, ``1.2.3``, ``--1``, ``1e``, or an empty string).  A
number too large for float64 (``1e999``) is refused, not read as infinity.  The value is
the correctly rounded float64 of the decimal (what ``float()`` gives for such a token).

JSON and TOML files are parsed by their own strict grammars (``json``, ``tomllib``);
what they decode is checked with :func:`forcetune.fileio.json_number` or the
validators of each file (a string where a number belongs is refused, never converted).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np

#: Decimal marks a file may declare.
DECIMAL_MARKS = (".", ",")

_PATTERN = {
    mark: rf"[+-]?(?:[0-9]+(?:{re.escape(mark)}[0-9]*)?|{re.escape(mark)}[0-9]+)(?:[eE][+-]?[0-9]+)?"
    for mark in DECIMAL_MARKS
}
_GRAMMAR = {mark: re.compile(p) for mark, p in _PATTERN.items()}
# Many cells joined by newlines, each a number with blanks around it: one regex pass
# checks a whole column (about twice as fast as a match per cell).
_COLUMN = {
    mark: re.compile(rf"(?:[ \t]*{p}[ \t]*\n)*[ \t]*{p}[ \t]*") for mark, p in _PATTERN.items()
}
#: What a number looks like, in words, for messages.
GRAMMAR_TEXT = "optional sign, ASCII digits, one decimal point, optional exponent"


def _grammar(decimal: str) -> re.Pattern:
    try:
        return _GRAMMAR[decimal]
    except KeyError:
        raise ValueError(f"decimal mark {decimal!r} is not one of {DECIMAL_MARKS}") from None


def is_number(text: str, *, decimal: str = ".") -> bool:
    """Whether :func:`parse_number` reads ``text`` (a number of the grammar, in range)."""
    _grammar(decimal)  # an unknown decimal mark is an error, not "no"
    try:
        parse_number(text, decimal=decimal)
    except ValueError:
        return False
    return True


def parse_number(text: str, *, decimal: str = ".", what: str = "value") -> float:
    """The float64 of ``text`` under the strict grammar (module docstring).

    Parameters
    ----------
    text : str
        Spaces and tabs around the number are allowed.
    decimal : {".", ","}
        Decimal mark.
    what : str
        What the text is, for the message (``"sample_rate_hz"``, ``"line 3"``, ...).

    Returns
    -------
    float
        Finite.

    Raises
    ------
    ValueError
        ``<what> = '<text>' is not a number (...)``, or out of range of float64.
    """
    if not isinstance(text, str):
        raise ValueError(f"{what} = {text!r} is not a number written as text")
    t = text.strip(" \t")
    if _grammar(decimal).fullmatch(t) is None:
        raise ValueError(f"{what} = {text!r} is not a number ({GRAMMAR_TEXT})")
    v = float(t.replace(",", ".") if decimal == "," else t)
    if not math.isfinite(v):
        raise ValueError(f"{what} = {text!r} is out of the range of a float64")
    return v


def parse_numbers(
    cells: Sequence[str], *, decimal: str = ".", missing: Sequence[str] = ()
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Many cells at once: numbers, declared missing values, and the rest.

    Parameters
    ----------
    cells : sequence of str
        The cells as read (spaces and tabs around them are removed first).
    decimal : {".", ","}
        Decimal mark.
    missing : sequence of str
        Cells that stand for "no value" (e.g. ``""``, ``"NaN"``, a sentinel such as
        ``"-9999"``), compared with the stripped text exactly; they take precedence
        over the grammar.

    Returns
    -------
    values : ndarray of float64, shape (n,)
        NaN where the cell is not a number.
    is_missing : ndarray of bool, shape (n,)
        The cell is one of ``missing``.
    is_bad : ndarray of bool, shape (n,)
        The cell is neither a number of the grammar (or is out of range) nor one of
        ``missing``.
    """
    match = _grammar(decimal).fullmatch
    comma = decimal == ","
    tokens = frozenset(m.strip(" \t") for m in missing)
    joined = "\n".join(cells)
    numeric_tokens = any(match(t) for t in tokens)
    if (
        cells
        and not numeric_tokens
        and joined.count("\n") == len(cells) - 1
        and _COLUMN[decimal].fullmatch(joined)
    ):
        # Every cell is a number (the usual case); float() ignores the blanks around it.
        v = np.array(
            [float(c.replace(",", ".")) for c in cells] if comma else list(map(float, cells))
        )
        ok = np.isfinite(v)
        if not ok.all():
            v[~ok] = np.nan
        return v, np.zeros(len(cells), dtype=bool), ~ok
    nan = math.nan
    values: list[float] = []
    kind: list[int] = []  # 0 number, 1 missing, 2 bad
    for cell in cells:
        t = cell.strip(" \t")
        if t in tokens:
            values.append(nan)
            kind.append(1)
        elif match(t) is not None:
            values.append(float(t.replace(",", ".") if comma else t))
            kind.append(0)
        else:
            values.append(nan)
            kind.append(2)
    v = np.array(values, dtype=np.float64)
    k = np.array(kind, dtype=np.int8)
    is_bad = k == 2
    overflow = np.isinf(v)
    if overflow.any():
        v[overflow] = np.nan
        is_bad |= overflow
    return v, k == 1, is_bad
