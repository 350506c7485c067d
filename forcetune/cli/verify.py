"""``forcetune verify``: closed-loop force-control check of a coefficient file on the simulator."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from forcetune import ranges
from forcetune.cli.common import (
    SCHEDULER,
    SERIAL,
    WORKERS,
    connect_timeout_option,
    executor_options,
    file_roles,
    handle_errors,
    print_json,
    print_table,
)
from forcetune.cli.progress import progress_display
from forcetune.cli.strict import number_option
from forcetune.compensator.prediction import Spec
from forcetune.pipeline.verify import (
    DEFAULT_PERIOD_S,
    DEFAULT_PERIODS,
    DEFAULT_TRANSIENT_PERIODS,
    RANDOM_PERIOD_S,
    STEPS,
)
from forcetune.pipeline.verify import verify as run_verify
from forcetune.verify.perturb import DEFAULT_RANGES
from forcetune.verify.result import VerifyResult


def _num(v: float | None, fmt: str, scale: float = 1.0) -> str:
    return "-" if v is None or not math.isfinite(v) else format(v * scale, fmt)


def _table(result: VerifyResult) -> None:
    s = result.summary()
    comp, base = s, s["baseline"]
    sp = result.spec
    tau_ms = _num(result.designed_delay_s, ".3f", 1e3)
    rows = [
        ["|f/f_des| min", _num(comp["magnitude_min"], ".4f"), _num(base["magnitude_min"], ".4f"),
         f">= {1 - sp.magnitude:.4g}"],
        ["  at (Hz)", _num(comp["magnitude_min_hz"], "g"), _num(base["magnitude_min_hz"], "g"), ""],
        ["|f/f_des| max", _num(comp["magnitude_max"], ".4f"), _num(base["magnitude_max"], ".4f"),
         f"<= {1 + sp.magnitude:.4g}"],
        ["  at (Hz)", _num(comp["magnitude_max_hz"], "g"), _num(base["magnitude_max_hz"], "g"), ""],
        ["phase error max (deg)", _num(comp["phase_error_max_deg"], ".2f"),
         _num(base["phase_error_max_deg"], ".2f"), f"<= {sp.phase_deg:g} (vs {tau_ms} ms)"],
        ["of spec used", _num(comp["spec_ratio"], ".3g"), _num(base["spec_ratio"], ".3g"), "<= 1"],
        ["J2 after J1 delay (%)", _num(comp["nrms_error_aligned"], ".2f", 100),
         _num(base["nrms_error_aligned"], ".2f", 100), ""],
        ["J3 after J1 delay (%)", _num(comp["peak_error_aligned"], ".2f", 100),
         _num(base["peak_error_aligned"], ".2f", 100), ""],
        ["J1 delay (ms)", _num(comp["delay_ms"], ".3f"), _num(base["delay_ms"], ".3f"),
         f"designed {tau_ms}"],
        ["J2 raw (%, delay in it)", _num(comp["nrms_error"], ".2f", 100),
         _num(base["nrms_error"], ".2f", 100), ""],
        ["J3 raw (%, delay in it)", _num(comp["peak_error"], ".2f", 100),
         _num(base["peak_error"], ".2f", 100), ""],
        ["limit events", str(comp["limit_events"]), str(base["limit_events"]), "0"],
        ["result", "PASS" if comp["pass"] else "FAIL", "PASS" if base["pass"] else "FAIL", ""],
    ]  # fmt: skip
    print_table(rows, header=["", "compensated", "C2 = 1", "spec"])
    typer.echo(
        "J1-J3 of the random-force run (the spec judges the multisine's f/f_des): J2 and J3"
        " after J1 compare f with f_des shifted by the measured delay J1; raw, the designed"
        " delay is in them (a delay d alone gives J2 = 2 sin(pi f d) at frequency f)"
    )


@handle_errors
@file_roles(reads=("coeffs", "rig", "history", "model"), writes=("out",))
def verify(
    coeffs: Path = typer.Argument(..., help="Coefficient file (forcetune.coefficients/1)."),
    rig: str = typer.Option(
        ..., "--rig", help="Rig to simulate: bundled name (see `forcetune rigs`) or rig file."
    ),
    band: tuple[float, float] = number_option(
        None,
        "--band",
        within=ranges.FREQUENCY,
        help="Band F_LO F_HI, Hz (default the band the coefficients were designed over).",
    ),
    magnitude_tol: float = number_option(
        0.02,
        "--magnitude-tol",
        within=ranges.FRACTION,
        help="Allowed | |f/f_des| - 1 | (fraction: 0.02 = +-2 %).",
    ),
    phase_tol: float = number_option(
        3.0,
        "--phase-tol",
        within=ranges.PHASE,
        help="Allowed phase error against the designed delay, degrees.",
    ),
    peak_force: float = number_option(
        None,
        "--peak-force",
        within=ranges.FORCE,
        help="Peak force of the tests, N (default: the largest using half of every rig limit).",
    ),
    perturb: int = typer.Option(
        0, "--perturb", min=0, help="Repeat the check on N rigs drawn around the nominal one."
    ),
    perturb_range: list[str] = typer.Option(
        None,
        "--perturb-range",
        help="NAME=FRACTION, repeatable; names "
        + ", ".join(f"{k} ({v:g})" for k, v in DEFAULT_RANGES.items())
        + " (defaults in brackets); loop_gain (0) scales kp, ki and kd;"
        " transport_delay_samples=N (0) adds up to N inner samples of delay either way.",
    ),
    perturb_pass: float = number_option(
        None,
        "--perturb-pass",
        within=ranges.FRACTION,
        help="Fraction of the perturbed rigs that must pass (default: reported, not judged).",
    ),
    seed: int = typer.Option(
        0, "--seed", min=0, help="Seed of excitations, sensor noise and rigs."
    ),
    noise: bool = typer.Option(
        True, "--noise/--no-noise", help="White sensor noise (the ADCs quantise either way)."
    ),
    nonlinear: bool = typer.Option(
        False, "--nonlinear", help="Also verify on the nonlinear simulator."
    ),
    period: float = number_option(
        DEFAULT_PERIOD_S,
        "--period",
        within=ranges.DURATION,
        help="Multisine period, s (line spacing 1/period).",
    ),
    periods: int = typer.Option(DEFAULT_PERIODS, "--periods", help="Measured periods."),
    transient_periods: int = typer.Option(
        DEFAULT_TRANSIENT_PERIODS, "--transient-periods", help="Periods before the measured ones."
    ),
    random_period: float = number_option(
        RANDOM_PERIOD_S,
        "--random-period",
        within=ranges.DURATION,
        help="Length of the random-force record, s (0: no random-force test).",
    ),
    out: Path = typer.Option(
        None, "--out", "-o", help="Directory for verify.json and the four force-run logs."
    ),
    force: bool = typer.Option(False, "--force", help="Replace existing files in --out."),
    history: str = typer.Option(
        None,
        "--history",
        help="Also play a force history or ground-motion record (CSV/NPZ/MAT/.AT2, or"
        " kanai-tajimi) with the compensator and C2 = 1, scored by J1-J3.",
    ),
    model: Path = typer.Option(
        None, "--model", help="Identified model: --history's zero-delay drive too."
    ),
    iterate: int = typer.Option(
        0, "--iterate", min=0, max=20, help="Runs of the iterated drive after the zero-delay one."
    ),
    mass: float = number_option(
        None,
        "--mass",
        within=ranges.MASS,
        help="Mass of a ground motion's effective force, kg (default m_st).",
    ),
    scheduler: str = SCHEDULER,
    workers: int = WORKERS,
    serial: bool = SERIAL,
    connect_timeout: float = connect_timeout_option(),
    json_out: bool = typer.Option(False, "--json", help="Print a machine-readable summary."),
) -> None:
    """Check a compensator on the simulated rig: f/f_des against a spec, next to C2 = 1.

    Exit status: 0 pass, 1 fail, 2 bad input.
    """
    executor = executor_options(scheduler, workers, serial, connect_timeout)
    with progress_display(STEPS, json_out=json_out) as progress:
        result = run_verify(
            coeffs,
            rig,
            band_hz=band,
            spec=Spec(magnitude_tol, phase_tol),
            peak_force=peak_force,
            seed=seed,
            noise=noise,
            nonlinear=nonlinear,
            perturb=perturb,
            perturb_ranges=perturb_range,
            perturb_pass=perturb_pass,
            period_s=period,
            periods=periods,
            transient_periods=transient_periods,
            random_period_s=random_period,
            history=history,
            model=model,
            iterations=iterate,
            mass_kg=mass,
            out_dir=out,
            force=force,
            executor=executor,
            progress=progress,
        )
    if json_out:
        print_json(result.summary())
    else:
        _report(result)
    if not result.passed:
        raise typer.Exit(1)


def _history_table(result: VerifyResult) -> None:
    h = result.history
    src = h.history.source
    typer.echo(
        f"force history {src.get('file', '')}: {h.history.duration_s:g} s, f_des RMS"
        f" {h.history.rms:.4g} N; J1-J3 over the record (J2 and J3 after the J1 delay first)"
    )
    rows = []
    for r in h.runs:
        e = r.error
        if e is None:
            rows.append([r.method, "-", "-", "-", "-", "-", r.failure or ""])
            continue
        i = e.indices
        rows.append(
            [
                r.method + ("" if r.iteration in (None, 0) else f" ({r.iteration})"),
                _num(i.nrms_error_aligned, ".2f", 100),
                _num(i.peak_error_aligned, ".2f", 100),
                _num(i.delay_ms, ".3f"),
                _num(i.nrms_error, ".2f", 100),
                _num(i.peak_error, ".2f", 100),
                _num(e.in_band, ".2f", 100),
            ]
        )
    print_table(
        rows,
        header=["method", "J2 aligned %", "J3 aligned %", "J1 ms", "J2 %", "J3 %", "J2 in band %"],
    )
    if h.verdict:
        typer.echo(f"drive iteration: {h.verdict}")


def _report(result: VerifyResult) -> None:
    ms = result.compensated.multisine.excitation
    lo, hi = result.band_hz
    typer.echo(
        f"verify {result.coefficients_file['file']} on {result.rig.name} (linear simulator,"
        f" noise {'on' if result.noise else 'off'}, seed {result.seed}) over {lo:g}-{hi:g} Hz:"
        f" spec +-{100 * result.spec.magnitude:g} % / +-{result.spec.phase_deg:g} deg against"
        f" the designed delay {_num(result.designed_delay_s, '.4f', 1e3)} ms"
        f" ({result.delay_source})"
    )
    typer.echo(
        f"force multisine: {ms.lines.size} lines, {ms.transient_periods} + {ms.periods} periods"
        f" of {ms.period_s:g} s, {result.plan.describe()}"
    )
    rnd = result.compensated.random
    if rnd is not None:
        typer.echo(
            f"random force: {rnd.excitation.period_s:g} s of band-limited noise after"
            f" {rnd.excitation.transient_periods} transient copy, {result.random_plan.describe()}"
        )
    _table(result)
    ex = result.exact
    if not ex["stable"]:
        typer.echo(
            f"the rig's linear force loop with these coefficients is UNSTABLE (pole radius"
            f" {ex['max_pole_radius']:.6g}): the exact response below is not what a run converges to"
        )
    typer.echo(
        f"simulator's exact linear f/f_des, compensated: {ex['compensated']['magnitude_min']:.4f}"
        f"-{ex['compensated']['magnitude_max']:.4f} at the lines,"
        f" {ex['between_lines']['magnitude_min']:.4f}-{ex['between_lines']['magnitude_max']:.4f}"
        f" between them; C2 = 1 down to {ex['baseline']['magnitude_min']:.4f} at"
        f" {ex['baseline']['magnitude_min_hz']:g} Hz"
    )
    if result.nonlinear is not None:
        nl = {k: c.summary() for k, c in result.nonlinear.items()}
        for label, d in (("compensated", nl["compensated"]), ("C2 = 1", nl["baseline"])):
            typer.echo(
                f"nonlinear simulator, {label}: |f/f_des| {_num(d['magnitude_min'], '.4f')}-"
                f"{_num(d['magnitude_max'], '.4f')}, phase error"
                f" {_num(d['phase_error_max_deg'], '.2f')} deg, J1 {_num(d['delay_ms'], '.3f')} ms,"
                f" J2 {_num(d['nrms_error'], '.2f', 100)} %, {d['limit_events']} limit events:"
                f" {'PASS' if d['pass'] else 'FAIL'}"
            )
    e = result.ensemble
    if e is not None:
        d = e.to_dict()
        varied = ", ".join(f"{k} +-{100 * v:g} %" for k, v in d["ranges"].items() if v > 0)
        pct, ph = d["percentiles"], d["phase_percentiles_deg"]
        rule = "" if e.pass_rule is None else f" (rule: {100 * e.pass_rule:g} %)"
        typer.echo(
            f"perturbed rigs ({varied}; seed {d['seed']}): {d['passed']} of {d['n']} pass"
            f"{rule}; worst magnitude error median {_num(pct['50'], '.2f', 100)} %,"
            f" 95th percentile {_num(pct['95'], '.2f', 100)} %; worst phase error median"
            f" {_num(ph['50'], '.2f')} deg, 95th percentile {_num(ph['95'], '.2f')} deg"
        )
    if result.history is not None:
        _history_table(result)
    for w in result.warnings:
        typer.echo(f"warning: {w}")
    for f in result.files:
        typer.echo(f"wrote {f}")
    if result.passed:
        typer.echo("PASS")
    else:
        typer.echo("FAIL: " + "; ".join(result.reasons()))
