"""``forcetune hybrid``: a real-time hybrid simulation on the simulated rig, or the score
of a logged one."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import typer

from forcetune import ranges
from forcetune.cli.common import file_roles, handle_errors, print_json, print_table
from forcetune.cli.progress import progress_display
from forcetune.cli.strict import number_option
from forcetune.rig import DEFAULT_RIG


def _pct(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{100 * v:.3f}"


def _ms(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{1e3 * v:.3g}"


def scores_table(scores: dict[str, Any]) -> None:
    """The J1-J9 table: one column per reference."""
    refs = [k for k in ("identified", "truth") if k in scores]
    first = scores[refs[0]]
    storeys = first["storeys"]
    rows = [
        ["J1 tracking delay (ms)", *(f"{scores[r]['J']['J1']:.3f}" for r in refs)],
        ["J2 f vs f_des, RMS (%)", *(_pct(scores[r]["J"]["J2"]) for r in refs)],
        ["J3 f vs f_des, peak (%)", *(_pct(scores[r]["J"]["J3"]) for r in refs)],
        ["J2 after J1 (%)", *(_pct(scores[r]["J2_aligned"]) for r in refs)],
        ["f vs f_int, RMS (%) (coupling)", *(_pct(scores[r]["coupling_rms_error"]) for r in refs)],
    ]
    storey_rows = []
    for j, st in enumerate(storeys):
        for kind, key in (("RMS", "rms"), ("peak", "peak")):
            name = st[f"{key}_index"]
            cells = [_pct(scores[r]["storeys"][j][f"{key}_error"]) for r in refs]
            storey_rows.append((int(name[1:]), [f"{name} {st['label']}, {kind} (%)", *cells]))
    rows += [row for _, row in sorted(storey_rows)]
    print_table(rows, header=["", *(f"vs {r}" for r in refs)])


def _stability(s: dict[str, Any]) -> None:
    verdict = "stable" if s["stable"] else "UNSTABLE"
    typer.echo(
        f"coupled loop (identified models): {verdict}, largest pole |z| ="
        f" {s['max_pole_radius']:.6f}; critical added delay {_ms(s['critical_added_delay_s'])} ms"
        f" (uncompensated part {_ms(s['critical_uncompensated_s'])} ms); least distance to -1"
        f" {s['stability_margin']:.3g} at {s['stability_margin_hz']:.3g} Hz, phase margin"
        f" {s['phase_margin_deg']:.3g} deg, gain margin {s['gain_margin']:.3g}"
    )
    modes = ", ".join(
        f"{f:.3g} Hz {100 * z0:.2f} -> {100 * z1:.2f} %"
        for f, z0, z1 in zip(
            s["modes_hz"], s["structure_damping"], s["coupled_damping"], strict=True
        )
    )
    typer.echo(f"modes, damping of the structure -> of the coupled loop: {modes}")
    if s["corners"]:
        bad = sum(1 for c in s["corners"] if not c["stable"] and c["rig_stable"])
        left = sum(1 for c in s["corners"] if not c["rig_stable"])
        typer.echo(
            f"drift ranges ({len(s['corners'])} corners, stated and x{s['drift']['stability_factor']:g}):"
            f" {'stable at every corner' if not bad else f'{bad} unstable corners'}"
            + (f" ({left} left out: the rig's own position loop is unstable there)" if left else "")
        )


@handle_errors
@file_roles(
    reads=("substructure", "model", "coeffs", "rig", "log", "channel_map", "integrator"),
    writes=("out",),
)
def hybrid(
    substructure: str = typer.Argument(
        None,
        help="Numerical substructure: a forcetune.substructure/1 file or a bundled one"
        " (three-storey-frame); with --log, default the one the log carries.",
    ),
    model: Path = typer.Option(..., "--model", help="Identified model of the rig (model.json)."),
    coeffs: Path = typer.Option(
        None, "--coeffs", help="Compensator the test runs (forcetune.coefficients/1 or /2)."
    ),
    rig: str = typer.Option(
        None,
        "--rig",
        help=f"Rig to simulate: bundled name or rig file (default {DEFAULT_RIG}, and the command"
        " says so).",
    ),
    compensation: str = typer.Option(
        "auto",
        "--compensation",
        help="Delay compensation: auto (model; off with C2 = 1), model (the interface force"
        " predicted ahead from the models' state), extrapolation (cubic), off.",
    ),
    delay: float = number_option(
        None,
        "--delay",
        within=ranges.DELAY,
        help="Delay to compensate, s (default the compensated loop's own at the modes).",
    ),
    added_delay: float = number_option(
        0.0,
        "--added-delay",
        within=ranges.DELAY,
        help="Leave this much of the delay uncompensated, s (a stability sweep).",
    ),
    scale: float = number_option(
        None,
        "--scale",
        within=ranges.SCALE,
        help="Factor on the record's accelerations (default the substructure file's).",
    ),
    limit_use: float = number_option(
        None,
        "--limit-use",
        within=ranges.FRACTION,
        help="Scale the record so that its tightest predicted rig limit is this fraction used.",
    ),
    duration: float = number_option(
        None, "--duration", within=ranges.DURATION, help="Play only the record's first seconds."
    ),
    tail: float = number_option(
        2.0, "--tail", within=ranges.DURATION, help="Quiet time after the record, s."
    ),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the sensor noise."),
    noise: bool = typer.Option(
        True, "--noise/--no-noise", help="White sensor noise (the ADCs quantise either way)."
    ),
    nonlinear: bool = typer.Option(False, "--nonlinear", help="The rig's nonlinear hydraulics."),
    log: Path = typer.Option(
        None, "--log", help="Score this logged hybrid test instead of running one."
    ),
    channel_map: Path = typer.Option(None, "--map", help="Channel map of --log."),
    integrator: Path = typer.Option(
        None,
        "--integrator",
        help="With --log: the integrator the controller ran (integrator.json), to replay the"
        " numerical DOFs the log lacks.",
    ),
    out: Path = typer.Option(
        None,
        "--out",
        "-o",
        help="Directory for hybrid.json, hybrid.mcap and the integrator (default hybrid/); with"
        " --log, the result file (default none).",
    ),
    force: bool = typer.Option(
        False, "--force", help="Run a test predicted unstable; replace existing files."
    ),
    json_out: bool = typer.Option(False, "--json", help="Print a machine-readable summary."),
) -> None:
    """Run a real-time hybrid simulation on the simulated rig (force-based substructuring),
    or score a logged one.

    Exit status: 0 run (or scored); 1 refused, predicted unstable (--force runs it), or
    stopped by the interlock (still logged and scored); 2 bad input.
    """
    from forcetune.errors import InputError

    if log is not None:
        if coeffs is not None or rig is not None:
            raise InputError("--log scores a logged test: --coeffs and --rig are for a run")
        _score(log, substructure, model, channel_map, integrator, scale, duration, out, force,
               json_out)  # fmt: skip
        return
    if channel_map is not None or integrator is not None:
        raise InputError("--map and --integrator go with --log")
    if coeffs is None:
        raise InputError("a hybrid test needs the compensator it runs (--coeffs coeffs.json)")
    if substructure is None:
        raise InputError("name the numerical substructure (a file, or three-storey-frame)")
    from forcetune.hybrid.plan import HybridOptions
    from forcetune.pipeline.hybrid import STEPS
    from forcetune.pipeline.hybrid import hybrid as run_hybrid

    default_rig = rig is None
    options = HybridOptions(
        compensation=compensation, delay_s=delay, added_delay_s=added_delay, scale=scale,
        limit_use=limit_use, duration_s=duration, tail_s=tail,
    )  # fmt: skip
    with progress_display(STEPS, json_out=json_out) as progress:
        result = run_hybrid(
            substructure, model=model, coefficients=coeffs,
            rig=DEFAULT_RIG if default_rig else rig, out_dir=out or Path("hybrid"),
            options=options, seed=seed, noise=noise, nonlinear=nonlinear, force=force,
            progress=progress,
        )  # fmt: skip
    s = result.summary() | {"rig_given": not default_rig}
    if json_out:
        print_json(s)
    else:
        _report(s, default_rig)
    if result.stopped:
        print(f"forcetune: {s['run']['interlock']}", file=sys.stderr)
        raise typer.Exit(1)


def _report(s: dict[str, Any], default_rig: bool) -> None:
    run, rec, sub = s["run"], s["record"], s["substructure"]
    chosen = " (the default rig: no --rig given)" if default_rig else ""
    typer.echo(
        f"hybrid test of {sub['name']} ({sub['dofs']} numerical DOFs, interface"
        f" {sub['interface_label']}) on {run['rig']}{chosen} ({run['model']} simulator):"
        f" {rec['file']} x {rec['scale']:.4g} (PGA {rec['peak_g']:.3g} g), {run['duration_s']:.2f}"
        f" s in {run['wall_s']:.2f} s ({run['realtime_factor']:.0f}x real time)"
    )
    typer.echo(f"delay compensation: {s['compensation']['description']}")
    _stability(s["stability"])
    for note in s["notes"]:
        typer.echo(f"note: {note}")
    scores_table({k: v for k, v in s["scores"].items() if k in ("identified", "truth")})
    typer.echo(
        "J2, J3: f against f_des (the designed delay is in them; J2 after J1 removes it);"
        " coupling: f against the interface force the numerical model needs at that instant;"
        " J4-J9: storey displacements against the reference (the whole structure solved"
        " numerically, physical storey as identified / as the simulator's truth)"
    )
    if run["stopped"]:
        typer.echo(f"STOPPED at {run['stopped_at_s']:.3f} s: {run['interlock']}")
    for w in s["warnings"]:
        typer.echo(f"warning: {w}")
    for f in s["files"].values():
        typer.echo(f"wrote {f}")


def _score(
    log, substructure, model, channel_map, integrator, scale, duration, out, force, json_out
) -> None:
    from forcetune.pipeline.hybrid import STEPS, score_log

    with progress_display(STEPS, json_out=json_out) as progress:
        result = score_log(
            log, substructure, model=model, channel_map=channel_map, integrator=integrator,
            scale=scale, duration_s=duration, out=out, force=force, progress=progress,
        )  # fmt: skip
    s = result.summary()
    if json_out:
        print_json(s)
        return
    sub = s["substructure"]
    how = "replayed through the integrator" if s["replayed"] else "as logged"
    typer.echo(
        f"logged hybrid test {log}: {sub['name']} ({sub['dofs']} numerical DOFs), numerical"
        f" DOFs {how}, {s['scores']['samples']} samples"
    )
    if s["replay_mismatch_N"] is not None:
        typer.echo(f"integrator replay: f_des within {s['replay_mismatch_N']:.3g} N of the log")
    for note in s["notes"]:
        typer.echo(f"note: {note}")
    scores_table({k: v for k, v in s["scores"].items() if k in ("identified", "truth")})
    for w in s["warnings"]:
        typer.echo(f"warning: {w}")
    for f in s["files"].values():
        typer.echo(f"wrote {f}")
