"""The iterate stage: a logged run of a drive in, the next drive out; or the whole loop on
the simulator.

:func:`iterate_log` reads a drive directory and a log of it having been played
(:func:`forcetune.logs.open_log`), measures the run, and writes the next drive (or says
why iteration stops).  :func:`iterate_simulated` does the whole loop on the simulated rig:
the zero-delay drive of a history (or a drive directory to start from), then play,
measure, correct, play again, up to a number of runs, with every drive and every log
written under one directory::

    DIR/iteration-0/drive.json, drive.csv, drive.drv, drive.npz, run.mcap
    DIR/iteration-1/...
    DIR/iterate.json          the runs, their errors and the verdict
"""

from __future__ import annotations

import json
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forcetune.compensator import Coefficients, load_coefficients
from forcetune.drive import (
    DEFAULT_SMOOTHING_HZ,
    IterationStep,
    drive_paths,
    load_drive,
    measure_run,
    next_drive,
    save_drive,
)
from forcetune.errors import InputError, Refused
from forcetune.fileio import check_new, jsonable, write_text
from forcetune.logs import open_log, write_log
from forcetune.pipeline.drive import make_drive
from forcetune.rig import Rig, load_rig
from forcetune.simulator import simulate

RUN_LOG = "run.mcap"
SUMMARY = "iterate.json"
_ITERATION_SUFFIX = re.compile(r"(.*?)-(\d+)")


def default_next_directory(drive_dir: str | os.PathLike, iteration: int) -> Path:
    """``drive`` -> ``drive-1``, ``drive-1`` -> ``drive-2``: next to the drive directory."""
    d = Path(drive_dir)
    if not d.name:  # "." or "/": name it after the directory itself
        d = d.resolve()
    m = _ITERATION_SUFFIX.fullmatch(d.name)
    base = m.group(1) if m and int(m.group(2)) == iteration - 1 else d.name
    return d.with_name(f"{base}-{iteration}")


