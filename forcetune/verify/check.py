"""One force test on the simulator, measured: ``f/f_des`` against a spec, J1-J3, limit events.

``f/f_des`` of a multisine run is measured exactly as identification measures FRFs:
:func:`forcetune.pipeline.identify.analyse_log` locates the excitation in ``f_des``, cuts
the measured periods and forms the periodic spectra, and ``f/f_des`` is their ratio
(:meth:`forcetune.sysid.frf.PeriodicSpectra.frf`, with its standard deviation from the
period-to-period scatter).  It is scored with
:func:`forcetune.compensator.prediction.tracking_error` against the designed delay: the
force should arrive intact, ``tau_d`` late.

The verdict is on the measured values (simple acceptance); :func:`spec_use_bounds` says
whether it would stand if every line moved by its expanded uncertainty (two standard
deviations, in the spirit of ISO 14253-1's decision rules): a verdict within the noise
is *inconclusive*, and says so, instead of pretending.

A run is *failed*, whatever it measured, when the stroke interlock stopped it or a limit
event (force, velocity, valve, spool, end stop, ADC range) occurred anywhere in it: a
verification that leaves the rig's linear, safe range has not verified anything.  Its
``f/f_des`` is still measured (when the run was not stopped) so that the numbers show.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from forcetune.compensator import Coefficients
from forcetune.compensator.prediction import Spec, TrackingError, tracking_error
from forcetune.errors import InputError
from forcetune.excitation import Multisine
from forcetune.logs import Event, Log
from forcetune.pipeline.identify import analyse_log
from forcetune.rig import Rig
from forcetune.simulator import SimulationResult, force_loop_poles, simulate
from forcetune.sysid.checks import events_in
from forcetune.sysid.frf import locate_excitation
from forcetune.sysid.model import FRF
from forcetune.verify.tracking import TrackingIndices, tracking_indices


@dataclass(frozen=True, eq=False)
class ForceRun:
    """A simulated force run and what was measured from its log.

    Attributes
    ----------
    name : str
        ``compensated_multisine``, ``baseline_random``, ...
    excitation : Multisine
    simulation : SimulationResult
    frf : FRF, optional
        ``f/f_des`` at the lines of the band (multisine runs).
    tracking : TrackingError, optional
        ``frf`` scored against the spec (multisine runs).
    indices : TrackingIndices, optional
        J1-J3 over the measured period (random runs).
    failure : str, optional
        Why the run fails whatever it measured (interlock, limit events, unusable log).
    notes : tuple of str
        Warnings of the analysis.
    """

    name: str
    excitation: Multisine
    simulation: SimulationResult
    frf: FRF | None = None
    tracking: TrackingError | None = None
    indices: TrackingIndices | None = None
    failure: str | None = None
    notes: tuple[str, ...] = ()

    @property
    def log(self) -> Log:
        """The run's log."""
        return self.simulation.log

    @property
    def limit_events(self) -> list[Event]:
        """Limit events of the whole run."""
        return events_in(self.log.events, -(2**62), 2**62)

    @property
    def noise_max(self) -> float:
        """Largest standard deviation of ``|f/f_des|`` over the lines, relative (NaN if none)."""
        if self.frf is None:
            return float("nan")
        return float(np.max(self.frf.std / np.abs(self.frf.h)))


#: Coverage factor of the expanded uncertainty of the verdict.
COVERAGE = 2.0


def spec_use_bounds(
    frf: FRF, designed_delay_s: float, spec: Spec, coverage: float = COVERAGE
) -> tuple[float, float]:
    """Fraction of the spec used with every line moved towards, then away from, the spec.

    A complex FRF estimate with standard deviation ``s`` (circular noise) has about
    ``s / sqrt(2)`` of it along ``h`` (magnitude) and ``s / (sqrt(2) |h|)`` radians across
    it (phase).  The worst case over the lines is taken with each line's magnitude and
    phase errors reduced, then increased, by ``coverage`` of those.

    Returns
    -------
    (float, float)
        Lower and upper bound of the spec fraction used; the measured value lies between.
    """
    h = frf.h
    w = 2 * np.pi * frf.f_hz
    mag = np.abs(np.abs(h) - 1.0)
    phase = np.degrees(np.abs(np.angle(h * np.exp(1j * w * designed_delay_s))))
    s_mag = coverage * frf.std / np.sqrt(2.0)
    s_phase = np.degrees(coverage * frf.std / (np.sqrt(2.0) * np.abs(h)))

    def use(sign: float) -> float:
        m = np.maximum(mag + sign * s_mag, 0.0) / spec.magnitude
        p = np.maximum(phase + sign * s_phase, 0.0) / spec.phase_deg
        return float(np.max(np.maximum(m, p)))

    return use(-1.0), use(1.0)


