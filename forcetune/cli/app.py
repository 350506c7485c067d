"""The typer application; its commands are imported when they are run.

Each command lives in its own module of :mod:`forcetune.cli`.  Importing one pulls in
the numerical stack it needs (numpy, scipy, control, the log readers), which costs
seconds of CPU on a busy machine, so the group below knows the commands by name and
one-line help only, and imports a command's module when that command is invoked (or
its ``--help`` is asked for).  ``forcetune --help``, ``--version`` and shell completion
of command names import none of them; a test holds the entry point to that budget.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import typer
import typer.main
from typer import _click
from typer.core import TyperCommand, TyperGroup
from typer.main import get_command_from_info
from typer.models import CommandInfo

from forcetune import __version__

#: The commands: name -> (module in forcetune.cli, its one-line help).  The module
#: defines a function of the command's name; the one-line help is the first sentence
#: of its docstring (a test keeps the two equal).
COMMANDS: dict[str, tuple[str, str]] = {
    "campaign": (
        "forcetune.cli.campaign",
        "Test campaigns: register runs, identify and evaluate them, follow the drift, report.",
    ),
    "demo": (
        "forcetune.cli.demo",
        "The whole chain on the simulator: excite, simulate, identify, tune, verify, report.",
    ),
    "drive": ("forcetune.cli.drive", "Write the drive that plays a force history with no delay."),
    "excite": (
        "forcetune.cli.excite",
        "Design a crest-factor-minimised multisine and write it for the rig.",
    ),
    "export": (
        "forcetune.cli.export",
        "Write a log as MCAP with per-sample plot topics (Foxglove, PlotJuggler) next to its"
        " blocks.",
    ),
    "hybrid": (
        "forcetune.cli.hybrid",
        "Run a real-time hybrid simulation on the simulated rig (force-based substructuring),"
        " or score a logged one.",
    ),
    "identify": (
        "forcetune.cli.identify",
        "Identify the inner-loop delay, the structure and k_LC from multisine test logs.",
    ),
    "info": (
        "forcetune.cli.info",
        "Show a log's channels, rates, units, durations, metadata, attachments, events, gaps,"
        " time stamp quality and warnings.",
    ),
    "iterate": (
        "forcetune.cli.iterate",
        "Correct a drive from a run of it: `iterate DRIVE_DIR LOG`, or"
        " `iterate --rig RIG --runs N HISTORY --model M`.",
    ),
    "report": (
        "forcetune.cli.report",
        "Write the test report: provenance, excitation, FRFs and models, force tracking,"
        " time histories, J1-J3, limit events and warnings, in one offline HTML file.",
    ),
    "rigs": ("forcetune.cli.rigs", "List the bundled rigs (or print one rig's file with --show)."),
    "simulate": (
        "forcetune.cli.simulate",
        "Simulate a test run on a rig and write its log (MCAP).",
    ),
    "spring": (
        "forcetune.cli.spring",
        "Which added compliance to fit: the robust design, stroke and velocity over a range"
        " of springs.",
    ),
    "tune": (
        "forcetune.cli.tune",
        "Design the outer-loop compensator (G_r, G_y, and G_f with force feedback) for an"
        " identified rig and write it.",
    ),
    "verify": (
        "forcetune.cli.verify",
        "Check a compensator on the simulated rig: f/f_des against a spec, next to C2 = 1.",
    ),
}


def command_function(name: str) -> Callable[..., Any]:
    """The function behind command ``name`` (its module is imported); for a group of
    commands (``campaign``), its :class:`typer.Typer`."""
    module, _ = COMMANDS[name]
    return getattr(importlib.import_module(module), name)


def leaf_commands() -> Iterator[tuple[str, Callable[..., Any], Callable[[], _click.Command]]]:
    """Every command a user runs: ``(name, function, build)``, the commands of a group
    named ``"group sub"`` (``"campaign add"``); ``build()`` gives its click command."""
    for name in COMMANDS:
        obj = command_function(name)
        if isinstance(obj, typer.Typer):
            for info in obj.registered_commands:
                yield (
                    f"{name} {info.name}",
                    info.callback,
                    lambda info=info: get_command_from_info(
                        info, pretty_exceptions_short=True, rich_markup_mode=None
                    ),
                )
        else:
            yield (
                name,
                obj,
                lambda name=name, obj=obj: get_command_from_info(
                    CommandInfo(name=name, callback=obj),
                    pretty_exceptions_short=True,
                    rich_markup_mode=None,
                ),
            )


class _Commands(Mapping):
    """The group's commands by name, each built on first access."""

    def __init__(self, build: Callable[[str], _click.Command]) -> None:
        self._build = build
        self._built: dict[str, _click.Command] = {}

    def __getitem__(self, name: str) -> _click.Command:
        if name not in COMMANDS:
            raise KeyError(name)
        if name not in self._built:
            self._built[name] = self._build(name)
        return self._built[name]

    def __iter__(self) -> Iterator[str]:
        return iter(COMMANDS)

    def __len__(self) -> int:
        return len(COMMANDS)


