"""``forcetune campaign``: many runs in one directory, their drift, and when to re-tune."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import typer

from forcetune.cli.common import (
    SCHEDULER,
    SERIAL,
    WORKERS,
    connect_timeout_option,
    executor_options,
    file_roles,
    handle_errors,
    print_error,
    print_json,
    print_table,
)
from forcetune.cli.progress import progress_display

campaign = typer.Typer(
    name="campaign",
    help=(
        "Test campaigns: register runs, identify and evaluate them, follow the drift, report."
        "\n\nA campaign is a directory of plain files (campaign.toml, runs.json, cache/,"
        " results.csv, drift.json, report.html): `add` registers logs and compensators,"
        " `run` identifies every identification run and evaluates every force run that is"
        " new or changed (cached by the log's SHA-256), `report` writes the campaign"
        " report, `status` shows where it stands, `remove` unregisters runs."
        "\n\nExit status: 0 done; 1 a re-tune is due (run, status, report); 2 bad input (a"
        " run that failed is named, the others are processed and written)."
    ),
    no_args_is_help=True,
    add_completion=False,
)

DIRECTORY = typer.Argument(..., help="The campaign directory.")
JSON = typer.Option(False, "--json", help="Print one JSON document on stdout.")


def _num(v, fmt: str, scale: float = 1.0) -> str:
    return "-" if v is None or not math.isfinite(v) else format(v * scale, fmt)


def _fail(lines: list[str], summary: dict, json_out: bool) -> None:
    """Bad input that left the rest done: one line each on stderr (then one line counting
    them, when there are several), exit 2; with ``--json`` the one document is the
    summary with that last line as its ``error``."""
    errors = [f"forcetune: error: {line}" for line in lines]
    if len(errors) > 1:
        for line in errors:
            print(line, file=sys.stderr)
        last = (
            f"forcetune: error: {len(errors)} bad inputs (each named above); everything else"
            " was done"
        )
    else:
        last = errors[0]
    print_error(last, 2, json_out, details=summary)
    raise typer.Exit(2)


@campaign.command("add")
@handle_errors
@file_roles(reads=("logs", "channel_map", "excitation", "coeffs"), writes=("directory",))
def add(
    directory: Path = DIRECTORY,
    logs: list[Path] = typer.Argument(None, help="Logs to register (any format forcetune reads)."),
    channel_map: Path = typer.Option(
        None, "--map", help="Channel map of the logs (foreign loggers)."
    ),
    excitation: Path = typer.Option(
        None, "--excitation", help="Excitation definition, for logs that carry none."
    ),
    kind: str = typer.Option(
        "auto", "--kind", help="auto (from the log's mode), identification or force."
    ),
    time: str = typer.Option(
        None,
        "--time",
        help="ISO 8601 time of the logs (UTC unless it has an offset; default each log's"
        " own) and from which --coeffs is in force (default: for the runs registered after"
        " it).",
    ),
    label: str = typer.Option("", "--label", help="A note kept with the entries."),
    coeffs: Path = typer.Option(
        None,
        "--coeffs",
        help="Register a compensator (coefficient file) first: in force from --time, else"
        " for the runs registered after it (the logs of this call included).",
    ),
    name: str = typer.Option(None, "--name", help="Name of a new campaign."),
    json_out: bool = JSON,
) -> None:
    """Register logs and compensators in a campaign (created on first use).

    Exit status: 0 registered; 2 bad input (a log that is not there is named; the
    others are registered).
    """
    from forcetune.pipeline.campaign import add_to_campaign

    result = add_to_campaign(
        directory, logs or [], channel_map=channel_map, excitation=excitation, kind=kind,
        time_iso=time, label=label, coefficients=coeffs, name=name,
    )  # fmt: skip
    s = result.summary()
    if not json_out:
        if result.created:
            typer.echo(f"created campaign {directory} ({directory / 'campaign.toml'})")
        if result.compensator is not None:
            c, new = result.compensator
            when = (
                f"from {c.time}"
                if c.time
                else f"for the runs registered after the first {c.after_seq}"
            )
            typer.echo(
                f"compensator {c.id} {'registered' if new else 'already registered'}: {c.file}, in force {when}"
            )
        for e, what in result.runs:
            typer.echo(f"{e.id} {what}: {e.log} ({e.kind})")
    if result.refused:
        _fail(result.refused, s, json_out)
    if json_out:
        print_json(s)


def _print_flags(result) -> None:
    drift = result.drift
    for f in drift.flags:
        mark = "FLAG" if f.pending else "flag (cleared)"
        typer.echo(f"{mark}: {f.describe()}")
    if drift.pending:
        typer.echo(
            f"RE-TUNE: {len(drift.pending)} change(s) stand since the compensator in force was designed"
        )
    for n in drift.notes:
        typer.echo(f"note: {n}")


def _print_runs(result) -> None:
    rows = []
    for row in result.rows:
        rows.append([
            str(row["number"]), row["run"], row["kind"], row["time_utc"][:19],
            row.get("verdict") or "-",
            _num(row.get("f_n_hz"), ".4f"), _num(row.get("zeta"), ".4f"),
            _num(row.get("tau_s"), ".3f", 1e3),
            _num(row.get("predicted_spec_ratio"), ".2f"), _num(row.get("measured_spec_ratio"), ".2f"),
            _num(row.get("j2_nrms_error_aligned"), ".2f", 100), row.get("flagged") or "",
        ])  # fmt: skip
    print_table(
        rows,
        header=["#", "run", "kind", "time (UTC)", "verdict", "f_n Hz", "zeta", "phase-slope fit delay ms",
                "predicted", "measured", "J2 aligned %", "flagged"],
    )  # fmt: skip


def _finish(result, json_out: bool, table: bool) -> None:
    s = result.summary()
    failed = [f"run {r.id} ({r.entry.log}): {r.failure}" for r in result.failed]
    if not json_out:
        if table:
            _print_runs(result)
        typer.echo(
            f"{s['runs']} runs ({s['identification_runs']} identification, {s['force_runs']}"
            f" force): {len(s['processed'])} processed ({s['executor']}), {s['cached']} from the"
            f" cache, {len(failed)} failed; {result.wall_s:.2f} s"
        )
        _print_flags(result)
        for f in result.files[:3]:
            typer.echo(f"wrote {f}")
    _conclude(result, s, json_out)


def _conclude(result, summary: dict, json_out: bool) -> None:
    """Failed runs: one line each, exit 2; else the JSON summary, and exit 1 when a re-tune
    is due."""
    failed = [f"run {r.id} ({r.entry.log}): {r.failure}" for r in result.failed]
    if failed:
        _fail(failed, summary, json_out)
    if json_out:
        print_json(summary)
    if result.drift.pending:
        raise typer.Exit(1)


@campaign.command("run")
@handle_errors
@file_roles(writes=("directory",))
def run(
    directory: Path = DIRECTORY,
    rehash: bool = typer.Option(
        False, "--rehash", help="Read every log for its SHA-256 (not trusting size, times, inode)."
    ),
    table: bool = typer.Option(False, "--table", help="Print the runs' table too."),
    scheduler: str = SCHEDULER,
    workers: int = WORKERS,
    serial: bool = SERIAL,
    connect_timeout: float = connect_timeout_option(),
    json_out: bool = JSON,
) -> None:
    """Identify and evaluate every new or changed run; write the table and the drift.

    Exit status: 0 done; 1 a re-tune is due; 2 bad input (failed runs are named, the
    others processed and written; a scheduler that cannot be reached: nothing is done).
    """
    from forcetune.pipeline.campaign import STEPS, run_campaign

    executor = executor_options(scheduler, workers, serial, connect_timeout)
    with progress_display(STEPS, json_out=json_out) as progress:
        result = run_campaign(directory, executor=executor, rehash=rehash, progress=progress)
    _finish(result, json_out, table)


@campaign.command("status")
@handle_errors
@file_roles(reads=("directory",))
def status(directory: Path = DIRECTORY, json_out: bool = JSON) -> None:
    """Show the campaign's runs, results and flags as cached (nothing is processed).

    Exit status: 0; 1 a re-tune is due; 2 bad input (not a campaign; runs not processed
    yet or failed are named).
    """
    from forcetune.pipeline.campaign import campaign_status

    _finish(campaign_status(directory), json_out, table=True)


@campaign.command("report")
@handle_errors
@file_roles(writes=("directory", "out"))
def report(
    directory: Path = DIRECTORY,
    out: Path = typer.Option(
        None, "--out", "-o", help="The campaign report (default DIRECTORY/report.html)."
    ),
    run_reports: bool = typer.Option(
        True, "--run-reports/--no-run-reports", help="Write (or update) each run's own report."
    ),
    force: bool = typer.Option(False, "--force", help="Replace an existing --out."),
    scheduler: str = SCHEDULER,
    workers: int = WORKERS,
    serial: bool = SERIAL,
    connect_timeout: float = connect_timeout_option(),
    json_out: bool = JSON,
) -> None:
    """Write the campaign report (trends, flags, the runs linking to their own reports).

    The campaign is processed first (new or changed runs only). Exit status: 0 written;
    1 written, and a re-tune is due; 2 bad input.
    """
    from forcetune.pipeline.campaign import STEPS, campaign_report

    executor = executor_options(scheduler, workers, serial, connect_timeout)
    with progress_display(STEPS, json_out=json_out) as progress:
        result = campaign_report(
            directory, out=out, force=force, run_reports=run_reports, executor=executor,
            progress=progress,
        )  # fmt: skip
    if not json_out:
        typer.echo(f"wrote {result.path} ({result.size_bytes / 1e6:.2f} MB)")
        for line in result.report_failures:
            typer.echo(f"warning: {line}")
    campaign_result = result.campaign
    campaign_result.files.insert(0, result.path)
    if not json_out:
        _print_flags(campaign_result)
    _conclude(campaign_result, {**campaign_result.summary(), "report": result.summary()}, json_out)


@campaign.command("remove")
@handle_errors
@file_roles(writes=("directory",))
def remove(
    directory: Path = DIRECTORY,
    runs: list[str] = typer.Argument(..., help="Ids of the runs to unregister (r0007 ...)."),
    json_out: bool = JSON,
) -> None:
    """Unregister runs (their logs and cached results are left alone).

    Exit status: 0 removed; 2 bad input (an id that is not registered: nothing removed).
    """
    from forcetune.pipeline.campaign import remove_runs

    gone = remove_runs(directory, runs)
    if json_out:
        print_json(
            {"campaign": str(directory), "removed": [{"run": e.id, "log": e.log} for e in gone]}
        )
    else:
        for e in gone:
            typer.echo(f"removed {e.id}: {e.log}")
