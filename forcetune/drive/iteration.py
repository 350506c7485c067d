"""From a measured run to the next drive (time waveform replication).

:func:`next_drive` scores the run (:mod:`forcetune.drive.measure`), decides whether to go
on (:mod:`forcetune.drive.verdict`) and, if so, makes the next drive with the update of
:mod:`forcetune.drive.update`, faded like the first and checked against the rig's limits
with the model's responses.  Its predicted force is the measured force plus the change
the measured FRF predicts.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.fft import irfft, rfft, rfftfreq

from forcetune.drive.design import predicted_signals
from forcetune.drive.drive import Drive
from forcetune.drive.force_error import force_error
from forcetune.drive.limits import limit_peaks
from forcetune.drive.measure import DriveRun
from forcetune.drive.update import (
    DEFAULT_GAIN,
    DEFAULT_SMOOTHING_HZ,
    MeasuredFRF,
    drive_update,
    error_weight,
    measured_frf,
)
from forcetune.drive.verdict import Verdict, judge
from forcetune.errors import InputError


@dataclass(frozen=True, eq=False)
class IterationStep:
    """One measured run and what follows from it.

    Attributes
    ----------
    drive : Drive
        The drive that was played.
    run : DriveRun
    record : dict
        The run's entry in the next drive's ``runs``.
    verdict : Verdict
    next : Drive or None
        The next drive (None when the verdict is to stop).
    frf : MeasuredFRF or None
    """

    drive: Drive
    run: DriveRun
    record: dict[str, Any]
    verdict: Verdict
    next: Drive | None
    frf: MeasuredFRF | None = None

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "iteration": self.drive.iteration,
            "run": self.run.summary(),
            "verdict": self.verdict.to_dict(),
            "next": None if self.next is None else {
                "iteration": self.next.iteration,
                "gain": self.next.gain,
                "retry": self.next.retry,
                "predicted": self.next.predicted.to_dict(),
            },
            "frf": self.record.get("frf"),
        }  # fmt: skip


def next_drive(
    drive: Drive,
    run: DriveRun,
    *,
    gain: float | None = None,
    smoothing_hz: float = DEFAULT_SMOOTHING_HZ,
    log_name: str | None = None,
) -> IterationStep:
    """Score a run of ``drive`` and make the next drive (see the module docstring).

    Parameters
    ----------
    drive : Drive
        The drive that was played.
    run : DriveRun
        Its measured run (:func:`forcetune.drive.measure.measure_run`).
    gain : float, optional
        Gain of the update, in (0, 1); default the drive's own, else
        :data:`~forcetune.drive.update.DEFAULT_GAIN` (halved on a retry).
    smoothing_hz : float
        Width of the local averages of the update, Hz.
    log_name : str, optional
        Recorded with the run.

    Raises
    ------
    InputError
        A gain outside (0, 1) or a non-positive smoothing width.
    """
    if gain is not None and not (math.isfinite(gain) and 0 < gain < 1):
        raise InputError(f"the iteration gain must be between 0 and 1, got {gain!r}")
    if not (math.isfinite(smoothing_hz) and smoothing_hz > 0):
        raise InputError(f"the smoothing width must be positive, got {smoothing_hz!r} Hz")
    record = {
        "iteration": drive.iteration,
        "retry": drive.retry,
        "gain": drive.gain,
        "log": log_name or run.source,
        **run.summary(),
    }
    verdict = judge([*drive.runs, record])
    record["verdict"] = verdict.to_dict()
    if verdict.action == "stop":
        return IterationStep(drive, run, record, verdict, None)
    base_gain = gain if gain is not None else (drive.gain or DEFAULT_GAIN)
    if verdict.action == "retry":
        if drive.basis is None:
            raise InputError("the drive has no earlier drive to step back to")
        start, force, step_gain = drive.basis[0], drive.basis[1], 0.5 * base_gain
    else:
        start, force, step_gain = drive.signal, run.force, base_gain
    lay, fs = drive.layout, drive.sample_rate_hz
    n_fft, samples = lay.n_fft, lay.samples
    f_hz = rfftfreq(n_fft, 1.0 / fs)
    bins = max(1, round(smoothing_hz * n_fft / fs))
    d_spec = rfft(start, n_fft)
    predicted = rfft(irfft(drive.response.force * d_spec, n_fft)[:samples], n_fft)
    frf = measured_frf(drive.response.force, predicted, rfft(force, n_fft), bins)
    window = lay.error_window()
    e_spec = rfft(window * (drive.f_target - force), n_fft)
    noise = run.noise_rms if math.isfinite(run.noise_rms) else 0.0
    weight = error_weight(e_spec, noise**2 * float(np.sum(window**2)), bins)
    rolloff = drive.band.rolloff(f_hz)
    delta = drive_update(e_spec, frf, weight, step_gain, rolloff)
    signal = irfft(d_spec + delta, n_fft)[:samples] * lay.command_window()
    new_spec = rfft(signal, n_fft)
    change = irfft(frf.h * (new_spec - d_spec), n_fft)[:samples]
    f_pred = force + change
    _, spectra = predicted_signals(new_spec, drive.response, samples, n_fft)
    spectra["f"] = (rfft(f_pred, n_fft), True)
    peaks = limit_peaks(spectra, drive.limits_given(), n_fft, samples, fs, lay.lead / fs)
    rec = lay.record_slice
    pred = force_error(f_pred[rec], drive.record, fs, drive.band.f_hi_hz, source="predicted force")
    inside = f_hz <= drive.band.f_hi_hz
    record["frf"] = {
        **frf.describe(inside, np.abs(predicted) ** 2),
        "error_weight_mean": float(np.sum(weight[inside] * np.abs(e_spec[inside]) ** 2)
                                   / max(float(np.sum(np.abs(e_spec[inside]) ** 2)), 1e-300)),
        "smoothing_hz": bins * fs / n_fft,
    }  # fmt: skip
    nxt = dataclasses.replace(
        drive,
        signal=signal,
        predicted_force=f_pred,
        predicted=pred,
        limits=peaks,
        iteration=drive.iteration + 1,
        gain=step_gain,
        retry=verdict.action == "retry",
        runs=(*drive.runs, record),
        basis=(start, force),
        warnings=drive.warnings,
    )
    return IterationStep(drive, run, record, verdict, nxt, frf)
