"""``forcetune spring``: which added compliance to fit."""

from __future__ import annotations

from pathlib import Path

import typer

from forcetune import ranges
from forcetune.cli.common import file_roles, handle_errors, print_json, print_table
from forcetune.cli.progress import progress_display
from forcetune.cli.strict import number_option
from forcetune.compensator.options import TuneOptions
from forcetune.compensator.prediction import Spec
from forcetune.pipeline.spring import STEPS
from forcetune.pipeline.spring import spring as run_spring


@handle_errors
@file_roles(reads=("model", "excitation", "rig"), writes=("out", "plot"))
def spring(
    model: Path = typer.Argument(
        ..., help="Identified model (forcetune.model/1 JSON, with its actuator model)."
    ),
    rig: str = typer.Option(
        None, "--rig", help="Rig (bundled name or rig file): its outer rate and limits."
    ),
    excitation: Path = typer.Option(
        None,
        "--excitation",
        help="Force excitation (JSON definition) whose stroke, velocity and peak force are"
        " judged on each spring.",
    ),
    peak_force: float = number_option(
        None,
        "--peak-force",
        within=ranges.FORCE,
        help="Peak force of the stroke check instead (a sine at the worst line), N.",
    ),
    k_lc: list[float] = number_option(
        None,
        "--k-lc",
        within=ranges.STIFFNESS,
        help="A spring to try, N/m (repeat the option; default 0.25 to 2 times the identified"
        " one).",
    ),
    force_feedback: str = typer.Option(
        "auto", "--force-feedback", help="Force feedback in the designs: auto, on or off."
    ),
    spec_magnitude: float = number_option(
        0.02, "--spec-magnitude", within=ranges.FRACTION, help="Tracking spec (fraction)."
    ),
    spec_phase: float = number_option(
        3.0, "--spec-phase", within=ranges.PHASE, help="Tracking spec, deg."
    ),
    robust_spec: tuple[float, float] = number_option(
        (0.05, 5.0),
        "--robust-spec",
        within=(ranges.FRACTION, ranges.PHASE),
        help="Spec MAG DEG every drifted rig must track to.",
    ),
    mc: int = typer.Option(200, "--mc", min=0, help="Rigs drawn for each design's check."),
    out: Path = typer.Option(None, "--out", "-o", help="Write the table as JSON here."),
    plot: Path = typer.Option(None, "--plot", help="Write a plot (PNG) here."),
    force: bool = typer.Option(False, "--force", help="Replace existing files."),
    json_out: bool = typer.Option(False, "--json", help="Print a machine-readable summary."),
) -> None:
    """Which added compliance to fit: the robust design, stroke and velocity over a range of springs.

    For each k_LC the identified model is carried to that spring (the actuator model
    predicts how the inner loop's load pair moves), the design tune would write is made
    on it, and the stroke, velocity and peak force the force test needs are read off; the
    recommended spring is the stiffest whose design meets both specs within the limits.

    Exit status: 0 a spring is recommended; 1 none of the sweep meets both specs; 2 bad
    input.
    """
    options = TuneOptions(
        force_feedback=force_feedback,
        spec=Spec(spec_magnitude, spec_phase),
        robust_spec=Spec(*robust_spec),
        peak_force=peak_force,
        mc_draws=mc,
    )
    with progress_display(STEPS, json_out=json_out) as progress:
        result = run_spring(
            model, k_values=k_lc or None, options=options, rig=rig, excitation_path=excitation,
            out=out, plot=plot, force=force, progress=progress,
        )  # fmt: skip
    s = result.sweep
    if json_out:
        print_json(result.summary())
    else:
        rows = []
        for o in s.options:
            rows.append(
                [
                    f"{o.k_lc:.4g}",
                    f"{o.sensitivity:.3g}",
                    o.design + (" *" if o is s.recommended else ""),
                    f"{o.nominal_fraction:.3g}",
                    f"{o.robust_fraction:.3g}",
                    "yes" if o.meets else "no",
                    "-" if o.stroke_m is None else f"{1e3 * o.stroke_m:.4g}",
                    "-" if o.velocity_m_per_s is None else f"{o.velocity_m_per_s:.3g}",
                    {True: "ok", False: "OVER", None: "-"}[o.stroke_ok],
                    "-" if o.peak_force_n is None else f"{o.peak_force_n:.4g}",
                ]
            )
        print_table(
            rows,
            header=[
                "k_LC N/m",
                "k_LC/(c w_n)",
                "design",
                "of spec",
                "of robust spec",
                "meets",
                "stroke mm",
                "velocity m/s",
                "limits",
                "peak force N",
            ],
        )
        typer.echo(f"identified k_LC {s.identified_k_lc:.4g} N/m; {s.reason}")
        for n in s.notes:
            typer.echo(f"note: {n}")
        for f in result.files:
            typer.echo(f"wrote {f}")
    if s.recommended is None:
        raise typer.Exit(1)
