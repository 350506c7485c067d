"""``forcetune demo``: the whole method on a bundled rig, with progress and a summary."""

from __future__ import annotations

from pathlib import Path

import typer

from forcetune import ranges
from forcetune.cli.common import file_roles, handle_errors, print_json, print_table
from forcetune.cli.progress import progress_display
from forcetune.cli.strict import number_option
from forcetune.compensator.prediction import Spec
from forcetune.pipeline.demo import STEPS
from forcetune.pipeline.demo import demo as run_demo
from forcetune.rig import DEFAULT_RIG
from forcetune.sysid import delay_names as dn


def _fmt(value: float, unit: str) -> str:
    if unit == "s":
        return f"{1e3 * value:.4f} ms"
    return f"{value:.6g} {unit}".rstrip()


def _hybrid_table(hy: dict) -> None:
    rec, run = hy["record"], hy["run"]
    typer.echo(
        f"\nHybrid simulation: {hy['substructure']} under {rec['file']} x {rec['scale']:.3g}"
        f" (PGA {rec['peak_g']:.3g} g, {run['duration_s']:.1f} s, {run['realtime_factor']:.0f}x"
        f" real time); {hy['compensation']}"
    )
    st = hy["stability"]
    crit = st["critical_added_delay_s"]
    typer.echo(
        f"  coupled loop predicted {'stable' if st['stable'] else 'UNSTABLE'}, critical added"
        f" delay {'-' if crit is None else f'{1e3 * crit:.3g} ms'}, least distance to -1"
        f" {st['stability_margin']:.3g}"
        + ("" if not run["stopped"] else f"; STOPPED: {run['interlock']}")
    )
    refs = list(hy["J"])
    names = list(hy["J"][refs[0]])
    rows = []
    for k in names:
        meaning = hy["criteria"][k]
        cells = [f"{hy['J'][r][k]:.3f}" if k == "J1" else f"{100 * hy['J'][r][k]:.3f} %" for r in refs]
        rows.append([k, meaning, *cells])
    print_table(rows, header=["", "criterion", *(f"vs reference ({r})" for r in refs)])


#: The force-tracking table's columns: J2 after J1 first, then J1 and the raw J2 (which
#: holds the designed delay), as ``verify`` and the report show them.
_TRACKING_COLUMNS = (
    ("|f/f_des| min - max", lambda d: f"{d['magnitude_min']:.4f} - {d['magnitude_max']:.4f}"),
    ("phase err, deg", lambda d: f"{d['phase_error_max_deg']:.2f}"),
    ("J2 after J1", lambda d: f"{100 * d['nrms_error_aligned']:.1f} %"),
    ("J1, ms", lambda d: f"{d['delay_ms']:.3f}"),
    ("J2 raw (delay in it)", lambda d: f"{100 * d['nrms_error']:.1f} %"),
    ("verdict", lambda d: "PASS" if d["pass"] else "FAIL"),
)


def _tracking_table(ft: dict) -> None:
    """The compensated and ``C2 = 1`` rows of the summary's ``force_tracking``."""
    rows = [
        [name, *(cell(ft[key]) for _, cell in _TRACKING_COLUMNS)]
        for name, key in (("compensated (tuned)", "compensated"), ("C2 = 1 (uncompensated)", "baseline"))
    ]
    print_table(rows, header=["compensator", *(h for h, _ in _TRACKING_COLUMNS)])


