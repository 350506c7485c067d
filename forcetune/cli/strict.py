"""Strict number options: a command-line number is parsed like a number in a file.

``click``'s float type is Python's ``float``, which takes ``1_000``, ``nan``, ``inf`` and
digits of other scripts; the options of ``drive`` and ``iterate`` use :func:`number`
instead (:func:`forcetune.history.numbers.parse_number`), so a bad value is a usage error
(one line, exit 2).
"""

from __future__ import annotations

import typer

from forcetune.errors import InputError
from forcetune.history.numbers import parse_number


def number(text: str | float) -> float:
    """A finite decimal number, or :class:`typer.BadParameter`."""
    if isinstance(text, float):
        return text
    try:
        return parse_number(str(text), "value")
    except InputError as exc:
        raise typer.BadParameter(str(exc).removeprefix("value: ")) from None
