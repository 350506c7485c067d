"""The ``forcetune`` command line: argument parsing and printing only.

All the work is done by importable functions in the other subpackages.  Errors that
forcetune raises on purpose (:class:`~forcetune.errors.ForcetuneError`) become a
one-line message on stderr and their exit status (2 for bad input, 1 for a refused
design); usage errors exit with 2 as well.
"""

from __future__ import annotations


def main(argv: list[str] | None = None) -> None:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``)."""
    from forcetune.cli.app import app

    app(args=argv, prog_name="forcetune")
