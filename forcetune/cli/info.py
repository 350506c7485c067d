"""``forcetune info``: what a log holds -- channels, metadata, attachments, events, gaps."""

from __future__ import annotations

from pathlib import Path

import typer

from forcetune.cli.common import handle_errors, print_json, print_table
from forcetune.logs import read_log
from forcetune.logs.describe import describe


def _size(n: int | None) -> str:
    if n is None:
        return "?"
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return str(n)


def _opt(v) -> str:
    return "" if v is None else f"{v:.6g}" if isinstance(v, float) else str(v)


@handle_errors
def info(
    log: Path = typer.Argument(..., help="Log file (.mcap)."),
    json_out: bool = typer.Option(False, "--json", help="Print a machine-readable summary."),
) -> None:
    """Show a log's channels, rates, units, durations, metadata, attachments, events and gaps."""
    d = describe(read_log(log))
    if json_out:
        print_json(d)
        return
    typer.echo(f"{d['file']}  {_size(d['size_bytes'])}  sha256 {d['sha256']}")
    span = f"{d['duration_s']:.3f} s"
    if d["start_utc"]:
        span += f", {d['start_utc']} to {d['end_utc']}"
    typer.echo(f"duration {span}")
    typer.echo("")
    print_table(
        [
            [
                c["signal"],
                c["topic"],
                c["unit"],
                f"{c['sample_rate_hz']:g}",
                c["samples"],
                f"{c['duration_s']:.3f}",
                f"{c['start_s']:.3f}",
                f"{c['end_s']:.3f}",
                len(c["gaps"]),
            ]
            for c in d["channels"]
        ],
        header=[
            "signal",
            "topic",
            "unit",
            "rate_hz",
            "samples",
            "duration_s",
            "start_s",
            "end_s",
            "gaps",
        ],
    )
    if d["metadata"]:
        typer.echo("\nmetadata")
        print_table([[k, v] for k, v in d["metadata"].items()])
    if d["attachments"]:
        typer.echo("\nattachments")
        print_table(
            [[a["name"], _size(a["size_bytes"]), a["media_type"]] for a in d["attachments"]],
            header=["name", "size", "media type"],
        )
    typer.echo(f"\nevents: {len(d['events'])}")
    if d["events"]:
        print_table(
            [
                [
                    f"{e['t_s']:.4f}",
                    e["kind"],
                    _opt(e["signal"]),
                    _opt(e["value"]),
                    _opt(e["limit"]),
                    e["message"],
                ]
                for e in d["events"]
            ],
            header=["t_s", "kind", "signal", "value", "limit", "message"],
        )
    typer.echo(f"\ngaps: {len(d['gaps'])}")
    if d["gaps"]:
        print_table(
            [
                [
                    g["signal"],
                    g["kind"],
                    f"{g['t_s']:.4f}",
                    f"{g['duration_s']:.4g}",
                    g["samples"],
                    g["index"],
                ]
                for g in d["gaps"]
            ],
            header=["signal", "kind", "t_s", "duration_s", "samples", "index"],
        )
    typer.echo(f"\nwarnings: {len(d['warnings'])}")
    for w in d["warnings"]:
        typer.echo(f"  {w}")
