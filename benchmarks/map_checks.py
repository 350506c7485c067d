"""False alarms and detections of identify's map sanity checks (forcetune.sysid.plausibility).

1. **No false alarm**: every bundled rig, and the paper rig varied one parameter at a
   time (valve bandwidth 20-200 Hz, transport delay 0-16 samples, P gain x0.5-x2, k_lc and
   k_st x0.1-x10, m_st x0.2-x5, sensor noise x0.1-x30), simulated in position mode (and the
   bundled rigs in force mode with C2 = 1), identified with the rig given: the checks must
   give no warning and no refusal.
2. **Detection**: one run exported as a controller's CSV (mm, kN) and read through a channel
   map with each fault of issue 13 (f in kN read as N, x_cmd in mm read as m, x_p/x_st
   swapped, f's sign flipped): each must be refused or warned about, naming the map line.

Run: ``python benchmarks/map_checks.py``; prints one line per case and the tally.
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import mapfaults

from forcetune import simulator
from forcetune.errors import InputError
from forcetune.excitation import design_multisine, write_excitation
from forcetune.pipeline.identify import identify
from forcetune.rig import bundled_rig_names, load_rig


def excitation(kind="position", peak=2e-3):
    return design_multisine(
        sample_rate_hz=1024.0,
        period_s=8.0,
        band_hz=(0.5, 20.0),
        periods=3,
        transient_periods=1,
        phase_method="schroeder",
        kind=kind,
        peak=peak,
    )


def variants():
    base = load_rig("paper-case2")
    for name in bundled_rig_names():
        yield name, load_rig(name), "position"
        yield name + " (force)", load_rig(name), "force"
    sv, ct, st, co, se = (
        base.servovalve,
        base.controller,
        base.structure,
        base.compliance,
        base.sensors,
    )
    for bw in (20.0, 40.0, 200.0):
        yield f"valve {bw:g} Hz", replace(base, servovalve=replace(sv, bandwidth_hz=bw)), "position"
    for n in (0, 8, 16):
        yield (
            f"delay {n} samples",
            replace(base, controller=replace(ct, transport_delay_samples=n)),
            "position",
        )
    for g in (0.5, 2.0):
        yield f"P gain x{g:g}", replace(base, controller=replace(ct, kp=ct.kp * g)), "position"
    for x in (0.1, 10.0):
        yield f"k_lc x{x:g}", replace(base, compliance=replace(co, k_lc=co.k_lc * x)), "position"
        yield f"k_st x{x:g}", replace(base, structure=replace(st, k_st=st.k_st * x)), "position"
    for x in (0.2, 5.0):
        yield f"m_st x{x:g}", replace(base, structure=replace(st, m_st=st.m_st * x)), "position"
    for x in (0.1, 30.0):
        noisy = replace(
            se,
            **{
                k: replace(getattr(se, k), noise_rms=getattr(se, k).noise_rms * x)
                for k in ("x_p", "x_st", "f")
            },
        )
        yield f"noise x{x:g}", replace(base, sensors=noisy), "position"


def main() -> None:
    alarms = runs = 0
    for label, rig, mode in variants():
        ms = excitation(mode, 50.0 if mode == "force" else 2e-3)
        try:
            log = simulator.simulate(rig, ms, mode=mode, seed=1).log
            r = identify([log], rig=rig, dynamic=False)
            w = r.model.quality["map_checks"]["warnings"]
            g = r.model.quality["map_checks"]["spectra"]["inner_gain_low"]
            verdict = "ok" if not w else "FALSE ALARM: " + w[0]
        except InputError as exc:
            g, verdict = float("nan"), f"refused: {exc}"
        runs += 1
        alarms += verdict != "ok"
        print(f"{label:24s} |x_p/x_cmd| low {g:.4f}  {verdict}")
    print(f"false alarms: {alarms} of {runs} runs")

    detected = 0
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        ms = excitation()
        write_excitation(ms, d / "exc", formats=())
        log = simulator.simulate(load_rig("paper-case2"), ms, seed=2).log
        csv = mapfaults.write_csv(log, d / "run.csv")
        for fault in mapfaults.FAULTS:
            mp = d / f"{fault}.toml"
            mp.write_text(mapfaults.map_text(fault))
            try:
                r = identify(
                    [csv],
                    channel_map=mp,
                    excitation=d / "exc.json",
                    rig="paper-case2",
                    dynamic=False,
                )
                w = r.model.quality["map_checks"]["warnings"]
                verdict = ("warned: " + w[0]) if w else "MISSED"
            except InputError as exc:
                verdict = f"refused: {exc}"
            ok = verdict != "MISSED" and f"{mp.name} line" in verdict
            detected += ok
            print(f"{fault:14s} {verdict}")
    print(f"map faults named: {detected} of {len(mapfaults.FAULTS)}")


if __name__ == "__main__":
    main()
