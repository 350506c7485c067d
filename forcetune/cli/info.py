"""``forcetune info``: what a log holds -- channels, metadata, attachments, events, gaps."""

from __future__ import annotations

from pathlib import Path

import typer

from forcetune.cli.common import file_roles, handle_errors, print_json, print_table
from forcetune.errors import InputError
from forcetune.fileio import check_new, write_text
from forcetune.logs.describe import describe_file
from forcetune.logs.formats.dispatch import source_word
from forcetune.logs.suggest import starter_map, survey

#: Value of --suggest-map given without a file: print the map.
_STDOUT = "-"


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


def _suggest(
    log: Path, target: str, json_out: bool, force: bool, channel_map: Path | None = None
) -> None:
    if target != _STDOUT:
        check_new([target], force, inputs=[log, channel_map])  # before the survey
    s = survey(log)
    text = starter_map(s)
    if json_out:
        print_json(s | {"map": text, "map_file": None if target == _STDOUT else target})
    if target != _STDOUT:
        write_text(target, text, force=force)
    if json_out:
        return
    csv = s["kind"] == "csv"
    for t in s["topics"]:
        if csv:  # a CSV file has columns and rows, not topics, schemas and messages
            typer.echo(
                f"{s['file']}  CSV  {t['messages']} rows  {_opt(t['rate_hz'])} Hz"
                f"  time column {s['time_column']!r}"
            )
        else:
            typer.echo(
                f"{t['topic'] or s['file']}  {t['encoding']}  schema {t['schema'] or '-'}"
                f"  {t['messages']} messages  {_opt(t['rate_hz'])} Hz"
                + (f"  stamps: {', '.join(t['stamps'])}" if t["stamps"] else "")
            )
        print_table(
            [
                [
                    f["field"],
                    f["samples"],
                    _opt(f["rate_hz"]),
                    _opt(f["min"]),
                    _opt(f["max"]),
                    f["signal"] or "",
                ]
                for f in t["fields"]
            ],
            header=["column" if csv else "field", "samples", "rate_hz", "min", "max", "guess"],
        )
        typer.echo("")
    if target == _STDOUT:
        typer.echo(text, nl=False)
    else:
        typer.echo(f"starter map written to {target}")


def _ns(v) -> str:
    return "-" if v is None else str(v)


def _print_mcap(d: dict) -> None:
    """An MCAP file read without a map: its records, channels and numeric fields."""
    typer.echo(f"{d['file']}  {_size(d['size_bytes'])}  sha256 {d['sha256']}")
    typer.echo(
        f"MCAP, profile {d['profile'] or '-'!s}, library {d['library'] or '-'!s};"
        f" {d['messages']} messages on {len(d['channels'])} channels"
        + ("" if d["duration_s"] is None else f" over {d['duration_s']:.6g} s")
        + f", {len(d['schemas'])} schemas, {len(d['attachments'])} attachments,"
        f" {len(d['metadata'])} metadata records"
    )
    if d["schemas"]:
        typer.echo("\nschemas")
        print_table(
            [
                [sc["id"], sc["name"], sc["encoding"] or "-", sc["size_bytes"]]
                for sc in d["schemas"]
            ],
            header=["id", "name", "encoding", "bytes"],
        )
    if d["channels"]:
        typer.echo("\nchannels")
        print_table(
            [
                [
                    c["id"],
                    c["topic"],
                    c["message_encoding"] or "-",
                    c["schema"] or "-",
                    c["messages"],
                    _opt(c["rate_hz"]),
                    _ns(c["start_ns"]),
                    _ns(c["end_ns"]),
                ]
                for c in d["channels"]
            ],
            header=[
                "id",
                "topic",
                "encoding",
                "schema",
                "messages",
                "rate_hz",
                "first_ns",
                "last_ns",
            ],
        )
    for c in d["channels"]:
        if c["note"]:
            typer.echo(f"\n{c['topic']}: {c['note']}")
        elif c["fields"]:
            typer.echo(f"\n{c['topic']}: numeric fields")
            print_table(
                [[f["field"], f["samples"], _opt(f["min"]), _opt(f["max"])] for f in c["fields"]],
                header=["field", "samples", "min", "max"],
            )
    if d["attachments"]:
        typer.echo("\nattachments")
        print_table(
            [
                [a["name"], a["media_type"] or "-", _size(a["size_bytes"]), a["log_time_ns"]]
                for a in d["attachments"]
            ],
            header=["name", "media type", "size", "log_time_ns"],
        )
    if d["metadata"]:
        typer.echo("\nmetadata")
        print_table(
            [[m["name"], k, v] for m in d["metadata"] for k, v in m["values"].items()]
            or [[m["name"], "", ""] for m in d["metadata"]],
            header=["record", "key", "value"],
        )
    typer.echo(f"\nwarnings: {len(d['warnings'])}")
    for w in d["warnings"]:
        typer.echo(f"  {w}")
    typer.echo(f"\nhint: {d['hint']}")


