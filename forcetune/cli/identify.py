"""``forcetune identify``: inner-loop delay, structure m/c/k and k_LC from logged tests."""

from __future__ import annotations

from pathlib import Path

import typer

from forcetune import ranges
from forcetune.cli.common import file_roles, handle_errors, print_json, print_table
from forcetune.cli.progress import progress_display
from forcetune.cli.strict import number_option
from forcetune.pipeline.identify import STEPS
from forcetune.pipeline.identify import identify as run_identify
from forcetune.sysid import delay_names as dn


def _fits(quality) -> str:
    """``; chi2 0.98`` or ``; DOES NOT FIT: chi2 214, 1.4 % at 4.6 Hz``."""
    if quality is None:
        return ""
    if quality.fits_data:
        return f"; chi2 {quality.chi2:.3g}"
    return (
        f"; DOES NOT FIT: chi2 {quality.chi2:.3g}, {100 * quality.error:.2g} % at"
        f" {quality.f_hz:g} Hz"
    )


def _pm(value: float, std: float, scale: float = 1.0, digits: int = 6) -> str:
    return f"{value * scale:.{digits}g} +- {std * scale:.2g}"


def _chi2(model, key: str) -> str:
    chi2 = model.quality["chi2"][key]
    verdict = "fits to within the noise" if chi2 < 2 else "misfit: std scaled by sqrt(chi2)"
    return f"chi2 {chi2:.3g} ({verdict})"


@handle_errors
@file_roles(reads=("logs", "excitation", "channel_map", "rig"), writes=("out", "plot"))
def identify(
    logs: list[Path] = typer.Argument(
        ..., help="Logged multisine runs (MCAP); several are fitted together."
    ),
    excitation: Path = typer.Option(
        None, "--excitation", help="Excitation definition (JSON) instead of the log's attachment."
    ),
    channel_map: Path = typer.Option(
        None, "--map", help="Channel map (TOML) for logs of other loggers (per-sample MCAP, CSV)."
    ),
    rig: str = typer.Option(
        None,
        "--rig",
        help="Rig (bundled name or rig file) the identified structure and k_LC must agree"
        " with (default: the rig a forcetune log carries).",
    ),
    band: tuple[float, float] | None = number_option(
        None,
        "--band",
        within=ranges.FREQUENCY,
        help="Band of the fits F_LO F_HI, Hz (default: all excited lines).",
    ),
    out: Path = typer.Option(
        Path("model.json"), "--out", "-o", help="Model file to write (forcetune.model/1 JSON)."
    ),
    plot: Path = typer.Option(
        None, "--plot", help="Directory for FRF plots (inner_loop/structure/compliance.png)."
    ),
    no_dynamic: bool = typer.Option(
        False, "--no-dynamic", help="Skip the delay-with-dynamics (delay-rational) and actuator fits."
    ),
    force: bool = typer.Option(False, "--force", help="Replace existing output files."),
    json_out: bool = typer.Option(False, "--json", help="Print a machine-readable summary."),
) -> None:
    """Identify the inner-loop delay, the structure and k_LC from multisine test logs.

    Exit status: 0 written (doubtful data gives warnings in the model's quality); 2 bad
    input (a log that does not read, a missing channel or excitation, a command that does
    not match the excitation, too few whole measured periods, clipping, limit events or
    damaged samples in the measured periods, an existing file without --force).
    """
    band_hz = None if band is None or band[0] is None else (band[0], band[1])
    with progress_display(STEPS, json_out=json_out) as progress:
        result = run_identify(
            logs,
            excitation=excitation,
            channel_map=channel_map,
            band_hz=band_hz,
            dynamic=not no_dynamic,
            out=out,
            plot_dir=plot,
            force=force,
            rig=rig,
            progress=progress,
        )
    for w in result.model.quality["map_checks"]["warnings"]:
        typer.echo(f"warning: {w}", err=True)
    if json_out:
        print_json(result.summary())
        return
    m = result.model
    il, st, co = m.inner_loop, m.structure, m.compliance
    sd = st.std
    rows = [
        [
            f"inner loop: {dn.PHASE_SLOPE_FIT.name}",
            _pm(il.tau_s, il.tau_std_s, 1e3, 5) + " ms",
            f"pure delay, gain {_pm(il.gain, il.gain_std, 1, 5)}; max error"
            f" {100 * il.max_magnitude_error:.2g} %, {il.max_phase_error_deg:.2g} deg",
        ],
    ]
    dyn = m.inner_loop_dynamic
    delays = m.delays()
    if dyn is not None:
        rows.append(
            [
                f"inner loop: {dn.TRANSPORT.name}",
                _pm(dyn.tau_s, dyn.tau_std_s, 1e3, 5) + " ms",
                f"delay-rational model ({'+'.join(dyn.factors)}); max error"
                f" {100 * dyn.max_magnitude_error:.2g} %, {dyn.max_phase_error_deg:.2g} deg"
                + _fits(dyn.quality),
            ]
        )
        if dn.LOW_FREQUENCY.key in delays:
            lf = delays[dn.LOW_FREQUENCY.key]
            rows.append(
                [
                    f"inner loop: {dn.LOW_FREQUENCY.name}",
                    f"{1e3 * lf['value_s']:.5g} ms",
                    "group delay at 0 Hz of the delay-rational model",
                ]
            )
    act = m.actuator
    if act is not None:
        p = act.params
        rows.append(
            [
                "actuator: velocity loop",
                f"{p['velocity_gain_per_s']:.4g} 1/s",
                f"valve {p['valve_hz']:.4g} Hz, {dn.ACTUATOR_LOOP.name}"
                f" {1e3 * p['loop_delay_s']:.3g} ms, oil stiffness"
                f" {p['oil_stiffness_n_per_m']:.4g} N/m" + _fits(act.quality),
            ]
        )
    valid = m.pure_delay_valid_to_hz
    rows += [
        ["pure delay valid to", "-" if valid is None else f"{valid:g} Hz", "1 % / 1 deg"],
        ["structure: m_st", _pm(st.m_st, sd["m_st"]) + " kg", ""],
        ["structure: c_st", _pm(st.c_st, sd["c_st"]) + " N s/m", ""],
        ["structure: k_st", _pm(st.k_st, sd["k_st"]) + " N/m", ""],
        ["structure: f_n", _pm(st.f_n_hz, sd["f_n_hz"]) + " Hz", ""],
        ["structure: zeta", _pm(st.zeta, sd["zeta"], 1, 5), _chi2(m, "structure")],
        [
            "compliance: k_lc",
            _pm(co.k_lc, co.k_lc_std) + " N/m",
            _chi2(m, "compliance"),
        ],
    ]
    coh = m.quality["coherence"]
    rows.append(
        [
            "coherence (min)",
            " / ".join(f"{coh[k]['min']:.3f}" for k in coh),
            "inner loop / structure / compliance",
        ]
    )
    band_hz_ = m.provenance["band_hz"]
    typer.echo(
        f"identified from {len(result.analyses)} log(s), {band_hz_[0]:g}-{band_hz_[1]:g} Hz,"
        f" periods {', '.join(str(p) for p in m.provenance['periods'])}"
    )
    print_table(rows, header=["parameter", "value +- std", "notes"])
    for d in delays.values():
        typer.echo(f"{d['name']}: {d['meaning']}")
    map_warnings = set(m.quality["map_checks"]["warnings"])
    for w in m.warnings:
        if w not in map_warnings:
            typer.echo(f"warning: {w}")
    for f in result.files:
        typer.echo(f"wrote {f}")
