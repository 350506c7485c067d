"""The whole chain on every bundled rig: excite -> simulate -> identify -> tune -> verify.

For the paper rigs ``paper-case1`` and ``paper-case2`` (physics.md section 3), the two
rigs whose inner loop is far from a delay, ``peaking-loop`` (x_p/x_cmd up to 1.19 at
17.4 Hz) and ``lagging-loop`` (0.31 at 20 Hz), and the two of issue 20, ``rths-benchmark``
(the RTHS benchmark's transfer system: a 25.9 ms inner loop carrying its structure's pair)
and ``stiff-spring`` (zeta 0.015 on a spring with k_LC / (c_st w_n) = 15), through
:func:`forcetune.pipeline.demo.demo` (the pipeline functions and the files they write,
exactly as a user would run the commands):

1. ``excite``: the default position multisine (0.5-20 Hz, 8 s period, 2 + 4 periods,
   2 mm peak) checked against the rig's limits;
2. ``simulate``: played in position mode on the simulator (sensor noise on);
3. ``identify``: the model from that log alone;
4. ``tune``: the coefficient file for the target spec, with the rig's outer rate and
   limits (nothing else is taken from the rig file); where the spec cannot be met over
   the band, tune says which band it can be met over and the demo tunes over that one;
5. ``verify``: force tests on the simulator against the target spec.

Where ``tune`` refuses, the demo pulls the lever tune names (force feedback, a softer
spring: the rig's spring changed and the chain run again from the position test, or a
narrower band) and says so; where no lever meets both specs the refusal is printed and the
design is written with ``--force`` over the requested band and verified, so that the
figures of the design tune would write exist for every rig.

Printed side by side for each rig, in the same run: the measured ``|f/f_des|`` and phase
error against the target (paper-case1 and the new rigs: +-2 %, +-3 deg; paper-case2:
+-1 %, +-2 deg), next to the simulator's exact linear response of the same coefficients
and tune's prediction, and next to **today's design** (``--form predictive``: the
predictive form with the inner-loop equaliser where it helps, what ``tune`` wrote before
the robust design; written with ``--force`` where it is refused) tuned from the same model
over the same band and verified the same way; ``C2 = 1``; J1-J3; the worst complex error
``max |f/f_des exp(j w tau_d) - 1|`` over the band (exact linear, both designs); the designed
delay and the costs; the stability margins; and the drift **measured on the rig**: 200
simulator rigs drawn within the stated drift ranges (valve bandwidth +-10 %, transport delay
+-1 inner sample, loop gain +-3 %, k_st and m_st +-1 %, c_st +-20 %;
:func:`forcetune.verify.perturb.perturbed_rigs`) and 200 within twice them, each judged by
the simulator's exact linear force loop (its poles and its ``f/f_des`` at the lines): the
fraction stable, the fraction within the robust spec (+-5 % / 5 deg; target 95 %), and the
rigs whose own position loop is unstable without any outer loop (counted apart: no
compensator is at fault there); and the wall time of ``tune`` against the 30 s target.

``--variants NAME ...`` also runs the chain on those named variants of each rig
(``tests/varied_rigs.py``: a slower or faster valve, more transport delay, a heavier or
lighter structure, less or more damping, a stiffer or softer spring, noisier sensors).

Run: ``python benchmarks/chain.py [--seed 0] [--rigs NAME ...] [--variants NAME ...] [--perturb 0]``
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import numpy as np
from varied_rigs import VARIANTS, varied_rig

from forcetune.compensator.coefficients import Coefficients
from forcetune.compensator.options import TuneOptions
from forcetune.compensator.prediction import Spec, spec_use
from forcetune.errors import InputError, Refused
from forcetune.excitation import load_excitation
from forcetune.pipeline.demo import TARGETS as DEMO_TARGETS
from forcetune.pipeline.demo import demo, output_paths
from forcetune.pipeline.tune import TuneResult, design, tune
from forcetune.pipeline.verify import verify
from forcetune.rig import Rig, load_rig
from forcetune.simulator.inner_loop import lifted_loop
from forcetune.simulator.response import force_frf, force_loop_poles, true_parameters
from forcetune.sysid.model import load_model
from forcetune.verify.band import designed_delay
from forcetune.verify.perturb import perturbed_rigs
from forcetune.verify.result import VerifyResult

RIGS = (
    "paper-case1",
    "paper-case2",
    "peaking-loop",
    "lagging-loop",
    "rths-benchmark",
    "stiff-spring",
)
PAPER = {"paper-case1": "0.80-1.10", "paper-case2": "~1 ('almost ideally one')"}
TUNE_TARGET_S = 30.0
ROBUST_TARGET = 0.95


def _range(d: dict) -> str:
    if d.get("magnitude_min") is None:
        return "not measured"
    return f"{d['magnitude_min']:.4f}-{d['magnitude_max']:.4f}"


def _num(d: dict, key: str, fmt: str, scale: float = 1.0) -> str:
    v = d.get(key)
    return "-" if v is None else format(scale * v, fmt)


def _row(label: str, *cells: str) -> str:
    return f"  {label:36s}" + "".join(f" {c:>22s}" for c in cells)


@dataclass
class ChainRun:
    """What the chain produced on one rig: the demo's, or, where tune refused, the steps
    after the refusal run with ``--force``.

    Attributes
    ----------
    tuned : TuneResult
    verified : VerifyResult
    files : dict of str to Path
        The demo's artefacts by role (:func:`forcetune.pipeline.demo.output_paths`).
    verify_s : float
        Wall time of the verify step, s.
    rig : Rig
        The rig the chain ran on (its spring changed where the demo pulled that lever).
    notes : list of str
        What the demo decided on its own.
    refusal : str or None
        tune's refusal, when the design was written with ``--force``.
    demo_error : str or None
        The line the demo stopped with (where tune refused).
    """

    tuned: TuneResult
    verified: VerifyResult
    files: dict[str, Path]
    verify_s: float
    rig: Rig
    notes: list[str] = field(default_factory=list)
    refusal: str | None = None
    demo_error: str | None = None


def run_chain(rig: Rig, work: Path, seed: int, spec: Spec) -> ChainRun:
    """The demo's chain on ``rig``; where tune refuses, tune ``--force`` and verify."""
    files = output_paths(work)
    try:
        result = demo(rig, work, seed=seed, spec=spec, write_report=False)
    except (Refused, InputError) as exc:
        if not files["model"].is_file() or files["coefficients"].exists():
            raise  # not a refusal of tune
        demo_error = str(exc)
    else:
        return ChainRun(
            result.tuned, result.verified, result.files, result.step_s["verify"], result.rig,
            result.notes,
        )  # fmt: skip
    # The demo identified the model and stopped at tune: what tune says, then --force.
    options = TuneOptions(spec=spec, seed=seed)
    try:
        tune(files["model"], files["coefficients"], options=options, rig=rig)
        raise AssertionError("tune refused in the demo but not on its own")
    except Refused as exc:  # the specs not met and no lever, or an unstable design, ...
        refusal = str(exc)
    tuned = tune(files["model"], files["coefficients"], options=options, rig=rig, force=True)
    t0 = time.perf_counter()
    verified = verify(files["coefficients"], rig, spec=spec, seed=seed + 2)
    return ChainRun(
        tuned, verified, files, time.perf_counter() - t0, rig, refusal=refusal,
        demo_error=demo_error,
    )  # fmt: skip


