"""Progress of a long-running stage, reported through a callback.

A pipeline stage that takes more than a moment names its steps in a ``STEPS`` table
(step -> what it does) and calls ``progress(step, "start")`` and
``progress(step, "done")`` around each; the command line turns that into a display on a
terminal (:mod:`forcetune.cli.progress`), a script passes nothing.

A step that works through many independent items (:func:`forcetune.parallel.run_map`)
also reports how far it got, between its start and its end, with the event
``Counts(done, total, failed).event()`` (``"12/200 done, 1 failed"``);
:meth:`Counts.parse` reads it back.  A callback that knows only ``"start"`` and
``"done"`` may ignore other events.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

#: A progress callback: ``progress(step, event)`` with ``event`` ``"start"``, ``"done"``
#: or, for a step over many items, a :class:`Counts` event.
Progress = Callable[[str, str], None]

_COUNTS = re.compile(r"^(\d+)/(\d+) done, (\d+) failed$")


@dataclass(frozen=True)
class Counts:
    """How far a step over many independent items got.

    Attributes
    ----------
    done : int
        Items finished (failed ones included).
    total : int
        Items in all.
    failed : int
        Items that failed.
    """

    done: int
    total: int
    failed: int = 0

    def event(self) -> str:
        """The progress event: ``"12/200 done, 1 failed"``."""
        return f"{self.done}/{self.total} done, {self.failed} failed"

    @classmethod
    def parse(cls, event: str) -> Counts | None:
        """The counts of an event written by :meth:`event` (None for another event)."""
        m = _COUNTS.match(event)
        return None if m is None else cls(int(m[1]), int(m[2]), int(m[3]))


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
