"""``forcetune export``: a log as MCAP with per-sample topics Foxglove and PlotJuggler plot."""

from __future__ import annotations

from pathlib import Path

import typer

from forcetune.cli.common import file_roles, handle_errors, print_json
from forcetune.cli.progress import progress_display
from forcetune.pipeline.export import STEPS, export_log


@handle_errors
@file_roles(reads=("log", "channel_map"), writes=("out",))
def export(
    log: Path = typer.Argument(..., help="Any log forcetune reads (MCAP or CSV)."),
    out: Path = typer.Option(..., "--out", "-o", help="MCAP file to write."),
    channel_map: Path = typer.Option(
        None, "--map", help="Channel map (TOML) for logs of other loggers (per-sample MCAP, CSV)."
    ),
    decimate: int = typer.Option(
        1, "--decimate", min=1, help="One plot message per N samples (1: every sample)."
    ),
    force: bool = typer.Option(False, "--force", help="Replace an existing output file."),
    json_out: bool = typer.Option(False, "--json", help="Print a machine-readable summary."),
) -> None:
    """Write a log as MCAP with per-sample plot topics (Foxglove, PlotJuggler) next to its blocks.

    Each sample (or every N-th, --decimate) is one JSON message on /plot/signals, its
    log_time the sample's time, one field per signal: Foxglove's Plot panel plots
    /plot/signals.x_p over time.  forcetune reads the file as before (the block topics).

    Exit status: 0 written; 2 bad input (a log that does not read, a wrong channel map, an
    existing file without --force).
    """
    with progress_display(STEPS, json_out=json_out) as progress:
        run = export_log(
            log, out, channel_map=channel_map, decimate=decimate, force=force, progress=progress
        )
    s = run.summary()
    if json_out:
        print_json(s)
        return
    for topic, names in s["plot_topics"].items():
        typer.echo(f"{topic}: {', '.join(names)}")
    typer.echo(
        f"wrote {s['out']}: {s['plot_messages']} plot messages (every"
        f" {'' if decimate == 1 else f'{decimate}th '}sample) in {s['wall_s']:.2f} s"
    )
    for w in s["warnings"]:
        typer.echo(f"warning: {w}")
