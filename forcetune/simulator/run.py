"""``simulate``: play an excitation on a rig, the way the lab's rig would, into a :class:`Log`.

A run is played a piece at a time (:class:`SimulationRun`): the excitation's samples, the
sensor noise, the plant's and controllers' states and the limit events all carry over
from one piece to the next, so a long run is written to its log while it goes on
(:mod:`forcetune.pipeline.simulate`) in memory that does not grow with its length, and
the pieces together are, bit for bit, the run :func:`simulate` returns in one
:class:`Log`.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune import __version__
from forcetune.compensator import Coefficients, c2_one
from forcetune.errors import InputError
from forcetune.excitation import Multisine
from forcetune.logs import (
    COEFFICIENTS_ATTACHMENT,
    EXCITATION_ATTACHMENT,
    RIG_ATTACHMENT,
    SIGNALS,
    Event,
    Log,
    Signal,
)
from forcetune.rig import Rig, load_rig
from forcetune.simulator import linear
from forcetune.simulator import nonlinear as nonlinear_sim
from forcetune.simulator.events import Final, RunEvents
from forcetune.simulator.force_command import GIVEN_FORCE, ForceCommand
from forcetune.simulator.inner_loop import lifted_loop
from forcetune.simulator.sensors import NoiseStream, SensorNoise, adc

MODES = ("position", "force")

#: Logged signals, in channel order.
LOGGED = ("x_cmd", "x_p", "f", "x_st", "u", "dp")

#: Outer samples simulated per piece (64 s at 1024 Hz: a few MB of work arrays).
PIECE_SAMPLES = 1 << 16

#: Run-metadata keys only known once the run has ended (written last in a log): the
#: integrator (a nonlinear run refines its step where it must), the duration and the
#: interlock's stop.
END_METADATA = ("integrator", "duration_s", "stopped")


@dataclass(eq=False)
class SimulationResult:
    """A simulated run.

    Attributes
    ----------
    log : Log
        The test log, as a rig logger would write it (or, for a run written to its
        log as it went, :class:`~forcetune.logs.stream.LogStream`: the record without
        the samples, which are in the file).
    rig : Rig
    mode : str
        ``position`` or ``force``.
    wall_s : float
        Wall time of the simulation (not of writing the log), s.
    interlock : Event or None
        The stroke interlock, if it stopped the run.
    integrator : str
        How the plant was integrated.
    """

    log: Log
    rig: Rig
    mode: str
    wall_s: float
    interlock: Event | None
    integrator: str

    @property
    def duration_s(self) -> float:
        """Simulated time, s."""
        return self.log.signal("x_p").duration_s

    @property
    def realtime_factor(self) -> float:
        """Simulated time over wall time."""
        return self.duration_s / self.wall_s if self.wall_s > 0 else math.inf

    @property
    def events(self) -> list[Event]:
        """Limit events, in time order."""
        return self.log.events

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune simulate --json``, without ``log``)."""
        t0 = self.log.signal("x_p").t0_ns
        return {
            "mode": self.mode,
            "rig": self.rig.name,
            "model": self.log.metadata["model"],
            "excitation_id": self.log.metadata["excitation_id"],
            "seed": int(self.log.metadata["seed"]) if self.log.metadata["seed"] else None,
            "noise": self.log.metadata["noise"] == "true",
            "samples": self.log.signal("x_p").n,
            "sample_rate_hz": self.log.signal("x_p").sample_rate_hz,
            "duration_s": self.duration_s,
            "wall_s": self.wall_s,
            "realtime_factor": self.realtime_factor,
            "stopped": self.interlock is not None,
            "interlock": self.interlock.message if self.interlock else None,
            "events": [{"time_s": (e.time_ns - t0) * 1e-9, **e.to_dict()} for e in self.events],
        }


def _drive(
    rig: Rig, excitation: Multisine | np.ndarray, mode: str
) -> tuple[Multisine | np.ndarray, int, str]:
    """The drive (a definition, played a piece at a time, or samples), its length and id."""
    fs = rig.controller.outer_rate_hz
    if isinstance(excitation, Multisine):
        if abs(excitation.sample_rate_hz - fs) > 1e-9 * fs:
            raise InputError(
                f"excitation {excitation.id} is sampled at {excitation.sample_rate_hz:g} Hz but rig"
                f" {rig.name} runs its outer loop at {fs:g} Hz (design it with"
                f" `forcetune excite --fs {fs:g}`)"
            )
        if excitation.kind != mode:
            want = "--mode force" if excitation.kind == "force" else "--mode position"
            raise InputError(
                f"excitation {excitation.id} is a {excitation.kind} excitation"
                f" ({excitation.signal_name}); it drives {want}"
            )
        return excitation, excitation.n_samples, excitation.id
    x = np.asarray(excitation, dtype=float)
    if x.ndim != 1 or x.size == 0 or not np.all(np.isfinite(x)):
        raise InputError("the drive signal must be a non-empty 1-D array of finite numbers")
    return x, x.size, "array-" + hashlib.sha256(x.tobytes()).hexdigest()[:12]


