"""Number options: parsed like a number in a file, finite, and in their physical range.

``click``'s float type is Python's ``float``, which takes ``1_000``, ``nan``, ``inf`` and
digits of other scripts.  Every number option of every command is declared with
:func:`number_option` instead: its text is read by :func:`number`
(:func:`forcetune.history.numbers.parse_number`), and its value (each value of a tuple
option) must lie in the option's :class:`~forcetune.ranges.PhysicalRange`, which its
``--help`` states.  A bad value is a usage error: one line naming the option, exit 2.
Checks that need more than the value (a prewarping frequency below Nyquist, a band
inside the model's) stay with the code that knows the rest.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import typer

from forcetune.errors import InputError
from forcetune.history.numbers import parse_number
from forcetune.ranges import PhysicalRange


def number(text: str | float) -> float:
    """A finite decimal number, or :class:`typer.BadParameter`."""
    if isinstance(text, float):
        return text
    try:
        return parse_number(str(text), "value")
    except InputError as exc:
        raise typer.BadParameter(str(exc).removeprefix("value: ")) from None


def in_ranges(*within: PhysicalRange) -> Callable[[Any], Any]:
    """An option callback: the value (or each value of a tuple, one range each) in range.

    A value that is not a float (an int, from a tuple of mixed types) is checked as a
    number too; None (an option not given) passes.
    """

    def check(value: Any) -> Any:
        if value is None:
            return value
        if isinstance(value, list):  # a repeated option: each value in the one range
            for v in value:
                check(v)
            return value
        values = value if isinstance(value, tuple) else (value,)
        for v, rng in zip(values, within * len(values) if len(within) == 1 else within,
                          strict=True):  # fmt: skip
            if not rng.contains(float(v)):
                raise typer.BadParameter(f"{v!r}: must be a {rng.describe()}")
        return value

    return check


def number_option(
    default: Any,
    *param_decls: str,
    within: PhysicalRange | tuple[PhysicalRange, ...],
    help: str,
    parse: bool = True,
    **kwargs: Any,
) -> Any:
    """A ``typer.Option`` holding a number (or a tuple of numbers) in a physical range.

    Parameters
    ----------
    default
        As for ``typer.Option`` (not checked: the command's own default is valid).
    *param_decls : str
        ``"--fs"``, ...
    within : PhysicalRange or tuple of PhysicalRange
        The range of the value; for a tuple option one range for every element, or one
        per element.
    help : str
        The option's help; the range is appended.
    parse : bool
        Read the text with :func:`number` (every element of a tuple is then a float);
        False for a tuple that mixes an int with a float (click converts, the callback
        still refuses a non-finite value).
    **kwargs
        Passed on to ``typer.Option``.
    """
    ranges = within if isinstance(within, tuple) else (within,)
    stated = "; ".join(dict.fromkeys(r.describe() for r in ranges))
    if parse:
        kwargs["parser"] = number
    return typer.Option(
        default,
        *param_decls,
        callback=in_ranges(*ranges),
        help=f"{help} Range: {stated}.",
        **kwargs,
    )