@dataclass(eq=False)
class IterateResult:
    """What :func:`iterate_log` did.

    Attributes
    ----------
    step : IterationStep
    directory : Path or None
        The next drive's directory (None when iteration stops).
    files : list of Path
    wall_s : float
    """

    step: IterationStep
    directory: Path | None
    files: list[Path] = field(default_factory=list)
    wall_s: float = float("nan")

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune iterate --json``)."""
        return {
            **self.step.summary(),
            "directory": None if self.directory is None else str(self.directory),
            "files": [str(f) for f in self.files],
            "wall_s": self.wall_s,
        }


def _write_next(step: IterationStep, out: Path | None, force: bool, inputs: list) -> list[Path]:
    if step.next is None or out is None:
        return []
    step.next.refuse_over_limits()
    return save_drive(step.next, out, force=force, inputs=inputs)


def iterate_log(
    drive_dir: str | os.PathLike,
    log: str | os.PathLike,
    *,
    out_dir: str | os.PathLike | None = None,
    channel_map: str | os.PathLike | None = None,
    gain: float | None = None,
    smoothing_hz: float = DEFAULT_SMOOTHING_HZ,
    force: bool = False,
) -> IterateResult:
    """Measure a logged run of a drive and write the next drive.

    Parameters
    ----------
    drive_dir : path-like
        The drive directory that was played.
    log : path-like
        Its log (MCAP, or CSV / per-sample MCAP with ``channel_map``).
    out_dir : path-like, optional
        Where the next drive goes (default :func:`default_next_directory`).
    gain, smoothing_hz
        See :func:`forcetune.drive.next_drive`.
    force : bool
        Replace the files of an existing directory (never an input).

    Raises
    ------
    InputError
        A bad drive directory or log, a log that does not contain the drive, a next
        drive over a rig limit, an existing file without ``force``.
    """
    t0 = time.perf_counter()
    drive = load_drive(drive_dir)
    out = (
        Path(out_dir)
        if out_dir is not None
        else default_next_directory(drive_dir, drive.iteration + 1)
    )
    inputs = [log, channel_map, *drive_paths(drive_dir).values()]
    check_new(drive_paths(out).values(), force, inputs=inputs)
    if not Path(log).is_file():
        raise InputError(f"log {log} does not exist")
    run = measure_run(open_log(log, channel_map), drive)
    step = next_drive(drive, run, gain=gain, smoothing_hz=smoothing_hz, log_name=Path(log).name)
    files = _write_next(step, out, force, inputs)
    return IterateResult(step, out if files else None, files, time.perf_counter() - t0)


@dataclass(eq=False)
class SimulatedIteration:
    """What :func:`iterate_simulated` did.

    Attributes
    ----------
    steps : list of IterationStep
        One per run played.
    directories : list of Path
        The drive directories, ``iteration-0`` first.
    logs : list of Path
    verdict : str
        The last step's verdict message.
    rig : str
    nonlinear : bool
    drive_s : float
        Wall time of the zero-delay drive (0 if started from a directory), s.
    step_s : list of float
        Wall time of each iterate step (measure the run, make and write the next drive), s.
    simulate_s : list of float
        Wall time of each simulated run (with writing its log), s.
    wall_s : float
    """

    steps: list[IterationStep]
    directories: list[Path]
    logs: list[Path]
    verdict: str
    rig: str
    nonlinear: bool
    drive_s: float = 0.0
    step_s: list[float] = field(default_factory=list)
    simulate_s: list[float] = field(default_factory=list)
    wall_s: float = float("nan")

    @property
    def first_iteration(self) -> int:
        """Iteration of the first drive played."""
        return self.steps[0].drive.iteration

    @property
    def best(self) -> int:
        """The run with the smallest in-band error."""
        return self.steps[-1].verdict.best_iteration

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune iterate --rig ... --json``)."""
        return {
            "rig": self.rig,
            "nonlinear": self.nonlinear,
            "runs": [s.summary() for s in self.steps],
            "verdict": self.verdict,
            "best_iteration": self.best,
            "best_directory": str(self.directories[self.best - self.first_iteration]),
            "directories": [str(d) for d in self.directories],
            "logs": [str(p) for p in self.logs],
            "drive_s": self.drive_s,
            "step_s": self.step_s,
            "simulate_s": self.simulate_s,
            "wall_s": self.wall_s,
        }


