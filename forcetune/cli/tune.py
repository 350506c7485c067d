"""``forcetune tune``: compensator coefficients from an identified model, checked first."""

from __future__ import annotations

from pathlib import Path

import typer

from forcetune.cli.common import handle_errors, print_json, print_table
from forcetune.compensator.prediction import Spec
from forcetune.pipeline.tune import DEFAULT_MC_DRAWS
from forcetune.pipeline.tune import tune as run_tune


@handle_errors
def tune(
    model: Path = typer.Argument(..., help="Identified model (forcetune.model/1 JSON)."),
    out: Path = typer.Option(
        Path("coefficients.json"), "--out", "-o", help="Coefficient file to write."
    ),
    baseline_out: Path = typer.Option(
        None, "--baseline-out", help="C2 = 1 baseline coefficients (default STEM-c2one.json)."
    ),
    header: Path = typer.Option(None, "--header", help="C header (default STEM.h)."),
    sample_rate: float = typer.Option(
        None, "--fs", help="Compensator rate, Hz (default the model's logging rate, or 1024)."
    ),
    band: tuple[float, float] = typer.Option(
        None, "--band", help="Band F_LO F_HI, Hz (default the model's band)."
    ),
    form: str = typer.Option(
        "predictive",
        "--form",
        help="predictive (stable x_st predictor, default) or smith (the paper's, Fig. 12).",
    ),
    delay_method: str = typer.Option(
        "thiran", "--delay-method", help="Fractional delay: thiran, lagrange or pade."
    ),
    delay_order: int = typer.Option(
        3, "--delay-order", min=0, max=8, help="Order of the fractional delay."
    ),
    prewarp: float = typer.Option(None, "--prewarp", help="Bilinear prewarping frequency, Hz."),
    internal_delay: float = typer.Option(
        None,
        "--internal-delay",
        help="Use this internal delay, s, instead of optimising it for force tracking.",
    ),
    inner_loop: str = typer.Option(
        "auto",
        "--inner-loop",
        help="Internal inner-loop model: auto, delay or delay-rational.",
    ),
    predictor_order: int = typer.Option(
        3, "--predictor-order", min=1, max=8, help="Order of the x_st predictor (predictive form)."
    ),
    predictor_corner: float = typer.Option(
        None,
        "--predictor-corner",
        help="Roll-off of the x_st predictor, Hz (default twice the band's top).",
    ),
    excitation: Path = typer.Option(
        None, "--excitation", help="Force excitation (JSON definition) for the stroke check."
    ),
    peak_force: float = typer.Option(
        None, "--peak-force", help="Peak force for the stroke check (a sine at the worst line), N."
    ),
    stroke: float = typer.Option(
        None,
        "--stroke",
        help="Rig stroke limit: displacement from mid-stroke, m (default the rig's).",
    ),
    rig: str = typer.Option(
        None,
        "--rig",
        help="Rig (bundled name or rig file): its stroke limit and outer rate are used.",
    ),
    objective: str = typer.Option(
        "robust",
        "--objective",
        help="What the internal delay minimises: robust (fraction of the spec used, mean over"
        " rigs drawn from the model covariance), spec (the same on the nominal rig) or"
        " complex (worst |f/f_des e^{jw tau_d} - 1| on the nominal rig).",
    ),
    spec_magnitude: float = typer.Option(
        0.02, "--spec-magnitude", help="Tracking spec: allowed | |f/f_des| - 1 | (fraction)."
    ),
    spec_phase: float = typer.Option(
        3.0, "--spec-phase", help="Tracking spec: allowed phase error vs the designed delay, deg."
    ),
    mc: int = typer.Option(
        DEFAULT_MC_DRAWS, "--mc", help="Monte Carlo draws over the model covariance (0: none)."
    ),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the Monte Carlo."),
    force: bool = typer.Option(
        False, "--force", help="Replace existing files; write an unstable or over-stroke design."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print a machine-readable summary."),
) -> None:
    """Design the outer-loop compensator (G_r, G_y) for an identified rig and write it."""
    result = run_tune(
        model,
        out,
        baseline_out=baseline_out,
        header=header,
        excitation_path=excitation,
        force=force,
        sample_rate_hz=sample_rate,
        band_hz=band,
        form=form,
        delay_method=delay_method,
        delay_order=delay_order,
        prewarp_hz=prewarp,
        internal_delay_s=internal_delay,
        inner_loop=inner_loop,
        predictor_order=predictor_order,
        predictor_corner_hz=predictor_corner,
        peak_force=peak_force,
        stroke=stroke,
        rig=rig,
        objective=objective,
        spec=Spec(spec_magnitude, spec_phase),
        mc_draws=mc,
        seed=seed,
    )
    summary = result.summary()
    if json_out:
        print_json(summary)
        return
    d = result.design
    sp = result.chosen.tracking.spec
    typer.echo(
        f"{d.form} compensator at {d.sample_rate_hz:g} Hz over"
        f" {summary['band_hz'][0]:g}-{summary['band_hz'][1]:g} Hz ({summary['lines']} lines):"
        f" internal delay {1e3 * d.internal_delay_s:.4f} ms ({d.inner_loop.kind}),"
        f" least-squares fit {1e3 * result.ls_delay_s:.4f} ms,"
        f" designed delay {1e3 * summary['designed_delay_s']:.4f} ms;"
        f" spec +-{100 * sp.magnitude:g} % / +-{sp.phase_deg:g} deg ({result.objective} objective)"
    )
    rows = []
    for p in result.predictions.values():
        t = p.tracking
        rows.append(
            [
                p.description,
                "-" if p.internal_delay_s is None else f"{1e3 * p.internal_delay_s:.4f}",
                f"{t.magnitude_min:.4f}",
                f"{t.magnitude_max:.4f}",
                f"{t.phase_error_max_deg:.2f}",
                f"{100 * t.error_max:.2f}",
                f"{t.spec_ratio:.3g}",
                {True: "yes", False: "NO", None: "-"}[p.stable],
            ]
        )
    print_table(
        rows,
        header=[
            "predicted f/f_des",
            "tau ms",
            "|.| min",
            "|.| max",
            "phase deg",
            "err %",
            "of spec",
            "stable",
        ],
    )
    s = result.stability
    typer.echo(
        f"stability: {'stable' if s.stable else 'UNSTABLE'}; gain margin {s.gain_margin:.3g}"
        f" at {s.gain_margin_hz:.3g} Hz, phase margin {s.phase_margin_deg:.3g} deg at"
        f" {s.phase_margin_hz:.3g} Hz, least distance to -1 {s.stability_margin:.3g} at"
        f" {s.stability_margin_hz:.3g} Hz"
    )
    mc_res = summary["monte_carlo"]
    if mc_res:
        typer.echo(
            f"uncertainty ({mc_res['draws']} draws): error {100 * mc_res['error_max_p50']:.2f} %"
            f" median, {100 * mc_res['error_max_p95']:.2f} % at 95 %; |f/f_des| 95 % band"
            f" {mc_res['magnitude_min_p2_5']:.4f}-{mc_res['magnitude_max_p97_5']:.4f};"
            f" spec met in {100 * mc_res['spec_met_fraction']:.0f} %,"
            f" stable in {100 * mc_res['stable_fraction']:.0f} %"
        )
    e = result.delay_error
    typer.echo(
        f"delay element: {d.delay.method} order {d.delay.order}, phase error"
        f" {e['phase_error_max_deg']:.2g} deg, group delay error"
        f" {e['group_delay_error_max_samples']:.2g} samples over the band"
    )
    if result.stroke is not None:
        ok = {True: "ok", False: "OVER", None: "no limit given"}[result.stroke.ok]
        typer.echo(f"stroke: {result.stroke.describe()} ({ok})")
    for w in result.warnings:
        typer.echo(f"warning: {w}")
    for f in result.files:
        typer.echo(f"wrote {f}")
