"""The simulate stage: load rig, excitation and coefficients, run the simulator, write the log.

An MCAP log is written while the run goes on, a piece at a time
(:class:`~forcetune.simulator.run.SimulationRun` into
:class:`~forcetune.logs.mcap.writer.LogWriter`), so memory does not grow with the run's
length; the other formats are written from the whole run in memory.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from forcetune.compensator import Coefficients, load_coefficients
from forcetune.errors import InputError
from forcetune.excitation import Multisine, enforce_limits, load_excitation
from forcetune.fileio import atomic_write, check_new
from forcetune.logs.formats.save import log_format, save_log
from forcetune.logs.log import SignalInfo
from forcetune.logs.mcap.writer import LogWriter, SignalLayout
from forcetune.logs.stream import LogStream
from forcetune.progress import Progress, step
from forcetune.rig import Rig, load_rig
from forcetune.simulator import SimulationResult
from forcetune.simulator.run import PIECE_SAMPLES, RunPiece, SimulationRun


@dataclass(frozen=True)
class SimulateRun:
    """What :func:`simulate_to_log` did.

    Attributes
    ----------
    result : SimulationResult
        For an MCAP log written as the run went on, its ``log`` is the record of what
        was written (:class:`~forcetune.logs.stream.LogStream`, without the samples).
    path : Path
        The log written.
    write_s : float
        Wall time of writing the log, s (for an MCAP log, the writing done during the
        run and the closing).
    """

    result: SimulationResult
    path: Path
    write_s: float

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune simulate --json``)."""
        s = self.result.summary()
        head = {k: s.pop(k) for k in ("mode", "rig", "duration_s", "wall_s", "realtime_factor")}
        events = s.pop("events")
        return {"log": str(self.path), **head, "events": events, **s, "write_s": self.write_s}


@dataclass(frozen=True)
class ExtraSignals:
    """Signals logged next to the simulator's, that the caller computes piece by piece
    (a hybrid test's numerical substructure).

    Attributes
    ----------
    units : dict of str to str
        Name and unit of each, in channel order.
    values : callable
        ``values(piece)``: their samples over a :class:`~forcetune.simulator.run.RunPiece`.
    """

    units: dict[str, str]
    values: Callable[[RunPiece], dict[str, np.ndarray]]


#: The steps of :func:`simulate_to_log`, with what each one does (for progress displays).
STEPS = {
    "simulate": "play the excitation on the simulated rig (an MCAP log is written as it goes)",
    "write": "write the log (MCAP: close it, its summary and indexes)",
}