def loop_instability(rig: Rig, coefficients: Coefficients) -> str | None:
    """Why the rig's linear force loop with ``coefficients`` is unstable, or None.

    Unstable means a pole of the closed outer loop (:func:`~forcetune.simulator.
    force_loop_poles`) or of ``G_r`` (in series with it) on or outside the unit circle.
    A slowly growing mode may not show in a short test; it fails the check all the same.
    """
    fs = rig.controller.outer_rate_hz
    for what, poles in (
        (
            f"the closed force loop on rig {rig.name} is unstable",
            force_loop_poles(rig, coefficients),
        ),
        ("G_r itself is unstable", coefficients.g_r.poles()),
        *(
            [("G_f itself is unstable", coefficients.g_f.poles())]
            if coefficients.g_f is not None
            else []
        ),
    ):
        if poles.size and np.max(np.abs(poles)) >= 1.0:
            p = poles[int(np.argmax(np.abs(poles)))]
            hz = abs(np.angle(p)) * fs / (2 * np.pi)
            return (
                f"{what}: pole radius {abs(p):.6g} at {hz:.3g} Hz (a longer test grows"
                " without bound)"
            )
    return None


def run_force_test(
    rig: Rig,
    excitation: Multisine,
    coefficients: Coefficients,
    *,
    seed: int,
    noise: bool = True,
    nonlinear: bool = False,
) -> SimulationResult:
    """Play a force excitation on the simulated rig with a compensator in the loop."""
    return simulate(
        rig,
        excitation,
        mode="force",
        coefficients=coefficients,
        seed=seed,
        noise=noise,
        nonlinear=nonlinear,
    )


def limit_failure(events: list[Event]) -> str | None:
    """Why a run with these events fails (the limit events of the whole run), or None."""
    events = events_in(events, -(2**62), 2**62)
    if events:
        kinds = sorted({e.kind for e in events})
        return f"{len(events)} limit event(s) ({', '.join(kinds)}); first: {events[0].message}"
    return None


def _failure(sim: SimulationResult) -> str | None:
    if sim.interlock is not None:
        return sim.interlock.message
    return limit_failure(sim.events)


def measure_force_log(
    name: str,
    log: Log,
    excitation: Multisine,
    band_hz: tuple[float, float],
    designed_delay_s: float | None,
    spec: Spec,
    decay_s: float | None = None,
) -> tuple[FRF, TrackingError, list[str]]:
    """``f/f_des`` of a force multisine's log over ``band_hz``, scored against ``spec``.

    Measured as identification measures FRFs (:func:`~forcetune.pipeline.identify.analyse_log`:
    the excitation located in ``f_des``, its measured periods cut, the period-averaged
    spectra); a simulated run's log or a rig's.

    Parameters
    ----------
    name : str
    log : Log
    excitation : Multisine
        The force multisine played.
    band_hz : (float, float)
    designed_delay_s : float or None
        ``tau_d`` the phase is judged against; None: the minimax fit of the measured phase.
    spec : Spec
    decay_s : float, optional
        Decay time of the structure's slowest mode (``2 m_st / c_st``), s: a start-up
        transient left in ``f`` is then named with the transient periods that remove it.

    Returns
    -------
    frf : FRF
        ``f/f_des`` at the lines of the band, with its standard deviation.
    tracking : TrackingError
    notes : list of str
        The analysis's warnings, and a start-up transient left in ``f``.

    Raises
    ------
    InputError
        What :func:`~forcetune.pipeline.identify.analyse_log` refuses (no excitation, a
        missing channel, fewer than 2 measured periods, limit events in them, ...).
    """
    analysis = analyse_log(log, excitation, band_hz)
    frf = analysis.spectra.frf("f", "f_des", "N/N")
    tracking = tracking_error(frf.f_hz, frf.h, designed_delay_s, spec)
    notes = list(analysis.warnings)
    f_transient = next(t for t in analysis.transients if t.channel == "f")
    if f_transient.significant:
        remedy = "more transient periods would remove it"
        if decay_s is not None and math.isfinite(decay_s) and decay_s > 0:
            more = f_transient.periods_to_settle(decay_s, excitation.period_s)
            remedy = (
                f"verify with --transient-periods {excitation.transient_periods + more}"
                f" to remove it (the structure decays with 2 m_st/c_st = {decay_s:.3g} s)"
            )
        notes.append(
            f"{name}: the first measured period of f differs from the others by"
            f" {100 * f_transient.level:.2g} % ({f_transient.ratio:.3g}x noise): start-up"
            f" transient; {remedy}"
        )
    return frf, tracking, notes