@dataclass(eq=False)
class RunPiece:
    """A piece of a simulated run, as the rig logger records it.

    Attributes
    ----------
    start : int
        Index of its first sample in the run.
    values : dict of str to ndarray, shape (m,)
        The logged signals (:data:`LOGGED`, and ``f_des`` in force mode), in their SI units.
    events : list of (Event, int)
        Limit events that became final in this piece (or, for the last piece, at the end
        of the run), with the sample at which they did (:mod:`forcetune.simulator.events`).
    """

    start: int
    values: dict[str, np.ndarray]
    events: list[Final] = field(default_factory=list)

    @property
    def n(self) -> int:
        """Samples in the piece."""
        return int(self.values["x_cmd"].size)


class SimulationRun:
    """A run on the simulated rig, played a piece at a time (:meth:`pieces`).

    Everything known before the run (its signals, the metadata of its start, the
    attachments) is there on construction; what the run decides (how long it lasted,
    whether the interlock stopped it, its events, the integrator it needed, the wall
    time) once :meth:`pieces` has been read through.

    Parameters
    ----------
    rig, excitation, mode, coefficients, seed, noise, nonlinear, substeps, start_time_ns
        See :func:`simulate`.
    force_command : ForceCommand, optional
        Force mode: what sets ``f_des`` each outer sample while the run goes on, from the
        drive sample (``excitation``, then an array: for a hybrid test the ground
        acceleration) and the measured signals (:mod:`forcetune.simulator.force_command`);
        the logged ``f_des`` is what it returned.  Default: the drive is ``f_des``.
    piece_samples : int
        Outer samples per piece (rounded up to whole blocks of
        :data:`forcetune.simulator.linear.CHUNK`); the result does not depend on it.

    Raises
    ------
    InputError
        As :func:`simulate`.
    """

    def __init__(
        self,
        rig: Rig | str | os.PathLike[str],
        excitation: Multisine | np.ndarray,
        *,
        mode: str = "position",
        coefficients: Coefficients | None = None,
        seed: int | None = 0,
        noise: bool = True,
        nonlinear: bool = False,
        substeps: int | None = None,
        start_time_ns: int | None = None,
        piece_samples: int = PIECE_SAMPLES,
        force_command: ForceCommand | None = None,
    ):
        if not isinstance(rig, Rig):
            rig = load_rig(rig)
        if mode not in MODES:
            raise InputError(f"unknown mode {mode!r}; choose position or force")
        fs = rig.controller.outer_rate_hz
        self.drive, self.planned, excitation_id = _drive(rig, excitation, mode)
        if mode == "position" and coefficients is not None:
            raise InputError("a coefficient file only applies to force mode (--mode force)")
        if force_command is not None and (mode != "force" or isinstance(excitation, Multisine)):
            raise InputError("a force command drives a force-mode run of a drive array")
        if mode == "force":
            if coefficients is None:
                coefficients = c2_one(rig.compliance.k_lc, fs)
            elif abs(coefficients.sample_rate_hz - fs) > 1e-9 * fs:
                raise InputError(
                    f"the coefficients run at {coefficients.sample_rate_hz:g} Hz but rig"
                    f" {rig.name} runs its outer loop at {fs:g} Hz"
                )
        if start_time_ns is None:
            start_time_ns = int(time.time()) * 1_000_000_000
        block = linear.CHUNK
        self.piece_samples = max(1, -(-int(piece_samples) // block)) * block
        self.rig, self.mode, self.coefficients = rig, mode, coefficients
        self.force_command = GIVEN_FORCE if force_command is None else force_command
        self.seed, self.noise, self.nonlinear, self.substeps = seed, noise, nonlinear, substeps
        self.sample_rate_hz, self.start_time_ns = fs, start_time_ns
        self.names = [n for n in (*LOGGED, "f_des") if n != "f_des" or mode == "force"]
        self.units = {n: SIGNALS[n][0] for n in self.names}
        self.metadata = self._start_metadata(excitation_id)
        self.attachments = {RIG_ATTACHMENT: rig.to_toml().encode("utf-8")}
        if isinstance(excitation, Multisine):
            self.attachments[EXCITATION_ATTACHMENT] = excitation.to_json().encode("utf-8")
        if coefficients is not None:
            self.attachments[COEFFICIENTS_ATTACHMENT] = coefficients.to_json().encode("utf-8")
        # What the run decides (set by pieces()).
        self.samples = 0
        self.wall_s = 0.0
        self.interlock: Event | None = None
        self.events: list[Event] = []
        self.end_events: list[Final] = []
        self.integrator = (
            "exact (zero-order-hold matrix exponential at the inner rate, lifted to the outer rate)"
        )
        self.end_metadata: dict[str, str] = {}

    def _start_metadata(self, excitation_id: str) -> dict[str, str]:
        rig, fs, start_time_ns = self.rig, self.sample_rate_hz, self.start_time_ns
        metadata = {
            "mode": self.mode,
            "rig": rig.name,
            "excitation_id": excitation_id,
            "sample_rate_hz": repr(float(fs)),
            "toolkit_version": __version__,
            "start_time": np.datetime_as_string(np.datetime64(start_time_ns, "ns"), unit="ms")
            + "Z",
            "seed": "" if self.seed is None else str(self.seed),
            "noise": "true" if self.noise else "false",
            "model": "nonlinear" if self.nonlinear else "linear",
            "inner_rate_hz": repr(float(rig.controller.inner_rate_hz)),
            "transport_delay_samples": str(rig.controller.transport_delay_samples),
            "simulator": f"forcetune.simulator {__version__}",
        }
        if self.nonlinear:
            metadata["nonlinear"] = ",".join(
                name
                for name in ("orifice", "spool_saturation", "friction", "end_stops")
                if getattr(rig.nonlinear, name)
            )
        if self.coefficients is not None:
            metadata["compensator"] = (
                ", ".join(
                    f"{name} {tf.num.size}/{tf.den.size}"
                    for name, tf in self.coefficients.filters().items()
                )
                + " coefficients (num/den)"
            )
        return metadata

    def _inputs(self) -> Iterator[tuple[np.ndarray, SensorNoise]]:
        """The drive and the sensor noise of each piece."""
        drive, step = self.drive, self.piece_samples
        w = NoiseStream(self.rig, self.planned, self.seed, self.noise)
        period = drive.periodic() if isinstance(drive, Multisine) else None
        for a in range(0, self.planned, step):
            b = min(self.planned, a + step)
            d = drive.samples(a, b, period) if period is not None else drive[a:b]
            yield d, w.take(b - a)

    def pieces(self) -> Iterator[RunPiece]:
        """Play the run a piece at a time.

        Yields
        ------
        RunPiece
            Consecutive pieces.  A run the interlock stops ends with the piece holding
            the sample where it tripped.

        Notes
        -----
        Once read through, :attr:`samples`, :attr:`interlock`, :attr:`events`,
        :attr:`end_events` (those that became final at the end of the run: the count of
        excursions beyond the listed ones, the stroke and the interlock),
        :attr:`end_metadata` (:data:`END_METADATA`) and :attr:`wall_s` (the time spent
        simulating, not consuming the pieces) describe the run.
        """
        rig, fs, sensors = self.rig, self.sample_rate_hz, self.rig.sensors
        t_wall = time.perf_counter()
        compensator = self.coefficients.filter() if self.coefficients is not None else None
        current: list[tuple[np.ndarray, SensorNoise]] = []  # the piece being simulated

        def feed() -> Iterator[tuple[np.ndarray, SensorNoise]]:
            for item in self._inputs():
                current.append(item)
                yield item

        runner = None
        command = self.force_command
        if self.nonlinear:
            runner = nonlinear_sim.NonlinearRun(rig, self.mode, compensator, self.substeps, command)
            trajectories = runner.pieces(feed())
        elif self.mode == "position":
            trajectories = linear.position_pieces(rig, lifted_loop(rig), feed())
        else:
            trajectories = linear.force_pieces(rig, lifted_loop(rig), feed(), compensator, command)
        tracker = RunEvents(rig, self.start_time_ns, fs, self.nonlinear)
        start = 0
        stopped_at = x_p_at_stop = None
        for traj in trajectories:
            _, w = current.pop()
            m = traj.n
            out = traj.outputs
            with np.errstate(over="ignore", invalid="ignore"):
                measured = {
                    "x_p": adc(out["meas_x_p"] + w.x_p[:m, 0], sensors.x_p),
                    "x_st": adc(out["meas_x_st"] + w.x_st[:m], sensors.x_st),
                    "f": adc(out["meas_f"] + w.f[:m], sensors.f),
                    "dp": adc(out["meas_dp"] + w.dp[:m], sensors.dp) if sensors.dp else out["dp"],
                }
            events = tracker.update(traj, measured, start)
            values = {"x_cmd": traj.x_cmd, "u": out["u"], **measured}
            if self.mode == "force":
                values["f_des"] = traj.f_des
            piece = RunPiece(start, {n: values[n] for n in self.names}, events)
            if traj.stopped_at is not None:
                stopped_at = traj.stopped_at
                x_p_at_stop = measured["x_p"][stopped_at - start]
            start += m
            self.samples = start
            self.wall_s += time.perf_counter() - t_wall
            yield piece
            t_wall = time.perf_counter()
        self.end_events = tracker.finish(start, stopped_at, x_p_at_stop)
        self.interlock, self.events = tracker.interlock, tracker.events
        if runner is not None:
            self.integrator = runner.integrator.describe()
        self.end_metadata = {"integrator": self.integrator, "duration_s": repr(start / fs)}
        if self.interlock is not None:
            self.end_metadata["stopped"] = self.interlock.message
        self.wall_s += time.perf_counter() - t_wall

    @property
    def full_metadata(self) -> dict[str, str]:
        """The run's metadata: that of its start, then :attr:`end_metadata`."""
        return {**self.metadata, **self.end_metadata}

    def collect(self) -> SimulationResult:
        """Play the run and keep it whole: the :class:`SimulationResult` of :func:`simulate`."""
        pieces = [p.values for p in self.pieces()]
        fs, t0 = self.sample_rate_hz, self.start_time_ns
        signals = {
            name: Signal(name, _join([p[name] for p in pieces]), fs, t0, self.units[name])
            for name in self.names
        }
        log = Log(
            signals=signals,
            metadata=self.full_metadata,
            attachments=dict(self.attachments),
            events=list(self.events),
        )
        return SimulationResult(
            log, self.rig, self.mode, self.wall_s, self.interlock, self.integrator
        )


def simulate(
    rig: Rig | str | os.PathLike[str],
    excitation: Multisine | np.ndarray,
    *,
    mode: str = "position",
    coefficients: Coefficients | None = None,
    seed: int | None = 0,
    noise: bool = True,
    nonlinear: bool = False,
    substeps: int | None = None,
    start_time_ns: int | None = None,
) -> SimulationResult:
    """Run an excitation on the simulated rig.

    Parameters
    ----------
    rig : Rig, str or path-like
        The rig, or a bundled rig's name or a rig file's path.
    excitation : Multisine or ndarray
        The definition (its sample rate must be the rig's outer rate), or the drive
        samples themselves at the outer rate: ``x_cmd`` (m) in position mode, ``f_des``
        (N) in force mode.
    mode : {"position", "force"}
        ``position``: the excitation is ``x_cmd``.  ``force``: it is ``f_des``, and the
        outer loop ``x_cmd = G_r f_des + G_y x_st (+ G_f f)`` runs on the measured ``x_st`` (and
        ``f``).
    coefficients : Coefficients, optional
        Force mode's compensator; default ``C2 = 1`` (:func:`~forcetune.compensator.c2_one`).
    seed : int or None
        Seed of the sensor noise.
    noise : bool
        ``False``: no white sensor noise (the ADCs still quantise).
    nonlinear : bool
        Simulate the nonlinearities the rig's ``[nonlinear]`` table switches on.
    substeps : int, optional
        Integration steps per inner sample in nonlinear mode (default: enough for the
        explicit terms, see :mod:`forcetune.simulator.nonlinear`).
    start_time_ns : int, optional
        Time stamp of the first sample, ns since the Unix epoch (default: now, whole
        seconds).

    Returns
    -------
    SimulationResult
        The whole run in memory (:class:`SimulationRun` plays it a piece at a time).

    Raises
    ------
    InputError
        Unknown mode, excitation at another rate or of the wrong kind, coefficients in
        position mode or at another rate.
    """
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
    )
    return run.collect()


def _join(parts: list[np.ndarray]) -> np.ndarray:
    return parts[0] if len(parts) == 1 else np.concatenate(parts)
