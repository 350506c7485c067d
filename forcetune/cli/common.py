"""What every command shares: error handling, JSON summaries and aligned tables."""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable, Sequence
from typing import Any

import typer

from forcetune.errors import ForcetuneError
from forcetune.fileio import jsonable


def handle_errors(func: Callable) -> Callable:
    """Turn forcetune's own errors into a one-line message and their exit status.

    :class:`~forcetune.errors.ForcetuneError` exits with its ``exit_code`` (2 for bad
    input, 1 for a refused design); a file that cannot be opened exits with 2.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except ForcetuneError as exc:
            print(f"forcetune: error: {exc}", file=sys.stderr)
            raise typer.Exit(exc.exit_code) from None
        except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError) as exc:
            print(f"forcetune: error: {exc.strerror}: {exc.filename}", file=sys.stderr)
            raise typer.Exit(2) from None

    return wrapper


def print_json(summary: dict[str, Any]) -> None:
    """Print a machine-readable summary on stdout."""
    typer.echo(json.dumps(jsonable(summary), indent=2))


def print_table(rows: Sequence[Sequence[Any]], header: Sequence[str] | None = None) -> None:
    """Print rows as an aligned plain-text table."""
    text = [[str(c) for c in r] for r in rows]
    if header:
        text.insert(0, [str(h) for h in header])
    widths = [max(len(r[i]) for r in text) for i in range(len(text[0]))]
    for j, r in enumerate(text):
        typer.echo("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
        if header and j == 0:
            typer.echo("  ".join("-" * w for w in widths))
