"""What goes into a report: everything computed from the logs, model, coefficients and
verify result, before any figure or HTML is made.

:func:`gather` takes :class:`~forcetune.logs.Log` objects and the loaded files (so it runs
without touching the file system) and returns a :class:`ReportData`.  Nothing here is new
analysis: the excitation is found and the periodic spectra are cut with
:mod:`forcetune.sysid.frf` exactly as identification does, a model missing from the
command line is fitted with :func:`forcetune.pipeline.identify.identify`, the
force-tracking ratio ``f/f_des`` of a force-control run is the same periodic FRF, its
score is :func:`forcetune.compensator.prediction.tracking_error` and the predicted curves
are :func:`forcetune.compensator.prediction.force_ratio`; J1-J3 come from
:mod:`forcetune.verify.tracking`.

Which inputs belong together is checked here too: a model, coefficient or verify file
of another rig or sample rate than a log is refused (:func:`check_belongs`).
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import math
import os
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from forcetune import __version__
from forcetune.compensator import Coefficients, c2_one
from forcetune.compensator.prediction import Spec, TrackingError, force_ratio, tracking_error
from forcetune.errors import InputError
from forcetune.excitation import LimitCheck, Multisine, check_limits
from forcetune.fileio import strict_json
from forcetune.logs import (
    COEFFICIENTS_ATTACHMENT,
    METHOD_METADATA,
    RIG_ATTACHMENT,
    SIGNALS,
    Log,
)
from forcetune.logs.describe import describe
from forcetune.number_text import parse_number
from forcetune.report.verify_record import VerifyRecord
from forcetune.rig import Rig, parse_rig
from forcetune.sysid.checks import events_in
from forcetune.sysid.frf import (
    ExcitationMatch,
    PeriodicSpectra,
    locate_excitation,
    nonlinear_distortion,
    periodic_spectra,
)
from forcetune.sysid.model import FRF, IdentifiedModel
from forcetune.verify.tracking import TrackingIndices, tracking_indices

#: Signals a report can show; a log holding none of them is refused.
USABLE_SIGNALS = ("x_cmd", "x_p", "f", "x_st", "f_des")

#: The relations identification measures: name -> (output, input, unit).
RELATIONS = {
    "inner_loop": ("x_p", "x_cmd", "m/m"),
    "structure": ("x_st", "f", "m/N"),
    "compliance": ("f", "x_p-x_st", "N/m"),
}

#: Relative tolerance on sample rates that must agree.
RATE_TOLERANCE = 1e-6

C2_ONE = "C2 = 1"
COMPENSATED = "compensated"


@dataclass(frozen=True)
class FileRef:
    """A file the report was made from.

    Attributes
    ----------
    path : str
    sha256 : str or None
    size_bytes : int or None
    """

    path: str
    sha256: str | None = None
    size_bytes: int | None = None

    @classmethod
    def of(cls, path: str | os.PathLike) -> FileRef:
        """The reference of an existing file (its SHA-256 and size)."""
        p = Path(path)
        data = p.read_bytes()
        return cls(str(p), hashlib.sha256(data).hexdigest(), len(data))


@dataclass(frozen=True)
class Note:
    """A warning for the report's warning list.

    Attributes
    ----------
    source : str
        Where it came from (a log's name, ``model``, ``verify``, ``report``, ...).
    message : str
    """

    source: str
    message: str


@dataclass(eq=False)
class LogReport:
    """One log and what the report computed from it.

    Attributes
    ----------
    log : Log
    role : str
        ``log`` for a log given on the command line, else its role in the verify file
        (``compensated_random``, ...).
    summary : dict
        :func:`forcetune.logs.describe.describe` of the log.
    rig : Rig or None
        The rig file attached to the log.
    coefficients : Coefficients or None
        The coefficient file attached to a force-control log.
    excitation : Multisine or None
        The attached excitation definition.
    match : ExcitationMatch or None
        Where the excitation was found in the recorded command.
    spectra : PeriodicSpectra or None
        Per-period spectra of the measured periods.
    window : (int, int) or None
        Samples ``[start, stop)`` of the measured periods, on the log's common time base.
    force_frf : FRF or None
        ``f / f_des`` at the excited lines of a force multisine run.
    scores : TrackingIndices or None
        J1-J3 of a force-control run.
    score_window : str
        Which samples the scores use.
    distortion : list of dict
        :func:`forcetune.sysid.frf.nonlinear_distortion` of each measured channel
        (odd and random-odd grids only).
    peaks : list of LimitCheck
        Measured peaks against the attached rig's limits (stroke, force, valve).
    notes : list of str
        What could not be computed and why.
    """

    log: Log
    role: str = "log"
    summary: dict[str, Any] = field(default_factory=dict)
    rig: Rig | None = None
    coefficients: Coefficients | None = None
    excitation: Multisine | None = None
    match: ExcitationMatch | None = None
    spectra: PeriodicSpectra | None = None
    window: tuple[int, int] | None = None
    force_frf: FRF | None = None
    scores: TrackingIndices | None = None
    score_window: str = ""
    distortion: list[dict[str, Any]] = field(default_factory=list)
    peaks: list[LimitCheck] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        """The log's file name (or ``log``)."""
        return Path(self.log.name).name

    @property
    def format(self) -> str | None:
        """The file's format as a user names it (``MCAP``, ``CSV``, ...), None for a log
        not read from a file."""
        from forcetune.logs.formats.dispatch import format_name

        src = self.log.source
        return format_name(src) if src and os.path.isfile(src) else None

    @property
    def described(self) -> str:
        """``run.mcap (MCAP, position)``, ``rig-controller.csv (CSV)``: what is known."""
        known = [k for k in (self.format, self.mode) if k]
        return f"{self.name} ({', '.join(known)})" if known else self.name

    @property
    def mode(self) -> str | None:
        """``position`` or ``force`` (from the metadata, else from the signals)."""
        if self.log.mode:
            return self.log.mode
        return "force" if "f_des" in self.log.signals else None

    @property
    def is_force(self) -> bool:
        """A run tracking a desired force, with both ``f`` and ``f_des``: a force-control
        run, or a drive played in position mode whose log names its method."""
        tracked = self.mode == "force" or bool(self.log.metadata.get(METHOD_METADATA))
        return tracked and {"f", "f_des"} <= set(self.log.signals)

    @property
    def compensation(self) -> str | None:
        """``C2 = 1``, ``compensated``, a drive's method, or ``None`` (not a force run, or
        no coefficients)."""
        if not self.is_force:
            return None
        if self.mode != "force":
            return str(self.log.metadata[METHOD_METADATA])
        if self.coefficients is None:
            return None
        return C2_ONE if is_c2_one(self.coefficients) else COMPENSATED


@dataclass(frozen=True, eq=False)
class ForceCurve:
    """One ``f / f_des`` curve of the force-tracking section.

    Attributes
    ----------
    label : str
    kind : {"measured", "predicted"}
    compensation : {"compensated", "C2 = 1"} or None
    frf : FRF
        ``f / f_des`` (standard deviations zero for a prediction).
    tracking : TrackingError
        Scored over the spec band against the designed delay.
    source : str
        File it came from.
    """

    label: str
    kind: str
    compensation: str | None
    frf: FRF
    tracking: TrackingError
    source: str


@dataclass(frozen=True, eq=False)
class ForceTracking:
    """The force-tracking section.

    Attributes
    ----------
    curves : list of ForceCurve
    spec : Spec
    designed_delay_s : float or None
        ``tau_d`` the phase is judged against (``None``: each curve its own minimax
        phase delay).
    band_hz : (float, float) or None
        Band of the spec (``None``: each curve's lines).
    spec_source : str
        Where the spec came from.
    """

    curves: list[ForceCurve]
    spec: Spec
    designed_delay_s: float | None
    band_hz: tuple[float, float] | None
    spec_source: str


@dataclass(frozen=True)
class ScoreRow:
    """One row of the J1-J3 table.

    Attributes
    ----------
    run : str
    compensation : str or None
    source : str
        ``verify file`` or ``log samples``.
    delay_ms : float
        J1, ms.
    nrms_error, peak_error : float
        J2 and J3 sample by sample (the delay included).
    nrms_error_aligned, peak_error_aligned : float or None
        J2 and J3 after ``f_des`` is delayed by J1 (``None``: a verify file that does not
        record them).
    window : str
    """

    run: str
    compensation: str | None
    source: str
    delay_ms: float
    nrms_error: float
    peak_error: float
    nrms_error_aligned: float | None = None
    peak_error_aligned: float | None = None
    window: str = ""

    @property
    def method(self) -> str:
        """How the force was commanded: ``tuned``, ``C2 = 1`` or ``unknown compensator``."""
        return method_name(self.compensation)


@dataclass(frozen=True, eq=False)
class ExcitationReport:
    """An excitation played in one or more of the logs.

    Attributes
    ----------
    excitation : Multisine
    logs : list of str
        Logs that played it.
    rig : str or None
        Rig whose limits it was checked against.
    checks : list of LimitCheck
        Against that rig's limits (empty without a rig).
    """

    excitation: Multisine
    logs: list[str]
    rig: str | None
    checks: list[LimitCheck]


@dataclass(eq=False)
class ReportData:
    """Everything a report shows.

    Attributes
    ----------
    logs : list of LogReport
        Logs given on the command line.
    verify_logs : list of LogReport
        The force-run logs of the verify file.
    model : IdentifiedModel or None
    model_origin : {"file", "logs"} or None
        ``--model`` or identified by the report from the logs.
    model_file, coefficients_file, verify_file : FileRef or None
    frfs : list of (str, str, FRF)
        Nonparametric FRFs ``(log, relation, frf)`` shown when no model is available.
    coefficients : Coefficients or None
    verify : VerifyRecord or None
    excitations : list of ExcitationReport
    force : ForceTracking or None
    scores : list of ScoreRow
    warnings : list of Note
    created : str
        UTC time the report was made.
    toolkit_version : str
    hybrid : HybridView or None
        A hybrid test (``--hybrid``: :mod:`forcetune.report.hybrid_view`).
    hybrid_file : FileRef or None
    """

    logs: list[LogReport]
    verify_logs: list[LogReport] = field(default_factory=list)
    model: IdentifiedModel | None = None
    model_origin: str | None = None
    model_file: FileRef | None = None
    frfs: list[tuple[str, str, FRF]] = field(default_factory=list)
    coefficients: Coefficients | None = None
    coefficients_file: FileRef | None = None
    verify: VerifyRecord | None = None
    verify_file: FileRef | None = None
    excitations: list[ExcitationReport] = field(default_factory=list)
    force: ForceTracking | None = None
    scores: list[ScoreRow] = field(default_factory=list)
    warnings: list[Note] = field(default_factory=list)
    created: str = ""
    toolkit_version: str = __version__
    hybrid: Any = None
    hybrid_file: FileRef | None = None

    @property
    def all_logs(self) -> list[LogReport]:
        """Given logs, then the verify file's."""
        return self.logs + self.verify_logs

    #: What the page says of a rig no log and no model records.
    NO_RIG = "not recorded in the log"

    def rig(self) -> str:
        """The rig, as far as it is known: the logs' (their run metadata), else the one the
        model was identified against (``identify --rig``), else :data:`NO_RIG`."""
        rigs = sorted({str(e.log.metadata["rig"]) for e in self.all_logs if e.log.metadata.get("rig")})
        if rigs:
            return ", ".join(rigs)
        prov = (self.model.provenance if self.model is not None else None) or {}
        if prov.get("rig"):
            return f"{prov['rig']} ({prov.get('rig_source') or 'from the model'})"
        return self.NO_RIG + ("s" if len(self.all_logs) > 1 else "")

    @property
    def distortion(self) -> list[dict[str, Any]]:
        """Nonlinear-distortion rows: each log's, and the model's for logs not given."""
        rows = [{"log": e.name, **d} for e in self.all_logs for d in e.distortion]
        if self.model is not None and self.model_origin == "file":
            have = {e.name for e in self.all_logs}
            for d in self.model.quality.get("nonlinear_distortion") or []:
                if Path(str(d.get("log"))).name not in have:
                    rows.append({**d, "log": Path(str(d.get("log"))).name + " (model)"})
        return rows


# -- small helpers ---------------------------------------------------------------------
#: How each compensation is called on the page.
METHOD_NAMES = {COMPENSATED: "tuned", C2_ONE: C2_ONE, None: "unknown compensator"}


def method_name(compensation: str | None) -> str:
    """The page's name of a compensation (``tuned``, ``C2 = 1``, ...)."""
    return METHOD_NAMES.get(compensation, str(compensation))


def is_c2_one(c: Coefficients) -> bool:
    """``G_r`` a constant and ``G_y = 1``: the uncompensated law ``x_cmd = f_des/k + x_st``."""
    if c.g_f is not None:
        return False
    g_r, g_y = c.g_r, c.g_y
    return (
        g_r.num.size == 1
        and g_r.den.size == 1
        and g_y.num.size == 1
        and g_y.den.size == 1
        and abs(g_y.num[0] - 1.0) < 1e-12
    )


def log_rate(log: Log) -> float | None:
    """Sample rate of a log: its metadata's, else its first usable signal's, Hz."""
    v = log.metadata.get("sample_rate_hz")
    if v:
        try:
            return parse_number(v, what="sample_rate_hz")
        except ValueError:
            pass
    for name in USABLE_SIGNALS:
        if name in log.signals:
            return log.signals[name].sample_rate_hz
    return None


def _rate_differs(a: float | None, b: float | None) -> bool:
    return a is not None and b is not None and abs(a - b) > RATE_TOLERANCE * max(a, b)


def _short(path: str | None) -> str:
    return Path(path).name if path else "?"


# -- one log -------------------------------------------------------------------------
def analyse_log(log: Log, role: str = "log") -> LogReport:
    """Everything the report shows about one log.

    Raises
    ------
    InputError
        If the log holds no signal the report can use (:data:`USABLE_SIGNALS`).
    """
    usable = [n for n in USABLE_SIGNALS if n in log.signals and log.signals[n].n > 0]
    if not usable or all(np.all(np.isnan(log.signals[n].values)) for n in usable):
        have = ", ".join(sorted(log.signals)) or "none"
        raise InputError(
            f"{log.name}: no signal the report can use (needs one of"
            f" {', '.join(USABLE_SIGNALS)}; the log has: {have})"
        )
    entry = LogReport(log=log, role=role, summary=describe(log))
    rig_text = log.attachment_text(RIG_ATTACHMENT)
    if rig_text is not None:
        try:
            entry.rig = parse_rig(rig_text, f"{entry.name}:{RIG_ATTACHMENT}")
        except InputError as exc:
            entry.notes.append(f"attached rig file not readable: {exc}")
    coef_text = log.attachment_text(COEFFICIENTS_ATTACHMENT)
    if coef_text is not None:
        try:
            entry.coefficients = Coefficients.from_dict(
                strict_json(coef_text), f"{entry.name}:{COEFFICIENTS_ATTACHMENT}"
            )
        except ValueError as exc:  # InputError, JSONDecodeError, NaN or infinity
            entry.notes.append(f"attached coefficient file not readable: {exc}")
    try:
        entry.excitation = log.excitation()
    except InputError as exc:
        entry.notes.append(f"attached excitation not readable: {exc}")
    if entry.excitation is not None:
        _periodic(entry, usable)
    if entry.is_force:
        _scores(entry)
    if entry.rig is not None:
        entry.peaks = measured_peaks(log, entry.rig)
    return entry


def _periodic(entry: LogReport, usable: list[str]) -> None:
    """Locate the excitation, cut the measured periods, FRF and distortion."""
    log, ms = entry.log, entry.excitation
    if ms.signal_name not in usable:
        entry.notes.append(
            f"excitation {ms.id} drives {ms.signal_name}, which the log does not hold"
        )
        return
    names = [ms.signal_name] + [n for n in usable if n != ms.signal_name]
    try:
        fs, t0, values = log.aligned(names)
        if _rate_differs(fs, ms.sample_rate_hz):
            raise InputError(
                f"signals are sampled at {fs:g} Hz but excitation {ms.id} at"
                f" {ms.sample_rate_hz:g} Hz"
            )
        signals = dict(zip(names, values, strict=True))
        entry.match = locate_excitation(signals[ms.signal_name], ms, source=entry.name)
        if ms.periods < 2:
            # A record made to be scored whole, not averaged (verify's random force, one
            # measured period by design): no FRF, and nothing to warn about; its J1-J3
            # are taken over the measured period.
            first = entry.match.start + ms.measured_start
            entry.window = (first, first + ms.periods * ms.period_samples)
            return
        ps = periodic_spectra(signals, ms, entry.match.start, source=entry.name)
    except InputError as exc:
        entry.notes.append(f"no frequency-domain analysis: {exc}")
        return
    entry.spectra = ps
    entry.window = (ps.start, ps.start + ps.periods * ms.period_samples)
    dt_ns = 1e9 / fs
    hits = events_in(
        log.events, t0 + round(entry.window[0] * dt_ns), t0 + round(entry.window[1] * dt_ns)
    )
    if hits:
        kinds = Counter(e.kind for e in hits)
        entry.notes.append(
            f"{len(hits)} limit event(s) during the measured periods"
            f" ({', '.join(f'{k} {n}' for k, n in kinds.items())}): the rig left its linear"
            " range, so the FRFs of this log are only its best linear approximation"
        )
    if ms.kind == "force" and {"f", "f_des"} <= set(names):
        entry.force_frf = ps.frf("f", "f_des", "N/N")
    if any(b.size for b in ps.detection_bins.values()):
        entry.distortion = [
            nonlinear_distortion(ps, c) for c in names if c != ms.signal_name and c != "f_des"
        ]


def _scores(entry: LogReport) -> None:
    log = entry.log
    try:
        fs, _, (f_des, f) = log.aligned(["f_des", "f"])
        periodic = entry.window is not None and entry.excitation is not None
        if periodic:
            a, b = entry.window
            ms = entry.excitation
            entry.score_window = f"{ms.periods} measured periods ({(b - a) / fs:.4g} s)"
            f_des, f = f_des[a:b], f[a:b]
            periodic = bool(np.all(np.isfinite(f_des)) and np.all(np.isfinite(f)))
        else:
            entry.score_window = f"whole log ({f.size / fs:.4g} s)"
        entry.scores = tracking_indices(f, f_des, fs, periodic=periodic, source=entry.name)
    except InputError as exc:
        entry.notes.append(f"no tracking scores: {exc}")


def measured_peaks(log: Log, rig: Rig) -> list[LimitCheck]:
    """Largest measured ``|x_p|``, ``|f|`` and ``|u|`` against the rig's stroke, force and
    valve limits (the signals' offsets included: a limit bounds the absolute value)."""
    out = []
    for quantity, name, limit in (
        ("stroke", "x_p", rig.limits.stroke),
        ("force", "f", rig.limits.force),
        ("valve", "u", rig.limits.valve),
    ):
        if limit is None or name not in log.signals:
            continue
        v = log.signals[name].values
        if v.size == 0 or np.all(np.isnan(v)):
            continue
        out.append(
            LimitCheck(quantity, float(np.nanmax(np.abs(v))), float(limit), SIGNALS[name][0])
        )
    return out


# -- belonging -------------------------------------------------------------------------
def check_belongs(
    logs: Sequence[Log],
    *,
    model: IdentifiedModel | None = None,
    model_source: str = "model",
    coefficients: Coefficients | None = None,
    coefficients_source: str = "coefficients",
    verify: VerifyRecord | None = None,
) -> None:
    """Refuse a model, coefficient or verify file of another rig or rate than a log.

    A log's rig is its metadata's ``rig`` and its rate its metadata's
    ``sample_rate_hz`` (or its signals'); the model's are its provenance's, the
    coefficient file's its ``sample_rate_hz`` and the rig of the model it records, the
    verify file's its ``rig.name`` and ``sample_rate_hz``.  What a file or log does not
    record is not compared.

    Raises
    ------
    InputError
        Naming the file, the log and both values.
    """
    others: list[tuple[str, str, str | None, float | None]] = []
    if model is not None:
        prov = model.provenance or {}
        fs = prov.get("sample_rate_hz")
        others.append(("model", model_source, prov.get("rig"), None if fs is None else float(fs)))
    if coefficients is not None:
        rig = ((coefficients.model or {}).get("provenance") or {}).get("rig")
        others.append(("coefficient file", coefficients_source, rig, coefficients.sample_rate_hz))
    if verify is not None:
        others.append(("verify file", verify.source, verify.rig_name, verify.sample_rate_hz))
    for log in logs:
        rig, fs = log.metadata.get("rig"), log_rate(log)
        for what, source, o_rig, o_fs in others:
            if rig and o_rig and rig != o_rig:
                raise InputError(
                    f"{source}: {what} of rig {o_rig!r} does not belong to log {log.name}"
                    f" (rig {rig!r})"
                )
            if _rate_differs(fs, o_fs):
                raise InputError(
                    f"{source}: {what} at {o_fs:g} Hz does not belong to log {log.name}"
                    f" (sampled at {fs:g} Hz)"
                )


# -- the whole report ----------------------------------------------------------------
def gather(
    logs: Sequence[Log],
    *,
    model: IdentifiedModel | None = None,
    model_file: FileRef | None = None,
    coefficients: Coefficients | None = None,
    coefficients_file: FileRef | None = None,
    verify: VerifyRecord | None = None,
    verify_file: FileRef | None = None,
    verify_logs: Mapping[str, Log] | None = None,
    identify_model: bool = True,
    notes: Sequence[Note] = (),
    channel_map: str | os.PathLike | None = None,
    hybrid: Any = None,
    hybrid_file: FileRef | None = None,
) -> ReportData:
    """Compute everything a report shows.

    Parameters
    ----------
    logs : sequence of Log
        The logs given on the command line (any mode).
    model : IdentifiedModel, optional
        ``--model``; without it (and with ``identify_model``) a model is identified from
        the position-mode multisine logs, or, where identification refuses them, their
        nonparametric FRFs are shown.
    coefficients : Coefficients, optional
    verify : VerifyRecord, optional
    verify_logs : mapping of str to Log, optional
        The verify file's force-run logs by role.
    model_file, coefficients_file, verify_file : FileRef, optional
        The files, for provenance.
    identify_model : bool
        Identify a model from the logs when none is given.
    notes : sequence of Note
        Warnings raised before (e.g. a verify log that could not be read).
    channel_map : path-like, optional
        The map the logs were read with: the identification's map checks name its lines.
    hybrid : HybridView, optional
        A hybrid test (:func:`forcetune.report.hybrid_view.read_hybrid`).
    hybrid_file : FileRef, optional

    Returns
    -------
    ReportData

    Raises
    ------
    InputError
        No log and no verify file, a log without usable signals, the same log twice, or
        a file that does not belong to the logs (:func:`check_belongs`).
    """
    if not logs and verify is None and hybrid is None:
        raise InputError("nothing to report: give at least one log, a verify or a hybrid file")
    names = [log.name for log in logs]
    if len(set(names)) != len(names):
        raise InputError(f"the same log is given twice ({', '.join(names)})")
    check_belongs(
        logs,
        model=model,
        model_source=model_file.path if model_file else "model",
        coefficients=coefficients,
        coefficients_source=coefficients_file.path if coefficients_file else "coefficients",
        verify=verify,
    )
    data = ReportData(
        logs=[analyse_log(log) for log in logs],
        verify_logs=[analyse_log(log, role) for role, log in (verify_logs or {}).items()],
        model=model,
        model_origin="file" if model is not None else None,
        model_file=model_file,
        coefficients=coefficients,
        coefficients_file=coefficients_file,
        verify=verify,
        verify_file=verify_file,
        warnings=list(notes),
        created=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds").replace("+00:00", "Z"),
        hybrid=hybrid,
        hybrid_file=hybrid_file,
    )
    if hybrid is not None:
        data.warnings += [Note("hybrid", w) for w in hybrid.summary.get("warnings", [])]
    if model is None and identify_model:
        _identify(data, channel_map)
    data.excitations = _excitations(data.all_logs)
    data.force = _force_tracking(data)
    data.scores = _score_rows(data)
    _collect_warnings(data)
    return data


def _identify(data: ReportData, channel_map: str | os.PathLike | None = None) -> None:
    """A model from the position-mode multisine logs, or their nonparametric FRFs."""
    from forcetune.pipeline.identify import identify

    runs = [
        e
        for e in data.logs
        if e.mode == "position" and e.excitation is not None and e.excitation.kind == "position"
    ]
    if not runs:
        return
    try:
        data.model = identify([e.log for e in runs], channel_map=channel_map).model
        data.model_origin = "logs"
        return
    except InputError as exc:
        data.warnings.append(
            Note("report", f"no model identified from the logs (give one with --model): {exc}")
        )
    for e in runs:
        if e.spectra is None:
            continue
        for relation, (out, inp, unit) in RELATIONS.items():
            needed = {out, *inp.split("-")}
            if needed <= set(e.spectra.spectra):
                data.frfs.append((e.name, relation, e.spectra.frf(out, inp, unit)))


def _excitations(entries: Sequence[LogReport]) -> list[ExcitationReport]:
    seen: dict[str, ExcitationReport] = {}
    for e in entries:
        ms = e.excitation
        if ms is None:
            continue
        if ms.id in seen:
            seen[ms.id].logs.append(e.name)
            continue
        checks: list[LimitCheck] = []
        if e.rig is not None:
            try:
                checks = check_limits(ms, e.rig.limits.for_kind(ms.kind))
            except InputError as exc:
                e.notes.append(f"excitation not checked against the rig's limits: {exc}")
        seen[ms.id] = ExcitationReport(ms, [e.name], e.rig.name if e.rig else None, checks)
    return list(seen.values())


def _designed_delay(data: ReportData) -> float | None:
    sources = [data.coefficients] + [e.coefficients for e in data.all_logs]
    for c in sources:
        if c is not None and not is_c2_one(c):
            v = (c.delay or {}).get("designed_delay_s")
            if v is not None and math.isfinite(float(v)):
                return float(v)
    return None


def _force_tracking(data: ReportData) -> ForceTracking | None:
    v = data.verify
    if v is not None:
        spec = Spec(float(v.spec["magnitude_tolerance"]), float(v.spec["phase_tolerance_deg"]))
        band = tuple(v.spec.get("band_hz") or v.band_hz)
        tau_d = v.designed_delay_s
        spec_source = f"{_short(v.source)} (spec of the verify run)"
    else:
        spec, band, tau_d = Spec(), None, _designed_delay(data)
        spec_source = "forcetune's default spec (+-2 %, +-3 deg), no --verify given"
        if tau_d is not None:
            spec_source += "; designed delay from the coefficient file"

    def curve(label, kind, comp, frf, source):
        f = frf if band is None else frf.band(*band)
        if f.f_hz.size < 2:
            return None
        return ForceCurve(label, kind, comp, f, tracking_error(f.f_hz, f.h, tau_d, spec), source)

    curves: list[ForceCurve | None] = []
    if v is not None:
        for key, comp in (("compensated", COMPENSATED), ("baseline", C2_ONE)):
            if key in v.frf:
                label = f"verify: {comp}"
                curves.append(curve(label, "measured", comp, v.frf[key], _short(v.source)))
    for e in data.logs:
        if e.force_frf is not None:
            label = f"{e.name} ({e.compensation or 'unknown compensator'})"
            curves.append(curve(label, "measured", e.compensation, e.force_frf, e.name))
    has_runs = any(c is not None for c in curves)
    m = data.model
    if m is not None and (has_runs or data.coefficients is not None):
        f_hz, il = _model_lines(m, band)
        s, k = m.structure.compliance(f_hz), m.compliance.k_lc
        fs = data.coefficients.sample_rate_hz if data.coefficients else log_rate_of(data)
        preds = [(C2_ONE, c2_one(k, fs or 1024.0))]
        if data.coefficients is not None and not is_c2_one(data.coefficients):
            preds.insert(0, (COMPENSATED, data.coefficients))
        for comp, c in preds:
            g_r, g_y, g_f = c.response(f_hz)
            ratio = force_ratio(g_r, g_y, s, k, il, g_f)
            frf = FRF(f_hz, ratio, np.zeros(f_hz.size), "f_des", "f", "N/N")
            src = _short(data.model_file.path) if data.model_file else "model from the logs"
            curves.append(curve(f"predicted: {comp}", "predicted", comp, frf, src))
    curves = [c for c in curves if c is not None]
    if not curves:
        return None
    return ForceTracking(curves, spec, tau_d, band, spec_source)


def log_rate_of(data: ReportData) -> float | None:
    """The sample rate of the first log that has one."""
    for e in data.all_logs:
        fs = log_rate(e.log)
        if fs:
            return fs
    return None


def _model_lines(m: IdentifiedModel, band) -> tuple[np.ndarray, np.ndarray]:
    """Lines and inner-loop FRF of a prediction: the measured one where the model has it."""
    frf = m.frf.get("inner_loop")
    if frf is not None and frf.f_hz.size >= 2:
        return frf.f_hz, frf.h
    lo, hi = band or m.inner_loop.band_hz
    f = np.linspace(float(lo), float(hi), 200)
    return f, (m.inner_loop_dynamic or m.inner_loop).response(f)


def _score_rows(data: ReportData) -> list[ScoreRow]:
    rows = []
    v = data.verify
    if v is not None:
        for comp, r in ((COMPENSATED, v.compensated), (C2_ONE, v.baseline)):
            if r is not None:
                rows.append(
                    ScoreRow(
                        f"verify ({comp})",
                        comp,
                        "verify file",
                        r.delay_ms,
                        r.nrms_error,
                        r.peak_error,
                        r.nrms_error_aligned,
                        r.peak_error_aligned,
                        "random-force run",
                    )
                )
    for e in data.all_logs:
        if e.scores is not None:
            s = e.scores
            rows.append(
                ScoreRow(
                    e.name,
                    e.compensation,
                    "log samples",
                    s.delay_ms,
                    s.nrms_error,
                    s.peak_error,
                    s.nrms_error_aligned,
                    s.peak_error_aligned,
                    e.score_window,
                )
            )
    return rows


def _collect_warnings(data: ReportData) -> None:
    w = data.warnings
    for e in data.all_logs:
        w += [Note(e.name, f"reader: {m}") for m in e.log.warnings]
        w += [Note(e.name, m) for m in e.notes]
        w += [Note(e.name, f"{c.quantity} limit: {c.describe()}") for c in e.peaks if not c.ok]
    if data.model is not None:
        src = "model" if data.model_origin == "file" else "identify (from the logs)"
        w += [Note(src, m) for m in data.model.warnings]
    if data.verify is not None:
        w += [Note("verify", m) for m in data.verify.warnings]
        if data.verify_file and data.coefficients_file:
            sha = data.verify.coefficients.get("sha256")
            if sha and data.coefficients_file.sha256 and sha != data.coefficients_file.sha256:
                w.append(
                    Note(
                        "report",
                        f"{_short(data.verify.source)} verified"
                        f" {data.verify.coefficients.get('file', 'other coefficients')}"
                        f" (sha256 {sha[:12]}...), not {_short(data.coefficients_file.path)}",
                    )
                )
    c = data.coefficients
    if c is not None:
        from forcetune.compensator.stability import instability

        w += [Note("coefficients", m) for m in instability(c, data.model)]
        src = ((c.model or {}).get("source") or {}).get("sha256")
        if src and data.model_file and data.model_file.sha256 and src != data.model_file.sha256:
            w.append(
                Note(
                    "report",
                    f"the coefficients were designed from"
                    f" {(c.model.get('source') or {}).get('file', 'another model')}"
                    f" (sha256 {src[:12]}...), not from {_short(data.model_file.path)}",
                )
            )
