"""The identify stage: inner-loop delay, structure m/c/k and k_LC from logged multisine tests.

:func:`identify` takes :class:`~forcetune.logs.Log` objects (so it runs without files),
finds the excitation in each, forms the FRFs ``x_p/x_cmd``, ``x_st/f`` and
``f/(x_p - x_st)`` from the measured periods (:mod:`forcetune.sysid.frf`), fits the
models of :mod:`forcetune.sysid` to all logs together and returns the
:class:`~forcetune.sysid.model.IdentifiedModel` with the joint covariance of
``(tau_s, m_st, c_st, k_st, k_lc)``, quality figures and warnings, and provenance.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from forcetune import __version__
from forcetune.errors import InputError
from forcetune.excitation import Multisine, load_excitation
from forcetune.fileio import check_new
from forcetune.logs import Log, open_log
from forcetune.logs.channel_map import as_channel_map
from forcetune.logs.formats.dispatch import open_log_stream
from forcetune.logs.log import RIG_ATTACHMENT
from forcetune.logs.map_lines import map_origin, name_unit_warnings
from forcetune.logs.stream import CHUNK_SAMPLES, LogStream, stream_of
from forcetune.progress import Progress, Steps
from forcetune.rig import Rig, load_rig
from forcetune.rig.file import parse_rig
from forcetune.sysid.actuator import ActuatorModel, fit_actuator
from forcetune.sysid.checks import ClippingCheck, events_in
from forcetune.sysid.compliance import fit_compliance
from forcetune.sysid.delay_names import PHASE_SLOPE_FIT
from forcetune.sysid.frf import (
    PeriodicSpectra,
    SpectraAccumulator,
    TransientCheck,
    noise_variance,
    nonlinear_distortion,
    transient_check,
)
from forcetune.sysid.inner_loop import (
    MAGNITUDE_TOLERANCE,
    PHASE_TOLERANCE_DEG,
    InnerLoopFit,
    LoadResonance,
    fit_delay_rational,
    fit_pure_delay,
    pure_delay_valid_to_hz,
)
from forcetune.sysid.locate import ExcitationMatch, locate_in_stream
from forcetune.sysid.model import CHI2_LIMIT, FRF, IdentifiedModel
from forcetune.sysid.plausibility import (
    check_against_rig,
    check_spectra,
    check_structure,
    settle,
)
from forcetune.sysid.plot import PLOTS, write_plots
from forcetune.sysid.relation import RelationFit, joint_covariance, relation_data
from forcetune.sysid.structure import fit_structure

#: Channels every identification needs (``f_des`` too in force-controlled runs).
CHANNELS = ("x_cmd", "x_p", "x_st", "f")

#: Coherence below which a line counts as poorly measured, and the fraction of such
#: lines in an FRF above which a warning is given.
COHERENCE_THRESHOLD = 0.9
LOW_COHERENCE_FRACTION = 0.1

#: Normalised cost above which a model is said not to explain its FRF within the noise.
CHI2_WARNING = CHI2_LIMIT


@dataclass(eq=False)
class LogAnalysis:
    """One log's periodic spectra and the checks made on it."""

    log: Log
    excitation: Multisine
    match: ExcitationMatch
    spectra: PeriodicSpectra
    sample_rate_hz: float
    t0_ns: int
    transients: list[TransientCheck]
    distortion: list[dict[str, Any]]
    noise_rms: dict[str, float]
    warnings: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.log.name