class LazyGroup(TyperGroup):
    """A typer group whose commands are imported when one is resolved.

    Listing the commands (the group's help, shell completion of a command name) uses
    the names and one-line helps of :data:`COMMANDS`, so it imports nothing.
    """

    def __init__(self, **attrs: Any) -> None:
        super().__init__(**attrs)
        self.commands = _Commands(self._build)  # type: ignore[assignment]
        self._listing = False

    def _build(self, name: str) -> _click.Command:
        obj = command_function(name)
        if isinstance(obj, typer.Typer):  # a group of commands: forcetune campaign add ...
            group = typer.main.get_group(obj)
            group.name = name
            return group
        return get_command_from_info(
            CommandInfo(name=name, callback=obj),
            pretty_exceptions_short=True,
            rich_markup_mode=self.rich_markup_mode,
        )

    def list_commands(self, ctx: _click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: _click.Context, cmd_name: str) -> _click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        if self._listing:  # a listing needs the name and one-line help only
            short = COMMANDS[cmd_name][1]
            return TyperCommand(name=cmd_name, help=short, short_help=short)
        return self.commands[cmd_name]

    def _listed(self, method: Callable[..., Any], *args: Any) -> Any:
        self._listing = True
        try:
            return method(*args)
        finally:
            self._listing = False

    def format_help(self, ctx: _click.Context, formatter: _click.HelpFormatter) -> None:
        return self._listed(super().format_help, ctx, formatter)

    def shell_complete(self, ctx: _click.Context, incomplete: str) -> list:
        return self._listed(super().shell_complete, ctx, incomplete)


app = typer.Typer(
    name="forcetune",
    cls=LazyGroup,
    help=(
        "Dynamic force control with servo-hydraulic actuators and added compliance:"
        " excite -> simulate/run the rig -> identify -> tune -> verify -> report."
        "\n\nExit status of every command: 0 done (or passed), 1 a stated refusal or"
        " fail (a spec not met, a design refused), 2 bad input or a usage error."
    ),
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"forcetune {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    ctx: typer.Context,
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
    threads: str = typer.Option(
        None,
        "--threads",
        metavar="N",
        help=(
            "Threads the numerical libraries (BLAS, OpenMP) may use; default"
            " $FORCETUNE_THREADS, else 1 (small repeated calls run faster on one thread,"
            " and a shared machine stays usable). Results do not depend on it."
        ),
    ),
) -> None:
    """forcetune command line."""
    from forcetune.errors import InputError
    from forcetune.threads import thread_count, thread_limit

    try:
        count = thread_count(threads)
    except InputError as exc:
        raise typer.BadParameter(str(exc), param_hint="--threads") from None
    ctx.with_resource(thread_limit(count))
