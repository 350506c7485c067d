"""The simulate stage: load rig, excitation and coefficients, run the simulator, write the log."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from forcetune.compensator import Coefficients, load_coefficients
from forcetune.errors import InputError
from forcetune.excitation import Multisine, enforce_limits, load_excitation
from forcetune.fileio import check_new
from forcetune.logs.formats.save import log_format, save_log
from forcetune.progress import Progress, step
from forcetune.rig import Rig, load_rig
from forcetune.simulator import SimulationResult, simulate


@dataclass(frozen=True)
class SimulateRun:
    """What :func:`simulate_to_log` did.

    Attributes
    ----------
    result : SimulationResult
    path : Path
        The log written.
    write_s : float
        Wall time of writing the log, s.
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


#: The steps of :func:`simulate_to_log`, with what each one does (for progress displays).
STEPS = {
    "simulate": "play the excitation on the simulated rig",
    "write": "write the log (MCAP)",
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
    with step(progress, "simulate"):
        result = simulate(
            rig,
            excitation,
            mode=mode,
            coefficients=coefficients,
            seed=seed,
            noise=noise,
            nonlinear=nonlinear,
            substeps=substeps,
        )
    t0 = time.perf_counter()
    with step(progress, "write"):
        path = save_log(result.log, out, fmt, force=force, plot_decimate=plot_decimate)
    return SimulateRun(result, Path(path), time.perf_counter() - t0)
