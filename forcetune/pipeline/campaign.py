"""The campaign stages: register runs and compensators, process the campaign, report it.

- :func:`add_to_campaign`: register logs (any format forcetune reads, with their maps)
  and compensators in a campaign directory (:mod:`forcetune.campaign.directory`), which
  it creates on first use;
- :func:`run_campaign`: identify every identification run and evaluate every force run
  that is new or changed (:func:`forcetune.campaign.work.process_run`, spread over
  workers by :func:`forcetune.parallel.run_map`), cache each result by its key, then the
  drift analysis (:mod:`forcetune.campaign.drift`), the table and ``drift.json``;
- :func:`campaign_report`: the per-run reports and the campaign report;
- :func:`remove_runs`: unregister runs.

A run that fails (a log that cannot be read, a missing map) is reported with its reason
and never stops the others: their results are cached and written all the same.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from forcetune.campaign.assemble import (
    CampaignRun,
    analyse,
    current_compensator,
    order_runs,
    rig_hint,
    rows,
)
from forcetune.campaign.cache import RunCache
from forcetune.campaign.config import CampaignConfig, IdentifyOptions
from forcetune.campaign.directory import (
    CampaignDirectory,
    CompensatorEntry,
    Registry,
    RunEntry,
    file_sha256,
    parse_time,
    register_compensator,
    register_run,
)
from forcetune.campaign.drift import DriftAnalysis
from forcetune.campaign.table import parquet_bytes, to_csv
from forcetune.campaign.work import (
    CompensatorChoice,
    RunReportJob,
    RunTask,
    process_run,
    still_valid,
    task_key,
    write_run_report,
)
from forcetune.errors import InputError
from forcetune.fileio import check_inputs, check_new, command_inputs, write_bytes, write_text
from forcetune.logs.formats.dispatch import unreadable_reason
from forcetune.parallel import ExecutorOptions, check_reachable, run_map
from forcetune.progress import Progress, Steps

#: The steps of the campaign stages (for progress displays).
STEPS = {
    "read": "read the campaign, hash its logs, find what is new or changed",
    "runs": "identify and evaluate the new or changed runs",
    "drift": "trends, drift flags and predicted tracking",
    "write": "write the table, drift.json and the per-run models",
    "reports": "write the per-run reports",
    "report": "write the campaign report",
}


# -- add ---------------------------------------------------------------------------------
@dataclass
class AddResult:
    """What :func:`add_to_campaign` registered."""

    directory: Path
    created: bool
    runs: list[tuple[RunEntry, str]] = field(default_factory=list)
    compensator: tuple[CompensatorEntry, bool] | None = None
    refused: list[str] = field(default_factory=list)
    registered: int = 0

    def summary(self) -> dict[str, Any]:
        c = self.compensator
        return {
            "campaign": str(self.directory),
            "created": self.created,
            "runs": [{"run": e.id, "log": e.log, "kind": e.kind, "what": what} for e, what in self.runs],
            "compensator": None
            if c is None
            else {"id": c[0].id, "file": c[0].file, "sha256": c[0].sha256, "new": c[1],
                  "time": c[0].time, "after_run_seq": c[0].after_seq},
            "refused": list(self.refused),
            "registered_runs": self.registered,
        }  # fmt: skip


def add_to_campaign(
    directory: str | os.PathLike,
    logs: Sequence[str | os.PathLike] = (),
    *,
    channel_map: str | os.PathLike | None = None,
    excitation: str | os.PathLike | None = None,
    kind: str = "auto",
    time_iso: str | None = None,
    label: str = "",
    coefficients: str | os.PathLike | None = None,
    name: str | None = None,
) -> AddResult:
    """Register logs (and a compensator) in a campaign; create the campaign if new.

    Parameters
    ----------
    directory : path-like
        The campaign directory.
    logs : sequence of path-like
        Logs to register (a log registered before gets the options given now).
    channel_map, excitation : path-like, optional
        The logs' channel map and excitation definition (for logs that carry none).
    kind : {"auto", "identification", "force"}
        What the logs are (``auto``: from the log's mode, else from an ``f_des`` channel).
    time_iso : str, optional
        ISO 8601 time: of the logs (else each log's own), and the time from which the
        compensator is in force (else from the runs registered after it).
    label : str
    coefficients : path-like, optional
        A compensator (coefficient file) to register first: the logs of the same call
        run under it.
    name : str, optional
        The campaign's name (a new campaign only).

    Returns
    -------
    AddResult
        A log that does not exist or is not a regular file is in ``refused`` (one line
        each) and not registered; the others are.

    Raises
    ------
    InputError
        A map, excitation or coefficient file that is missing or invalid, a bad time or
        kind (nothing is registered).
    """
    d = CampaignDirectory(directory)
    time_ns = None if time_iso is None else parse_time(time_iso)
    for p, what in ((channel_map, "channel map"), (excitation, "excitation file")):
        if p is not None and not Path(p).is_file():
            raise InputError(f"{what} {p} does not exist")
    check_inputs([channel_map, excitation, coefficients])
    if excitation is not None:
        from forcetune.excitation import load_excitation

        load_excitation(excitation)
    if channel_map is not None:
        from forcetune.logs.channel_map import load_channel_map

        load_channel_map(channel_map)
    result = AddResult(d.path, created=not d.exists)
    inputs = [*logs, channel_map, excitation, coefficients]
    check_new([d.config_file, d.runs_file], True, inputs=inputs)  # before anything is written
    with command_inputs(inputs), d.lock():
        if not d.exists:
            d.create(CampaignConfig(name=name or d.path.resolve().name))
        else:
            d.config()  # an invalid campaign.toml is refused before anything is registered
        registry = d.registry()
        if coefficients is not None:
            result.compensator = register_compensator(
                d, registry, Path(coefficients), time_ns, label
            )
        for log in logs:
            p = Path(log)
            if not p.is_file():
                result.refused.append(f"log {log} does not exist or is not a file")
                continue
            try:
                check_inputs([p])
            except InputError as exc:
                result.refused.append(str(exc))
                continue
            unreadable = unreadable_reason(p)
            if unreadable is not None:
                result.refused.append(unreadable)
                continue
            result.runs.append(
                register_run(
                    d, registry, p,
                    channel_map=None if channel_map is None else Path(channel_map),
                    excitation=None if excitation is None else Path(excitation),
                    kind=kind, time_ns=time_ns, label=label,
                )
            )  # fmt: skip
        d.save_registry(registry)
    result.registered = len(registry.runs)
    return result


def remove_runs(directory: str | os.PathLike, run_ids: Sequence[str]) -> list[RunEntry]:
    """Unregister runs (their logs and cached results stay where they are).

    Raises
    ------
    InputError
        Not a campaign, or an id that is not registered (nothing is removed).
    """
    d = CampaignDirectory(directory)
    d.config()
    with d.lock():
        registry = d.registry()
        gone = [registry.run(i) for i in run_ids]
        registry.runs = [r for r in registry.runs if r not in gone]
        d.save_registry(registry)
    return gone


# -- run ---------------------------------------------------------------------------------
@dataclass
class CampaignResult:
    """A processed campaign.

    Attributes
    ----------
    directory : Path
    config : CampaignConfig
    registry : Registry
    runs : list of CampaignRun
        In campaign order.
    drift : DriftAnalysis
    rows : list of dict
        The table.
    executor : str
        Where the new runs were processed.
    files : list of Path
    wall_s : float
    """

    directory: Path
    config: CampaignConfig
    registry: Registry
    runs: list[CampaignRun]
    drift: DriftAnalysis
    rows: list[dict[str, Any]]
    executor: str = ""
    files: list[Path] = field(default_factory=list)
    wall_s: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def failed(self) -> list[CampaignRun]:
        """Runs that have no result and cannot get one as they are (bad input, lost work)."""
        return [r for r in self.runs if r.state == "failed"]

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune campaign run --json``)."""
        kinds = [r.kind for r in self.runs if r.ok]
        return {
            "campaign": str(self.directory),
            "name": self.config.name,
            "runs": len(self.runs),
            "identification_runs": kinds.count("identification"),
            "force_runs": kinds.count("force"),
            "processed": [r.id for r in self.runs if r.processed],
            "new": [r.id for r in self.runs if r.state == "new"],
            "cached": sum(1 for r in self.runs if r.record is not None and not r.processed),
            "failed": [{"run": r.id, "log": r.entry.log, "reason": r.failure} for r in self.failed],
            "executor": self.executor,
            "flags": [f.to_dict() for f in self.drift.flags],
            "re_tune": bool(self.drift.pending),
            "advice": self.drift.advice,
            "notes": [*self.notes, *self.drift.notes],
            "compensators": [
                {"id": c.id, "file": c.file, "time": c.time, "after_run_seq": c.after_seq}
                for c in self.registry.compensators
            ],
            "files": [str(f) for f in self.files],
            "wall_s": self.wall_s,
        }


def _choices(d: CampaignDirectory, registry: Registry) -> tuple[CompensatorChoice, ...]:
    return tuple(
        CompensatorChoice(
            c.id, str(d.resolve(c.file)), c.sha256,
            None if c.time is None else parse_time(c.time, "time"), c.after_seq,
        )
        for c in registry.compensators
    )  # fmt: skip


def _identify_options(d: CampaignDirectory, config: CampaignConfig) -> IdentifyOptions:
    """The options with the rig named relative to the campaign directory resolved."""
    rig = config.identify.rig
    if rig is not None and (rig.endswith(".toml") or "/" in rig) and not Path(rig).is_absolute():
        rig = str(d.path / rig)
    return replace(config.identify, rig=rig)


def _task(d, config, entry, choices, identify) -> RunTask:
    return RunTask(
        run_id=entry.id,
        seq=entry.seq,
        log=str(d.resolve(entry.log)),
        channel_map=None if entry.map is None else str(d.resolve(entry.map)),
        excitation=None if entry.excitation is None else str(d.resolve(entry.excitation)),
        kind=entry.kind,
        time_ns=None if entry.time is None else parse_time(entry.time, "time"),
        identify=identify,
        force=config.force,
        compensators=choices,
    )


def _keyed(task: RunTask, cache: RunCache, rehash: bool) -> tuple[str | None, str, str | None]:
    """(key, log SHA-256, reason it cannot be keyed)."""
    inputs = {}
    for what, p in (
        ("log", task.log),
        ("channel map", task.channel_map),
        ("excitation file", task.excitation),
    ):
        if p is not None and not Path(p).is_file():
            return None, "", f"{what} {p} does not exist"
    try:
        sha = cache.sha256(Path(task.log), rehash)
        for what, p in (("map", task.channel_map), ("excitation", task.excitation)):
            inputs[what] = None if p is None else file_sha256(p)
    except OSError as exc:
        return None, "", f"{exc.strerror or exc}: {exc.filename or task.log}"
    return task_key(task, sha, inputs), sha, None


@dataclass
class _Read:
    """A campaign as read: its settings, registry, runs with their cached results, and the
    runs to process."""

    directory: CampaignDirectory
    config: CampaignConfig
    registry: Registry
    choices: tuple[CompensatorChoice, ...]
    cache: RunCache
    runs: list[CampaignRun]
    todo: list[tuple[int, RunTask, str]]
    inputs: list[str | None]
    notes: list[str]


def _read(d: CampaignDirectory, rehash: bool) -> _Read:
    config = d.config()
    registry = d.registry()
    cache = RunCache(d)
    choices = _choices(d, registry)
    identify = _identify_options(d, config)
    inputs: list[str | None] = []
    runs: list[CampaignRun] = []
    todo: list[tuple[int, RunTask, str]] = []
    shas: dict[str, str] = {}
    notes = []
    for entry in registry.runs:
        task = _task(d, config, entry, choices, identify)
        inputs += [task.log, task.channel_map, task.excitation]
        key, sha, reason = _keyed(task, cache, rehash)
        if sha and sha in shas:
            notes.append(
                f"runs {shas[sha]} and {entry.id} are the same log content (SHA-256"
                f" {sha[:12]}...): one result for both"
            )
        shas.setdefault(sha, entry.id)
        record = None if key is None else cache.load(key)
        hint = None
        if record is not None and not still_valid(record, task):
            hint = record.get("time_ns")
            record = None  # a force run whose compensator may have changed: evaluated again
        runs.append(CampaignRun(entry, Path(task.log), key, record, reason, time_hint=hint))
        if key is not None and record is None:
            todo.append((len(runs) - 1, task, sha))
    return _Read(d, config, registry, choices, cache, runs, todo, inputs, notes)


def _analysed(
    state: _Read, runs: list[CampaignRun]
) -> tuple[list[CampaignRun], DriftAnalysis, list]:
    """The runs in campaign order, their drift analysis and table rows."""
    d = state.directory
    ordered = order_runs(runs, state.choices)
    compensators = _load_compensators(d, state.registry)
    drift = analyse(
        ordered, compensators, state.config.drift, state.config.force.spec, rig_hint(ordered),
        current_compensator(ordered, state.choices),
    )  # fmt: skip
    return ordered, drift, rows(ordered, drift, _report_links(d, ordered))


def _outputs(d: CampaignDirectory, registry: Registry) -> list[Path]:
    """Files a campaign run writes whose names are known before it runs."""
    return [
        d.results_csv, d.results_parquet, d.drift_file,
        *(d.run_dir(r.id) / name for r in registry.runs for name in ("model.json", "report.html")),
    ]  # fmt: skip


def run_campaign(
    directory: str | os.PathLike,
    *,
    executor: ExecutorOptions | None = None,
    rehash: bool = False,
    progress: Progress | None = None,
) -> CampaignResult:
    """Process a campaign: new or changed runs, the drift analysis, the table.

    Parameters
    ----------
    directory : path-like
        The campaign directory.
    executor : ExecutorOptions, optional
        Where the runs are processed (default: the local process pool).
    rehash : bool
        Read every log again for its SHA-256 (instead of trusting an unchanged size,
        modification time and inode).
    progress : callable, optional
        ``progress(step, event)`` for the steps of :data:`STEPS` (and run counts).

    Returns
    -------
    CampaignResult
        Failed runs are in it with their reasons; the others' results are written.

    Raises
    ------
    InputError
        Not a campaign, an invalid ``campaign.toml`` or registry, a file of the campaign
        that is one of its logs, a Dask scheduler that cannot be reached (nothing is
        processed or written).
    """
    t0 = time.perf_counter()
    steps = Steps(progress)
    steps("read")
    d = CampaignDirectory(directory)
    state = _read(d, rehash)
    check_new(_outputs(d, state.registry), True, inputs=state.inputs)
    check_reachable(executor)
    steps.done()
    executor = executor or ExecutorOptions()
    todo = state.todo
    mapped = run_map(
        process_run, [t for _, t, _ in todo], executor=executor, progress=progress, step="runs"
    )
    runs = list(state.runs)
    with command_inputs(state.inputs), d.lock():
        for (i, task, sha), outcome in zip(todo, mapped.outcomes, strict=True):
            r = runs[i]
            if outcome.ok:
                record = {**outcome.value, "log": {"path": task.log, "sha256": sha}}
                state.cache.store(r.key, record)
                runs[i] = replace(r, record={**record, "key": r.key}, processed=True)
            else:
                runs[i] = replace(r, reason=f"not processed: {outcome.error}", processed=True)
        state.cache.save_hashes()
        steps("drift")
        ordered, drift, table = _analysed(state, runs)
        steps("write")
        files = _write_results(d, ordered, drift, table)
    steps.done()
    return CampaignResult(
        d.path, state.config, state.registry, ordered, drift, table,
        mapped.executor if todo else "nothing to process", files, time.perf_counter() - t0,
        state.notes,
    )  # fmt: skip


def campaign_status(directory: str | os.PathLike) -> CampaignResult:
    """The campaign as cached: runs, results, drift and flags; nothing processed or written.

    Runs not processed yet are ``new`` (and left out of the drift analysis).

    Raises
    ------
    InputError
        Not a campaign, an invalid ``campaign.toml`` or registry.
    """
    t0 = time.perf_counter()
    d = CampaignDirectory(directory)
    state = _read(d, rehash=False)
    ordered, drift, table = _analysed(state, state.runs)
    return CampaignResult(
        d.path, state.config, state.registry, ordered, drift, table, "nothing processed", [],
        time.perf_counter() - t0, state.notes,
    )  # fmt: skip


def _report_links(d: CampaignDirectory, runs: list[CampaignRun]) -> dict[str, str]:
    """Each run's own report that exists, relative to the campaign directory."""
    out = {}
    for r in runs:
        p = d.run_dir(r.id) / "report.html"
        if p.is_file():
            out[r.id] = str(p.relative_to(d.path))
    return out


def _load_compensators(d: CampaignDirectory, registry: Registry) -> dict:
    from forcetune.compensator import load_coefficients

    return {c.id: load_coefficients(d.resolve(c.file)) for c in registry.compensators}


def _write_results(d: CampaignDirectory, runs, drift: DriftAnalysis, table) -> list[Path]:
    """The table (CSV, and Parquet with pyarrow), drift.json and each run's model.json."""
    from forcetune.fileio import jsonable

    files = [write_text(d.results_csv, to_csv(table), force=True)]
    parquet = parquet_bytes(table)
    if parquet is not None:
        files.append(write_bytes(d.results_parquet, parquet, force=True))
    text = json.dumps(jsonable(drift.to_dict()), indent=1, allow_nan=False)
    files.append(write_text(d.drift_file, text + "\n", force=True))
    for r in runs:
        if r.ok and r.kind == "identification":
            p = d.run_dir(r.id) / "model.json"
            if r.processed or not p.is_file():
                text = json.dumps(jsonable(r.record["model"]), indent=1, allow_nan=False) + "\n"
                files.append(write_text(p, text, force=True))
    return files


# -- report ------------------------------------------------------------------------------
@dataclass
class CampaignReportResult:
    """What :func:`campaign_report` wrote.

    Attributes
    ----------
    campaign : CampaignResult
    path : Path
        The campaign report.
    size_bytes : int
    sections : list of str
    figures : int
    run_reports : list of Path
        Per-run reports written now (an unchanged run's is kept).
    report_failures : list of str
        Runs whose own report could not be made, with the reason.
    wall_s : float
    """

    campaign: CampaignResult
    path: Path
    size_bytes: int
    sections: list[str]
    figures: int
    run_reports: list[Path] = field(default_factory=list)
    report_failures: list[str] = field(default_factory=list)
    wall_s: float = 0.0

    def summary(self) -> dict[str, Any]:
        return {
            "out": str(self.path),
            "size_bytes": self.size_bytes,
            "sections": self.sections,
            "figures": self.figures,
            "run_reports_written": [str(p) for p in self.run_reports],
            "run_report_failures": list(self.report_failures),
            "wall_s": self.wall_s,
        }


def _report_jobs(d: CampaignDirectory, result: CampaignResult) -> list[RunReportJob]:
    """The per-run reports that are missing or out of date."""
    comp = {c.id: str(d.resolve(c.file)) for c in result.registry.compensators}
    jobs = []
    for r in result.runs:
        if not r.ok:
            continue
        out = d.run_dir(r.id) / "report.html"
        model = coeffs = None
        if r.kind == "identification":
            model = str(d.run_dir(r.id) / "model.json")
        else:
            cid = (r.record.get("compensator") or {}).get("id")
            coeffs = comp.get(cid) if cid is not None else None
        key = f"{r.key} {coeffs or ''}"
        key_file = out.with_suffix(".key")
        if out.is_file() and key_file.is_file() and key_file.read_text().strip() == key.strip():
            continue
        m = None if r.entry.map is None else str(d.resolve(r.entry.map))
        jobs.append(RunReportJob(str(r.log), str(out), model, coeffs, m, key.strip()))
    return jobs


def campaign_report(
    directory: str | os.PathLike,
    *,
    out: str | os.PathLike | None = None,
    force: bool = False,
    run_reports: bool = True,
    executor: ExecutorOptions | None = None,
    progress: Progress | None = None,
) -> CampaignReportResult:
    """Process the campaign (new or changed runs only), then write its report.

    Parameters
    ----------
    directory : path-like
    out : path-like, optional
        The report file (default ``DIRECTORY/report.html``, the campaign's own, which is
        replaced; another existing file only with ``force``).
    force : bool
    run_reports : bool
        Write each run's own report (``runs/<id>/report.html``) where it is missing or
        out of date, on the executor.
    executor : ExecutorOptions, optional
    progress : callable, optional

    Raises
    ------
    InputError
        What :func:`run_campaign` raises, or an existing ``out`` without ``force``.
    """
    from forcetune.report.campaign import CampaignPage, render_campaign

    t0 = time.perf_counter()
    d = CampaignDirectory(directory)
    target = d.report_file if out is None else Path(out)
    own = out is None or os.path.abspath(target) == os.path.abspath(d.report_file)
    check_new([target], force or own)
    result = run_campaign(d.path, executor=executor, progress=progress)
    steps = Steps(progress)
    written, failures = [], []
    if run_reports:
        jobs = _report_jobs(d, result)
        mapped = run_map(
            write_run_report, jobs, executor=executor, progress=progress, step="reports"
        )
        for job, o in zip(jobs, mapped.outcomes, strict=True):
            if o.ok:
                written.append(Path(job.out))
            else:
                failures.append(f"{Path(job.out).parent.name}: report not written: {o.error}")
    steps("report")
    inputs = [str(r.log) for r in result.runs]
    with command_inputs(inputs), d.lock():
        drift = result.drift
        table = rows(result.runs, drift, _report_links(d, result.runs))
        write_text(d.results_csv, to_csv(table), force=True)
        page = CampaignPage(
            result.config.name,
            str(d.path),
            table,
            drift,
            [
                {"id": c.id, "file": c.file, "sha256": c.sha256, "time": c.time,
                 "after_seq": c.after_seq, "label": c.label}
                for c in result.registry.compensators
            ],
            result.executor,
        )  # fmt: skip
        html, info = render_campaign(page)
        path = write_text(target, html, force=force or own)
    steps.done()
    result.rows = table
    return CampaignReportResult(
        result, path, path.stat().st_size, info["sections"], info["figures"], written, failures,
        time.perf_counter() - t0,
    )  # fmt: skip
