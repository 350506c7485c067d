"""``forcetune tune``: compensator coefficients from an identified model, checked first."""

from __future__ import annotations

from pathlib import Path

import typer

from forcetune import ranges
from forcetune.cli.common import (
    connect_timeout_option,
    executor_options,
    file_roles,
    handle_errors,
    print_json,
    print_table,
)
from forcetune.cli.progress import progress_display
from forcetune.cli.strict import number_option
from forcetune.compensator.drift import (
    DEFAULT_C_ST,
    DEFAULT_K_ST,
    DEFAULT_LOOP_GAIN,
    DEFAULT_M_ST,
    DEFAULT_STABILITY_FACTOR,
    DEFAULT_VALVE_BANDWIDTH,
    DriftRanges,
)
from forcetune.compensator.equaliser import Rolloff
from forcetune.compensator.options import (
    DEFAULT_MAX_COMMAND_GAIN,
    DEFAULT_MAX_NOISE_GAIN,
    DEFAULT_MC_DRAWS,
    ClassicOptions,
    TuneOptions,
)
from forcetune.compensator.prediction import Spec
from forcetune.compensator.synthesis import Margins
from forcetune.compensator.tune_result import TuneResult, margin_meaning
from forcetune.pipeline.tune import STEPS
from forcetune.pipeline.tune import tune as run_tune
from forcetune.sysid import delay_names as dn


