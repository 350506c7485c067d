"""The ``forcetune`` command line: argument parsing and printing only.

All the work is done by importable functions in the other subpackages.  Errors that
forcetune raises on purpose (:class:`~forcetune.errors.ForcetuneError`) become a
one-line message on stderr and their exit status (2 for bad input, 1 for a refused
design); usage errors exit with 2 as well.
"""

from __future__ import annotations


def main(argv: list[str] | None = None) -> None:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``).

    A usage error (unknown option, a value of the wrong type or out of range, a missing
    argument) is one line on stderr naming the command, and exit status 2; with
    ``--json`` anywhere among the arguments (it is every command's option, so it may
    come after the command's name) it is also ``{"error": ..., "exit_status": 2}`` on
    stdout, as the errors of a running command are (:func:`.common.print_error`).
    """
    import sys
    import warnings

    from forcetune.cli.app import app
    from forcetune.errors import ForcetuneWarning

    args = sys.argv[1:] if argv is None else list(argv)
    options = args[: args.index("--")] if "--" in args else args
    as_json = "--json" in options
    try:
        # The command line prints each stage's warnings itself (``warning: ...`` lines,
        # the --json document's lists); the warnings module's copies of them, which the
        # notebook API issues, would print them twice.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ForcetuneWarning)
            rv = app(args=args, prog_name="forcetune", standalone_mode=False)
    except Exception as exc:
        # click's (or typer's bundled click's) ClickException: format_message, exit_code
        message = getattr(exc, "format_message", None)
        if message is None or not isinstance(getattr(exc, "exit_code", None), int):
            raise
        ctx = getattr(exc, "ctx", None)
        if type(exc).__name__ == "NoArgsIsHelpError" and ctx is not None:  # bare: its help
            print(ctx.get_help(), file=sys.stderr)
            sys.exit(exc.exit_code)
        where = ctx.command_path if ctx is not None else "forcetune"
        hint = f" (see {where} --help)" if ctx is not None else ""
        from forcetune.cli.common import print_error

        print_error(f"{where}: {' '.join(message().split())}{hint}", exc.exit_code, as_json)
        sys.exit(exc.exit_code)
    sys.exit(rv if isinstance(rv, int) else 0)