@handle_errors
@file_roles(reads=("log", "channel_map"), writes=("map_file",))
def info(
    log: Path = typer.Argument(..., help="Log file (.mcap or .csv)."),
    map_file: Path | None = typer.Argument(
        None, metavar="[FILE]", help="With --suggest-map: where to write the starter map."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print a machine-readable summary."),
    channel_map: Path | None = typer.Option(
        None, "--map", help="Channel map (TOML) for a per-sample MCAP or CSV log."
    ),
    suggest_map: bool = typer.Option(
        False,
        "--suggest-map",
        help="List every numeric field with rate and range, and write a starter channel map"
        " to FILE (`info LOG --suggest-map FILE`; printed when no FILE is given).",
    ),
    force: bool = typer.Option(False, "--force", help="Replace an existing --suggest-map FILE."),
) -> None:
    """Show a log's channels, rates, units, durations, metadata, attachments, events, gaps,
    time stamp quality and warnings.

    Signals are used together only if they share one sample rate (within 1 ppm) and their
    sampling instants coincide (within 0.1 sample); the "time bases" section shows which
    signals can be combined.

    Exit status: 0 described (damage is listed as warnings); 2 a file that is not a log
    forcetune reads, or a wrong channel map.
    """
    if suggest_map:
        _suggest(log, str(map_file) if map_file else _STDOUT, json_out, force, channel_map)
        return
    if map_file is not None:
        raise InputError(f"unexpected argument {map_file} (a FILE goes with --suggest-map)")
    d = describe_file(log, channel_map)
    if json_out:
        print_json(d)
        return
    if d["kind"] == "mcap":
        _print_mcap(d)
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
            source_word(log),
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
    timed = [c for c in d["channels"] if c["timing"]]
    if timed:
        typer.echo("\ntime stamps (per-sample signals; jitter in sample periods)")
        print_table(
            [
                [
                    c["signal"],
                    c["timing"]["source"],
                    f"{c['timing']['rate_hz']:.9g}",
                    f"{c['timing']['jitter_rms_samples']:.3g}",
                    f"{c['timing']['jitter_max_samples']:.3g}",
                    c["timing"]["duplicates"],
                    c["timing"]["collisions"],
                    c["timing"]["non_monotonic"],
                    c["missing_samples"],
                    c["nonfinite_values"],
                    c["bad_values"],
                ]
                for c in timed
            ],
            header=[
                "signal",
                "source",
                "rate_hz",
                "jitter_rms",
                "jitter_max",
                "duplicates",
                "collisions",
                "backwards",
                "missing",
                "nonfinite",
                "bad",
            ],
        )
    bases = d["time_bases"]
    typer.echo(f"\ntime bases: {len(bases)} ({d['alignment_rule']})")
    for b in bases:
        typer.echo(f"  {', '.join(b['signals'])}: {b['sample_rate_hz']:.9g} Hz")
    typer.echo(f"\nwarnings: {len(d['warnings'])}")
    for w in d["warnings"]:
        typer.echo(f"  {w}")
