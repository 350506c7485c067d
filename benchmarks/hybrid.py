"""Real-time hybrid simulation (issue 21): the targets, side by side in one run.

1. **The bundled frame on paper-case1** (the demo's chain: excite -> simulate -> identify ->
   tune with today's default design), the bundled record scaled so its tightest predicted
   rig limit is half used (``--limit-use 0.5``), run on the simulator (sensor noise on):
   tuned + delay compensation, tuned without it, and ``C2 = 1``; J1-J9 against the
   reference with the physical storey as identified and as the simulator's truth, next to
   the targets (J4 <= 2 %, J5 <= 3 %, J6-J9 <= 2 % / 3 % against the identified; 5 % / 8 %
   against the truth).  Also the delay compensation's variants: the designed delay
   instead of the loop's own at the modes, the model-free cubic extrapolation, and
   today's predictive design.
2. **The stability prediction checked on the simulator**: the delay left uncompensated
   swept around its predicted critical value (the coupled loop's analysis from the
   identified models), each run a short stretch of the record then 40 s of free response
   without sensor noise, whose growth rate (the least-squares slope of the log of the
   response's 2 s RMS) changes sign at the simulator's critical value.
3. **Real time**: the C step of a 10-DOF substructure (a ten-storey frame, the delay
   compensation on), compiled with ``cc -O2``, timed over 10^6 steps; the Python step of
   the same; and the Python hybrid runs' real-time factors.
4. **Every bundled rig and one unlike them** (``data/rig-controller-rig.toml``: a 4000 /
   1000 Hz controller, and a frame scaled to each rig's own storey): the chain through
   the hybrid test, its outcome (J4-J9, or the refusal it ends with and why).

Run: ``python benchmarks/hybrid.py [--seed 0] [--parts 1234]`` (about 10 min on the shared
2-core machine).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from forcetune.compensator import c2_one
from forcetune.errors import InputError, Refused
from forcetune.hybrid.controller import Compensation, hybrid_step
from forcetune.hybrid.export import c_header
from forcetune.hybrid.file import parse_substructure
from forcetune.hybrid.plan import HybridOptions
from forcetune.logs import read_log
from forcetune.pipeline.demo import demo, output_paths
from forcetune.pipeline.hybrid import hybrid
from forcetune.pipeline.tune import TuneOptions, tune
from forcetune.rig import load_rig

RIGS = ("paper-case1", "paper-case2", "peaking-loop", "lagging-loop", "rths-benchmark",
        "stiff-spring")  # fmt: skip
UNLIKE = Path(__file__).resolve().parent.parent / "data" / "rig-controller-rig.toml"
TARGETS = {"identified": (0.02, 0.03), "truth": (0.05, 0.08)}
J_ROWS = ("J1", "J2", "J3", "J4", "J5", "J6", "J7", "J8", "J9")
FRAME = "three-storey-frame"


def _pct(v: float) -> str:
    return f"{100 * v:.3f} %" if math.isfinite(v) else "-"


def _table(rows: list[list[str]], header: list[str]) -> None:
    text = [header, *rows]
    w = [max(len(r[i]) for r in text) for i in range(len(header))]
    for i, r in enumerate(text):
        print("  " + "  ".join(c.ljust(w[j]) for j, c in enumerate(r)))
        if i == 0:
            print("  " + "  ".join("-" * x for x in w))


def chain(rig, work: Path, seed: int, substructure) -> tuple[Path, Path, list[str]]:
    """The demo's chain up to tune on ``rig`` (its model and coefficient files), no
    verify runs beyond the demo's own; where tune refuses, ``--force``."""
    files = output_paths(work)
    notes: list[str] = []
    try:
        result = demo(rig, work, seed=seed, write_report=False, history=None,
                      substructure=substructure)  # fmt: skip
        notes += result.notes
    except (Refused, InputError) as exc:
        if not files["model"].is_file():
            raise
        notes.append(f"demo stopped: {exc}")
        try:
            tune(files["model"], files["coefficients"], rig=rig, replace=True)
        except Refused as refusal:
            notes.append(f"tune refused: {refusal}; written with --force")
            tune(files["model"], files["coefficients"], rig=rig, force=True)
    return files["model"], files["coefficients"], notes


