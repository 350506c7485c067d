"""The progress display of the commands: one line per step, on stderr, on a terminal only.

A step's line appears when it starts (steps a run does not need never show): a spinner,
the step and what it does, and the time since it started; a finished step says "done".
A step over many items (runs, perturbed rigs) shows how many are done of how many, and how
many failed, as it goes.  With ``--json``, or when stderr is not a terminal (a script,
a pipe, a log file), nothing is shown.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from forcetune.progress import Counts, Progress


@contextmanager
def progress_display(steps: Mapping[str, str], *, json_out: bool) -> Iterator[Progress | None]:
    """A display for the steps of one command, or ``None`` where none is wanted.

    Parameters
    ----------
    steps : mapping of str to str
        The stage's steps in order, with what each one does.
    json_out : bool
        The command prints a machine-readable summary: no display.

    Yields
    ------
    callable or None
        The callback to pass to the pipeline stage.
    """
    if json_out or not sys.stderr.isatty():
        yield None
        return
    from rich.console import Console
    from rich.progress import Progress as Display
    from rich.progress import SpinnerColumn, TextColumn, TimeElapsedColumn

    display = Display(
        SpinnerColumn(finished_text="[green]done[/]"),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=False,
    )
    tasks: dict[str, Any] = {}

    def update(step: str, event: str) -> None:
        counts = Counts.parse(event)
        if event == "start":
            tasks[step] = display.add_task(f"{step}: {steps.get(step, '')}", total=1)
        elif step in tasks and counts is not None:
            failed = f", {counts.failed} failed" if counts.failed else ""
            what = f"{step}: {steps.get(step, '')}"
            display.update(
                tasks[step], description=f"{what} ({counts.done}/{counts.total}{failed})"
            )
        elif step in tasks:
            display.update(tasks[step], completed=1)

    with display:
        yield update
