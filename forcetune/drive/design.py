"""The zero-delay drive: the command computed offline so that the force arrives on time.

For a history known in advance no causal loop is needed.  With the identified models,
the force a drive produces is ``F = H(f) D`` (:mod:`forcetune.drive.response`), so the
drive that gives the desired force with no delay is

    D = R(f) F_des / H(f),    for a position drive  x_cmd = R (1/k_lc + S) f_des / IL,

evaluated by FFT over the padded drive (:mod:`forcetune.drive.layout`): ``IL`` the best
inner-loop estimate (:mod:`forcetune.drive.inner_loop`: the measured FRF where measured,
the stable refit elsewhere), ``R`` the zero-phase roll-off above the band
(:mod:`forcetune.drive.band`).  The inverse is non-causal (it advances by the inner
loop's delay, and the roll-off is two-sided), which an offline drive can be; the lead
holds what comes before the record.  The command is then faded in and out, the
predicted force recomputed from the faded command, and every rig limit checked
(:mod:`forcetune.drive.limits`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.fft import irfft, rfft, rfftfreq

from forcetune.compensator import Coefficients
from forcetune.drive.band import DriveBand, drive_band
from forcetune.drive.drive import Drive
from forcetune.drive.force_error import force_error
from forcetune.drive.inner_loop import InnerLoopEstimate, inner_loop_estimate
from forcetune.drive.layout import (
    DEFAULT_FADE_S,
    DEFAULT_LEAD_S,
    DriveLayout,
    decay_rate,
    drive_layout,
)
from forcetune.drive.limits import limit_peaks
from forcetune.drive.response import SIGNAL, DriveResponse, drive_response
from forcetune.errors import InputError
from forcetune.history import ForceHistory
from forcetune.sysid.model import IdentifiedModel


def _slowest_decay(model: IdentifiedModel, coefficients: Coefficients | None) -> float:
    """Slowest decay rate of the responses involved, 1/s."""
    st = model.structure
    rate = decay_rate(st.c_st, st.m_st)
    if coefficients is not None:
        fs = coefficients.sample_rate_hz
        for tf in coefficients.filters().values():
            p = tf.poles()
            if p.size:
                r = float(np.max(np.abs(p)))
                if 0 < r < 1:
                    rate = min(rate, -fs * math.log(r))
    return rate


def predicted_signals(drive_spec: np.ndarray, response: DriveResponse, samples: int, n_fft: int):
    """The drive's predicted force and the spectra the limit check needs.

    Returns
    -------
    force : ndarray, shape (samples,)
        Predicted force, N.
    spectra : dict
        ``name -> (rfft spectrum over n_fft, predicted)`` of the drive signal, the
        predicted force, piston and (force drives) command.
    """
    f_spec = response.force * drive_spec
    force = irfft(f_spec, n_fft)[:samples]
    name = SIGNAL[response.kind][0]
    spectra: dict[str, tuple[np.ndarray, bool]] = {name: (drive_spec, False), "f": (f_spec, True),
                                                  "x_p": (response.piston * drive_spec, True)}  # fmt: skip
    if response.kind == "force":
        spectra["x_cmd"] = (response.command * drive_spec, True)
    return force, spectra


def design_drive(
    history: ForceHistory,
    model: IdentifiedModel,
    limits: dict[str, float],
    *,
    coefficients: Coefficients | None = None,
    band_hz: tuple[float, float] | None = None,
    rolloff_end_hz: float | None = None,
    lead_s: float = DEFAULT_LEAD_S,
    tail_s: float | None = None,
    fade_s: float = DEFAULT_FADE_S,
    inner_loop: InnerLoopEstimate | None = None,
    provenance: dict[str, Any] | None = None,
) -> Drive:
    """The zero-delay drive of a force history (see the module docstring).

    Parameters
    ----------
    history : ForceHistory
        The desired force at the rig's outer rate.
    model : IdentifiedModel
        The identified rig.
    limits : dict
        The rig's ``stroke`` (m), ``velocity`` (m/s), ``acceleration`` (m/s^2) and
        ``force`` (N) limits that are set.
    coefficients : Coefficients, optional
        The real-time compensator the rig runs: the drive is then the pre-shaped
        ``f_des`` (a force drive), else ``x_cmd`` (a position drive).
    band_hz : (float, float), optional
        Band the drive relies on, within the model's (default the model's).
    rolloff_end_hz : float, optional
        End of the command's roll-off, Hz (default twice the band's top).
    lead_s, tail_s, fade_s
        See :func:`forcetune.drive.layout.drive_layout`.
    inner_loop : InnerLoopEstimate, optional
        Default :func:`~forcetune.drive.inner_loop.inner_loop_estimate` of the model.
    provenance : dict, optional
        Recorded in the drive (files and their hashes).

    Returns
    -------
    Drive
        Not yet checked against its limits (:meth:`Drive.refuse_over_limits`).
    """
    fs = history.sample_rate_hz
    if coefficients is not None and abs(coefficients.sample_rate_hz - fs) > 1e-9 * fs:
        raise InputError(
            f"the coefficients run at {coefficients.sample_rate_hz:g} Hz but the rig's outer"
            f" rate is {fs:g} Hz"
        )
    warnings = []
    model_fs = model.provenance.get("sample_rate_hz")
    if model_fs and abs(float(model_fs) - fs) > 1e-9 * fs:
        warnings.append(
            f"the model was measured at {float(model_fs):g} Hz but the drive plays at {fs:g} Hz:"
            " the hold inside the measured inner loop differs"
        )
    il = inner_loop or inner_loop_estimate(model)
    frf = model.frf.get("inner_loop")
    model_band = (
        (float(il.f_hz[0]), float(il.f_hz[-1])) if il.f_hz.size else tuple(model.inner_loop.band_hz)
    )
    if frf is None or not frf.f_hz.size:
        warnings.append(
            "the model has no measured inner-loop FRF: the drive inverts the fitted inner-loop"
            " model alone"
        )
    band: DriveBand = drive_band(model_band, fs, band_hz, rolloff_end_hz)
    layout: DriveLayout = drive_layout(
        fs, history.n, _slowest_decay(model, coefficients), lead_s=lead_s, tail_s=tail_s,
        fade_s=fade_s,
    )  # fmt: skip
    n_fft, samples = layout.n_fft, layout.samples
    f = rfftfreq(n_fft, 1.0 / fs)
    response = drive_response(
        f, il.response(f), model.structure.compliance(f), model.compliance.k_lc, coefficients
    )
    target = layout.target(history.f_des)
    r = band.rolloff(f)
    keep = r > 0
    d_spec = np.zeros(f.size, dtype=complex)
    d_spec[keep] = r[keep] * rfft(target, n_fft)[keep] / response.force[keep]
    signal = irfft(d_spec, n_fft)[:samples] * layout.command_window()
    drive_spec = rfft(signal, n_fft)
    force, spectra = predicted_signals(drive_spec, response, samples, n_fft)
    rec = layout.record_slice
    predicted = force_error(force[rec], history.f_des, fs, band.f_hi_hz, source="predicted force")
    peaks = limit_peaks(spectra, limits, n_fft, samples, fs, layout.lead / fs)
    prov = dict(provenance or {})
    prov["inner_loop"] = il.describe()
    prov["structure"] = {"m_st": model.structure.m_st, "c_st": model.structure.c_st,
                         "k_st": model.structure.k_st, "f_n_hz": model.structure.f_n_hz,
                         "zeta": model.structure.zeta}  # fmt: skip
    prov["k_lc"] = model.compliance.k_lc
    kind = "position" if coefficients is None else "force"
    return Drive(
        kind=kind,
        signal=signal,
        f_target=target,
        layout=layout,
        band=band,
        response=response,
        predicted_force=force,
        predicted=predicted,
        limits=peaks,
        rig_limits=dict(limits),
        provenance=prov,
        warnings=tuple(warnings),
    )
