"""Force histories on paper-case1 with ``--nonlinear``: zero-delay drive, iterated drive,
``C2 = 1`` and the tuned real-time compensator, side by side in one run.

The models come from a simulated position-mode test, exactly as ``forcetune demo``
makes them (:mod:`forcetune.pipeline.demo`'s excite -> simulate -> identify -> tune
steps), not from the rig file.  The history is the bundled record (``kanai-tajimi``:
60 s, PGA 0.35 g, resampled from 200 Hz to the rig's 1024 Hz, effective force on the
identified ``m_st``).  Then, on the nonlinear simulated rig (orifice flow, spool
saturation, seal friction, end stops) with its sensor noise:

1. ``drive``: the zero-delay drive (``x_cmd`` for the inner loop), played once;
2. ``iterate``: that drive iterated on the rig (up to ``--runs`` runs, the zero-delay
   drive first), each run measured and corrected;
3. ``C2 = 1`` and the tuned compensator: the same record (with the same lead and tail)
   played as ``f_des`` in force mode.

For each: J1 (delay), J2 (normalised RMS error) and J3 (normalised peak error) of the
logged force over the record (:func:`forcetune.verify.tracking.tracking_indices`, as
verify scores its random force), J2's part in the band (DC-20 Hz) and above it, and the
noise floor: the J2 the load cell's noise alone scores (1 N RMS against the record's
56 N: 1.8 %; 0.35 % in the band).  Because that floor exceeds the iterated target, each
command is also replayed once on the same rig with the sensors' white noise off (the
ADCs still quantise: 0.09 N RMS), which shows the command's own accuracy.

Targets (issue 12): zero-delay J2 <= 2 % and |J1| <= 0.2 ms; iterated J2 <= 0.5 % in at
most 4 iterations, no iteration worse by more than the noise; ``drive`` and one
``iterate`` step under 5 s for a 60 s record at 1024 Hz (timed in-process and as the
command).

Run: ``python benchmarks/drive.py [--seed 0] [--runs 5]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from forcetune.compensator import c2_one, load_coefficients
from forcetune.drive import force_error
from forcetune.pipeline.drive import make_drive
from forcetune.pipeline.excite import excite
from forcetune.pipeline.identify import identify, read_logs
from forcetune.pipeline.iterate import iterate_simulated
from forcetune.pipeline.simulate import simulate_to_log
from forcetune.pipeline.tune import SpecNotMet, tune
from forcetune.rig import load_rig
from forcetune.simulator import simulate

RIG = "paper-case1"
TARGETS = {
    "drive_j2": 0.02,
    "drive_j1_ms": 0.2,
    "iterated_j2": 0.005,
    "iterations": 4,
    "wall_s": 5.0,
}
FORCETUNE = [sys.executable, "-m", "forcetune"]


def models(work: Path, seed: int) -> tuple[Path, Path]:
    """model.json and coeffs.json as the demo makes them."""
    rig = load_rig(RIG)
    ex = excite(work / "excitation", rig=rig, formats=("csv",), seed=seed)
    run = simulate_to_log(work / "position.mcap", rig=rig, excitation=ex.excitation, seed=seed + 1)
    identify(read_logs([run.path]), out=work / "model.json")
    kw = dict(rig=rig, seed=seed, baseline_out=work / "coeffs-c2one.json", header=work / "coeffs.h")
    try:
        tune(work / "model.json", work / "coeffs.json", **kw)
    except SpecNotMet as exc:  # as the demo does: tune over the band the rig can track
        tune(
            work / "model.json",
            work / "coeffs.json",
            band_hz=exc.attainability.attainable_band_hz,
            **kw,
        )
    return work / "model.json", work / "coeffs.json"


def score(force, drive, noise_rms=None):
    rec = drive.layout.record_slice
    return force_error(
        force[rec], drive.record, drive.sample_rate_hz, drive.band.f_hi_hz, noise_rms
    )


def played(rig, signal, mode, seed, coefficients=None, noise=True):
    sim = simulate(
        rig, signal, mode=mode, coefficients=coefficients, seed=seed, noise=noise, nonlinear=True
    )
    if sim.interlock is not None:
        raise SystemExit(f"interlock: {sim.interlock.message}")
    return sim.log.aligned(["f"])[2][0]


def row(label, noisy, quiet, note=""):
    i, q = noisy.indices, quiet.indices
    return (
        f"  {label:28s} {i.delay_ms:+8.3f} {100 * i.nrms_error:7.3f} {100 * noisy.in_band:8.3f}"
        f" {100 * noisy.out_of_band:8.3f} {100 * i.peak_error:7.3f} | {q.delay_ms:+8.3f}"
        f" {100 * q.nrms_error:7.3f} {100 * quiet.in_band:8.3f} {100 * q.peak_error:7.3f}  {note}"
    )


def timed_command(args: list[str]) -> float:
    t0 = time.perf_counter()
    r = subprocess.run([*FORCETUNE, *args], capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"forcetune {' '.join(args)} failed: {r.stderr.strip()}")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--runs", type=int, default=5, help="runs of the iterated drive (zero-delay first)"
    )
    args = ap.parse_args()
    load0 = os.getloadavg()
    rig = load_rig(RIG)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        t0 = time.perf_counter()
        model, coeffs = models(work, args.seed)
        print(
            f"{RIG}: models identified from a simulated position test in {time.perf_counter() - t0:.1f} s"
        )
        made = make_drive("kanai-tajimi", work / "drive", model=model, rig=rig)
        h = made.history
        print(
            f"record: {h.source['file']}, {h.duration_s:g} s at {h.sample_rate_hz:g} Hz (from"
            f" {h.source['native_rate_hz']:g} Hz), f_des RMS {h.rms:.2f} N, peak {h.peak:.1f} N"
            f" on m = {h.mass_kg:.4g} kg; drive {made.drive.layout.samples / h.sample_rate_hz:.1f} s"
        )
        worst = min(made.drive.limits, key=lambda p: p.margin)
        print(f"  tightest limit: {worst.describe()}")
        t_cli_drive = timed_command(["drive", "kanai-tajimi", "--model", str(model), "--rig", RIG,
                                     "--out", str(work / "drive-cli")])  # fmt: skip
        it = iterate_simulated(work / "drive", work / "iterate", rig=rig, runs=args.runs,
                               nonlinear=True, seed=args.seed + 10)  # fmt: skip
        first_log = it.logs[0]
        t_cli_start = min(timed_command(["--version"]) for _ in range(2))
        t_cli_iter = timed_command(["iterate", str(work / "drive"), str(first_log), "--out",
                                    str(work / "next-cli")])  # fmt: skip
        drive0 = made.drive
        runs = [(s.drive, s.run) for s in it.steps]
        best_k = it.best - it.first_iteration
        best_drive = runs[best_k][0]
        tuned = load_coefficients(coeffs)
        baseline = c2_one(tuned.model["compliance"]["k_lc"], rig.controller.outer_rate_hz)
        s = args.seed + 100
        results = []
        for k, (d, run) in enumerate(runs):
            quiet = score(played(rig, d.signal, "position", s + k, noise=False), d)
            results.append(
                (f"iteration {d.iteration}" + (" (zero-delay)" if k == 0 else ""), run.error, quiet)
            )
        sigma = runs[0][1].noise_rms
        for label, c in (("C2 = 1", baseline), ("tuned compensator", tuned)):
            noisy = score(played(rig, drive0.f_target, "force", s + 50, c), drive0, sigma)
            quiet = score(played(rig, drive0.f_target, "force", s + 51, c, noise=False), drive0)
            results.append((label, noisy, quiet))
    load1 = os.getloadavg()
    print()
    head = "  {:28s} {:>8s} {:>7s} {:>8s} {:>8s} {:>7s} | {:>8s} {:>7s} {:>8s} {:>7s}"
    print(
        "  " + " " * 28 + " measured force (sensor noise on)            | replayed, white noise off"
    )
    print(
        head.format(
            "", "J1 ms", "J2 %", "in band", "outside", "J3 %", "J1 ms", "J2 %", "in band", "J3 %"
        )
    )
    for (label, noisy, quiet), step in zip(results, [*it.steps, None, None], strict=False):
        note = step.verdict.reason if step is not None else ""
        print(row(label, noisy, quiet, note))
    floor = runs[0][1].error
    print(
        f"  noise floor (load cell {sigma:.3g} N RMS, estimated above the roll-off): J2"
        f" {100 * floor.noise_floor:.3f} %, in band {100 * floor.noise_floor_in_band:.3f} %"
    )
    print(f"  verdict: {it.verdict}")
    zero, best = results[0], results[best_k]
    in_band = [r.error.in_band for _, r in runs]
    floors = [r.error.noise_floor_in_band for _, r in runs]
    never_worse = all(
        b * b <= a * a + n * n for a, b, n in zip(in_band, in_band[1:], floors[1:], strict=False)
    )
    print()
    print("targets (issue 12):")
    z = zero[1]
    print(f"  zero-delay  J2 {100 * z.j2:.3f} % (measured; replayed quiet {100 * zero[2].j2:.3f} %)"
          f" <= 2 %: {z.j2 <= TARGETS['drive_j2']};  |J1| {abs(z.indices.delay_ms):.3f} ms <= 0.2 ms:"
          f" {abs(z.indices.delay_ms) <= TARGETS['drive_j1_ms']}")  # fmt: skip
    b = best[1]
    print(f"  iterated    best is iteration {best_drive.iteration}: J2 measured {100 * b.j2:.3f} % (noise"
          f" floor {100 * b.noise_floor:.3f} %), in band {100 * b.in_band:.3f} % (floor"
          f" {100 * b.noise_floor_in_band:.3f} %), replayed quiet {100 * best[2].j2:.3f} %; <= 0.5 %:"
          f" measured {b.j2 <= 0.005}, in band {b.in_band <= 0.005}, quiet {best[2].j2 <= 0.005};"
          f" iterations {best_drive.iteration} <= 4: {best_drive.iteration <= 4}; never worse by more"
          f" than the noise: {never_worse}")  # fmt: skip
    print(f"  timing      drive: stage {made.wall_s:.2f} s (computation {made.compute_s:.2f} s), command"
          f" {t_cli_drive:.2f} s; iterate step: stage {', '.join(f'{x:.2f}' for x in it.step_s)} s,"
          f" command {t_cli_iter:.2f} s (target 5 s); the command line's start-up alone (forcetune"
          f" --version, best of 2) {t_cli_start:.2f} s")  # fmt: skip
    print(f"  machine     {os.cpu_count()} cores, load average {load0[0]:.2f} at the start, {load1[0]:.2f}"
          f" at the end (1-minute)")  # fmt: skip


if __name__ == "__main__":
    main()