@handle_errors
@file_roles(reads=("rig",), writes=("out",))
def demo(
    rig: str = typer.Option(DEFAULT_RIG, "--rig", help="Bundled rig name or rig file."),
    out: Path = typer.Option(
        Path("forcetune-demo"), "--out", "-o", help="Directory for the artefacts."
    ),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the excitations and sensor noise."),
    magnitude_tol: float = number_option(
        None,
        "--magnitude-tol",
        within=ranges.FRACTION,
        help="Allowed | |f/f_des| - 1 | (default: the rig's target, else 0.02).",
    ),
    phase_tol: float = number_option(
        None,
        "--phase-tol",
        within=ranges.PHASE,
        help="Allowed phase error vs the designed delay, deg (default: the rig's target, else 3).",
    ),
    no_report: bool = typer.Option(False, "--no-report", help="Skip the HTML report."),
    force: bool = typer.Option(False, "--force", help="Replace the artefacts of an earlier demo."),
    json_out: bool = typer.Option(False, "--json", help="Print a machine-readable summary."),
) -> None:
    """The whole chain on the simulator: excite, simulate, identify, tune, verify, report.

    Exit status: 0 when force control passes its spec, 1 when it does not, 2 bad input.
    """
    spec = None
    if magnitude_tol is not None or phase_tol is not None:
        spec = Spec(magnitude_tol if magnitude_tol is not None else 0.02,
                    phase_tol if phase_tol is not None else 3.0)  # fmt: skip
    with progress_display(STEPS, json_out=json_out) as update:
        if update is None and not json_out:  # not a terminal: one line per step

            def update(step: str, event: str) -> None:
                if event == "start":
                    typer.echo(f"{step}: {STEPS[step]} ...", err=True)

        result = run_demo(
            rig, out, seed=seed, spec=spec, write_report=not no_report, force=force,
            progress=update,
        )  # fmt: skip
    summary = result.summary()
    if json_out:
        print_json(summary)
        raise typer.Exit(0 if result.passed else 1)
    label = {"tau_s": f"tau_s ({dn.PHASE_SLOPE_FIT.name})"}
    rows = [
        [label.get(name, name), _fmt(p["true"], p["unit"]), _fmt(p["identified"], p["unit"]),
         f"{_fmt(p['std'], p['unit'])}", f"{100 * p['error']:+.3f} %"]
        for name, p in result.parameters().items()
    ]  # fmt: skip
    typer.echo(f"\nRig {result.rig.name}: identified against the truth")
    print_table(rows, header=["parameter", "true", "identified", "std", "error"])
    ft = summary["force_tracking"]
    band = summary["band_hz"]
    typer.echo(
        f"\nForce tracking f/f_des over {band[0]:g}-{band[1]:g} Hz (spec +-{100 * result.spec.magnitude:g} %,"
        f" +-{result.spec.phase_deg:g} deg of the designed delay {1e3 * ft['designed_delay_s']:.3f} ms)"
    )
    _tracking_table(ft)
    fh = summary.get("force_history")
    if fh:
        src = fh["source"]
        typer.echo(
            f"\nEffective force of {src.get('file', 'the record')} ({fh['duration_s']:g} s, f_des RMS"
            f" {fh['rms_N']:.4g} N): J1-J3 over the record"
        )
        hist_rows = []
        for method, r in fh["runs"].items():
            if r.get("failure"):
                hist_rows.append([method, "-", "-", "-", "-", r["failure"]])
                continue
            it = r.get("iteration")
            hist_rows.append(
                [
                    method + (f" ({it})" if it else ""),
                    f"{100 * r['J2_aligned']:.2f} %",
                    f"{100 * r['J3_aligned']:.2f} %",
                    f"{r['J1_delay_ms']:.3f}",
                    f"{100 * r['J2_nrms_error']:.2f} %",
                    f"{100 * r['J2_in_band']:.2f} %",
                ]
            )
        print_table(
            hist_rows,
            header=["method", "J2 after J1", "J3 after J1", "J1, ms", "J2", "J2 in band"],
        )
        if fh.get("verdict"):
            typer.echo(f"  drive iteration: {fh['verdict']}")
    hy = summary.get("hybrid")
    if hy:
        _hybrid_table(hy)
    for reason in summary["reasons"]:
        typer.echo(f"  fail: {reason}")
    for n in summary["notes"]:
        typer.echo(f"  {n}")  # each names its step (tune: ..., identify: ...)
    for w in summary["warnings"]:
        typer.echo(f"  note: {w}")
    typer.echo("\nArtefacts:")
    for role, path in summary["files"].items():
        typer.echo(f"  {role:24s} {path}")
    steps = ", ".join(f"{k} {v:.1f} s" for k, v in summary["steps_s"].items())
    typer.echo(f"\n{'PASS' if result.passed else 'FAIL'} in {result.wall_s:.1f} s ({steps})")
    raise typer.Exit(0 if result.passed else 1)