def j_cells(result, ref: str) -> list[str]:
    s = result.summary()
    j = s["scores"][ref]["J"]
    return [f"{j['J1']:.3f}"] + [_pct(j[k]) for k in J_ROWS[1:]]


def main_table(model: Path, coeffs: Path, work: Path, seed: int) -> dict:
    """Part 1: the three runs, and the compensation's variants."""
    rig = load_rig("paper-case1")
    from forcetune.sysid.model import load_model

    k_lc = load_model(model).compliance.k_lc
    base = HybridOptions(limit_use=0.5)
    runs = {}
    cases = {
        "tuned + delay compensation": (coeffs, base, False),
        "tuned, no delay compensation": (coeffs, HybridOptions(limit_use=0.5, compensation="off"), True),
        "C2 = 1": (None, base, True),
    }  # fmt: skip
    c2 = c2_one(k_lc, rig.controller.outer_rate_hz)
    for i, (name, (c, opts, forced)) in enumerate(cases.items()):
        out = work / f"run-{i}"
        try:
            runs[name] = hybrid(FRAME, model=model, coefficients=c or c2, rig=rig, out_dir=out,
                                options=opts, seed=seed + 10, force=forced)  # fmt: skip
        except Refused as exc:
            print(f"  {name}: {exc}")
    first = next(iter(runs.values()))
    rec = first.plan.record
    st = first.plan.stability
    print(
        f"\n1. {FRAME} on paper-case1 under {rec.source['file']} x {rec.scale:.4g} (PGA"
        f" {rec.peak / 9.80665:.3g} g, {rec.duration_s:.1f} s incl. the tail), record at"
        f" {100 * base.limit_use:g} % of the tightest rig limit; designed delay"
        f" {1e3 * first.plan.coefficients.delay['designed_delay_s']:.3f} ms"
    )
    print(
        f"   coupled loop (identified models, tuned + compensation): stable={st.stable},"
        f" critical added delay {1e3 * st.critical_added_delay_s:.3g} ms, uncompensated part"
        f" {1e3 * st.critical_uncompensated_s:.3g} ms, least distance to -1"
        f" {st.stability_margin:.3g}, drift ranges stable={st.stable_within_ranges}"
    )
    for name, r in runs.items():
        s = r.plan.stability
        print(
            f"   {name}: predicted {'stable' if s.stable and s.stable_within_ranges else 'UNSTABLE'}"
            f" ({s.reason() or 'margin ' + format(s.stability_margin, '.3g')});"
            f" run {'STOPPED: ' + r.run.result.interlock.message if r.stopped else 'to the end'},"
            f" {r.run.result.realtime_factor:.0f}x real time"
        )
    for ref in ("identified", "truth"):
        lo, hi = TARGETS[ref]
        print(f"\n   against the reference, physical storey as {ref} (targets: J4, J6, J7 <="
              f" {100 * lo:g} %, J5, J8, J9 <= {100 * hi:g} %)")  # fmt: skip
        cols = list(runs)
        rows = [[k, *(j_cells(runs[c], ref)[i] for c in cols)] for i, k in enumerate(J_ROWS)]
        rows.append(["J2 after J1", *(_pct(runs[c].summary()["scores"][ref]["J2_aligned"]) for c in cols)])
        rows.append(["coupling f-f_int", *(_pct(runs[c].summary()["scores"][ref]["coupling_rms_error"]) for c in cols)])
        _table(rows, ["", *cols])
    # the compensation's variants, tuned design
    variants = {
        "loop's delay at the modes (default)": base,
        "designed delay": HybridOptions(limit_use=0.5, delay_s=first.plan.coefficients.delay["designed_delay_s"]),
        "cubic extrapolation": HybridOptions(limit_use=0.5, compensation="extrapolation"),
    }  # fmt: skip
    predictive = work / "coeffs-predictive.json"
    tune(model, predictive, options=TuneOptions(form="predictive"), rig=rig, force=True)
    designs = {name: coeffs for name in variants}
    for name, opts in (("predictive design, loop's delay", base),
                       ("predictive design, designed delay", None)):  # fmt: skip
        variants[name] = opts
        designs[name] = predictive
    rows = []
    for i, (name, opts) in enumerate(variants.items()):
        if opts is None:
            from forcetune.compensator import load_coefficients

            designed = load_coefficients(predictive).delay["designed_delay_s"]
            opts = HybridOptions(limit_use=0.5, delay_s=designed)
        r = runs["tuned + delay compensation"] if i == 0 else hybrid(
            FRAME, model=model, coefficients=designs[name], rig=rig,
            out_dir=work / f"variant-{i}", options=opts, seed=seed + 10, force=True)  # fmt: skip
        j = r.summary()["scores"]["identified"]
        rows.append([name, f"{1e3 * r.plan.step.compensation.delay_s:.4f} ms",
                     *(_pct(j["J"][k]) for k in ("J4", "J5", "J6", "J7", "J8", "J9")),
                     _pct(j["coupling_rms_error"])])  # fmt: skip
    print("\n   delay compensation variants (tuned design, against the identified reference)")
    _table(rows, ["method", "delay", "J4", "J5", "J6", "J7", "J8", "J9", "coupling"])
    return runs