@handle_errors
@file_roles(
    reads=("model", "excitation", "rig"), writes=("out", "baseline_out", "header", "matlab")
)
def tune(
    model: Path = typer.Argument(..., help="Identified model (forcetune.model/1 JSON)."),
    out: Path = typer.Option(
        Path("coefficients.json"), "--out", "-o", help="Coefficient file to write."
    ),
    baseline_out: Path = typer.Option(
        None, "--baseline-out", help="C2 = 1 baseline coefficients (default STEM-c2one.json)."
    ),
    header: Path = typer.Option(None, "--header", help="C header (default STEM.h)."),
    matlab: Path = typer.Option(
        None, "--mat", help="MATLAB/Simulink .mat file of the filters (default STEM.mat)."
    ),
    sample_rate: float = number_option(
        None,
        "--fs",
        within=ranges.SAMPLE_RATE,
        help="Compensator rate, Hz (default the rig's, the model's, or 1024).",
    ),
    band: tuple[float, float] = number_option(
        None,
        "--band",
        within=ranges.FREQUENCY,
        help="Band F_LO F_HI, Hz (default the model's band).",
    ),
    form: str = typer.Option(
        "auto",
        "--form",
        help="auto (the robust synthesis and today's predictive compensator compete),"
        " robust, predictive (stable x_st predictor) or smith (the paper's, Fig. 12).",
    ),
    force_feedback: str = typer.Option(
        "auto",
        "--force-feedback",
        help="Feed back the measured force (coefficient file version 2): auto (where the"
        " robust spec needs it), on or off.",
    ),
    spec_magnitude: float = number_option(
        0.02,
        "--spec-magnitude",
        within=ranges.FRACTION,
        help="Tracking spec: allowed | |f/f_des| - 1 | (fraction).",
    ),
    spec_phase: float = number_option(
        3.0,
        "--spec-phase",
        within=ranges.PHASE,
        help="Tracking spec: allowed phase error vs the designed delay, deg.",
    ),
    robust_spec: tuple[float, float] = number_option(
        (0.05, 5.0),
        "--robust-spec",
        within=(ranges.FRACTION, ranges.PHASE),
        help="Spec MAG DEG every rig within the drift ranges must track to.",
    ),
    valve_range: float = number_option(
        DEFAULT_VALVE_BANDWIDTH,
        "--valve-range",
        within=ranges.FRACTION,
        help="Drift: +- valve bandwidth (fraction).",
    ),
    delay_range: float = number_option(
        None,
        "--delay-range",
        within=ranges.DELAY,
        help="Drift: +- transport delay, s (default one inner sample of --rig, else 1/4096 s).",
    ),
    gain_range: float = number_option(
        DEFAULT_LOOP_GAIN,
        "--gain-range",
        within=ranges.FRACTION,
        help="Drift: +- inner-loop gain (fraction).",
    ),
    stiffness_range: float = number_option(
        DEFAULT_K_ST,
        "--stiffness-range",
        within=ranges.FRACTION,
        help="Drift: +- structure stiffness k_st (fraction).",
    ),
    mass_range: float = number_option(
        DEFAULT_M_ST,
        "--mass-range",
        within=ranges.FRACTION,
        help="Drift: +- structure mass m_st (fraction).",
    ),
    damping_range: float = number_option(
        DEFAULT_C_ST,
        "--damping-range",
        within=ranges.FRACTION,
        help="Drift: +- structure damping c_st (fraction).",
    ),
    k_lc_range: float = number_option(
        0.0,
        "--k-lc-range",
        within=ranges.FRACTION,
        help="Drift: +- added compliance k_LC (fraction).",
    ),
    stability_factor: float = number_option(
        DEFAULT_STABILITY_FACTOR,
        "--stability-factor",
        within=ranges.STABILITY_FACTOR,
        help="The design stays stable on drifts this many times the ranges.",
    ),
    valve_hz: float = number_option(
        None,
        "--valve-hz",
        within=ranges.FREQUENCY,
        help="Valve bandwidth the drift applies to, Hz (default the rig's, else inferred).",
    ),
    margins: tuple[float, float, float, float] = number_option(
        (Margins().nominal, Margins().stated, Margins().twice, Margins().band),
        "--margins",
        within=ranges.MODULUS_MARGIN,
        help="Least distance of the loop to -1 (modulus margin) NOMINAL STATED TWICE BAND: on"
        " the identified rig, the drifted rigs and the rigs at the stability factor, and"
        " inside the band (where cancelling a lightly damped resonance has c_st w_n / k_LC).",
    ),
    max_command_gain: float = number_option(
        DEFAULT_MAX_COMMAND_GAIN,
        "--max-command-gain",
        within=ranges.GAIN,
        help="Largest closed-loop |k_LC x_cmd / f_des| above the band (C2 = 1: 1).",
    ),
    max_noise_gain: float = number_option(
        DEFAULT_MAX_NOISE_GAIN,
        "--max-noise-gain",
        within=ranges.GAIN,
        help="Largest closed-loop gain from sensor noise (x_st; load cell times k_LC) to"
        " x_cmd above the band.",
    ),
    excitation: Path = typer.Option(
        None, "--excitation", help="Force excitation (JSON definition) for the stroke check."
    ),
    peak_force: float = number_option(
        None,
        "--peak-force",
        within=ranges.FORCE,
        help="Peak force for the stroke check (a sine at the worst line), N.",
    ),
    stroke: float = number_option(
        None,
        "--stroke",
        within=ranges.LENGTH,
        help="Rig stroke limit: displacement from mid-stroke, m (default the rig's).",
    ),
    velocity: float = number_option(
        None,
        "--velocity",
        within=ranges.VELOCITY,
        help="Rig piston velocity limit, m/s (default the rig's).",
    ),
    rig: str = typer.Option(
        None,
        "--rig",
        help="Rig (bundled name or rig file): its outer rate, limits, inner rate and valve.",
    ),
    mc: int = typer.Option(
        DEFAULT_MC_DRAWS,
        "--mc",
        help="Rigs drawn from the model covariance and the drift ranges for the check (0: none).",
    ),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the draws."),
    scheduler: str = typer.Option(
        None,
        "--scheduler",
        metavar="ADDRESS",
        help="Run the Monte Carlo's stability checks on the Dask cluster at ADDRESS"
        " (tcp://host:8786; pip install 'forcetune\\[cluster]'). Default: this process.",
    ),
    workers: int = typer.Option(
        None,
        "--workers",
        min=1,
        help="Run the Monte Carlo's stability checks on this many local worker processes"
        " (for a large --mc). Default: this process.",
    ),
    connect_timeout: float = connect_timeout_option(),
    inner_loop: str = typer.Option(
        "auto",
        "--inner-loop",
        help="Predictive/smith forms: internal inner-loop model auto, delay or delay-rational.",
    ),
    equalise: str = typer.Option(
        "auto",
        "--equalise",
        help="Predictive form: inner-loop equaliser auto, on or off.",
    ),
    rolloff: tuple[int, float] = number_option(
        None,
        "--rolloff",
        within=(ranges.ORDER, ranges.FREQUENCY),
        parse=False,
        help="Predictive form: equaliser roll-off ORDER HZ (Butterworth) instead of a grid.",
    ),
    internal_delay: float = number_option(
        None,
        "--internal-delay",
        within=ranges.DELAY,
        help="Predictive/smith forms: use this internal delay, s, instead of searching it.",
    ),
    predictor_order: int = typer.Option(
        3, "--predictor-order", min=1, max=8, help="Predictive form: order of the x_st predictor."
    ),
    predictor_corner: float = number_option(
        None,
        "--predictor-corner",
        within=ranges.FREQUENCY,
        help="Predictive form: roll-off of the x_st predictor, Hz (default twice the band's top).",
    ),
    objective: str = typer.Option(
        "robust",
        "--objective",
        help="Predictive/smith forms: what the internal-delay search minimises: robust, spec"
        " or complex.",
    ),
    delay_method: str = typer.Option(
        "thiran", "--delay-method", help="Predictive/smith forms: thiran, lagrange or pade."
    ),
    delay_order: int = typer.Option(
        3, "--delay-order", min=0, max=8, help="Predictive/smith forms: fractional-delay order."
    ),
    prewarp: float = number_option(
        None,
        "--prewarp",
        within=ranges.FREQUENCY,
        help="Predictive/smith forms: bilinear prewarping frequency, Hz.",
    ),
    force: bool = typer.Option(
        False,
        "--force",
        help="Replace existing files; write a design that fails a check.",
    ),
    json_out: bool = typer.Option(False, "--json", help="Print a machine-readable summary."),
) -> None:
    """Design the outer-loop compensator (G_r, G_y, and G_f with force feedback) for an
    identified rig and write it.

    Exit status: 0 written; 1 refused (unstable within twice the drift ranges, fewer than
    95 % of the drifted rigs within the robust spec, the spec not met over the band, worse
    than C2 = 1 somewhere, over-stroke: the message names what limits and the lever that
    would meet it; --force writes it anyway); 2 bad input.
    """
    options = TuneOptions(
        sample_rate_hz=sample_rate,
        band_hz=band,
        form=form,
        force_feedback=force_feedback,
        spec=Spec(spec_magnitude, spec_phase),
        robust_spec=Spec(*robust_spec),
        drift=DriftRanges(
            valve_bandwidth=valve_range,
            transport_delay_s=delay_range,
            loop_gain=gain_range,
            k_st=stiffness_range,
            m_st=mass_range,
            c_st=damping_range,
            k_lc=k_lc_range,
            valve_hz=valve_hz,
            stability_factor=stability_factor,
        ),
        margins=Margins(*margins),
        max_command_gain=max_command_gain,
        max_noise_gain=max_noise_gain,
        peak_force=peak_force,
        stroke=stroke,
        velocity=velocity,
        mc_draws=mc,
        seed=seed,
        classic=ClassicOptions(
            inner_loop=inner_loop,
            equalise=equalise,
            rolloff=None if rolloff is None else Rolloff(*rolloff),
            internal_delay_s=internal_delay,
            predictor_order=predictor_order,
            predictor_corner_hz=predictor_corner,
            prewarp_hz=prewarp,
            objective=objective,
            delay_method=delay_method,
            delay_order=delay_order,
        ),
    )
    # The draws run here unless a pool or a cluster is asked for (200 checks take a few
    # seconds, less than starting worker processes).
    executor = None
    if scheduler is not None or workers is not None:
        executor = executor_options(scheduler, workers, False, connect_timeout)
    with progress_display(STEPS, json_out=json_out) as progress:
        result = run_tune(
            model,
            out,
            options=options,
            rig=rig,
            excitation_path=excitation,
            baseline_out=baseline_out,
            header=header,
            matlab=matlab,
            force=force,
            progress=progress,
            executor=executor,
        )
    if json_out:
        print_json(result.summary())
        return
    _print(result)


