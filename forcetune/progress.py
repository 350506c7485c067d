"""Progress of a long-running stage, reported through a callback.

A pipeline stage that takes more than a moment names its steps in a ``STEPS`` table
(step -> what it does) and calls ``progress(step, "start")`` and
``progress(step, "done")`` around each; the command line turns that into a display on a
terminal (:mod:`forcetune.cli.progress`), a script passes nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

#: A progress callback: ``progress(step, event)`` with ``event`` ``"start"`` or ``"done"``.
Progress = Callable[[str, str], None]


@contextmanager
def step(progress: Progress | None, name: str) -> Iterator[None]:
    """Report ``name`` started on entry and done on a normal exit (nothing if no callback)."""
    if progress is not None:
        progress(name, "start")
    yield
    if progress is not None:
        progress(name, "done")


class Steps:
    """Steps of a stage that follow one another: calling it with a step ends the last one.

    Parameters
    ----------
    progress : callable or None
        The callback (nothing is reported without one).

    Examples
    --------
    >>> steps = Steps(print_progress)  # doctest: +SKIP
    >>> steps("read"); ...; steps("identify"); ...; steps.done()  # doctest: +SKIP
    """

    def __init__(self, progress: Progress | None):
        self._progress = progress
        self._current: str | None = None

    def __call__(self, name: str) -> None:
        self.done()
        if self._progress is not None:
            self._progress(name, "start")
        self._current = name

    def done(self) -> None:
        """End the current step (if any)."""
        if self._current is not None and self._progress is not None:
            self._progress(self._current, "done")
        self._current = None