def growth_rate(x: np.ndarray, fs: float, start_s: float, window_s: float = 2.0) -> float:
    """Least-squares slope of ``ln`` of the 2 s RMS of ``x`` after ``start_s``, 1/s."""
    a = int(start_s * fs)
    w = int(window_s * fs)
    seg = x[a:]
    n = seg.size // w
    rms = np.sqrt(np.mean(seg[: n * w].reshape(n, w) ** 2, axis=1))
    t = (np.arange(n) + 0.5) * window_s
    ok = rms > 0
    return float(np.polyfit(t[ok], np.log(rms[ok]), 1)[0])


def sweep(model: Path, coeffs: Path, work: Path, seed: int) -> None:
    """Part 2: the uncompensated part of the delay swept on the simulator."""
    rig = load_rig("paper-case1")
    probe = hybrid(FRAME, model=model, coefficients=coeffs, rig=rig, out_dir=work / "probe",
                   options=HybridOptions(limit_use=0.5, duration_s=2.0, tail_s=0.5),
                   seed=seed)  # fmt: skip
    crit = probe.plan.stability.critical_uncompensated_s
    pure = probe.plan.stability.critical_added_delay_s
    factors = (0.8, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2)
    rates = []
    for i, f in enumerate(factors):
        opts = HybridOptions(limit_use=0.5, duration_s=6.0, tail_s=40.0, added_delay_s=f * crit)
        r = hybrid(FRAME, model=model, coefficients=coeffs, rig=rig, out_dir=work / f"sweep-{i}",
                   options=opts, seed=seed, noise=False, force=True)  # fmt: skip
        x = read_log(r.files["log"]).signal("x_st").values
        rate = growth_rate(x, rig.controller.outer_rate_hz, 8.0)
        rates.append(rate)
        print(f"   added delay {1e3 * f * crit:.3f} ms ({f:.2f} x predicted): growth rate"
              f" {rate:+.4f} 1/s{' (interlock stop)' if r.stopped else ''}")  # fmt: skip
    rates = np.array(rates)
    d = np.array(factors) * crit
    cross = None
    for k in range(len(d) - 1):
        if rates[k] < 0 <= rates[k + 1]:
            cross = d[k] + (d[k + 1] - d[k]) * (-rates[k]) / (rates[k + 1] - rates[k])
            break
    print(
        f"\n2. stability prediction: predicted critical uncompensated delay {1e3 * crit:.3f} ms"
        f" (critical added pure delay {1e3 * pure:.3f} ms); simulator: "
        + ("no sign change in the sweep" if cross is None else
           f"{1e3 * cross:.3f} ms, {100 * (cross / crit - 1):+.1f} % of the prediction (target 10 %)")
    )  # fmt: skip


