"""Limit events of a run: stroke interlock, force, velocity, valve, spool, end stops, ADC range.

Limits are checked at the logged samples (the outer rate).  An *excursion* is a run of
consecutive samples beyond a limit; each excursion gives one
:class:`~forcetune.logs.Event` at its first sample, carrying the peak value reached and
how long it lasted.  At most :data:`MAX_PER_KIND` excursions of one kind are listed; a
last event of that kind counts the rest.
"""

from __future__ import annotations

import numpy as np

from forcetune.logs import SIGNALS, Event
from forcetune.rig import Rig
from forcetune.simulator.trajectory import Trajectory

MAX_PER_KIND = 20


def excursions(values: np.ndarray, limit: float, inclusive: bool = False) -> list[tuple[int, int]]:
    """Runs of samples with ``|values| > limit`` (``>=`` if ``inclusive``).

    Returns
    -------
    list of (start, stop)
        Half-open index ranges.
    """
    a = np.abs(values)
    over = (a >= limit) if inclusive else (a > limit)
    over |= ~np.isfinite(values)
    if not over.any():
        return []
    edges = np.diff(np.concatenate(([0], over.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _time_ns(t0_ns: int, k: int, fs: float) -> int:
    return t0_ns + round(k * 1e9 / fs)


def excursion_events(
    kind: str,
    label: str,
    signal: str | None,
    unit: str,
    values: np.ndarray,
    limit: float,
    t0_ns: int,
    fs: float,
    inclusive: bool = False,
) -> list[Event]:
    """One event per excursion of ``values`` beyond ``limit``."""
    runs = excursions(values, limit, inclusive)
    events = []
    for start, stop in runs[:MAX_PER_KIND]:
        seg = values[start:stop]
        finite = np.isfinite(seg)
        peak = (
            float(seg[np.argmax(np.where(finite, np.abs(seg), -1.0))])
            if finite.any()
            else float("nan")
        )
        events.append(
            Event(
                time_ns=_time_ns(t0_ns, start, fs),
                kind=kind,
                message=(
                    f"{label} {peak:.4g} {unit} beyond the limit {limit:.4g} {unit}"
                    f" at t = {start / fs:.4f} s for {(stop - start) / fs * 1e3:.0f} ms"
                ),
                signal=signal,
                value=peak,
                limit=float(limit),
            )
        )
    if len(runs) > MAX_PER_KIND:
        rest = runs[MAX_PER_KIND:]
        events.append(
            Event(
                time_ns=_time_ns(t0_ns, rest[0][0], fs),
                kind=kind,
                message=(
                    f"{len(rest)} more {label} excursions beyond {limit:.4g} {unit} between"
                    f" t = {rest[0][0] / fs:.3f} s and {rest[-1][1] / fs:.3f} s"
                ),
                signal=signal,
                limit=float(limit),
            )
        )
    return events


def run_events(
    rig: Rig,
    traj: Trajectory,
    measured: dict[str, np.ndarray],
    t0_ns: int,
    fs: float,
    nonlinear: bool,
) -> tuple[list[Event], Event | None]:
    """All limit events of a run, in time order, and the interlock event if it tripped.

    ``valve``: the controller's output beyond the valve-command range; ``spool_saturation``:
    the spool asked to move to or beyond its travel limit (``K_v |u| >= spool_limit``), i.e.
    the valve delivers its full flow whatever the controller wants.  Nonlinear runs check
    these at every inner sample (the command is clipped there); linear runs, whose model
    has no such limits, flag the logged samples beyond them.

    Parameters
    ----------
    rig : Rig
    traj : Trajectory
        True values, pre-noise ADC inputs and saturation records of the run.
    measured : dict
        Logged (noisy, quantised) channels by signal name.
    t0_ns : int
        Time of the first sample, ns.
    fs : float
        Sample rate, Hz.
    nonlinear : bool
        Whether the run simulated the nonlinearities.
    """
    lim, nl = rig.limits, rig.nonlinear
    outputs, stopped_at = traj.outputs, traj.stopped_at
    events: list[Event] = []
    events += excursion_events("force", "f", "f", "N", measured["f"], lim.force, t0_ns, fs)
    if lim.velocity is not None:
        events += excursion_events(
            "velocity", "piston velocity", None, "m/s", outputs["v_p"], lim.velocity, t0_ns, fs
        )
    spool = rig.servovalve.spool_limit
    if traj.saturation is not None:
        valve_cmd, demand, inclusive = traj.saturation["valve"], traj.saturation["spool"], True
    else:
        valve_cmd, demand, inclusive = outputs["u"], rig.servovalve.k_v * outputs["u"], False
    events += excursion_events("valve", "valve command", "u", "V", valve_cmd, lim.valve, t0_ns, fs)
    events += excursion_events(
        "spool_saturation", "spool demand", None, "(full flow = 1)", demand, spool, t0_ns, fs,
        inclusive=inclusive,
    )  # fmt: skip
    if nonlinear and nl.end_stops:
        events += excursion_events(
            "end_stop", "piston", None, "m", outputs["x_p"], rig.actuator.half_stroke, t0_ns, fs
        )
    for ch, sensor in rig.sensors.channels().items():
        events += excursion_events(
            "adc_overrange",
            f"{ch} ADC input",
            ch,
            SIGNALS[ch][0],
            outputs[f"meas_{ch}"],
            sensor.adc_range,
            t0_ns,
            fs,
        )
    interlock = None
    if stopped_at is not None:
        x = float(measured["x_p"][stopped_at])
        t = stopped_at / fs
        events.append(
            Event(
                _time_ns(t0_ns, stopped_at, fs),
                "stroke",
                f"x_p {x * 1e3:.4g} mm beyond the stroke limit {lim.stroke * 1e3:.4g} mm at t = {t:.4f} s",
                "x_p",
                x,
                lim.stroke,
            )
        )
        interlock = Event(
            _time_ns(t0_ns, stopped_at, fs),
            "interlock",
            f"stroke interlock: measured x_p = {x * 1e3:.4g} mm beyond +-{lim.stroke * 1e3:.4g} mm"
            f" at t = {t:.4f} s; run stopped",
            "x_p",
            x,
            lim.stroke,
        )
        events.append(interlock)
    events.sort(key=lambda e: e.time_ns)  # stable: the interlock comes last at its instant
    return events, interlock
