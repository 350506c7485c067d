"""The work of one run of a campaign: identify it, or evaluate it against its compensator.

:func:`process_run` is the work item of ``forcetune campaign run``
(:func:`forcetune.parallel.run_map`): it reads one log and returns a JSON-ready record,
which the campaign caches under the run's key.  It depends on its :class:`RunTask` only
(paths, options, the compensators registered), so it gives the same record wherever it
runs.  Bad input (a log that cannot be read, a missing channel, a map that does not fit,
an excitation not found) is a record with ``status = "failed"`` and the one-line reason:
the input will not get better by running it again, so it is cached like a result.

An **identification run** (a position-controlled multisine) is identified as ``forcetune
identify`` would (:func:`forcetune.pipeline.identify.identify`): the record holds the whole
model (``forcetune.model/1``, with its measured FRFs, which the drift analysis needs).

A **force run** is judged against the compensator that ran it: the coefficient file
attached to the log (a forcetune log carries it), else the one registered in the campaign
for the run's time (:func:`compensator_in_force`).  A force multisine gives ``f/f_des`` at
its lines against the spec and the designed delay (as ``verify`` measures it,
:func:`forcetune.verify.check.measure_force_log`); every force run gets J1-J3 (over the
measured periods of a multisine, else over the whole log) and its limit events.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from forcetune import __version__
from forcetune.campaign.config import ForceOptions, IdentifyOptions
from forcetune.compensator.prediction import Spec
from forcetune.errors import InputError

RECORD_FORMAT = "forcetune.campaign_run/1"

#: Logs whose first time stamp is before this are not on a wall clock (ns since the epoch:
#: 2000-01-01).
WALL_CLOCK_NS = 946_684_800 * 1_000_000_000


@dataclass(frozen=True)
class CompensatorChoice:
    """A registered compensator, as a run chooses among them.

    Attributes
    ----------
    id : str
    path : str
        Its copy in the campaign.
    sha256 : str
    time_ns : int or None
        In force from this time on (None: by registration order).
    after_seq : int
        In force for runs registered after the first ``after_seq``.
    """

    id: str
    path: str
    sha256: str
    time_ns: int | None
    after_seq: int


def compensator_in_force(
    choices: tuple[CompensatorChoice, ...], time_ns: int, seq: int
) -> CompensatorChoice | None:
    """The compensator in force for a run of this time and registration order.

    A compensator registered with a time is in force for the runs from that time on; one
    registered without is in force for the runs registered after it.  Of those in force
    for the run, the one registered last wins; None when none is.
    """
    active = [
        c
        for c in choices
        if (c.time_ns is not None and time_ns >= c.time_ns)
        or (c.time_ns is None and seq > c.after_seq)
    ]
    return active[-1] if active else None


@dataclass(frozen=True)
class RunTask:
    """Everything :func:`process_run` needs for one run (picklable).

    Attributes
    ----------
    run_id : str
    seq : int
        Registration order.
    log : str
        Path to open.
    channel_map, excitation : str, optional
        Paths to open.
    kind : {"auto", "identification", "force"}
        As registered.
    time_ns : int, optional
        The run's time as registered (else from the log).
    identify : IdentifyOptions
        With ``rig`` a path or bundled name to open.
    force : ForceOptions
    compensators : tuple of CompensatorChoice
        The compensators registered (a force run without an attached one chooses).
    """

    run_id: str
    seq: int
    log: str
    channel_map: str | None
    excitation: str | None
    kind: str
    time_ns: int | None
    identify: IdentifyOptions
    force: ForceOptions
    compensators: tuple[CompensatorChoice, ...] = ()


def task_key(task: RunTask, log_sha256: str, inputs_sha256: dict[str, str | None]) -> str:
    """The cache key of a run: its log's content and the options that change its result.

    The key covers the log's SHA-256, the declared kind, the channel map's and excitation
    file's contents, the identification and force options, the record format and the
    toolkit's version.  What chooses a force run's compensator (the compensators
    registered, the run's registered time and order: :func:`compensator_choice`) is
    recorded with a force run's result and checked when it is read back, since whether a
    run is a force run is only known once its log has been read: so registering a
    compensator re-evaluates the force runs, never an identification.
    """
    spec = task.force.spec
    d = {
        "format": RECORD_FORMAT,
        "version": __version__,
        "log": log_sha256,
        "kind": task.kind,
        "inputs": inputs_sha256,
        "identify": {
            "band_hz": task.identify.band_hz,
            "dynamic": task.identify.dynamic,
            "rig": task.identify.rig,
        },
        "force": {
            "spec": None if spec is None else [spec.magnitude, spec.phase_deg],
            "j2_aligned_max": task.force.j2_aligned_max,
        },
    }
    text = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def compensator_choice(task: RunTask) -> list:
    """What chooses a force run's compensator, as its record keeps it (JSON-ready)."""
    return [[[c.sha256, c.time_ns, c.after_seq] for c in task.compensators], task.time_ns, task.seq]


def still_valid(record: dict[str, Any], task: RunTask) -> bool:
    """A cached record holds for the task as it is now: an identification, or a force run
    whose compensator would be chosen from the same registrations."""
    return record.get("kind") != "force" or record.get("choice") == compensator_choice(task)


def _run_time(log, task: RunTask) -> tuple[int, str]:
    """The run's time (ns since the epoch) and where it came from."""
    if task.time_ns is not None:
        return task.time_ns, "registered"
    start = log.metadata.get("start_time")
    if start:
        from forcetune.campaign.directory import parse_time

        try:
            return parse_time(start, "start_time"), "log metadata"
        except InputError:
            pass
    t0 = min((s.t0_ns for s in log.signals.values()), default=0)
    if t0 >= WALL_CLOCK_NS:
        return int(t0), "first time stamp"
    return os.stat(task.log).st_mtime_ns, "file modification time"


def _kind(log, declared: str) -> str:
    if declared != "auto":
        return declared
    mode = str(log.metadata.get("mode", "")).lower()
    if mode in ("force", "position"):
        return "force" if mode == "force" else "identification"
    return "force" if "f_des" in log.signals else "identification"


def process_run(task: RunTask) -> dict[str, Any]:
    """Identify or evaluate one run; a JSON-ready record (see the module docstring).

    Bad input is a record with ``status = "failed"`` and ``reason``; anything else raised
    (a bug, a lost worker) is left to :func:`forcetune.parallel.run_map`, so that it is
    not cached.
    """
    from forcetune.logs import open_log
    from forcetune.logs.formats.dispatch import open_log_stream

    # The record is the log's, not the run's: a log registered twice shares it.
    record: dict[str, Any] = {"format": RECORD_FORMAT, "status": "ok"}
    try:
        path = Path(task.log)
        if not path.is_file():
            raise InputError(f"log {task.log} does not exist")
        # Streamed (memory for a chunk, whatever the log's length: identify reads it so);
        # a force run is read whole, for its time histories.
        log = open_log_stream(path, task.channel_map)
        record["time_ns"], record["time_source"] = _run_time(log, task)
        record["kind"] = kind = _kind(log, task.kind)
        record["rig"] = _rig_hint(log)
        record["warnings"] = []
        if kind == "identification":
            record.update(_identification(log, task))
        else:
            log = open_log(path, task.channel_map)
            record.update(_force(log, task, record["time_ns"]), choice=compensator_choice(task))
    except InputError as exc:
        record.update(status="failed", reason=" ".join(str(exc).split()))
    return record


def _rig_hint(log) -> dict[str, float | None]:
    """The inner rate and valve bandwidth of the rig a log carries (or its metadata says)."""
    from forcetune.logs.log import RIG_ATTACHMENT
    from forcetune.rig.file import parse_rig

    out: dict[str, float | None] = {"inner_rate_hz": None, "valve_hz": None}
    text = log.attachment_text(RIG_ATTACHMENT)
    if text is not None:
        try:
            rig = parse_rig(text, f"{log.name}: attached rig")
        except InputError:
            rig = None
        if rig is not None:
            out["inner_rate_hz"] = rig.controller.inner_rate_hz
            out["valve_hz"] = None if rig.servovalve is None else rig.servovalve.bandwidth_hz
    if out["inner_rate_hz"] is None:
        try:
            out["inner_rate_hz"] = float(log.metadata["inner_rate_hz"])
        except (KeyError, TypeError, ValueError):
            pass
    return out


def _identification(log, task: RunTask) -> dict[str, Any]:
    from forcetune.excitation import load_excitation
    from forcetune.pipeline.identify import identify

    opts = task.identify
    excitation = None if task.excitation is None else load_excitation(task.excitation)
    result = identify(
        [log],
        excitation=excitation,
        band_hz=opts.band_hz,
        dynamic=opts.dynamic,
        rig=opts.rig,
    )
    model = result.model
    # No wall time in the record: it is the same, bit for bit, wherever the run is made.
    return {"model": model.to_dict(), "warnings": list(model.warnings)}


def _coefficients(log, task: RunTask, time_ns: int) -> tuple[Any, dict[str, Any], list[str]]:
    """The compensator that ran the log, what it is, and notes."""
    from forcetune.compensator import Coefficients, load_coefficients
    from forcetune.logs.log import COEFFICIENTS_ATTACHMENT

    notes = []
    registered = compensator_in_force(task.compensators, time_ns, task.seq)
    text = log.attachment_text(COEFFICIENTS_ATTACHMENT)
    if text is not None:
        try:
            coeffs = Coefficients.from_dict(json.loads(text), f"{log.name}: attached coefficients")
        except (ValueError, TypeError) as exc:
            raise InputError(
                f"{log.name}: its attached coefficient file is not readable ({exc})"
            ) from None
        sha = hashlib.sha256(text.encode()).hexdigest()
        who = {"source": "attached", "sha256": sha, "id": None}
        if registered is not None:
            other = load_coefficients(registered.path)
            if other.to_dict() == coeffs.to_dict():
                who["id"] = registered.id
            else:
                notes.append(
                    f"the log's attached compensator is not {registered.id}, the one registered"
                    " for its time: judged with the attached one (what ran)"
                )
        return coeffs, who, notes
    if registered is None:
        raise InputError(
            f"{log.name}: a force run without an attached coefficient file, and no compensator"
            " registered for its time (forcetune campaign add DIR --coeffs FILE --time T)"
        )
    coeffs = load_coefficients(registered.path)
    return coeffs, {"source": "registered", "sha256": registered.sha256, "id": registered.id}, notes


def design_spec(coefficients) -> Spec | None:
    """The spec the compensator was designed for, from its file (None if not recorded)."""
    m = coefficients.model if isinstance(coefficients.model, dict) else {}
    design = m.get("design") if isinstance(m.get("design"), dict) else {}
    pred = design.get("predicted") if isinstance(design.get("predicted"), dict) else {}
    spec = pred.get("spec") if isinstance(pred.get("spec"), dict) else None
    try:
        return None if spec is None else Spec(float(spec["magnitude"]), float(spec["phase_deg"]))
    except (KeyError, TypeError, ValueError, InputError):
        return None


def _force(log, task: RunTask, time_ns: int) -> dict[str, Any]:
    import numpy as np

    from forcetune.sysid.frf import locate_excitation
    from forcetune.verify.band import designed_delay, verification_band
    from forcetune.verify.check import limit_failure, measure_force_log, spec_use_bounds
    from forcetune.verify.tracking import tracking_indices

    coeffs, who, notes = _coefficients(log, task, time_ns)
    fs, _, (f_des, f) = log.aligned(["f_des", "f"])
    spec = task.force.spec or design_spec(coeffs) or Spec()
    band, band_notes = verification_band(coeffs, None, fs, "the compensator")
    tau_d = designed_delay(coeffs)
    out: dict[str, Any] = {
        "compensator": who,
        "spec": {"magnitude": spec.magnitude, "phase_deg": spec.phase_deg},
        "band_hz": list(band),
        "designed_delay_s": tau_d,
    }
    failure = limit_failure(log.events)
    excitation = None
    if task.excitation is not None:
        from forcetune.excitation import load_excitation

        excitation = load_excitation(task.excitation)
    else:
        attached = log.excitation()
        excitation = attached if attached is not None and attached.signal_name == "f_des" else None
    segment, periodic = slice(None), False
    if excitation is not None:
        quiet = log if failure is None else _without_events(log)
        frf, tracking, more = measure_force_log(
            log.name, quiet, excitation, band, tau_d, spec, _decay_time(coeffs)
        )
        lo, hi = spec_use_bounds(frf, tracking.designed_delay_s, spec)
        out["tracking"] = tracking.to_dict()
        out["spec_ratio_bounds"] = [lo, hi]
        out["lines"] = int(frf.f_hz.size)
        notes += more + band_notes
        start = locate_excitation(f_des, excitation, source=log.name).start
        segment = slice(start + excitation.measured_start, start + excitation.measured_stop)
        periodic = bool(np.all(np.isfinite(f[segment])) and np.all(np.isfinite(f_des[segment])))
    indices = tracking_indices(f[segment], f_des[segment], fs, periodic=periodic, source=log.name)
    out["indices"] = indices.to_dict()
    out["scored_over"] = "measured periods" if excitation is not None else "whole log"
    out["limit_events"] = len(log.events)
    out["failure"] = failure
    if failure is not None:
        verdict = "fail"
    elif "tracking" in out:
        verdict = "pass" if out["tracking"]["spec_ratio"] <= 1.0 else "fail"
    elif task.force.j2_aligned_max is not None:
        verdict = "pass" if indices.nrms_error_aligned <= task.force.j2_aligned_max else "fail"
    else:
        verdict = "scored"
    out["verdict"] = verdict
    out["warnings"] = [*notes, *(f"reader: {w}" for w in log.warnings)]
    return out


def _decay_time(coefficients) -> float | None:
    """``2 m_st / c_st`` of the structure the compensator was designed for, s (or None)."""
    m = coefficients.model if isinstance(coefficients.model, dict) else {}
    st = m.get("structure") if isinstance(m.get("structure"), dict) else {}
    try:
        return 2 * float(st["m_st"]) / float(st["c_st"]) if float(st["c_st"]) > 0 else None
    except (KeyError, TypeError, ValueError):
        return None


def _without_events(log):
    import dataclasses

    return dataclasses.replace(log, events=[])


@dataclass(frozen=True)
class RunReportJob:
    """One run's own report, as a work item (:func:`forcetune.parallel.run_map`).

    Attributes
    ----------
    log : str
    out : str
        The report file.
    model : str, optional
        The run's identified model (identification runs).
    coefficients : str, optional
        The compensator it ran with (force runs).
    channel_map : str, optional
    key : str
        What the report is made of; written next to it (``report.key``), so an unchanged
        run's report is not made again.
    """

    log: str
    out: str
    model: str | None
    coefficients: str | None
    channel_map: str | None
    key: str


def write_run_report(job: RunReportJob) -> int:
    """Write one run's report (:func:`forcetune.pipeline.report.report`); its size, bytes."""
    from forcetune.fileio import write_text
    from forcetune.pipeline.report import report

    result = report(
        [job.log],
        out=job.out,
        model=job.model,
        coefficients=job.coefficients,
        channel_map=job.channel_map,
        force=True,
    )
    write_text(Path(job.out).with_suffix(".key"), job.key + "\n", force=True)
    return result.size_bytes
