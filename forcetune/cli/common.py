"""What every command shares: error handling, the files it reads and writes, JSON summaries
and aligned tables.

Light on purpose: a command that needs no numerics (``rigs``) starts without numpy, so
:mod:`forcetune.fileio` is imported when a command runs, not when it is defined.
"""

from __future__ import annotations

import functools
import inspect
import json
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import typer

from forcetune.errors import ForcetuneError

#: Name of the ``--json`` parameter of every command (see :func:`handle_errors`).
JSON_PARAMETER = "json_out"


def print_error(
    line: str, exit_status: int, as_json: bool, details: dict[str, Any] | None = None
) -> None:
    """Print an error: the line on stderr and, for ``--json``, an object on stdout.

    The object is ``{"error": <the line>, "exit_status": N, **details}``: the one JSON
    document a command prints on an error or refusal, so a script that reads stdout
    always gets exactly one document (the summary on success, this otherwise).  What a
    refusal knows beyond its line (tune's attainable band, say) travels as the
    exception's :attr:`~forcetune.errors.ForcetuneError.details`; a command never prints
    a document of its own before raising.
    """
    print(line, file=sys.stderr)
    if as_json:
        from forcetune.fileio import jsonable

        extra = {k: v for k, v in (details or {}).items() if k not in ("error", "exit_status")}
        print(json.dumps(jsonable({"error": line, "exit_status": exit_status, **extra})))


def handle_errors(func: Callable) -> Callable:
    """Turn forcetune's own errors into a one-line message and their exit status.

    :class:`~forcetune.errors.ForcetuneError` exits with its ``exit_code`` (2 for bad
    input, 1 for a refused design); a file that cannot be opened or written, or any
    other operating-system error on a file, exits with 2.  With ``--json`` the error is
    also a JSON object on stdout (:func:`print_error`), holding the exception's
    ``details``.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        as_json = bool(kwargs.get(JSON_PARAMETER))
        try:
            return func(*args, **kwargs)
        except ForcetuneError as exc:
            print_error(f"forcetune: error: {exc}", exc.exit_code, as_json, exc.details)
            raise typer.Exit(exc.exit_code) from None
        except OSError as exc:
            what = f"{exc.strerror or exc}" + (f": {exc.filename}" if exc.filename else "")
            print_error(f"forcetune: error: {' '.join(what.split())}", 2, as_json)
            raise typer.Exit(2) from None
        except MemoryError:
            print_error("forcetune: error: out of memory (the input is larger than this machine holds)",
                        2, as_json)  # fmt: skip
            raise typer.Exit(2) from None

    return wrapper


@dataclass(frozen=True)
class FileRoles:
    """Which parameters of a command name files it reads and files (or stems, directories)
    it writes.

    Attributes
    ----------
    reads : tuple of str
        Parameter names whose values are input files (a path, a list of paths, or a name
        that may be a path, such as ``--rig``).
    writes : tuple of str
        Parameter names whose values say where outputs go (a file, a stem or a directory).
    """

    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()


def _paths(value: Any) -> list[str | os.PathLike]:
    if value is None or isinstance(value, bool):
        return []
    if isinstance(value, (str, os.PathLike)):
        return [value]
    if isinstance(value, (list, tuple)):
        return [v for item in value for v in _paths(item)]
    return []


def file_roles(reads: Sequence[str] = (), writes: Sequence[str] = ()) -> Callable:
    """Declare a command's input and output parameters; run it with its inputs protected.

    The command runs inside :func:`forcetune.fileio.command_inputs` with the values of
    ``reads``, so no file it writes can be one of them (by device and inode), even with
    ``--force``.  The declaration is kept as ``func.file_roles`` (a :class:`FileRoles`);
    the tests enumerate it with every command's parameters, so a new option that names a
    file has to be declared here.
    """
    roles = FileRoles(tuple(reads), tuple(writes))

    def decorate(func: Callable) -> Callable:
        params = set(inspect.signature(func).parameters)
        unknown = (set(roles.reads) | set(roles.writes)) - params
        if unknown:
            raise TypeError(f"{func.__name__} has no parameter {', '.join(sorted(unknown))}")

        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            bound = inspect.signature(func).bind_partial(*args, **kwargs)
            read = [p for name in roles.reads for p in _paths(bound.arguments.get(name))]
            from forcetune.fileio import check_inputs, command_inputs

            check_inputs(read)  # a FIFO or a device is refused before anything is opened
            with command_inputs(read):
                return func(*args, **kwargs)

        wrapper.file_roles = roles
        return wrapper

    return decorate


#: The options of a command whose independent work items can run in parallel
#: (:mod:`forcetune.parallel`): used as ``scheduler: str = SCHEDULER`` and so on, then
#: :func:`executor_options`.
SCHEDULER = typer.Option(
    None,
    "--scheduler",
    metavar="ADDRESS",
    help="Run the independent work on the Dask cluster whose scheduler is at ADDRESS"
    " (tcp://host:8786; needs pip install 'forcetune\\[cluster]'). Default: a local process"
    " pool.",
)
WORKERS = typer.Option(
    None,
    "--workers",
    min=1,
    help="Processes of the local pool (default: one per core). Results do not depend on it.",
)
SERIAL = typer.Option(
    False, "--serial", help="Run the independent work in this process, one item after another."
)


def connect_timeout_option():
    """The ``--connect-timeout`` option (a number in its range: :mod:`forcetune.cli.strict`,
    imported here on use, since it loads numpy and this module must not)."""
    from forcetune import ranges
    from forcetune.cli.strict import number_option

    return number_option(
        10.0,
        "--connect-timeout",
        within=ranges.DURATION,
        metavar="S",
        help="How long to wait for --scheduler to answer, s.",
    )


def executor_options(
    scheduler: str | None, workers: int | None, serial: bool, connect_timeout_s: float = 10.0
):
    """The :class:`~forcetune.parallel.ExecutorOptions` of ``--scheduler``, ``--workers``,
    ``--serial`` and ``--connect-timeout`` (each item runs with the command's ``--threads``)."""
    from forcetune.parallel import ExecutorOptions
    from forcetune.threads import current_limit

    return ExecutorOptions.choose(
        scheduler=scheduler,
        workers=workers,
        serial=serial,
        threads=current_limit(),
        connect_timeout_s=connect_timeout_s,
    )


def print_json(summary: dict[str, Any]) -> None:
    """Print a machine-readable summary on stdout."""
    from forcetune.fileio import jsonable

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
