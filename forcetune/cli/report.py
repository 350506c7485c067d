"""``forcetune report``: the post-test report, one self-contained HTML file (optionally PDF)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from forcetune.cli.common import file_roles, handle_errors, print_json
from forcetune.cli.progress import progress_display
from forcetune.pipeline.report import STEPS
from forcetune.pipeline.report import report as run_report


@handle_errors
@file_roles(reads=("logs", "model", "coeffs", "verify", "channel_map", "hybrid"), writes=("out",))
def report(
    logs: list[Path] = typer.Argument(
        None, help="Test logs (MCAP): position and/or force runs, in any number."
    ),
    model: Path = typer.Option(
        None, "--model", help="Identified model (forcetune.model/1); default: identify the logs."
    ),
    coeffs: Path = typer.Option(
        None, "--coeffs", help="Compensator coefficients (forcetune.coefficients/1)."
    ),
    verify: Path = typer.Option(
        None, "--verify", help="Verify result (forcetune.verify/1); its force logs are read too."
    ),
    channel_map: Path = typer.Option(
        None, "--map", help="Channel map (TOML) for logs of other loggers (per-sample MCAP, CSV)."
    ),
    hybrid: Path = typer.Option(
        None,
        "--hybrid",
        help="Hybrid test result (hybrid.json of `forcetune hybrid`); its log is read too.",
    ),
    out: Path = typer.Option(Path("report.html"), "--out", "-o", help="HTML file to write."),
    pdf: bool = typer.Option(
        False, "--pdf", help="Also print it to PDF (next to --out) with headless Chromium."
    ),
    force: bool = typer.Option(False, "--force", help="Replace existing output files."),
    json_out: bool = typer.Option(False, "--json", help="Print a machine-readable summary."),
) -> None:
    """Write the test report: provenance, excitation, FRFs and models, force tracking,
    time histories, J1-J3, limit events and warnings, in one offline HTML file.

    Exit status: 0 written (doubts are warnings on the page and on stderr); 2 bad input
    (a log, model, coefficient or verify file that does not read, an existing file
    without --force).
    """
    with progress_display(STEPS, json_out=json_out) as progress:
        result = run_report(
            logs or [],
            out=out,
            model=model,
            coefficients=coeffs,
            verify=verify,
            channel_map=channel_map,
            hybrid=hybrid,
            pdf=pdf,
            force=force,
            progress=progress,
        )
    s = result.summary()
    for w in s["warnings"]:  # on stderr, where a script or a terminal sees them
        print(f"forcetune: warning: {w}", file=sys.stderr)
    if json_out:
        print_json(s)
        return
    typer.echo(
        f"report of {len(s['logs'])} log(s)"
        + (f" and {len(s['verify_logs'])} verify log(s)" if s["verify_logs"] else "")
        + f": {len(s['sections'])} sections, {s['figures']} figures,"
        f" {s['size_bytes'] / 1e6:.2f} MB"
    )
    if s["verify_pass"] is not None:
        typer.echo(f"verify: {'PASS' if s['verify_pass'] else 'FAIL'}")
    typer.echo(f"wrote {result.path}")
    if result.pdf is not None:
        typer.echo(f"wrote {result.pdf}")