def analyse_log(
    log: Log | LogStream,
    excitation: Multisine | None = None,
    band_hz: tuple[float, float] | None = None,
    *,
    chunk_samples: int = CHUNK_SAMPLES,
) -> LogAnalysis:
    """Locate the excitation in one log, cut its measured periods and check them.

    A log that ends before the excitation does (or starts after its measured periods
    begin) is analysed from the whole measured periods it holds, with a warning saying
    how many; with fewer than 2 it is refused.

    The samples are gone through a chunk at a time, three times: twice the command, to
    locate the excitation (:func:`~forcetune.sysid.locate.locate_in_stream`), then every
    channel, one DFT per measured period (:class:`~forcetune.sysid.frf.SpectraAccumulator`)
    and the clipping check; a :class:`~forcetune.logs.stream.LogStream` reads its file
    on each pass, so the memory held is that of a chunk and of the per-period spectra,
    not that of the log.  The result does not depend on the chunk size.

    Parameters
    ----------
    log : Log or LogStream
    excitation : Multisine, optional
        Overrides the definition attached to the log.
    band_hz : (float, float), optional
        Lines kept, Hz (default: all excited lines).
    chunk_samples : int
        Samples per chunk of each pass.

    Raises
    ------
    InputError
        Missing excitation or channel, another sample rate than the excitation's, an
        excitation not found in the command (or found as well a whole number of periods
        away), fewer than 2 whole measured periods in the log or in the excitation, no
        excited line in the band, clipped signals or limit events in the measured periods,
        or samples there that the reader found missing, unreadable or logged twice with
        different values.
    """
    stream = log if isinstance(log, LogStream) else stream_of(log)
    ms = excitation if excitation is not None else stream.excitation()
    if ms is None:
        raise InputError(
            f"{stream.name}: no excitation definition attached to the log; give it with"
            " --excitation FILE"
        )
    names = list(CHANNELS)
    if ms.signal_name not in names:
        names.append(ms.signal_name)
    fs, t0_ns, _, n = stream.time_base(names)
    if abs(fs - ms.sample_rate_hz) > 1e-6 * fs:
        raise InputError(
            f"{stream.name}: signals are sampled at {fs:g} Hz but excitation {ms.id} at"
            f" {ms.sample_rate_hz:g} Hz"
        )
    if ms.periods < 2:
        raise InputError(
            f"{stream.name}: excitation {ms.id} has {ms.periods} measured period(s); at least"
            " 2 are needed to estimate the noise"
        )

    def command():
        for start, x in stream.chunks([ms.signal_name], chunk_samples, align=names):
            yield start, x[0]

    match = locate_in_stream(command, n, ms, source=stream.name, chunk_samples=chunk_samples)
    _refuse_damage(stream, names, ms, fs, t0_ns, match)
    measured = [c for c in names if c != ms.signal_name]
    clipping = ClippingCheck(measured)
    rows = [names.index(c) for c in measured]
    acc = SpectraAccumulator(
        names,
        ms,
        match.start,
        n,
        drop_periods=match.first_period,
        periods=match.periods,
        source=stream.name,
        also=lambda seg: clipping.update(seg[rows]),
    )
    for start, values in stream.chunks(names, chunk_samples):
        acc.feed(start, values)
        if start + values.shape[-1] >= acc.span[1]:
            break  # the measured periods are in: the rest of the log is not needed
    ps = acc.result()
    lo, hi = ps.start, ps.start + ps.periods * ms.period_samples
    clipped = clipping.result()
    if clipped:
        c = clipped[0]
        t = (lo + c.index) / fs
        raise InputError(
            f"{stream.name}: {c.channel} is clipped at {c.value:.6g}: {c.run} consecutive"
            f" samples at that value from {t:.3f} s into the log ({c.count} in the measured"
            " periods); lower the excitation level or the channel's gain"
        )
    dt_ns = 1e9 / fs
    t_lo, t_hi = t0_ns + round(lo * dt_ns), t0_ns + round(hi * dt_ns)
    hits = events_in(stream.events, t_lo, t_hi)
    if hits:
        e = hits[0]
        raise InputError(
            f"{stream.name}: {e.kind} event during the measured periods,"
            f" {(e.time_ns - t0_ns) * 1e-9:.3f} s into the log ({e.message});"
            f" {len(hits)} such event(s)"
        )
    warnings = [f"{stream.name}: reader: {w}" for w in stream.warnings]
    missing = match.describe_missing(ms)
    if match.periods < ms.periods:
        last = match.first_period + match.periods
        warnings.append(
            f"{stream.name}: the log holds {match.periods} of the {ms.periods} measured periods"
            f" of excitation {ms.id} ({missing}): identified from those {match.periods}"
            f" (measured periods {match.first_period + 1} to {last})"
        )
    elif missing:
        warnings.append(
            f"{stream.name}: the log does not hold the start of excitation {ms.id} ({missing});"
            f" all {ms.periods} measured periods are in it"
        )
    outside = events_in(stream.events, -(2**62), 2**62)
    if outside:
        warnings.append(
            f"{stream.name}: {len(outside)} limit event(s) outside the measured periods"
            f" (first: {outside[0].kind}, {(outside[0].time_ns - t0_ns) * 1e-9:.3f} s into"
            " the log)"
        )
    if match.correlation < 0.999:
        warnings.append(
            f"{stream.name}: {ms.signal_name} matches excitation {ms.id} with correlation"
            f" {match.correlation:.4f} only (a recorded command normally matches to 0.999+)"
        )
    if abs(match.scale - 1) > 0.01:
        why = (
            "it enters no FRF"
            if ms.signal_name != "x_cmd"
            else "played at another level than defined, or x_cmd's scale is off by that"
            " factor: the inner loop's gain check tells which"
        )
        warnings.append(
            f"{stream.name}: {ms.signal_name} is {match.scale:.4g} x the amplitude of excitation"
            f" {ms.id} ({why})"
        )
    if ps.periods == 2:
        warnings.append(
            f"{stream.name}: only 2 measured periods: the noise has 1 degree of freedom per"
            " line and the start-up transient cannot be checked; excite again with"
            " `forcetune excite --periods 4` (or more)"
        )
    if band_hz is not None:
        ps = ps.band(*band_hz)
    transients = [transient_check(ps, c) for c in ("x_p", "x_st", "f")]
    distortion = []
    if any(b.size for b in ps.detection_bins.values()):
        distortion = [nonlinear_distortion(ps, c) for c in ("x_p", "x_st", "f")]
    n_per = ms.period_samples
    noise_rms = {}
    for c in measured:
        var = noise_variance(ps.channel(c)) * ps.periods  # per period, per line
        # White noise of RMS sigma gives a per-period line variance of 4 sigma^2 / N.
        noise_rms[c] = float(math.sqrt(float(np.median(var)) * n_per / 4))
    return LogAnalysis(
        stream, ms, match, ps, fs, t0_ns, transients, distortion, noise_rms, warnings
    )