#: The stated drift ranges on the simulator's rig (tune's defaults,
#: :class:`forcetune.compensator.drift.DriftRanges`), as perturbation ranges.
STATED_DRIFT = {
    "valve_bandwidth": 0.1,
    "transport_delay_samples": 1.0,
    "loop_gain": 0.03,
    "k_st": 0.01,
    "m_st": 0.01,
    "c_st": 0.2,
    "k_lc": 0.0,
}
DRIFT_DRAWS = 200
ROBUST_SPEC = Spec(0.05, 5.0)


@dataclass(frozen=True)
class DriftOnRig:
    """A compensator on simulator rigs drawn within ``factor`` times the stated drift."""

    factor: float
    draws: int
    rig_unstable: int
    stable: int
    within: int

    @property
    def judged(self) -> int:
        return self.draws - self.rig_unstable

    def text(self) -> str:
        own = f", {self.rig_unstable} unstable without any outer loop" if self.rig_unstable else ""
        return (
            f"x{self.factor:g}: stable {self.stable}/{self.judged}, within +-5 %/5 deg"
            f" {self.within}/{self.judged}{own}"
        )


def drift_on_rig(
    rig: Rig, coefficients: Coefficients, f_hz: np.ndarray, factor: float, seed: int
) -> DriftOnRig:
    """``coefficients`` on :data:`DRIFT_DRAWS` simulator rigs within ``factor`` times
    :data:`STATED_DRIFT`, judged by the exact linear force loop."""
    ranges = {k: v * factor for k, v in STATED_DRIFT.items()}
    tau_d = designed_delay(coefficients) or 0.0
    own_bad = stable = within = 0
    for pr in perturbed_rigs(rig, DRIFT_DRAWS, seed, ranges):
        if np.max(np.abs(np.linalg.eigvals(lifted_loop(pr.rig).a))) >= 1.0:
            own_bad += 1
            continue
        if np.max(np.abs(force_loop_poles(pr.rig, coefficients))) >= 1.0:
            continue
        stable += 1
        ratio = force_frf(pr.rig, coefficients, f_hz)["f"]
        within += bool(np.max(spec_use(f_hz, ratio, tau_d, ROBUST_SPEC)) <= 1.0)
    return DriftOnRig(factor, DRIFT_DRAWS, own_bad, stable, within)