TIMING_C = r"""#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "step.h"
int main(void) {
    int n = 1000000, pad = forcetune_hybrid_LOOKAHEAD_PAD;
    double *a = malloc((n + pad) * sizeof(double)), *x = malloc(n * sizeof(double));
    unsigned s = 1;
    for (int k = 0; k < n + pad; k++) { s = s * 1103515245u + 12345u; a[k] = ((s >> 8) % 2000 - 1000) * 1e-3; }
    for (int k = 0; k < n; k++) { s = s * 1103515245u + 12345u; x[k] = ((s >> 8) % 2000 - 1000) * 1e-6; }
    forcetune_hybrid_state st; forcetune_hybrid_reset(&st);
    struct timespec t0, t1; double acc = 0.0;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (int k = 0; k < n; k++) acc += forcetune_hybrid_step(&st, x[k], &a[k]);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double us = ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) * 1e-3 / n;
    printf("%.4f %g\n", us, acc);
    return 0;
}
"""


def ten_storeys() -> str:
    """A ten-storey frame as matrices (masses 50 kg, storeys 30 kN/m, 2 % Rayleigh)."""
    n = 10
    k = 30000.0
    kk = np.zeros((n, n))
    for j in range(n):
        if j + 1 < n:
            kk[j, j] += k
            kk[j + 1, j + 1] += k
            kk[j, j + 1] -= k
            kk[j + 1, j] -= k
    rows = lambda a: "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in r) + "]" for r in a) + "]"  # noqa: E731
    return (
        'format = "forcetune.substructure/1"\nname = "ten-storey-frame"\n[matrices]\n'
        f"mass_kg = {rows(np.eye(n) * 50.0)}\nstiffness_n_per_m = {rows(kk)}\n"
        "[interface]\ndof = 1\nstiffness_n_per_m = 30000.0\n"
        '[damping]\nkind = "modal"\nratios = 0.02\n'
    )


def real_time(runs: dict, work: Path) -> None:
    """Part 3: the C step's time per sample, the Python step's, the runs' real-time factor."""
    sub = parse_substructure(ten_storeys(), "ten-storey-frame.toml")
    step = hybrid_step(sub, (77.1, 29.0, 27320.0), 77.1, 1 / 1024, Compensation("model", 0.007))
    print(f"\n3. real time: a {sub.n}-DOF substructure, state of {step.state_size} numbers,"
          f" {step.lookahead} ground samples ahead (delay compensation 7 ms)")  # fmt: skip
    cc = shutil.which("cc")
    if cc is None:
        print("   no C compiler: the C step is not timed")
    else:
        d = work / "c"
        d.mkdir(exist_ok=True)
        (d / "step.h").write_text(c_header(step))
        (d / "t.c").write_text(TIMING_C.replace("forcetune_hybrid_LOOKAHEAD_PAD", str(step.lookahead + 1)))
        subprocess.run([cc, "-O2", "-o", str(d / "t"), str(d / "t.c")], check=True)
        times = [float(subprocess.run([str(d / "t")], capture_output=True, text=True,
                                      check=True).stdout.split()[0]) for _ in range(3)]  # fmt: skip
        print(f"   C step (cc -O2): {min(times):.3f} us per step (median {np.median(times):.3f};"
              " target 10 us)")  # fmt: skip
    s = step.new_state()
    a = [0.1] * (step.lookahead + 1)
    t0 = time.perf_counter()
    for _ in range(2000):
        step.step(s, 1e-4, a)
    py = (time.perf_counter() - t0) / 2000
    print(f"   Python step of the same: {1e6 * py:.1f} us per step ({1 / (py * 1024):.1f}x real"
          " time at 1024 Hz, the step alone)")  # fmt: skip
    for name, r in runs.items():
        res = r.run.result
        print(f"   Python hybrid run on the simulator, {name}: {res.duration_s:.1f} s in"
              f" {res.wall_s:.2f} s, {res.realtime_factor:.0f}x real time (target 10x)")  # fmt: skip


def scaled_frame(rig) -> str:
    """The bundled frame with its storeys scaled to ``rig``'s structure (its masses by
    m_st / 77.1 kg, stiffnesses by k_st / 27.32 kN/m: the same modes relative to it)."""
    st = rig.structure
    fm, fk = st.m_st / 77.1, st.k_st / 27320.0
    return (
        'format = "forcetune.substructure/1"\n'
        f'name = "frame-on-{rig.name}"\n[storeys]\n'
        f"masses_kg = [{60.0 * fm!r}, {45.0 * fm!r}]\n"
        f"stiffnesses_n_per_m = [{24000.0 * fk!r}, {16000.0 * fk!r}]\n"
        '[damping]\nkind = "modal"\nratios = 0.02\n'
    )


