"""The export stage: any log forcetune reads, written as a log Foxglove and PlotJuggler plot.

:func:`export_log` reads a log (forcetune's MCAP, another logger's MCAP or a CSV through
a channel map) and writes it in forcetune's block layout with the per-sample plot topics
of :mod:`forcetune.logs.mcap.plot_topics` next to the blocks.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from forcetune.errors import InputError
from forcetune.fileio import check_new
from forcetune.logs import open_log, write_log
from forcetune.logs.mcap.plot_topics import plot_groups
from forcetune.progress import Progress, step


@dataclass(frozen=True)
class ExportRun:
    """What :func:`export_log` wrote.

    Attributes
    ----------
    source : Path
    path : Path
    topics : dict of str to list of str
        Plot topic -> the signals (fields) it carries.
    messages : int
        Plot messages written.
    decimate : int
    wall_s : float
    warnings : list of str
        The reader's warnings on the source.
    """

    source: Path
    path: Path
    topics: dict[str, list[str]]
    messages: int
    decimate: int
    wall_s: float
    warnings: list[str]

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune export --json``)."""
        return {
            "log": str(self.source),
            "out": str(self.path),
            "plot_topics": self.topics,
            "plot_messages": self.messages,
            "decimate": self.decimate,
            "wall_s": self.wall_s,
            "warnings": self.warnings,
        }


#: The steps of :func:`export_log`, with what each one does (for progress displays).
STEPS = {
    "read": "read the log",
    "write": "write the blocks and the per-sample plot topics (MCAP)",
}


def export_log(
    log: str | os.PathLike,
    out: str | os.PathLike,
    *,
    channel_map: str | os.PathLike | None = None,
    decimate: int = 1,
    force: bool = False,
    progress: Progress | None = None,
) -> ExportRun:
    """Write ``log`` as an MCAP log with per-sample plot topics.

    Parameters
    ----------
    log : path-like
        Any log forcetune reads (:func:`forcetune.logs.open_log`).
    out : path-like
        The MCAP file to write (refused if it exists and ``force`` is false, or if it is
        the source or the map).
    channel_map : path-like, optional
        For logs of other loggers.
    decimate : int
        One plot message per ``decimate`` samples (1: every sample).
    force : bool
    progress : callable, optional
        ``progress(step, "start" | "done")`` around each step of :data:`STEPS`.

    Raises
    ------
    InputError
        Unreadable source, bad ``decimate``, existing output.
    """
    t0 = time.perf_counter()
    if not (isinstance(decimate, int) and decimate >= 1):
        raise InputError(f"--decimate must be a positive whole number, got {decimate!r}")
    check_new([out], force, inputs=[log, channel_map])
    if not Path(log).exists():
        raise InputError(f"log {log} does not exist")
    with step(progress, "read"):
        src = open_log(log, channel_map)
    groups = plot_groups(list(src.signals.values()), decimate)
    with step(progress, "write"):
        path = write_log(src, out, force=force, plot_decimate=decimate)
    return ExportRun(
        Path(log),
        Path(path),
        {g.topic: g.names for g in groups},
        sum(g.times_ns.size for g in groups),
        decimate,
        time.perf_counter() - t0,
        list(src.warnings),
    )