def measure_multisine(
    name: str,
    sim: SimulationResult,
    excitation: Multisine,
    band_hz: tuple[float, float],
    designed_delay_s: float | None,
    spec: Spec,
) -> ForceRun:
    """``f/f_des`` of a multisine run over ``band_hz``, scored against ``spec``.

    Parameters
    ----------
    name : str
    sim : SimulationResult
    excitation : Multisine
        The force multisine played.
    band_hz : (float, float)
    designed_delay_s : float or None
        ``tau_d`` the phase is judged against; None: the minimax fit of the measured phase.
    spec : Spec
    """
    failure = _failure(sim)
    run = ForceRun(name, excitation, sim, failure=failure)
    if sim.interlock is not None:
        return run
    # Limit events already fail the run; measure the rest of it as identification would.
    log = dataclasses.replace(sim.log, events=[]) if failure else sim.log
    st = sim.rig.structure
    decay_s = 2 * st.m_st / st.c_st if st.c_st > 0 else None
    try:
        frf, tracking, notes = measure_force_log(
            name, log, excitation, band_hz, designed_delay_s, spec, decay_s
        )
    except InputError as exc:
        return dataclasses.replace(run, failure=failure or str(exc))
    return dataclasses.replace(run, frf=frf, tracking=tracking, notes=tuple(notes))


def measure_random(name: str, sim: SimulationResult, excitation: Multisine) -> ForceRun:
    """J1-J3 of a random-force run over its measured period."""
    failure = _failure(sim)
    run = ForceRun(name, excitation, sim, failure=failure)
    if sim.interlock is not None:
        return run
    fs, _, (f, f_des) = sim.log.aligned(["f", "f_des"])
    start = locate_excitation(f_des, excitation, source=name).start
    seg = slice(start + excitation.measured_start, start + excitation.measured_stop)
    return dataclasses.replace(run, indices=tracking_indices(f[seg], f_des[seg], fs))


@dataclass(frozen=True, eq=False)
class ForceCheck:
    """A compensator's force tests: the multisine against the spec, the random force's J1-J3.

    Attributes
    ----------
    label : str
        ``compensated`` or ``baseline``.
    multisine : ForceRun
    random : ForceRun, optional
    instability : str, optional
        Why the linear loop of this compensator and rig is unstable (see
        :func:`loop_instability`); a short run may not show it.
    """

    label: str
    multisine: ForceRun
    random: ForceRun | None = None
    instability: str | None = None

    @property
    def runs(self) -> list[ForceRun]:
        return [r for r in (self.multisine, self.random) if r is not None]

    @property
    def failures(self) -> list[str]:
        """Reasons the check fails beyond the spec (instability, interlock, limit events,
        no data)."""
        out = [] if self.instability is None else [self.instability]
        out += [f"{r.name}: {r.failure}" for r in self.runs if r.failure]
        if self.multisine.tracking is None and not self.multisine.failure:
            out.append(f"{self.multisine.name}: f/f_des could not be measured")
        return out

    @property
    def passed(self) -> bool:
        """Spec met over the band and no run failed."""
        t = self.multisine.tracking
        return t is not None and t.spec_ratio <= 1.0 and not self.failures

    @property
    def spec_ratio_bounds(self) -> tuple[float, float]:
        """:func:`spec_use_bounds` of the multisine (NaN when not measured)."""
        run = self.multisine
        if run.frf is None or run.tracking is None:
            return (float("nan"), float("nan"))
        return spec_use_bounds(run.frf, run.tracking.designed_delay_s, run.tracking.spec)

    @property
    def conclusive(self) -> bool:
        """Whether the verdict stands with every line moved by its expanded uncertainty."""
        if self.failures:
            return True
        lo, hi = self.spec_ratio_bounds
        return bool(hi <= 1.0 or lo > 1.0)

    def summary(self) -> dict[str, Any]:
        """The keys of ``verify --json`` (and of its ``baseline``) for this compensator."""
        t, ix = self.multisine.tracking, None if self.random is None else self.random.indices
        nan = float("nan")
        d: dict[str, Any] = {"pass": self.passed}
        d["band_hz"] = list(t.band_hz) if t else None
        d["lines"] = None if self.multisine.frf is None else int(self.multisine.frf.f_hz.size)
        for key in ("magnitude_min", "magnitude_max", "phase_error_max_deg"):
            d[key] = getattr(t, key) if t else nan
        d["magnitude_min_hz"] = t.magnitude_min_hz if t else nan
        d["magnitude_max_hz"] = t.magnitude_max_hz if t else nan
        d["magnitude_error_max"] = (
            max(abs(t.magnitude_min - 1), abs(t.magnitude_max - 1)) if t else nan
        )
        d["error_max"] = t.error_max if t else nan
        d["spec_ratio"] = t.spec_ratio if t else nan
        d["spec_ratio_bounds"] = list(self.spec_ratio_bounds)
        d["conclusive"] = self.conclusive
        d["designed_delay_s"] = t.designed_delay_s if t else nan
        d["noise_std_max"] = self.multisine.noise_max
        for key in ("nrms_error", "peak_error", "delay_ms", "nrms_error_aligned",
                    "peak_error_aligned"):  # fmt: skip
            d[key] = getattr(ix, key) if ix else nan
        d["limit_events"] = sum(len(r.limit_events) for r in self.runs)
        d["failures"] = self.failures
        return d
