"""The typer application and its commands."""

from __future__ import annotations

import typer

from forcetune import __version__
from forcetune.cli import (
    demo,
    drive,
    excite,
    identify,
    info,
    iterate,
    report,
    rigs,
    simulate,
    tune,
    verify,
)

app = typer.Typer(
    name="forcetune",
    help=(
        "Dynamic force control with servo-hydraulic actuators and added compliance:"
        " excite -> simulate/run the rig -> identify -> tune -> verify -> report."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"forcetune {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """forcetune command line."""


app.command("demo")(demo.demo)
app.command("drive")(drive.drive)
app.command("excite")(excite.excite)
app.command("identify")(identify.identify)
app.command("info")(info.info)
app.command("iterate")(iterate.iterate)
app.command("report")(report.report)
app.command("rigs")(rigs.rigs)
app.command("simulate")(simulate.simulate)
app.command("tune")(tune.tune)
app.command("verify")(verify.verify)
