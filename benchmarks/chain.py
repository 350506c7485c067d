"""The whole chain on the paper rig: excite -> simulate -> identify -> tune -> verify.

For ``paper-case1`` and ``paper-case2`` (physics.md section 3), through
:func:`forcetune.pipeline.demo.demo` (the pipeline functions and the files they write,
exactly as a user would run the commands):

1. ``excite``: the default position multisine (0.5-20 Hz, 8 s period, 1 + 4 periods,
   2 mm peak) checked against the rig's limits;
2. ``simulate``: played in position mode on the simulator (sensor noise on);
3. ``identify``: the model from that log alone;
4. ``tune``: the coefficient file for the target spec, with the rig's outer rate and
   stroke limit (nothing else is taken from the rig file);
5. ``verify``: force tests on the simulator against issue 6's target spec.

Printed side by side for each rig: the measured ``|f/f_des|`` and phase error over
0.5-20 Hz against the target (case 1: +-2 %, +-3 deg; case 2: +-1 %, +-2 deg) and the
paper's measured Smith predictor (case 1: -20 %/+10 %; case 2: "almost ideally one"), next
to the simulator's exact linear response of the same coefficients (what the measurement
would give without noise) and tune's prediction; the ``C2 = 1`` baseline at 3 Hz against
the anchors (physics.md: 0.21 and 0.82 from the continuous model; the simulator's
discrete loop has 0.37 ms more delay and gives 0.201 and 0.807); J1-J3; and the wall time
of ``tune`` + ``verify`` against the 30 s target.

``--diagnose`` adds one what-if row per rig that is not part of the chain: the same
identified model with the inner-loop model's gain fixed at 1 before tuning.

Run: ``python benchmarks/chain.py [--seed 0] [--perturb 0] [--diagnose]``
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

from forcetune.compensator.prediction import Spec
from forcetune.pipeline.demo import TARGETS as DEMO_TARGETS
from forcetune.pipeline.demo import demo
from forcetune.pipeline.tune import design
from forcetune.pipeline.verify import verify
from forcetune.rig import load_rig
from forcetune.sysid.model import load_model

TARGETS: dict[int, Spec] = {1: DEMO_TARGETS["paper-case1"], 2: DEMO_TARGETS["paper-case2"]}
PAPER = {1: "0.80-1.10", 2: "~1 ('almost ideally one')"}
#: |f/f_des| of C2 = 1 at 3 Hz: physics.md's continuous model and the simulator's.
ANCHORS = {1: (0.21, 0.201), 2: (0.82, 0.807)}
TUNE_VERIFY_TARGET_S = 30.0


def _range(d: dict) -> str:
    return f"{d['magnitude_min']:.4f}-{d['magnitude_max']:.4f}"


def _row(label: str, *cells: str) -> str:
    return f"  {label:34s}" + "".join(f" {c:>20s}" for c in cells)


def chain(case: int, seed: int, perturb: int, diagnose: bool, work: Path) -> float:
    name = f"paper-case{case}"
    rig = load_rig(name)
    spec = TARGETS[case]
    result = demo(rig, work / name, seed=seed, spec=spec, write_report=False)
    if perturb:
        v = verify(result.files["coefficients"], rig, spec=spec, seed=seed + 2, perturb=perturb)
    else:
        v = result.verified
    tuned = result.tuned
    t_prep = sum(result.step_s[k] for k in ("excite", "simulate", "identify"))
    t_tune, t_verify = result.step_s["tune"], result.step_s["verify"]
    model_path = result.files["model"]
    s = v.summary()
    ex_lin = s["exact_linear"]
    m = load_model(model_path)
    st, truth = m.structure, rig.structure
    print(
        f"{name}: excite + simulate + identify {t_prep:.1f} s; identified tau"
        f" {1e3 * m.inner_loop.tau_s:.3f} ms (gain {m.inner_loop.gain:.4f}), m_st"
        f" {100 * (st.m_st / truth.m_st - 1):+.3f} %, k_st {100 * (st.k_st / truth.k_st - 1):+.3f} %,"
        f" zeta {100 * (st.zeta / truth.zeta - 1):+.2f} %,"
        f" k_lc {100 * (m.compliance.k_lc / rig.compliance.k_lc - 1):+.3f} % against the rig file"
    )
    d = tuned.design
    print(
        f"  tune: {d.form}, internal model {d.inner_loop.kind} with delay"
        f" {1e3 * d.internal_delay_s:.3f} ms, designed delay"
        f" {1e3 * tuned.chosen.tracking.designed_delay_s:.3f} ms"
    )
    print(_row("", "verify (measured)", "exact linear", "tune's prediction", "target", "paper"))
    pred = tuned.chosen.tracking
    print(
        _row(
            "|f/f_des| over 0.5-20 Hz",
            _range(s),
            _range(ex_lin["compensated"]),
            f"{pred.magnitude_min:.4f}-{pred.magnitude_max:.4f}",
            f"{1 - spec.magnitude:.2f}-{1 + spec.magnitude:.2f}",
            PAPER[case],
        )
    )
    print(_row("  between the lines (exact)", "", _range(ex_lin["between_lines"])))
    print(
        _row(
            "phase error vs designed delay, deg",
            f"{s['phase_error_max_deg']:.2f}",
            f"{ex_lin['compensated']['phase_error_max_deg']:.2f}",
            f"{pred.phase_error_max_deg:.2f}",
            f"<= {spec.phase_deg:g}",
        )
    )
    lo, hi = s["spec_ratio_bounds"]
    verdict = "PASS" if s["pass"] else "FAIL"
    print(
        _row(
            "fraction of the target spec used",
            f"{s['spec_ratio']:.2f} [{lo:.2f}, {hi:.2f}]",
            f"{ex_lin['compensated']['spec_ratio']:.2f}",
            f"{pred.spec_ratio:.2f}",
            "<= 1",
        )
    )
    print(_row("verdict", f"{verdict}{'' if s['conclusive'] else ' (within noise)'}"))
    b = s["baseline"]
    phys, sim = ANCHORS[case]
    print(
        _row(
            "C2 = 1: |f/f_des| min (at Hz)",
            f"{b['magnitude_min']:.4f} ({b['magnitude_min_hz']:g})",
            f"{ex_lin['baseline']['magnitude_min']:.4f}"
            f" ({ex_lin['baseline']['magnitude_min_hz']:g})",
            "",
            f"{sim} (physics {phys})",
        )
    )
    for key, label, scale, fmt in (
        ("delay_ms", "J1 delay, ms", 1.0, ".3f"),
        ("nrms_error", "J2 RMS error, %", 100.0, ".2f"),
        ("peak_error", "J3 peak error, %", 100.0, ".2f"),
        ("nrms_error_aligned", "J2 after the J1 delay, %", 100.0, ".2f"),
        ("peak_error_aligned", "J3 after the J1 delay, %", 100.0, ".2f"),
    ):
        print(
            _row(
                f"{label} (comp. / C2 = 1)",
                f"{format(scale * s[key], fmt)} / {format(scale * b[key], fmt)}",
            )
        )
    if s["perturb"]:
        p = s["perturb"]
        print(
            _row(
                f"perturbed rigs ({p['n']}): pass",
                f"{p['passed']} of {p['n']}",
                "",
                "",
                f"worst |.|-1 p50 {100 * p['percentiles']['50']:.2f} %,"
                f" p95 {100 * p['percentiles']['95']:.2f} %",
            )
        )
    plan = s["excitation"]["multisine"]
    print(
        f"  force multisine: peak {plan['peak_n']:.4g} N ({plan['plan']['binding']}-limited),"
        f" noise std of |f/f_des| up to {100 * s['noise_std_max']:.2g} % per line"
    )
    total = t_tune + t_verify
    print(
        f"  wall: tune {t_tune:.2f} s + verify {t_verify:.2f} s = {total:.2f} s"
        f" (target < {TUNE_VERIFY_TARGET_S:g} s: {'met' if total < TUNE_VERIFY_TARGET_S else 'NOT met'})"
    )
    for w in s["warnings"]:
        print(f"  note: {w}")
    if diagnose:
        il = dataclasses.replace(m.inner_loop, gain=1.0)
        what_if = design(dataclasses.replace(m, inner_loop=il), rig=rig, spec=spec)
        vw = verify(what_if.coefficients, rig, spec=spec, seed=seed).summary()
        print(
            _row(
                "what-if: inner-loop gain fixed at 1",
                _range(vw),
                _range(vw["exact_linear"]["compensated"]),
                f"{what_if.chosen.tracking.magnitude_min:.4f}-"
                f"{what_if.chosen.tracking.magnitude_max:.4f}",
                "PASS" if vw["pass"] else "FAIL",
            )
        )
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--perturb", type=int, default=0, help="perturbed rigs in verify")
    ap.add_argument("--diagnose", action="store_true", help="add the what-if row")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="forcetune-chain-") as tmp:
        walls = [chain(case, args.seed, args.perturb, args.diagnose, Path(tmp)) for case in (1, 2)]
    print(f"tune + verify: at most {max(walls):.2f} s (target < {TUNE_VERIFY_TARGET_S:g} s)")


if __name__ == "__main__":
    main()