def simulate_to_log(
    out: str | os.PathLike,
    *,
    rig: Rig | str | os.PathLike,
    excitation: Multisine | str | os.PathLike,
    mode: str = "position",
    coefficients: Coefficients | str | os.PathLike | None = None,
    seed: int | None = 0,
    noise: bool = True,
    nonlinear: bool = False,
    substeps: int | None = None,
    force: bool = False,
    fmt: str | None = None,
    plot_decimate: int | None = None,
    progress: Progress | None = None,
    piece_samples: int = PIECE_SAMPLES,
    start_time_ns: int | None = None,
) -> SimulateRun:
    """Simulate a run and write its MCAP log.

    Parameters
    ----------
    out : path-like
        The log file (``.mcap``); refused before anything runs if it exists and ``force``
        is false.  Written atomically, so a failed run leaves no file under this name.
    rig : Rig, str or path-like
        A rig, a bundled rig's name or a rig file.
    excitation : Multisine or path-like
        The excitation definition (``forcetune excite``'s JSON), at the rig's outer rate.
    mode, seed, noise, nonlinear, substeps
        See :func:`forcetune.simulator.simulate`.
    coefficients : Coefficients or path-like, optional
        Force mode's compensator (``forcetune.coefficients/1`` file); default ``C2 = 1``.
    force : bool
        Replace an existing log.
    fmt : {"mcap", "hdf5", "tdms", "rpc"}, optional
        Log format (default: from the suffix of ``out``, else ``mcap``;
        :mod:`forcetune.logs.formats.save`).
    plot_decimate : int, optional
        Also write every ``plot_decimate``-th sample on the per-sample plot topics
        (:mod:`forcetune.logs.mcap.plot_topics`, for Foxglove and PlotJuggler; MCAP only).
    progress : callable, optional
        ``progress(step, "start" | "done")`` around each step of :data:`STEPS`.
    piece_samples : int
        Outer samples simulated and written at a time (MCAP); the log does not depend
        on it.
    start_time_ns : int, optional
        Time stamp of the first sample, ns since the Unix epoch (default: now, whole
        seconds).

    Returns
    -------
    SimulateRun
    """
    out = Path(out)
    if plot_decimate is not None and not (isinstance(plot_decimate, int) and plot_decimate >= 1):
        raise InputError(f"plot decimation must be a positive whole number, got {plot_decimate!r}")
    inputs = [x for x in (rig, excitation, coefficients) if isinstance(x, (str, os.PathLike))]
    check_new([out], force, inputs=inputs)  # before anything is read
    fmt = log_format(out, fmt)
    rig = rig if isinstance(rig, Rig) else load_rig(rig)
    if not isinstance(excitation, Multisine):
        excitation = load_excitation(excitation)
    if coefficients is not None and not isinstance(coefficients, Coefficients):
        coefficients = load_coefficients(coefficients)
    # As a rig's controller would: refuse an excitation over the rig's limits up front.
    enforce_limits(excitation, rig.limits.for_kind(excitation.kind))
    run = SimulationRun(
        rig,
        excitation,
        mode=mode,
        coefficients=coefficients,
        seed=seed,
        noise=noise,
        nonlinear=nonlinear,
        substeps=substeps,
        start_time_ns=start_time_ns,
        piece_samples=piece_samples,
    )
    if fmt == "mcap":
        return write_run(run, out, force, plot_decimate, progress)
    with step(progress, "simulate"):
        result = run.collect()
    t0 = time.perf_counter()
    with step(progress, "write"):
        path = save_log(result.log, out, fmt, force=force, plot_decimate=plot_decimate)
    return SimulateRun(result, Path(path), time.perf_counter() - t0)


def write_run(
    run: SimulationRun,
    out: Path,
    force: bool,
    plot_decimate: int | None = None,
    progress: Progress | None = None,
    extra: ExtraSignals | None = None,
    on_piece: Callable[[RunPiece], None] | None = None,
) -> SimulateRun:
    """Play ``run`` and write its MCAP log as it goes (a piece at a time).

    Parameters
    ----------
    run : SimulationRun
    out : Path
        The log (written atomically; an existing file only with ``force``).
    force, plot_decimate, progress
        As for :func:`simulate_to_log`.
    extra : ExtraSignals, optional
        More signals to log, after the simulator's.
    on_piece : callable, optional
        Called with each piece once it is written (to keep what the caller needs).
    """
    fs, t0_ns = run.sample_rate_hz, run.start_time_ns
    units = dict(run.units)
    if extra is not None:
        units.update(extra.units)

    def at(k: int) -> int:  # time of sample k, ns
        return t0_ns + round(k * 1e9 / fs)

    layouts = [SignalLayout(n, u, fs, t0_ns) for n, u in units.items()]
    write_s = 0.0
    with atomic_write(out, force) as fh:
        with step(progress, "simulate"):
            writer = LogWriter(
                fh,
                layouts,
                metadata=run.metadata,
                attachments=run.attachments,
                plot_decimate=plot_decimate,
            )
            for piece in run.pieces():
                t = time.perf_counter()
                for event, k in piece.events:
                    writer.add_events([event], at(k))
                values = piece.values if extra is None else {**piece.values, **extra.values(piece)}
                writer.add_samples(values)
                write_s += time.perf_counter() - t
                if on_piece is not None:
                    on_piece(piece)
        t = time.perf_counter()
        with step(progress, "write"):
            for event, k in run.end_events:
                writer.add_events([event], at(k))
            writer.finish(run.end_metadata)
    write_s += time.perf_counter() - t
    record = LogStream(
        signals={n: SignalInfo(n, fs, t0_ns, u, run.samples) for n, u in units.items()},
        metadata=run.full_metadata,
        attachments=dict(run.attachments),
        events=list(run.events),
        source=str(out),
    )
    result = SimulationResult(record, run.rig, run.mode, run.wall_s, run.interlock, run.integrator)
    return SimulateRun(result, out, write_s)