def _refuse_damage(
    log: Log | LogStream,
    names: list[str],
    ms: Multisine,
    fs: float,
    t0_ns: int,
    match: ExcitationMatch,
):
    """Refuse a log whose reader found untrusted samples inside the measured periods.

    Missing samples, values that are not numbers, instants logged twice with different
    values and cuts of the time base (:meth:`~forcetune.logs.Log.damage_between`) would
    be fitted as if they were data; the reader's warnings alone do not stop that.

    Raises
    ------
    InputError
        Naming the first such record, where it is, and how many there are.
    """
    dt_ns = 1e9 / fs
    lo = match.start + ms.measured_start + match.first_period * ms.period_samples
    hi = lo + match.periods * ms.period_samples
    t_lo, t_hi = t0_ns + round(lo * dt_ns), t0_ns + round(hi * dt_ns)
    damage = log.damage_between(names, t_lo, t_hi)
    if damage:
        _, g = damage[0]
        raise InputError(
            f"{log.name}: the reader found {len(damage)} damaged stretch(es) inside the measured"
            f" periods ({(t_lo - t0_ns) * 1e-9:.3f}-{(t_hi - t0_ns) * 1e-9:.3f} s into the"
            f" log), the first: {g.message}; identification needs them intact (repair the"
            " log, or record the test again)"
        )


