"""The whole chain on four rigs: excite -> simulate -> identify -> tune -> verify.

For the paper rigs ``paper-case1`` and ``paper-case2`` (physics.md section 3) and the two
rigs whose inner loop is far from a delay, ``peaking-loop`` (x_p/x_cmd up to 1.19 at
17.4 Hz) and ``lagging-loop`` (0.31 at 20 Hz), through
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

Printed side by side for each rig, in the same run: the measured ``|f/f_des|`` and phase
error against the target (paper-case1 and the new rigs: +-2 %, +-3 deg; paper-case2:
+-1 %, +-2 deg), next to the simulator's exact linear response of the same coefficients
and tune's prediction, and next to **today's compensator** (``--equalise off``, optimised over
the whole band as before attainability existed: the predictive form without the inner-loop
equaliser, ``f/f_des = IL``) tuned from the same model and verified the same way;
``C2 = 1``; J1-J3; the designed delay and command gain; the rig-variation Monte Carlo of
tune (the issue's target: valve bandwidth +-10 % and transport delay +-1 inner sample, 95 %
of 200 draws stable and within +-5 %; and the default, which adds loop gain +-3 %); and the
wall time of ``tune`` against the 30 s target.

Run: ``python benchmarks/chain.py [--seed 0] [--rigs NAME ...] [--perturb 0]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from forcetune.compensator.prediction import Spec
from forcetune.pipeline.demo import TARGETS as DEMO_TARGETS
from forcetune.pipeline.demo import demo
from forcetune.pipeline.tune import design
from forcetune.pipeline.verify import verify
from forcetune.rig import load_rig
from forcetune.sysid.model import load_model

RIGS = ("paper-case1", "paper-case2", "peaking-loop", "lagging-loop")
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


def chain(name: str, seed: int, perturb: int, work: Path) -> dict:
    rig = load_rig(name)
    spec = DEMO_TARGETS.get(name, Spec(0.02, 3.0))
    result = demo(rig, work / name, seed=seed, spec=spec, write_report=False)
    v = result.verified
    if perturb:
        v = verify(result.files["coefficients"], rig, spec=spec, seed=seed + 2, perturb=perturb)
    s = v.summary()
    band = tuple(s["band_hz"])
    tuned = result.tuned
    m = load_model(result.files["model"])
    st, truth = m.structure, rig.structure
    print(
        f"{name}: identified m_st {100 * (st.m_st / truth.m_st - 1):+.3f} %, k_st"
        f" {100 * (st.k_st / truth.k_st - 1):+.3f} %, zeta {100 * (st.zeta / truth.zeta - 1):+.2f} %,"
        f" k_lc {100 * (m.compliance.k_lc / rig.compliance.k_lc - 1):+.3f} % against the rig file"
    )
    for note in result.notes:
        print(f"  {note}")
    d = tuned.design
    eq = d.equaliser
    print(
        f"  tune ({tuned.wall_s:.1f} s): {d.form}, "
        + (
            f"equalised (roll-off order {eq.rolloff.order} at {eq.rolloff.corner_hz:.3g} Hz)"
            if eq is not None
            else f"no equaliser, internal model {d.inner_loop.kind}"
        )
        + f", designed delay {1e3 * tuned.chosen.tracking.designed_delay_s:.3f} ms, command gain"
        f" {tuned.costs['command_gain']:.3g}, x_st noise gain {tuned.costs['x_st_noise_gain']:.3g}"
    )
    # Today's compensator from the same model, verified over the same band.
    t0 = time.perf_counter()
    today = design(
        m, rig=rig, spec=spec, band_hz=band, equalise="off", attainable=False, force=True, seed=seed
    )
    t_today = time.perf_counter() - t0
    vt = verify(today.coefficients, rig, spec=spec, seed=seed + 2).summary()
    ex = s["exact_linear"]
    print(
        _row(
            "",
            "verify (measured)",
            "exact linear",
            "tune's prediction",
            "today: measured",
            "target",
        )
    )
    pred = tuned.chosen.tracking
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
    print(
        _row(
            "verdict",
            "PASS" if s["pass"] else "FAIL",
            "",
            "",
            "PASS" if vt["pass"] else "FAIL",
        )
    )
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
    # The rig-variation Monte Carlo, as tune runs it, over the band tuned.
    out = {"name": name, "pass": s["pass"], "tune_s": tuned.wall_s, "today_tune_s": t_today}
    for label, gain in (
        ("valve +-10 %, delay +-1 inner sample", 0.0),
        ("and loop gain +-3 %", 0.03),
    ):
        r = design(
            m,
            rig=rig,
            spec=spec,
            band_hz=band,
            gain_range=gain,
            mc_draws=200,
            seed=seed,
            force=True,
        )
        mc = r.monte_carlo
        within = mc.within_fraction
        target = f" (target {100 * ROBUST_TARGET:.0f} %)" if gain == 0.0 else ""
        print(
            _row(
                f"variation: {label}",
                f"stable {100 * mc.stable_fraction:.0f} %",
                f"within {100 * within:.0f} %{target}",
                f"corners {'stable' if mc.corners_stable else 'UNSTABLE'}",
            )
        )
        if gain == 0.0:
            out["robust"] = within
    print(
        f"  wall: tune {tuned.wall_s:.2f} s (target < {TUNE_TARGET_S:g} s:"
        f" {'met' if tuned.wall_s < TUNE_TARGET_S else 'NOT met'}), today's tune {t_today:.2f} s,"
        f" verify {result.step_s['verify']:.2f} s"
    )
    for w in s["warnings"]:
        print(f"  note: {w}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--perturb", type=int, default=0, help="perturbed rigs in verify")
    ap.add_argument("--rigs", nargs="+", default=list(RIGS), help="bundled rigs or rig files")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="forcetune-chain-") as tmp:
        rows = [chain(name, args.seed, args.perturb, Path(tmp)) for name in args.rigs]
    print()
    for r in rows:
        robust = f"{100 * r['robust']:.0f} %" if "robust" in r else "-"
        print(
            f"{r['name']:14s} {'PASS' if r['pass'] else 'FAIL'}; tune {r['tune_s']:.1f} s;"
            f" valve/delay variation within +-5 %: {robust}"
        )


if __name__ == "__main__":
    main()
