"""``tune`` on the paper rig: predicted force tracking, robustness, and a multirate check.

For both damping cases of the paper rig (physics.md section 3) prints, side by side:

1. wall time of ``forcetune.pipeline.tune.design`` (search, checks, 200-draw Monte Carlo);
2. predicted ``f/f_des`` over 0.5-20 Hz of the chosen design against the baselines named
   in issue 6: ``C2 = 1`` (anchors 0.21 / 0.82 at 3 Hz), the paper's Smith predictor with
   the least-squares delay (5.84 ms) and with the chosen internal delay;
3. robustness: worst ``| |f/f_des| - 1 |`` when the structure model is off by 3 % (m_st,
   k_st) or the internal delay by 5 %, for the paper's Smith predictor and the predictive
   form (physics.md: ~20 % for the Smith predictor in case 1);
4. a time-domain check on forcetune's simulator (linear model; inner loop at 4096 Hz with
   its 4-sample transport delay, compensator and logging at 1024 Hz with zero-order hold),
   without and with sensor noise: tune from the simulator's inner-loop FRF, run a 72 s
   force multisine through the coefficient file, and compare ``f/f_des`` measured over
   the last three periods with the prediction; the paper's Smith predictor is run the
   same way to show what its unstable ``G_r`` does to a test longer than a minute.

Run: ``python benchmarks/tune.py [--no-sim]``
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import linear_rig as lr

from forcetune.compensator.prediction import force_ratio, tracking_error
from forcetune.compensator.predictor import design_compensator, with_delay
from forcetune.excitation import design_multisine
from forcetune.pipeline.tune import design
from forcetune.simulator import simulate
from forcetune.simulator.response import inner_loop_frf

FS = 1024.0
PERIOD = 8192  # 8 s at 1024 Hz: lines every 0.125 Hz


def _row(name, t, tau=None):
    tau_s = "-" if tau is None else f"{1e3 * tau:.3f}"
    return (
        f"  {name:44s} {tau_s:>7s} {t.magnitude_min:8.4f} {t.magnitude_max:8.4f}"
        f" {t.phase_error_max_deg:8.2f} {100 * t.error_max:7.2f}"
    )


def predictions(case: int) -> None:
    model = lr.identified_model(case)
    t0 = time.perf_counter()
    r = design(model, force=True)
    wall = time.perf_counter() - t0
    print(f"paper-case{case}: design {wall:.2f} s (wall); objective {r.objective}")
    print(
        f"  {'predicted f/f_des, 0.5-20 Hz':44s} {'tau ms':>7s} {'|.|min':>8s} {'|.|max':>8s}"
        f" {'ph deg':>8s} {'err %':>7s}"
    )
    f, il, s = r.f_hz, r.inner_loop_measured, model.structure.compliance(r.f_hz)
    print(_row("C2 = 1 (baseline)", r.predictions["c2_one"].tracking))
    sm_ls = design_compensator(model.structure, lr.K_LC, model.inner_loop, FS, form="smith")
    t_ls = tracking_error(f, force_ratio(*sm_ls.response(f), s, lr.K_LC, il))
    print(_row("paper Smith predictor, LS delay (baseline)", t_ls, model.inner_loop.tau_s))
    if "smith" in r.predictions:
        p = r.predictions["smith"]
        print(_row("paper Smith predictor, chosen delay", p.tracking, p.internal_delay_s))
    p = r.predictions["ls_delay"]
    print(_row("predictive form, LS delay", p.tracking, p.internal_delay_s))
    p = r.chosen
    print(_row(f"chosen: {r.design.form}, searched delay", p.tracking, p.internal_delay_s))
    mc = r.monte_carlo.to_dict()
    print(
        f"  Monte Carlo ({mc['draws']} draws): error p95 {100 * mc['error_max_p95']:.2f} %,"
        f" |f/f_des| 95 % band {mc['magnitude_min_p2_5']:.4f}-{mc['magnitude_max_p97_5']:.4f},"
        f" spec met {100 * mc['spec_met_fraction']:.0f} %, stable {100 * mc['stable_fraction']:.0f} %"
    )
    print(
        f"  stability: filters {'stable' if r.stability.filters_stable else 'UNSTABLE'},"
        f" smith filters {'stable' if r.predictions.get('smith', r.chosen).stable else 'UNSTABLE'}"
    )
    # Robustness to structure and delay errors of the model inside the compensator.
    tau = r.design.internal_delay_s
    print(f"  {'robustness: worst | |f/f_des| - 1 |':44s} {'smith':>8s} {'predictive':>10s}")
    for label, kw in (
        ("m_st +3 %", {"m": 1.03}),
        ("m_st -3 %", {"m": 0.97}),
        ("k_st +3 %", {"k": 1.03}),
        ("k_st -3 %", {"k": 0.97}),
        ("internal delay +5 %", {"t": 1.05}),
    ):
        st = dataclasses.replace(
            model.structure,
            m_st=model.structure.m_st * kw.get("m", 1.0),
            k_st=model.structure.k_st * kw.get("k", 1.0),
        )
        out = []
        for form in ("smith", "predictive"):
            d = design_compensator(
                st, lr.K_LC, with_delay(model.inner_loop, tau * kw.get("t", 1.0)), FS, form=form
            )
            h = force_ratio(*d.response(f), s, lr.K_LC, il)
            out.append(np.max(np.abs(np.abs(h) - 1)))
        print(f"  {label:44s} {100 * out[0]:7.2f}% {100 * out[1]:9.2f}%")


def on_simulator(case: int, noise: bool) -> None:
    rig = lr.rig(case)
    t0 = time.perf_counter()
    il = inner_loop_frf(rig, lr.LINES_HZ)
    model = lr.identified_model(case, inner_loop_h=il)
    print(
        f"paper-case{case} on the simulator (linear, noise {'on' if noise else 'off'}):"
        f" inner-loop LS delay {1e3 * model.inner_loop.tau_s:.3f} ms"
        " (continuous 5.84 ms + half a 1024 Hz sample of zero-order hold)"
    )
    ms = design_multisine(kind="force", peak=100.0, periods=8, transient_periods=1, seed=4)
    fl = ms.frequencies_hz
    for form in ("predictive", "smith"):
        r = design(model, rig=rig, form=form, force=True)
        sim = simulate(rig, ms, mode="force", coefficients=r.coefficients, noise=noise, seed=1)
        x_cmd = sim.log.signal("x_cmd").values
        peaks = [
            np.max(np.abs(x_cmd[i * PERIOD : (i + 1) * PERIOD]))
            for i in range(min(9, x_cmd.size // PERIOD))
        ]
        line = f"  {form:10s} internal {1e3 * r.design.internal_delay_s:.3f} ms:"
        if sim.interlock is None:
            a, b = ms.measured_start + 5 * PERIOD, ms.measured_stop  # last 3 periods
            f = np.fft.rfft(sim.log.signal("f").values[a:b])[3 * ms.lines]
            fd = np.fft.rfft(sim.log.signal("f_des").values[a:b])[3 * ms.lines]
            h = f / fd
            td = r.coefficients.delay["designed_delay_s"]
            # the prediction also holds points between the lines; compare at the lines
            idx = np.searchsorted(r.f_hz, fl - 1e-9)
            assert np.allclose(r.f_hz[idx], fl), "prediction points miss the lines"
            at_lines = r.chosen.ratio[idx]
            ph = np.degrees(np.max(np.abs(np.angle(h * np.exp(2j * np.pi * fl * td)))))
            line += (
                f" predicted |f/f_des| {r.chosen.tracking.magnitude_min:.4f}-"
                f"{r.chosen.tracking.magnitude_max:.4f}, measured {np.min(np.abs(h)):.4f}-"
                f"{np.max(np.abs(h)):.4f}, phase {ph:.2f} deg (designed delay"
                f" {1e3 * td:.3f} ms); measured/predicted - 1 <="
                f" {np.max(np.abs(h / at_lines - 1)):.1e}"
            )
        else:
            line += f" run stopped: {sim.interlock.message}"
        print(line)
        print(f"  {'':10s} x_cmd peak per 8 s period (m): {' '.join(f'{p:.3g}' for p in peaks)}")
    print(f"  (wall time {time.perf_counter() - t0:.1f} s)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-sim", action="store_true", help="skip the multirate check")
    args = parser.parse_args()
    for case in (1, 2):
        predictions(case)
        print()
    if not args.no_sim:
        for case in (1, 2):
            for noise in (False, True):
                on_simulator(case, noise)
                print()


if __name__ == "__main__":
    main()
