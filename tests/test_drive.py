"""Zero-delay drives and their iteration, against the simulated rig.

Tolerances come from what cannot be removed: the load cell's ADC (16 bits over +-10 kN:
a step of 0.305 N, 0.088 N RMS, 0.18 % of a 50 N RMS force) with the sensor noise off,
and the history's own content above the band (the drive rolls the command off there).
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from drivesynth import FS, band_limited_force, rig_model
from scipy.fft import irfft, rfft

from forcetune.compensator import c2_one
from forcetune.drive import (
    DriveRun,
    design_drive,
    force_error,
    judge,
    load_drive,
    measure_run,
    next_drive,
    save_drive,
)
from forcetune.drive.limits import peak
from forcetune.errors import InputError
from forcetune.logs import Log, Signal
from forcetune.rig import load_rig
from forcetune.simulator import simulate

RIG = load_rig("paper-case1")
LIMITS = RIG.limits.given()
#: RMS of the load cell's quantisation, N.
ADC_RMS = 2 * RIG.sensors.f.adc_range / 2**RIG.sensors.f.adc_bits / math.sqrt(12)


@pytest.fixture(scope="module")
def history():
    return band_limited_force(10.0, 50.0)


@pytest.fixture(scope="module")
def drive(history):
    return design_drive(history, rig_model(), LIMITS)


def _played(drive, **kw):
    sim = simulate(RIG, drive.signal, mode=drive.kind, seed=kw.pop("seed", 1), **kw)
    return sim, sim.log.aligned(["f"])[2][0]


def test_zero_delay_drive_on_the_linear_rig(drive, history):
    # The prediction is exact in the band (the inverse), what is left is above it.
    assert drive.predicted.in_band < 1e-4
    assert abs(drive.predicted.indices.delay_ms) < 1e-3
    _, f = _played(drive, noise=False)
    e = force_error(f[drive.layout.record_slice], history.f_des, FS, 20.0)
    floor = math.hypot(ADC_RMS / history.rms, drive.predicted.j2)
    assert abs(e.indices.delay_ms) < 0.02  # J1: no delay (the causal loop: 6 ms)
    assert e.j2 < 1.5 * floor  # J2 at the ADC's floor (0.18 %)
    assert e.j2 < 0.003


def test_zero_delay_drive_on_the_nonlinear_rig(history):
    # Orifice flow, spool saturation, seal friction: the issue's targets J1 0.2 ms, J2 2 %
    # (a short tail: the command fades out while the structure still rings, after the record).
    d = design_drive(history, rig_model(), LIMITS, tail_s=4.0)
    _, f = _played(d, noise=False, nonlinear=True)
    e = force_error(f[d.layout.record_slice], history.f_des, FS, 20.0)
    assert abs(e.indices.delay_ms) < 0.2 and e.j2 < 0.02


def test_force_drive_through_the_compensator(history):
    # A rig running C2 = 1 (f/f_des 0.2 at 3 Hz): the pre-shaped f_des gives the force.
    coeffs = c2_one(RIG.compliance.k_lc, FS)
    d = design_drive(history, rig_model(), LIMITS, coefficients=coeffs, tail_s=4.0)
    assert d.kind == "force" and d.signal_name == "f_des"
    rec = d.layout.record_slice
    for signal, bound in ((d.signal, 0.003), (d.f_target, None)):
        sim = simulate(RIG, signal, mode="force", coefficients=coeffs, seed=1, noise=False)
        e = force_error(sim.log.aligned(["f"])[2][0][rec], history.f_des, FS, 20.0)
        if bound is not None:
            assert e.j2 < bound and abs(e.indices.delay_ms) < 0.02
        else:  # the history itself through C2 = 1: the resonance's collapse
            assert e.j2 > 0.2


def test_limit_peaks_of_a_sine_and_the_refusal(history):
    n, fs, a, f0 = 8192, FS, 0.01, 5.0
    x = a * np.sin(2 * np.pi * f0 * np.arange(n) / fs)
    w = 2 * np.pi * f0
    for order, expected in ((0, a), (1, a * w), (2, a * w * w)):
        value, _ = peak(rfft(x), n, n, fs, order)
        assert value == pytest.approx(expected, rel=1e-3)
    big = dataclasses.replace(history, f_des=8 * history.f_des)
    d = design_drive(big, rig_model(), LIMITS)
    with pytest.raises(
        InputError, match=r"exceeds the rig's limits: .* at t = .* s of the drive .* over by"
    ) as exc:
        d.refuse_over_limits()
    worst = min(d.limits, key=lambda p: p.margin)
    assert worst.describe() in str(exc.value)
    # Issue 23 item 2: every limit exceeded is named (value, limit, margin), none within,
    # and the largest scale at which the same drive passes every limit.
    msg = str(exc.value)
    for p in d.limits:
        assert (p.describe() in msg) == (not p.ok)
    assert "margin -" in msg
    scale = float(msg.split("scale the history by at most ")[1].split(" ")[0])
    top = np.max(np.abs(d.record))
    details = exc.value.details
    assert (f"(peak force {details['largest_passing_peak']:.4g} N) to pass every limit"
            f" (--scale {scale:.4g} multiplies the file's values by that)") in msg  # fmt: skip
    assert [(e["quantity"], e["signal"]) for e in details["limits_exceeded"]] == [
        (p.quantity, p.signal) for p in sorted(d.limits, key=lambda p: p.margin) if not p.ok
    ]
    assert details["scale_factor"] == pytest.approx(scale, rel=1e-3)
    assert details["largest_passing_peak"] == pytest.approx(scale * top, rel=1e-3)
    assert scale == pytest.approx(min(p.limit / p.value for p in d.limits), rel=1e-3)
    ok = design_drive(dataclasses.replace(history, f_des=8 * 0.999 * scale * history.f_des),
                      rig_model(), LIMITS)  # fmt: skip
    ok.refuse_over_limits()
    assert all(p.ok for p in ok.limits)


def _log(signals, fs=FS, mode="position"):
    return Log({k: Signal(k, v, fs, 0, "m" if k == "x_cmd" else "N") for k, v in signals.items()},
               metadata={"mode": mode})  # fmt: skip


def test_a_log_that_does_not_contain_the_drive(drive):
    pre = np.zeros(500)
    x, f = np.concatenate([pre, drive.signal]), np.concatenate([pre, drive.predicted_force])
    run = measure_run(_log({"x_cmd": x, "f": f}), drive)
    assert run.start_index == 500 and run.correlation > 0.999999
    bad = [
        ({"x_cmd": x[::-1].copy(), "f": f}, {}, "does not contain the drive"),
        (
            {"x_cmd": x[: x.size // 2], "f": f[: x.size // 2]},
            {},
            "does not contain the whole drive",
        ),
        ({"x_cmd": 0.95 * x, "f": f}, {}, r"0.95 times its amplitude"),
        ({"x_cmd": x, "f": f}, {"fs": 2048.0}, "rate mismatch"),
        ({"x_cmd": x, "f": f}, {"mode": "force"}, "force-mode log"),
        ({"x_cmd": x, "f": np.where(np.arange(x.size) == 9000, np.nan, f)}, {}, "missing samples"),
        ({"x_cmd": x}, {}, "no signal 'f'"),
    ]
    for signals, kw, message in bad:
        with pytest.raises(InputError, match=message):
            measure_run(_log(signals, **kw), drive)


def test_update_with_an_exact_measured_frf(drive):
    # A rig whose force response is the model's with 5 % more gain: the run measures
    # that (coherence 1, no noise), and one step of gain g leaves 1 - g of the error.
    g = 0.6
    true_h = 1.05 * drive.response.force
    n_fft, n = drive.layout.n_fft, drive.layout.samples

    def play(signal):
        return irfft(true_h * rfft(signal, n_fft), n_fft)[:n]

    f = play(drive.signal)
    rec = drive.layout.record_slice
    err = force_error(f[rec], drive.record, FS, 20.0, 0.0)
    run = DriveRun(f, drive.signal, 0, 1.0, 1.0, 0.0, err, "exact")
    step = next_drive(drive, run, gain=g)
    e0 = drive.f_target - f
    e1 = drive.f_target - play(step.next.signal)
    assert np.sqrt(np.mean(e1[rec] ** 2)) == pytest.approx(
        (1 - g) * np.sqrt(np.mean(e0[rec] ** 2)), rel=0.02
    )
    assert np.allclose(step.next.predicted_force, play(step.next.signal), atol=1e-3 * np.std(f))


def test_iteration_removes_a_model_error_on_the_rig():
    # The model's k_lc 3 % stiff and m_st 0.5 % heavy: the zero-delay drive is a few
    # per cent off; each run (sensor noise on) corrects it, down to the noise floor.
    hist = band_limited_force(10.0, 50.0, seed=2)
    d = design_drive(hist, rig_model(k_lc=1.03, m_st=1.005), LIMITS, tail_s=4.0)
    errors = []
    for k in range(4):
        sim = simulate(RIG, d.signal, mode="position", seed=10 + k)
        step = next_drive(d, measure_run(sim.log, d))
        errors.append(step.run.error)
        if step.next is None:
            break
        d = step.next
    first, last = errors[0], errors[-1]
    assert first.in_band > 0.01 and len(errors) == 4
    assert errors[1].in_band < 0.45 * first.in_band  # gain 0.7: 0.3 left where exact
    for a, b in itertools.pairwise(errors):  # never worse by more than the noise
        assert b.in_band**2 < a.in_band**2 + b.noise_floor_in_band**2
    assert last.in_band < 1.5 * last.noise_floor_in_band
    # the noise floor is the load cell's 1 N RMS over the 50 N desired force
    assert last.noise_floor == pytest.approx(math.hypot(1.0, ADC_RMS) / 50.0, rel=0.1)


def _runs(*errors, floor=0.003, retry_last=False):
    out = [{"iteration": k, "J2_in_band": e, "noise_floor_in_band": floor, "retry": False}
           for k, e in enumerate(errors)]  # fmt: skip
    out[-1]["retry"] = retry_last
    return out


def test_verdicts():
    assert judge(_runs(0.02)).action == "continue"
    assert judge(_runs(0.02, 0.008)).reason == "improving"
    assert judge(_runs(0.02, 0.0031)).reason == "converged"  # own error 0.08 % under 0.15 %
    assert judge(_runs(0.02, 0.01, 0.0097)).reason == "stalled"
    v = judge(_runs(0.02, 0.01, 0.02))
    assert v.action == "retry" and v.best_iteration == 1
    assert judge(_runs(0.02, 0.01, 0.02, retry_last=True)).action == "stop"
    # within the noise of the best run: not worse, but not progress either
    assert judge(_runs(0.02, 0.01, 0.0104)).reason == "stalled"


def test_drive_directory_round_trip(drive, tmp_path):
    files = save_drive(drive, tmp_path / "d")
    assert [p.name for p in files] == ["drive.json", "drive.csv", "drive.npz", "drive.drv"]
    back = load_drive(tmp_path / "d")
    # drive.drv: the RPC III drive file the controller plays, each value its float32
    from forcetune.logs import open_log

    drv = open_log(tmp_path / "d" / "drive.drv").signals["x_cmd"]
    assert np.array_equal(drv.values, drive.signal.astype(np.float32).astype(float))
    assert drv.sample_rate_hz == drive.sample_rate_hz and drv.unit == "m"
    assert np.array_equal(back.signal, drive.signal) and back.layout == drive.layout
    assert np.array_equal(back.response.force, drive.response.force)
    assert back.predicted.j2 == pytest.approx(drive.predicted.j2)
    head = (tmp_path / "d" / "drive.csv").read_text().splitlines()
    assert head[0] == "time_s,x_cmd_m" and len(head) == drive.layout.samples + 1
    with pytest.raises(InputError, match="already exists"):
        save_drive(drive, tmp_path / "d")
    with pytest.raises(InputError, match="is an input"):
        save_drive(drive, tmp_path / "d", force=True, inputs=[tmp_path / "d" / "drive.csv"])
    other = tmp_path / "e"
    save_drive(dataclasses.replace(drive, signal=2 * drive.signal), other)
    (tmp_path / "d" / "drive.npz").write_bytes((other / "drive.npz").read_bytes())
    with pytest.raises(InputError, match="does not belong"):
        load_drive(tmp_path / "d")