def run_on(rig, frame, model, coeffs, out, opts, seed) -> tuple[str, str]:
    """A hybrid test of ``frame`` on ``rig`` (forced where refused): its outcome, its modes."""
    prefix = ""
    try:
        r = hybrid(frame, model=model, coefficients=coeffs, rig=rig, out_dir=out, options=opts,
                   seed=seed)  # fmt: skip
    except Refused as exc:
        prefix = f"hybrid refused (exit 1): {exc}; with --force: "
        r = hybrid(frame, model=model, coefficients=coeffs, rig=rig, out_dir=out, options=opts,
                   seed=seed, force=True)  # fmt: skip
    j = r.summary()["scores"]["identified"]["J"]
    stop = f"STOPPED at {r.evaluation.stopped_at_s:.1f} s by the interlock, " if r.stopped else "ran, "
    text = prefix + stop + ", ".join(f"{k} {100 * j[k]:.2f} %" for k in ("J4", "J5", "J6", "J8"))
    left = r.plan.stability.rig_unstable_corners
    if left:
        text += (f" ({len(left)} of {len(r.plan.stability.corners)} drift corners left out:"
                 " the rig's own position loop is unstable there)")  # fmt: skip
    return text, ", ".join(f"{v:.2g}" for v in r.plan.stability.modes_hz)


def every_rig(work: Path, seed: int, rigs: tuple[str, ...]) -> None:
    """Part 4: the hybrid chain on every bundled rig and one unlike them."""
    print("\n4. the hybrid chain on every bundled rig and one unlike them (frame scaled to each"
          " rig's storey; demo chain, tune's default design, record at 50 % of the limits)")  # fmt: skip
    rows = []
    for name in rigs:
        rig = load_rig(name)
        d = work / f"rig-{rig.name}"
        d.mkdir(parents=True, exist_ok=True)
        frame = d / "frame.toml"
        frame.write_text(scaled_frame(rig))
        t0 = time.perf_counter()
        opts = HybridOptions(limit_use=0.5, duration_s=20.0)
        try:
            model, coeffs, notes = chain(rig, d / "chain", seed, None)
            refused = any(n.startswith("tune refused") for n in notes)
            outcome, f = run_on(rig, frame, model, coeffs, d / "default", opts, seed)
            if refused:
                outcome = "tune refused (written with --force); " + outcome
                predictive = d / "predictive.json"
                tune(model, predictive, options=TuneOptions(form="predictive"), rig=rig, force=True)
                more, _ = run_on(rig, frame, model, predictive, d / "predictive", opts, seed)
                outcome += f" | today's predictive design (--form predictive --force): {more}"
        except InputError as exc:
            outcome, f = f"bad input (exit 2): {exc}", "-"
        rows.append([rig.name, f, outcome, f"{time.perf_counter() - t0:.0f} s"])
        print(f"   {rig.name}: {outcome}", flush=True)
    _table(rows, ["rig", "modes (Hz)", "outcome", "wall"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--parts", default="1234", help="Which parts to run (default all: 1234).")
    ap.add_argument("--rigs", nargs="+", default=[*RIGS, str(UNLIKE)], help="Rigs of part 4.")
    args = ap.parse_args()
    print(f"load average before: {os.getloadavg()}")
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        if set(args.parts) & set("123"):
            model, coeffs, notes = chain(load_rig("paper-case1"), work / "chain", args.seed, None)
            for n in notes:
                print(f"  chain: {n}")
        runs = main_table(model, coeffs, work, args.seed) if set(args.parts) & set("13") else {}
        if "2" in args.parts:
            sweep(model, coeffs, work, args.seed)
        if "3" in args.parts:
            real_time(runs, work)
        if "4" in args.parts:
            every_rig(work, args.seed, tuple(args.rigs))
    print(f"\nload average after: {os.getloadavg()}; {time.perf_counter() - t0:.0f} s in all")


if __name__ == "__main__":
    sys.exit(main())