@dataclass(eq=False)
class IdentifyResult:
    """What :func:`identify` produced.

    Attributes
    ----------
    model : IdentifiedModel
    analyses : list of LogAnalysis
    files : list of Path
        Files written (model file, plots).
    wall_s : float
        Wall time, s.
    """

    model: IdentifiedModel
    analyses: list[LogAnalysis]
    fits: dict[str, Any]
    files: list[Path] = field(default_factory=list)
    wall_s: float = float("nan")

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune identify --json``)."""
        d = self.model.summary()
        d["files"] = [str(f) for f in self.files]
        d["wall_s"] = self.wall_s
        return d


def _frf_from_fit(fit: RelationFit, input: str, output: str, unit: str, invert: bool) -> FRF:
    """The measured FRF of a relation (transient-corrected), all logs combined.

    ``invert`` gives ``input / output`` (the structure relation is fitted as
    ``f = D x_st`` but reported as ``x_st / f``).
    """
    f_all, h_all, var_all, per = [], [], [], []
    for b in fit.blocks:
        h = b.measured
        var = b.residual_variance / np.abs(b.data.u.mean(axis=0)) ** 2
        if invert:
            var = var / np.abs(h) ** 4
            h = 1 / h
        f_all.append(b.data.f_hz)
        h_all.append(h)
        var_all.append(var)
        per.append(np.full(h.size, b.data.periods))
    f, h, var, p = (np.concatenate(v) for v in (f_all, h_all, var_all, per))
    # Lines measured in several logs: inverse-variance weighted mean.
    uniq, inv = np.unique(np.round(f, 9), return_inverse=True)
    w = 1 / np.maximum(var, 1e-300)
    wsum = np.bincount(inv, weights=w)
    hm = (np.bincount(inv, weights=w * h.real) + 1j * np.bincount(inv, weights=w * h.imag)) / wsum
    vm = 1 / wsum
    pm = np.bincount(inv, weights=p).astype(int)
    coh = 1 / (1 + pm * vm / np.maximum(np.abs(hm) ** 2, 1e-300))
    return FRF(uniq, hm, np.sqrt(vm), input, output, unit, coh, int(p.max()))


def _coherence_quality(frf: FRF, name: str, warnings: list[str]) -> dict[str, Any]:
    coh = frf.coherence
    low = coh < COHERENCE_THRESHOLD
    out = {
        "min": float(coh.min()),
        "mean": float(coh.mean()),
        "threshold": COHERENCE_THRESHOLD,
        "lines_below": int(low.sum()),
        "lines": int(coh.size),
    }
    if low.sum() > LOW_COHERENCE_FRACTION * coh.size:
        worst = int(np.argmin(coh))
        warnings.append(
            f"{name} FRF {frf.output}/{frf.input}: coherence below {COHERENCE_THRESHOLD:g} at"
            f" {int(low.sum())} of {coh.size} lines (lowest {coh[worst]:.3f} at"
            f" {frf.f_hz[worst]:g} Hz): the excitation is too weak there for this noise;"
            " the standard deviations account for it; " + _level_remedy(coh)
        )
    return out


def _level_remedy(coh: np.ndarray) -> str:
    """The excitation level that brings all but the allowed fraction of lines to the
    coherence threshold: the coherence of one period is ``SNR / (1 + SNR)`` and the
    signal-to-noise power ratio grows with the square of the level."""
    allowed = int(LOW_COHERENCE_FRACTION * coh.size)
    c = float(np.clip(np.sort(coh)[allowed], 1e-12, 1 - 1e-12))
    target = COHERENCE_THRESHOLD / (1 - COHERENCE_THRESHOLD)
    k = math.sqrt(target / (c / (1 - c)))
    return (
        f"excite at {k:.3g} times the level (`forcetune excite --peak`, {k:.3g} x the present"
        " peak) to bring all but"
        f" {100 * LOW_COHERENCE_FRACTION:g} % of the lines above {COHERENCE_THRESHOLD:g}"
    )


def _fit_warning(name: str, what: str, fit: RelationFit, warnings: list[str]) -> None:
    if fit.chi2 > CHI2_WARNING:
        warnings.append(
            f"{name}: the {what} does not explain the measured FRF to within the noise"
            f" (chi2 = {fit.chi2:.3g}, RMS residual {100 * fit.residual:.3g} %); its standard"
            f" deviations are scaled by sqrt(chi2) = {math.sqrt(fit.chi2):.3g}"
        )


def _inner_loop_fit_warnings(dyn: InnerLoopFit, load: LoadResonance) -> list[str]:
    """What to say about the delay-rational fit: where and by how much it misses the
    measured FRF when it does not fit to within the noise."""
    q = dyn.model.quality
    if q is None or q.fits_data:
        return []
    name = "+".join(dyn.structure)
    return [
        f"inner loop: the delay-rational model ({name}) {q.describe()}: it does not explain"
        " the measured x_p/x_cmd to within the noise (inner_loop.dynamic.fits_data = false;"
        f" the structure on its spring resonates at {load.f_hz:.4g} Hz); a design on it"
        " inherits that error; its standard deviations are scaled by"
        f" sqrt(chi2) = {math.sqrt(q.chi2):.3g}"
    ]


def _actuator_warnings(actuator: ActuatorModel | None) -> list[str]:
    """What to say about the actuator model (or its absence)."""
    if actuator is None:
        return [
            "actuator: no physical model of the actuator could be fitted to x_p/x_cmd (too few"
            " lines, or no fit converged): the inner loop cannot be predicted on another spring"
        ]
    q = actuator.quality
    if q is None or q.fits_data:
        return []
    return [
        f"actuator: the physical model of the actuator under position control {q.describe()}"
        " (actuator.fits_data = false): its prediction of the inner loop on another spring"
        " is off by at least that much"
    ]


#: The steps of :func:`identify`, with what each one does (for progress displays).
STEPS = {
    "read": "read the logs, locate the excitation, check the measured periods",
    "identify": "identify inner loop, structure and k_LC",
    "write": "write the model (and plots)",
}


def identify(
    logs: Sequence[Log | str | os.PathLike],
    *,
    excitation: Multisine | str | os.PathLike | None = None,
    channel_map: str | os.PathLike | None = None,
    band_hz: tuple[float, float] | None = None,
    dynamic: bool = True,
    out: str | os.PathLike | None = None,
    plot_dir: str | os.PathLike | None = None,
    force: bool = False,
    rig: Rig | str | os.PathLike | None = None,
    progress: Progress | None = None,
    chunk_samples: int = CHUNK_SAMPLES,
) -> IdentifyResult:
    """Identify the rig from one or more logged multisine tests.

    Parameters
    ----------
    logs : sequence of Log, LogStream or path-like
        Position- or force-controlled runs of multisine excitations (e.g. a low-level
        and a high-level run); all are fitted together.  Paths are opened with
        :func:`stream_logs` (after the outputs have been checked): a log in forcetune's
        MCAP layout is read a chunk at a time, in memory that does not grow with its
        length (:func:`analyse_log`).
    excitation : Multisine or path-like, optional
        Definition (or its JSON file) to use instead of each log's attachment.
    channel_map : path-like, optional
        Channel map for the logs given as paths that come from other loggers.
    band_hz : (float, float), optional
        Band of the fits, Hz (default: every excited line).
    dynamic : bool
        Also fit the delay with low-order dynamics (``delay-rational``) and the physical
        model of the actuator (:mod:`forcetune.sysid.actuator`).
    out : path-like, optional
        Model file to write (``forcetune.model/1`` JSON).
    plot_dir : path-like, optional
        Directory for PNG plots of the FRFs with uncertainty bands and fitted models.
    force : bool
        Replace existing files.
    rig : Rig, bundled rig name or path-like, optional
        Rig file the identified structure and ``k_lc`` must agree with
        (:mod:`forcetune.sysid.plausibility`); default: the rig a forcetune log carries.
    progress : callable, optional
        ``progress(step, "start" | "done")`` around each step of :data:`STEPS`.
    chunk_samples : int
        Samples per chunk when the logs are gone through (:func:`analyse_log`); the
        model does not depend on it.

    Returns
    -------
    IdentifyResult

    Raises
    ------
    InputError
        For any input that cannot give a trustworthy model (see :func:`analyse_log`),
        or an existing output without ``force``.
    """
    t_start = time.perf_counter()
    if not logs:
        raise InputError("no log given")
    if band_hz is not None:
        f_lo, f_hi = (float(b) for b in band_hz)
        if not (math.isfinite(f_lo) and math.isfinite(f_hi) and 0 <= f_lo < f_hi):
            raise InputError(f"band [{f_lo:g}, {f_hi:g}] Hz is not an increasing band")
        band_hz = (f_lo, f_hi)
    # Refuse existing outputs before the work, not after it.
    targets = [] if out is None else [Path(out)]
    if plot_dir is not None:
        targets += [Path(plot_dir) / f"{name}.png" for name in PLOTS]
    sources = [lg.source if isinstance(lg, (Log, LogStream)) else lg for lg in logs]
    read = [*sources, channel_map, None if isinstance(rig, Rig) else rig]
    if not isinstance(excitation, Multisine):
        read.append(excitation)
    check_new(targets, force, inputs=read)
    steps = Steps(progress)
    steps("read")
    paths = [lg for lg in logs if not isinstance(lg, (Log, LogStream))]
    if paths:
        by_path = iter(stream_logs(paths, channel_map))
        logs = [lg if isinstance(lg, (Log, LogStream)) else next(by_path) for lg in logs]
    if excitation is not None and not isinstance(excitation, Multisine):
        excitation = load_excitation(excitation)
    analyses = [analyse_log(log, excitation, band_hz, chunk_samples=chunk_samples) for log in logs]
    warnings: list[str] = [w for a in analyses for w in a.warnings]
    names = [a.name for a in analyses]
    if len(set(names)) != len(names):
        raise InputError(f"the same log is given twice ({', '.join(names)})")

    cmap = as_channel_map(channel_map)
    checks = MapChecks(map_origin(cmap), _rig_for_checks(rig, analyses))
    warnings += checks.names(cmap)
    warnings += checks.spectra(analyses)

    steps("identify")
    inner = [relation_data(a.spectra, "x_cmd", "x_p", "lpm") for a in analyses]
    struct = [relation_data(a.spectra, "x_st", "f") for a in analyses]
    comp = [relation_data(a.spectra, "x_p-x_st", "f") for a in analyses]
    # The structure and k_lc first: the inner loop's load pair sits where the structure on
    # its spring resonates, and the actuator model needs the load it carried.
    structure, st_fit = fit_structure(struct)
    compliance, co_fit = fit_compliance(comp)
    pure = fit_pure_delay(inner)
    load = LoadResonance.of(structure, compliance.k_lc)
    dyn: InnerLoopFit | None = fit_delay_rational(inner, pure, load=load) if dynamic else None
    valid_to = pure_delay_valid_to_hz(inner)
    cov6 = joint_covariance([pure.fit, st_fit, co_fit])
    cov = cov6[1:, 1:]  # drop the pure delay's gain: (tau, m, c, k, k_lc)

    frf = {
        "inner_loop": _frf_from_fit(pure.fit, "x_cmd", "x_p", "m/m", invert=False),
        "structure": _frf_from_fit(st_fit, "f", "x_st", "m/N", invert=True),
        "compliance": _frf_from_fit(co_fit, "x_p-x_st", "f", "N/m", invert=False),
    }
    band = (float(frf["inner_loop"].f_hz.min()), float(frf["inner_loop"].f_hz.max()))
    actuator = fit_actuator(frf["inner_loop"], structure, compliance.k_lc) if dynamic else None

    # -- quality and warnings ------------------------------------------------------------
    quality: dict[str, Any] = {"warnings": warnings}
    quality["coherence"] = {
        k: _coherence_quality(v, k.replace("_", " "), warnings) for k, v in frf.items()
    }
    fits = {"inner_loop": pure.fit, "structure": st_fit, "compliance": co_fit}
    if dyn is not None:
        fits["inner_loop_dynamic"] = dyn.fit
    quality["chi2"] = {k: f.chi2 for k, f in fits.items()}
    quality["residuals"] = {k: f.residual for k, f in fits.items()}
    if actuator is not None and actuator.quality is not None:
        quality["chi2"]["actuator"] = actuator.quality.chi2
    _fit_warning("structure", "single-degree-of-freedom model", st_fit, warnings)
    _fit_warning("compliance", "pure stiffness k_lc", co_fit, warnings)
    if dyn is not None:
        warnings += _inner_loop_fit_warnings(dyn, load)
    if dynamic:
        warnings += _actuator_warnings(actuator)
    if valid_to is None or valid_to < band[1]:
        where = "at no line" if valid_to is None else f"only up to {valid_to:g} Hz"
        better = ""
        if dyn is not None:
            better = (
                f"; the delay-rational model ({'+'.join(dyn.structure)}) fits to"
                f" {100 * dyn.model.max_magnitude_error:.3g} % and"
                f" {dyn.model.max_phase_error_deg:.3g} deg"
            )
        warnings.append(
            f"inner loop: a pure delay ({PHASE_SLOPE_FIT.name} {1e3 * pure.model.tau_s:.4g} ms)"
            f" describes x_p/x_cmd to {100 * MAGNITUDE_TOLERANCE:g} %/{PHASE_TOLERANCE_DEG:g} deg {where}"
            f" (max error {100 * pure.model.max_magnitude_error:.3g} %,"
            f" {pure.model.max_phase_error_deg:.3g} deg over {band[0]:g}-{band[1]:g} Hz){better}"
        )
    warnings += checks.model(structure, compliance)
    quality["map_checks"] = checks.summary()
    quality["transient"] = []
    for a in analyses:
        for tc in a.transients:
            quality["transient"].append({"log": a.name, **tc.to_dict()})
        sig = [tc for tc in a.transients if tc.significant]
        if sig:
            worst = max(sig, key=lambda t: t.level)
            warnings.append(
                f"{a.name}: start-up transient still present in the measured periods: the"
                f" first one differs from the others by {100 * worst.level:.3g} % in"
                f" {worst.channel} ({worst.ratio:.3g}x noise); it is modelled in the structure"
                " and compliance fits (transient term); " + _inner_transient(a)
                + "; " + _transient_remedy(a, worst, structure)
            )
    quality["nonlinear_distortion"] = []
    for a in analyses:
        for d in a.distortion:
            quality["nonlinear_distortion"].append({"log": a.name, **d})
            levels = [(k, d[f"{k}_db"]) for k in ("odd", "even") if d.get(f"{k}_db") is not None]
            if levels:
                txt = ", ".join(f"{k} lines {v:.1f} dB" for k, v in levels)
                warnings.append(
                    f"{a.name}: nonlinear distortion in {d['channel']} above the noise ({txt}"
                    " relative to the excited lines): the rig is not linear at this level;"
                    " the FRFs are its best linear approximation"
                )
    if len(analyses) > 1:
        _consistency(st_fit, warnings)
    quality["noise_rms"] = {a.name: a.noise_rms for a in analyses}
    quality["pure_delay_tolerance"] = {
        "magnitude": MAGNITUDE_TOLERANCE,
        "phase_deg": PHASE_TOLERANCE_DEG,
    }

    provenance = {
        "logs": [
            {
                "name": a.name,
                "sha256": a.log.sha256,
                "mode": a.log.mode,
                "rig": a.log.metadata.get("rig"),
                "excitation_id": a.excitation.id,
                "excitation": a.match.to_dict(a.sample_rate_hz),
                "periods_used": a.spectra.periods,
                "first_period": a.spectra.first_period,
                "lines": int(a.spectra.f_hz.size),
            }
            for a in analyses
        ],
        "channels": {
            "inner_loop": ["x_cmd", "x_p"],
            "structure": ["f", "x_st"],
            "compliance": ["x_p", "x_st", "f"],
        },
        "band_hz": list(band),
        "coherence_min": {k: float(v.coherence.min()) for k, v in frf.items()},
        "periods": [a.spectra.periods for a in analyses],
        "sample_rate_hz": analyses[0].sample_rate_hz,
        **_provenance_rig(rig, checks.rig, analyses[0].log),
        "toolkit_version": __version__,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    model = IdentifiedModel(
        inner_loop=pure.model,
        structure=structure,
        compliance=compliance,
        inner_loop_dynamic=None if dyn is None else dyn.model,
        pure_delay_valid_to_hz=valid_to,
        covariance=cov,
        frf=frf,
        quality=quality,
        provenance=provenance,
        actuator=actuator,
    )
    model.validate("identified model")
    result = IdentifyResult(model, analyses, {**fits})
    steps("write")
    files: list[Path] = []
    if plot_dir is not None:
        files += write_plots(model, plot_dir, force=force)
    if out is not None:
        files.append(model.save(out, force=force))
    steps.done()
    result.files = files
    result.wall_s = time.perf_counter() - t_start
    return result


@dataclass
class MapChecks:
    """The map sanity checks of one identification (:mod:`forcetune.sysid.plausibility`).

    Attributes
    ----------
    origin : callable
        ``origin(signal)``: the map line a signal comes from.
    rig : (Rig, str) or None
        The rig file to agree with and its name.
    figures : dict
        What the checks measured.
    """

    origin: Any
    rig: tuple[Rig, str] | None
    figures: dict[str, Any] = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)

    def names(self, channel_map) -> list[str]:
        """Map entries whose scale disagrees with their column's or field's unit name."""
        found = name_unit_warnings(channel_map)
        self.messages += found
        return found

    def spectra(self, analyses: Sequence[LogAnalysis]) -> list[str]:
        """Check the spectra before the fits; refuse gross faults, return warnings."""
        scales = [a.match.scale for a in analyses if a.excitation.signal_name == "x_cmd"]
        scale = float(np.median(scales)) if scales else None
        found, self.figures["spectra"] = check_spectra(
            [a.spectra for a in analyses], self.origin, scale
        )
        return self._settle(found)

    def model(self, structure, compliance) -> list[str]:
        """Check the fitted structure and ``k_lc`` (and against the rig file, if any)."""
        found = check_structure(structure, self.origin)
        if self.rig is not None:
            more, self.figures["rig"] = check_against_rig(
                structure, compliance, self.rig[0], self.origin, self.rig[1]
            )
            found += more
        return self._settle(found)

    def _settle(self, found) -> list[str]:
        out = settle(found)
        self.messages += out
        return out

    def summary(self) -> dict[str, Any]:
        """``quality["map_checks"]``: the figures and the warnings given."""
        return {**self.figures, "warnings": list(self.messages)}


def _provenance_rig(
    rig: Rig | str | os.PathLike | None, checked: tuple[Rig, str] | None, log: Log
) -> dict[str, Any]:
    """The model's ``rig`` and ``rig_source``: the rig the log's run metadata names, else
    the one given to identify (``--rig``; a foreign log records none), else None."""
    if log.metadata.get("rig"):
        return {"rig": log.metadata["rig"], "rig_source": "the log's run metadata"}
    if rig is not None and checked is not None:
        given = rig.name if isinstance(rig, Rig) else str(rig)
        return {"rig": checked[0].name, "rig_source": f"given to identify: --rig {given}"}
    return {"rig": None, "rig_source": None}


def _rig_for_checks(
    rig: Rig | str | os.PathLike | None, analyses: Sequence[LogAnalysis]
) -> tuple[Rig, str] | None:
    """The rig given, or the one the first log carries (a forcetune log's attachment)."""
    if isinstance(rig, Rig):
        return rig, f"rig {rig.name}"
    if rig is not None:
        return load_rig(rig), f"rig {rig}"
    for a in analyses:
        text = a.log.attachment_text(RIG_ATTACHMENT)
        if text is not None:
            try:
                return parse_rig(text, f"{a.name}: attached rig"), f"the rig attached to {a.name}"
            except InputError:
                return None
    return None


def _inner_transient(a: LogAnalysis) -> str:
    """How much the transient biases the inner-loop FRF (all periods vs the later half)."""
    ps = a.spectra
    p = ps.periods
    if p < 3:
        return "the inner-loop FRF is not corrected for it"
    u, y = ps.channel("x_cmd"), ps.channel("x_p")
    g_all = y.mean(0) / u.mean(0)
    late = slice(p // 2, None)
    g_late = y[late].mean(0) / u[late].mean(0)
    dev = np.abs(g_late / g_all - 1)
    return (
        f"the inner-loop FRF from all periods differs from the later {p - p // 2} by up to"
        f" {100 * float(dev.max()):.2g} % (at {ps.f_hz[int(np.argmax(dev))]:g} Hz)"
    )


def _transient_remedy(a: LogAnalysis, worst, structure) -> str:
    """The option and value that would let the structure settle before the measured
    periods: the transient periods from its identified decay time ``2 m_st / c_st``."""
    ms = a.excitation
    decay_s = 2 * structure.m_st / structure.c_st
    more = worst.periods_to_settle(decay_s, ms.period_s)
    return (
        f"excite again with `forcetune excite --transient-periods {ms.transient_periods + more}`"
        f" (now {ms.transient_periods}; the structure decays with 2 m_st/c_st = {decay_s:.3g} s,"
        f" {more} more period(s) of {ms.period_s:g} s bring the first measured period within"
        " the noise)"
    )


def _consistency(st_fit: RelationFit, warnings: list[str]) -> None:
    """Warn when the logs' structure FRFs disagree beyond their noise (level dependence)."""
    for b in st_fit.blocks:
        rel = b.e / np.sqrt(b.v)
        chi2 = float(np.mean(np.abs(rel) ** 2))
        if chi2 > CHI2_WARNING:
            warnings.append(
                f"{b.data.name}: the combined structure model misses this log's x_st/f by"
                f" {chi2:.3g}x its noise: the logs disagree (level-dependent, nonlinear"
                " structure?)"
            )


def read_logs(
    paths: Sequence[str | os.PathLike], channel_map: str | os.PathLike | None = None
) -> list[Log]:
    """Read logs with :func:`forcetune.logs.open_log` (any layout forcetune understands).

    Parameters
    ----------
    paths : sequence of path-like
        MCAP or CSV logs.
    channel_map : path-like, optional
        Channel map for logs of other loggers (per-sample MCAP, CSV).

    Raises
    ------
    InputError
        If a file is missing or not a readable log.
    """
    return [open_log(p, channel_map) for p in _existing(paths)]


def stream_logs(
    paths: Sequence[str | os.PathLike], channel_map: str | os.PathLike | None = None
) -> list[LogStream]:
    """:func:`read_logs`, each log opened to be read chunk by chunk
    (:func:`~forcetune.logs.formats.dispatch.open_log_stream`)."""
    return [open_log_stream(p, channel_map) for p in _existing(paths)]


def _existing(paths: Sequence[str | os.PathLike]) -> Sequence[str | os.PathLike]:
    for p in paths:
        if not Path(p).exists():
            raise InputError(f"log {p} does not exist")
    return paths