def _print(result: TuneResult) -> None:
    """The human-readable report of a design."""
    s = result.summary()
    c = result.chosen
    req = result.requirements
    sp, rs = req.spec, req.robust_spec
    typer.echo(
        f"{c.name} compensator ({result.coefficients.format}) at"
        f" {s['sample_rate_hz']:g} Hz over {s['band_hz'][0]:g}-{s['band_hz'][1]:g} Hz"
        f" ({s['lines']} lines): {dn.DESIGNED.describe(s['designed_delay_s'])};"
        f" spec +-{100 * sp.magnitude:g} % /"
        f" +-{sp.phase_deg:g} deg, robust spec +-{100 * rs.magnitude:g} % /"
        f" +-{rs.phase_deg:g} deg on every drifted rig"
    )
    rows = []
    for cand in [*result.candidates, None]:
        name = "C2 = 1" if cand is None else cand.name
        p = result.predictions["c2_one" if cand is None else cand.name]
        t = p.tracking
        rows.append(
            [
                name + (" (written)" if cand is c else ""),
                f"{t.magnitude_min:.4f}",
                f"{t.magnitude_max:.4f}",
                f"{t.phase_error_max_deg:.2f}",
                f"{t.spec_ratio:.3g}",
                "-" if p.robust_fraction is None else f"{p.robust_fraction:.3g}",
                "-" if p.margin is None else f"{p.margin:.3g}",
                {True: "yes", False: "NO", None: "-"}[p.stable],
            ]
        )
    print_table(
        rows,
        header=[
            "predicted f/f_des",
            "|.| min",
            "|.| max",
            "phase deg",
            "of spec",
            "of robust spec",
            "distance to -1",
            "stable",
        ],
    )
    typer.echo(f"choice: {result.choice_reason}")
    rob = s["robustness"]
    typer.echo(
        f"drift designed for: {result.drift.describe()}; stable on"
        f" {result.drift.stability_factor:g} times these"
    )
    m = rob["least_distance_to_minus_one"]
    typer.echo(
        f"robustness: least distance to -1 {m:.3g} at {rob['least_distance_hz']:.4g} Hz"
        f" (drifted rigs {rob['margins'].get('stated', float('nan')):.3g}, at"
        f" {result.drift.stability_factor:g}x {rob['margins'].get('twice', float('nan')):.3g}):"
        f" {margin_meaning(m)}"
    )
    mc = result.monte_carlo
    if mc is not None:
        typer.echo(
            f"drawn rigs ({mc.draws}, the model's covariance and the drift ranges):"
            f" {100 * mc.within_fraction:.0f} % within the robust spec, {100 * mc.stable_fraction:.0f} %"
            f" stable; every corner of {result.drift.stability_factor:g}x the ranges"
            f" {'stable' if mc.corners_stable else 'NOT stable'}"
            + (
                f" (of those the rig's own position loop runs: {mc.rig_unstable_count} draws and"
                f" {len(mc.rig_unstable_corners)} inner-loop corners left out, see the warning)"
                if mc.rig_unstable_count or mc.rig_unstable_corners
                else ""
            )
        )
        rows = []
        for name, v in mc.sensitivity.items():
            unit = "ms" if name == "transport_delay" else "%"
            amount = 1e3 * v["range"] if name == "transport_delay" else 100 * v["range"]
            rows.append(
                [
                    (name if name.endswith(("_st", "_lc")) else name.replace("_", " "))
                    + (" (probe)" if v.get("probe") else ""),
                    f"+-{amount:.3g} {unit}",
                    f"{100 * v['magnitude_change_max']:.3g} %",
                    f"{v['phase_change_max_deg']:.3g}",
                    f"{100 * v['magnitude_error_max']:.3g} %",
                    f"{v['at_hz']:.4g}",
                ]
            )
        typer.echo(
            "each drift alone, at either end of its range: how far it moves f/f_des from the"
            " identified rig's, and the error then:"
        )
        print_table(
            rows,
            header=["drift", "range", "moves |f/f_des| by", "moves phase by deg",
                    "| |f/f_des| - 1 | then", "worst at Hz"],
        )  # fmt: skip
    st = result.stability
    typer.echo(
        f"stability (identified model): {'stable' if st.stable else 'UNSTABLE'};"
        f" {st.margins_text()}"
    )
    co = result.costs
    typer.echo(
        f"costs above the band: command |k_LC x_cmd / f_des| up to {co['command_gain']:.3g}"
        f" (limit {req.max_command_gain:g}); noise gain x_st -> x_cmd {co['x_st_noise_gain']:.3g},"
        f" load cell -> k_LC x_cmd {co['f_noise_gain']:.3g} (limit {req.max_noise_gain:g})"
    )
    if result.sensor_noise is not None:
        typer.echo(f"sensor noise: {result.sensor_noise.describe()}")
    if result.stroke is not None:
        ok = {True: "ok", False: "OVER", None: "no limit given"}[result.stroke.ok]
        typer.echo(f"stroke: {result.stroke.describe()} ({ok})")
    for lever in result.levers:
        typer.echo(f"lever: {lever.text}")
    for w in result.warnings:
        typer.echo(f"warning: {w}")
    for f in result.files:
        typer.echo(f"wrote {f}")