def worst_error(rig: Rig, coefficients: Coefficients, f_hz: np.ndarray) -> float:
    """``max |f/f_des exp(j w tau_d) - 1|`` of the simulator's exact linear force loop."""
    tau_d = designed_delay(coefficients) or 0.0
    ratio = force_frf(rig, coefficients, f_hz)["f"]
    return float(np.max(np.abs(ratio * np.exp(2j * np.pi * f_hz * tau_d) - 1.0)))


def chain(rig: Rig, seed: int, perturb: int, work: Path) -> dict:
    name = rig.name
    spec = DEMO_TARGETS.get(name, Spec(0.02, 3.0))
    run = run_chain(rig, work / name, seed, spec)
    rig = run.rig  # the spring may have been changed (the lever tune named)
    v = run.verified
    if perturb:
        v = verify(run.files["coefficients"], rig, spec=spec, seed=seed + 2, perturb=perturb)
    s = v.summary()
    band = tuple(s["band_hz"])
    tuned = run.tuned
    m = load_model(run.files["model"])
    st, truth = m.structure, rig.structure
    print(
        f"{name}: identified m_st {100 * (st.m_st / truth.m_st - 1):+.3f} %, k_st"
        f" {100 * (st.k_st / truth.k_st - 1):+.3f} %, zeta {100 * (st.zeta / truth.zeta - 1):+.2f} %,"
        f" k_lc {100 * (m.compliance.k_lc / rig.compliance.k_lc - 1):+.3f} % against the rig file"
    )
    il, dyn = m.inner_loop, m.inner_loop_dynamic
    excitation = load_excitation(run.files["excitation"])
    tau_true = true_parameters(rig, excitation.frequencies_hz)["tau_s"]
    fit = ""
    if dyn is not None:
        fit = (
            f"; {dyn.kind} fits to {100 * dyn.max_magnitude_error:.2f} % /"
            f" {dyn.max_phase_error_deg:.2f} deg (chi2 {m.quality['chi2']['inner_loop_dynamic']:.3g})"
        )
        if "low_frequency_delay_s" in dyn.params:
            fit += f", low-frequency delay {1e3 * dyn.params['low_frequency_delay_s']:.2f} ms"
    print(
        f"  inner loop: pure delay {1e3 * il.tau_s:.3f} ms (the same fit of the simulator's"
        f" exact FRF: {1e3 * tau_true:.3f} ms, {100 * (il.tau_s / tau_true - 1):+.3f} %){fit}"
    )
    for note in run.notes:
        print(f"  {note}")
    if run.refusal is not None:
        print(f"  demo stopped: {run.demo_error}")
        print(f"  (excited with {excitation.transient_periods} transient periods)")
        print(f"  tune refused: {run.refusal}")
        print("  written with --force over the requested band and verified:")
    a = tuned.chosen.assessment
    print(
        f"  tune ({tuned.wall_s:.1f} s): {tuned.chosen.description}; designed delay"
        f" {1e3 * tuned.designed_delay_s:.3f} ms, command gain {a.command_gain:.3g}, noise gains"
        f" x_st {a.x_st_noise_gain:.3g} / f {a.f_noise_gain:.3g}; {tuned.coefficients.format}"
    )
    # Today's design from the same model, verified over the same band.
    t0 = time.perf_counter()
    today = design(
        m, TuneOptions(form="predictive", band_hz=band, spec=spec, seed=seed), rig=rig,
        force=True, find_levers=False,
    )  # fmt: skip
    t_today = time.perf_counter() - t0
    vt = verify(today.coefficients, rig, spec=spec, seed=seed + 2).summary()
    ex = s["exact_linear"]
    print(_row("", "verify (measured)", "exact linear", "tune's prediction", "today: measured",
               "target"))  # fmt: skip
    pred = tuned.predictions["chosen"].tracking
    print(
        _row(
            f"|f/f_des| over {band[0]:g}-{band[1]:g} Hz",
            _range(s),
            _range(ex["compensated"]),
            f"{pred.magnitude_min:.4f}-{pred.magnitude_max:.4f}",
            _range(vt),
            f"{1 - spec.magnitude:.2f}-{1 + spec.magnitude:.2f}",
        )
    )
    print(_row("  between the lines (exact)", "", _range(ex["between_lines"]), "", ""))
    print(
        _row(
            "phase error vs designed delay, deg",
            _num(s, "phase_error_max_deg", ".2f"),
            f"{ex['compensated']['phase_error_max_deg']:.2f}",
            f"{pred.phase_error_max_deg:.2f}",
            _num(vt, "phase_error_max_deg", ".2f"),
            f"<= {spec.phase_deg:g}",
        )
    )
    print(
        _row(
            "fraction of the target spec used",
            _num(s, "spec_ratio", ".2f"),
            f"{ex['compensated']['spec_ratio']:.2f}",
            f"{pred.spec_ratio:.2f}",
            _num(vt, "spec_ratio", ".2f"),
            "<= 1",
        )
    )
    print(_row("verdict", "PASS" if s["pass"] else "FAIL", "", "", "PASS" if vt["pass"] else "FAIL"))
    lines = np.asarray(excitation.frequencies_hz, dtype=float)
    lines = lines[(lines >= band[0]) & (lines <= band[1])]
    err, err_today = worst_error(rig, tuned.coefficients, lines), worst_error(
        rig, today.coefficients, lines
    )
    print(_row("worst |f/f_des e^(jw tau_d) - 1| (exact)", f"{err:.4f}", "", "",
               f"{err_today:.4f}", f"ratio {err / err_today:.3g}"))  # fmt: skip
    b = s["baseline"]
    print(
        _row(
            "C2 = 1: |f/f_des| min (at Hz)",
            f"{b['magnitude_min']:.4f} ({b['magnitude_min_hz']:g})",
            f"{ex['baseline']['magnitude_min']:.4f}",
        )
    )
    for key, label, scale, fmt in (
        ("delay_ms", "J1 delay, ms", 1.0, ".3f"),
        ("nrms_error_aligned", "J2 after the J1 delay, %", 100.0, ".2f"),
        ("peak_error_aligned", "J3 after the J1 delay, %", 100.0, ".2f"),
    ):
        print(
            _row(
                f"{label} (tuned / C2 = 1 / today)",
                f"{_num(s, key, fmt, scale)} / {_num(b, key, fmt, scale)}"
                f" / {_num(vt, key, fmt, scale)}",
            )
        )
    for reason in vt["reasons"]:
        print(f"  today: {reason}")
    if s["perturb"]:
        p = s["perturb"]
        print(_row(f"perturbed rigs ({p['n']}): pass", f"{p['passed']} of {p['n']}"))
    drift = [drift_on_rig(rig, c, lines, f, seed) for c in (tuned.coefficients,)
             for f in (1.0, 2.0)]  # fmt: skip
    drift_today = [drift_on_rig(rig, today.coefficients, lines, f, seed) for f in (1.0, 2.0)]
    for d, dt in zip(drift, drift_today, strict=True):
        print(_row(f"drift on the rig, {d.draws} draws", d.text(), "", "", dt.text()))
    mc = tuned.monte_carlo
    if mc is not None:
        print(
            _row(
                "tune's own Monte Carlo (its model)",
                f"within {100 * mc.within_fraction:.0f} %",
                f"stable {100 * mc.stable_fraction:.0f} %",
                f"corners x{mc.drift.stability_factor:g} "
                + ("stable" if mc.corners_stable else "UNSTABLE"),
            )
        )
    stab = tuned.stability
    print(
        _row(
            "stability: least |1 + L| (at Hz)",
            f"{stab.stability_margin:.3g} ({stab.stability_margin_hz:.3g})",
            "phase margin "
            + (
                f"{stab.phase_margin_deg:.3g} deg ({stab.phase_margin_hz:.3g} Hz)"
                if math.isfinite(stab.phase_margin_deg)
                else "- (no gain crossover)"
            ),
            f"gain margin {stab.gain_margin:.3g} ({stab.gain_margin_hz:.3g} Hz)",
        )
    )
    print(
        f"  wall: tune {tuned.wall_s:.2f} s (target < {TUNE_TARGET_S:g} s:"
        f" {'met' if tuned.wall_s < TUNE_TARGET_S else 'NOT met'}), today's tune {t_today:.2f} s,"
        f" verify {run.verify_s:.2f} s"
    )
    for w in s["warnings"]:
        print(f"  note: {w}")
    stated, twice = drift
    return {
        "name": name,
        "pass": s["pass"],
        "tune_s": tuned.wall_s,
        "today_tune_s": t_today,
        "refused": run.refusal is not None,
        "lever": next((n for n in run.notes if "pulled the lever" in n), None),
        "error": err,
        "error_today": err_today,
        "within": stated.within / max(stated.judged, 1),
        "twice_stable": twice.stable == twice.judged,
        "twice_rig_unstable": twice.rig_unstable,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--perturb", type=int, default=0, help="perturbed rigs in verify")
    ap.add_argument("--rigs", nargs="+", default=list(RIGS), help="bundled rigs or rig files")
    ap.add_argument(
        "--variants",
        nargs="+",
        default=[],
        choices=list(VARIANTS),
        help="also run these variants of each rig (tests/varied_rigs.py)",
    )
    args = ap.parse_args()
    rigs = []
    for name in args.rigs:
        base = load_rig(name)
        rigs += [base] + [varied_rig(base, v) for v in args.variants]
    with tempfile.TemporaryDirectory(prefix="forcetune-chain-") as tmp:
        rows = [chain(rig, args.seed, args.perturb, Path(tmp)) for rig in rigs]
    print()
    for r in rows:
        print(
            f"{r['name']:14s} {'PASS' if r['pass'] else 'FAIL'}; tune {r['tune_s']:.1f} s;"
            f" worst error {r['error']:.4f} (today {r['error_today']:.4f});"
            f" stated drift within +-5 %/5 deg {100 * r['within']:.0f} %;"
            f" twice the drift {'all stable' if r['twice_stable'] else 'NOT all stable'}"
            + (f" ({r['twice_rig_unstable']} rigs unstable by themselves)"
               if r["twice_rig_unstable"] else "")
            + ("; tune refused, written with --force" if r["refused"] else "")
            + (f"; {r['lever']}" if r["lever"] else "")
        )  # fmt: skip

if __name__ == "__main__":
    main()
