"""Force histories as a test signal: every way of commanding the force, side by side.

A force history known in advance (a ground-motion record's effective force, a prepared
waveform) can be played four ways on the simulated rig:

``tuned``
    as ``f_des`` through the real-time compensator of the coefficient file;
``C2 = 1``
    as ``f_des`` through ``x_cmd = f_des / k_lc + x_st``;
``zero-delay drive``
    as the ``x_cmd`` computed offline from the identified models
    (:func:`forcetune.drive.design_drive`), in position mode;
``iterated drive``
    that drive played, measured and corrected on the rig (:func:`forcetune.drive.next_drive`)
    up to a number of runs; the best run is kept.

Each is scored over the record by J1 (delay), J2 (normalised RMS error) and J3
(normalised peak error), also after removing J1, with J2 split into the band and above it
and the load cell's noise floor (:func:`forcetune.drive.force_error`).  All runs share the
drive's layout (lead, record, tail), so the force-mode runs play exactly the target the
drives are made for.  The drive runs' logs carry that target as ``f_des`` and their method
in the metadata, so a report shows them like the force-mode runs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.compensator import Coefficients
from forcetune.drive import Drive, ForceError, design_drive, force_error, measure_run, next_drive
from forcetune.drive.layout import decay_rate, drive_layout
from forcetune.drive.measure import noise_rms
from forcetune.errors import InputError
from forcetune.history import ForceHistory
from forcetune.logs import METHOD_METADATA, Log, Signal
from forcetune.rig import Rig
from forcetune.simulator import simulate
from forcetune.sysid.model import IdentifiedModel

#: The methods, in the order they are shown.
METHODS = ("tuned", "C2 = 1", "zero-delay drive", "iterated drive")


@dataclass(frozen=True, eq=False)
class HistoryRun:
    """One way of playing the history, and how well the force followed it.

    Attributes
    ----------
    method : str
        One of :data:`METHODS`.
    error : ForceError or None
        Over the record (None when the run did not finish).
    log : Log or None
        The run's log (with ``f_des`` the target and the method in its metadata).
    failure : str or None
        Why it did not finish (the rig's interlock).
    iteration : int or None
        The drive's iteration (drives only).
    """

    method: str
    error: ForceError | None
    log: Log | None = None
    failure: str | None = None
    iteration: int | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        d: dict[str, Any] = {"method": self.method, "iteration": self.iteration}
        d["failure"] = self.failure
        d.update(self.error.to_dict() if self.error is not None else {})
        return d


@dataclass(frozen=True, eq=False)
class HistoryCheck:
    """The history played every way.

    Attributes
    ----------
    history : ForceHistory
    runs : list of HistoryRun
        In the order of :data:`METHODS` (the drives only with a model).
    iterations : list of dict
        Each run of the drive (the zero-delay one first): iteration, J2, J2 in the band,
        and the verdict after it (why the iteration stopped, after the last).
    band_top_hz : float
        Top of the band the drives rely on (the split of J2), Hz.
    warnings : list of str
    """

    history: ForceHistory
    runs: list[HistoryRun]
    iterations: list[dict[str, Any]] = field(default_factory=list)
    band_top_hz: float = float("nan")
    warnings: list[str] = field(default_factory=list)

    @property
    def verdict(self) -> str | None:
        """The iteration's last verdict (None without drives)."""
        return self.iterations[-1]["verdict"] if self.iterations else None

    def run(self, method: str) -> HistoryRun | None:
        """The run of ``method`` (None if not played)."""
        return next((r for r in self.runs if r.method == method), None)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the ``history`` section of ``verify.json``)."""
        h = self.history
        return {
            "source": h.summary(),
            "duration_s": h.duration_s,
            "sample_rate_hz": h.sample_rate_hz,
            "rms_N": h.rms,
            "peak_N": float(np.max(np.abs(h.f_des))),
            "band_top_hz": self.band_top_hz,
            "runs": {r.method: r.to_dict() for r in self.runs},
            "iterations": list(self.iterations),
            "verdict": self.verdict,
            "warnings": list(self.warnings),
        }


def _with_target(log: Log, target: np.ndarray, method: str) -> Log:
    """The log with the target force as ``f_des`` (drives) and the method recorded."""
    signals = dict(log.signals)
    if "f_des" not in signals:
        ref = signals["f"]
        n = min(ref.values.size, target.size)
        values = np.zeros(ref.values.size)
        values[:n] = target[:n]
        signals["f_des"] = Signal("f_des", values, ref.sample_rate_hz, ref.t0_ns, "N")
    return dataclasses.replace(
        log, signals=signals, metadata={**log.metadata, METHOD_METADATA: method}
    )


def _force(log: Log) -> np.ndarray:
    return log.signal("f").values


#: The demo's record is scaled to this fraction of the largest scale its zero-delay drive
#: passes every limit at (the iterated drives differ from it by the few per cent the
#: iteration corrects).
DRIVE_LIMIT_FRACTION = 0.9


def history_scale_within_limits(
    rig: Rig, history: ForceHistory, model: IdentifiedModel
) -> float:
    """The largest factor (at most 1) ``history`` can be played by, as the zero-delay drive
    of ``model``, within the rig's limits, times :data:`DRIVE_LIMIT_FRACTION` when it is
    below 1.

    The drive is linear in the record, so its peaks scale with it.
    """
    from forcetune.rig.limits import largest_scale

    drive = design_drive(history, model, rig.limits.given())
    scale = largest_scale((p.value, p.limit) for p in drive.limits)
    return 1.0 if scale >= 1.0 else DRIVE_LIMIT_FRACTION * scale


def check_history(
    rig: Rig,
    history: ForceHistory,
    pairs: dict[str, Coefficients],
    *,
    model: IdentifiedModel | None = None,
    iterations: int = 0,
    seed: int = 0,
    noise: bool = True,
    nonlinear: bool = False,
) -> HistoryCheck:
    """Play ``history`` with each compensator of ``pairs`` and, with ``model``, as drives.

    Parameters
    ----------
    rig : Rig
        The simulated rig.
    history : ForceHistory
        At the rig's outer rate.
    pairs : dict of str to Coefficients
        ``tuned`` and ``C2 = 1`` (either may be missing).
    model : IdentifiedModel, optional
        The identified rig, for the zero-delay drive and its iteration.
    iterations : int
        Runs of the iterated drive after the zero-delay one (0: none).
    seed, noise, nonlinear
        Of the simulated runs (run ``k`` of this check gets ``seed + k``).

    Raises
    ------
    InputError
        A history at another rate than the rig's outer rate, iterations without a model,
        or a drive over the rig's limits.
    """
    fs = rig.controller.outer_rate_hz
    if abs(history.sample_rate_hz - fs) > 1e-9 * fs:
        raise InputError(
            f"the history is at {history.sample_rate_hz:g} Hz, the rig's outer rate is {fs:g} Hz"
        )
    if iterations and model is None:
        raise InputError("iterating a drive needs the identified model (--model)")
    if int(iterations) != iterations or iterations < 0:
        raise InputError(f"iterations must be a non-negative whole number, got {iterations!r}")
    warnings: list[str] = []
    drive: Drive | None = None
    if model is not None:
        drive = design_drive(history, model, rig.limits.given())
        drive.refuse_over_limits()
        layout, target, band_top = drive.layout, drive.f_target, drive.band.f_hi_hz
    else:
        st = _structure(pairs)
        layout = drive_layout(fs, history.n, decay_rate(*st) if st else 1.0)
        target = np.zeros(layout.samples)
        target[layout.record_slice] = history.f_des
        band_top = 0.4 * fs
    rec = layout.record_slice
    runs: list[HistoryRun] = []
    k = 0
    noise_level = None
    for method in ("tuned", "C2 = 1"):
        c = pairs.get(method)
        if c is None:
            continue
        sim = simulate(rig, target, mode="force", coefficients=c, seed=seed + k, noise=noise,
                       nonlinear=nonlinear)  # fmt: skip
        k += 1
        log = _with_target(sim.log, target, method)
        if sim.interlock is not None:
            runs.append(HistoryRun(method, None, log, sim.interlock.message))
            continue
        f = _force(log)
        if f.size < rec.stop:
            runs.append(HistoryRun(method, None, log, "the run ended before the record did"))
            continue
        if noise_level is None:
            noise_level = noise_rms(f, fs, min(2.0 * band_top, 0.4 * fs)) if noise else 0.0
        err = force_error(f[rec], history.f_des, fs, band_top, noise_level or None)
        runs.append(HistoryRun(method, err, log))
    steps: list[dict[str, Any]] = []
    if drive is not None:
        best: HistoryRun | None = None
        current = drive
        for it in range(iterations + 1):
            sim = simulate(rig, current.signal, mode="position", seed=seed + k, noise=noise,
                           nonlinear=nonlinear)  # fmt: skip
            k += 1
            method = "zero-delay drive" if it == 0 else "iterated drive"
            log = _with_target(sim.log, current.f_target, method)
            if sim.interlock is not None:
                failed = HistoryRun(method, None, log, sim.interlock.message, current.iteration)
                runs.append(failed)
                break
            run = measure_run(log, current)
            record = HistoryRun(method, run.error, log, None, current.iteration)
            if it == 0:
                runs.append(record)
            elif best is None or run.error.in_band < best.error.in_band:
                best = record
            step = next_drive(current, run)
            steps.append(
                {
                    "iteration": current.iteration,
                    "J2": run.error.j2,
                    "J2_in_band": run.error.in_band,
                    "verdict": step.verdict.message,
                }
            )
            if step.next is None or it == iterations:
                break
            current = step.next
        if best is not None:
            runs.append(best)
    return HistoryCheck(history, runs, steps, float(band_top), warnings)


def _structure(pairs: dict[str, Coefficients]) -> tuple[float, float] | None:
    """``(c_st, m_st)`` recorded in a coefficient file, for the ring-down of the layout."""
    for c in pairs.values():
        st = (c.model or {}).get("structure") if isinstance(c.model, dict) else None
        if isinstance(st, dict):
            c_st, m_st = st.get("c_st"), st.get("m_st")
            if isinstance(c_st, int | float) and isinstance(m_st, int | float) and m_st > 0:
                return float(c_st), float(m_st)
    return None