def iterate_simulated(
    source: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    rig: Rig | str | os.PathLike,
    runs: int,
    model: str | os.PathLike | None = None,
    coefficients: str | os.PathLike | Coefficients | None = None,
    nonlinear: bool = False,
    seed: int = 0,
    noise: bool = True,
    gain: float | None = None,
    smoothing_hz: float = DEFAULT_SMOOTHING_HZ,
    force: bool = False,
    progress: Callable[[str], None] | None = None,
    **history_options: Any,
) -> SimulatedIteration:
    """Iterate a drive on the simulated rig (see the module docstring).

    Parameters
    ----------
    source : path-like
        A force history (then ``model`` is needed for its zero-delay drive) or a drive
        directory to start from.
    out_dir : path-like
    rig : Rig, str or path-like
        The simulated rig (its outer rate and limits also shape the drive).
    runs : int
        Runs to play at most (the zero-delay drive is the first).
    model : path-like, optional
        Identified model (for a history).
    coefficients : path-like or Coefficients, optional
        For a force drive: the compensator the simulated rig runs.
    nonlinear, seed, noise
        See :func:`forcetune.simulator.simulate`; run ``k`` uses seed ``seed + k``.
    gain, smoothing_hz
        See :func:`forcetune.drive.next_drive`.
    force : bool
        Replace existing files under ``out_dir``.
    progress : callable, optional
        Called with one line after each run.
    **history_options
        Passed to :func:`forcetune.pipeline.drive.make_drive` (``kind``, ``columns``,
        ``mass_kg``, ``scale``, ``resample``, ``baseline``, ``taper_s``, ``band_hz``,
        ``rolloff_end_hz``, ``lead_s``, ``tail_s``, ``fade_s``).

    Raises
    ------
    InputError
        Bad input (as :func:`make_drive` and :func:`iterate_log`).
    Refused
        The simulated rig stopped a run (its stroke interlock).
    """
    t0 = time.perf_counter()
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise InputError(f"runs must be a whole number of at least 1, got {runs!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} is not a directory")
    rig_obj = rig if isinstance(rig, Rig) else load_rig(rig)
    coeffs = coefficients
    if coeffs is not None and not isinstance(coeffs, Coefficients):
        coeffs = load_coefficients(coeffs)
    src = Path(source)
    from_dir = src.is_dir()
    inputs = [p for p in (source, model, coefficients, rig) if isinstance(p, (str, os.PathLike))]
    first = 0
    if from_dir:
        inputs += list(drive_paths(src).values())
        first = load_drive(src).iteration

    def iteration_dir(it: int) -> Path:
        return out / f"iteration-{it}"

    its = range(first, first + runs)
    planned = [out / SUMMARY, *(iteration_dir(it) / RUN_LOG for it in its)]
    for it in range(first + (1 if from_dir else 0), first + runs + 1):
        planned += drive_paths(iteration_dir(it)).values()
    check_new(planned, force, inputs=inputs)
    drive_s = 0.0
    if from_dir:
        drive = load_drive(src)
        directories = [src]
    else:
        if model is None:
            raise InputError("a history needs --model for its zero-delay drive")
        t1 = time.perf_counter()
        made = make_drive(source, iteration_dir(0), model=model, rig=rig_obj,
                          coefficients=coeffs, force=force, **history_options)  # fmt: skip
        drive_s = time.perf_counter() - t1
        drive, directories = made.drive, [iteration_dir(0)]
    if drive.kind == "force" and coeffs is None:
        raise InputError("a force drive needs the coefficients the rig runs (--coeffs)")
    if drive.kind == "position" and coeffs is not None:
        raise InputError("a position drive is played without coefficients (drop --coeffs)")
    steps: list[IterationStep] = []
    logs: list[Path] = []
    step_s: list[float] = []
    sim_s: list[float] = []
    for k in range(runs):
        it = drive.iteration
        log_path = iteration_dir(it) / RUN_LOG
        t1 = time.perf_counter()
        sim = simulate(rig_obj, drive.signal, mode=drive.kind, coefficients=coeffs,
                       seed=seed + k, noise=noise, nonlinear=nonlinear)  # fmt: skip
        write_log(sim.log, log_path, force=force)
        sim_s.append(time.perf_counter() - t1)
        logs.append(log_path)
        if sim.interlock is not None:
            raise Refused(
                f"the simulated rig stopped the run of iteration {it} ({directories[-1]}):"
                f" {sim.interlock.message}"
            )
        t1 = time.perf_counter()
        run = measure_run(sim.log, drive)
        step = next_drive(drive, run, gain=gain, smoothing_hz=smoothing_hz, log_name=str(log_path))
        steps.append(step)
        if step.next is not None:
            _write_next(step, iteration_dir(it + 1), force, inputs)
            directories.append(iteration_dir(it + 1))
        step_s.append(time.perf_counter() - t1)
        if progress:
            e = run.error
            progress(
                f"iteration {it}: J1 {e.indices.delay_ms:+.3f} ms, J2 {100 * e.j2:.3g} % (in"
                f" band {100 * e.in_band:.3g} %, outside {100 * e.out_of_band:.3g} %, noise"
                f" floor {100 * (e.noise_floor or 0):.3g} %): {step.verdict.message}"
            )
        if step.next is None:
            break
        drive = step.next
    verdict = steps[-1].verdict.message
    if steps[-1].next is not None:
        verdict += f" (after {len(steps)} run(s); the next drive, not played: {directories[-1]})"
    result = SimulatedIteration(
        steps, directories, logs, verdict, rig_obj.name, nonlinear,
        drive_s, step_s, sim_s, time.perf_counter() - t0,
    )  # fmt: skip
    write_text(out / SUMMARY, json.dumps(jsonable(result.summary()), indent=2) + "\n", force=force)
    return result
