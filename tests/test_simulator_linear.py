"""The linear simulator: faithfulness to an independent model, physics anchors, sensors, limits."""

from __future__ import annotations

import dataclasses
import json

import control
import numpy as np
import pytest
from discrete_rig import continuous_inner_loop, inner_closed_loop, outer_rate_inner_loop

from forcetune.compensator import c2_one
from forcetune.errors import InputError
from forcetune.excitation import design_multisine
from forcetune.logs import COEFFICIENTS_ATTACHMENT, EXCITATION_ATTACHMENT, RIG_ATTACHMENT, SIGNALS
from forcetune.rig import load_rig
from forcetune.simulator import inner_loop_frf, plant_model, position_frf, simulate

CASES = ("paper-case1", "paper-case2")


def fine_adcs(rig, bits: int = 24):
    """The rig with high-resolution ADCs (to test physics, not quantisation)."""
    s = rig.sensors
    return dataclasses.replace(
        rig,
        sensors=dataclasses.replace(
            s,
            x_p=dataclasses.replace(s.x_p, adc_bits=bits),
            x_st=dataclasses.replace(s.x_st, adc_bits=bits),
            f=dataclasses.replace(s.f, adc_bits=bits),
        ),
    )


def steady_frf(log, ms, out: str, inp: str) -> np.ndarray:
    """FFT of the last measured period at the excited lines."""
    stop = ms.measured_stop
    start = stop - ms.period_samples
    y = np.fft.rfft(log.signal(out).values[start:stop])
    u = np.fft.rfft(log.signal(inp).values[start:stop])
    return y[ms.lines] / u[ms.lines]


@pytest.fixture(scope="module")
def position_multisine():
    # 4 s period (0.25 Hz lines, 0.5-20 Hz).  Case 1's structure mode on the spring
    # (3.9 Hz, zeta 0.0076) decays with a 5.3 s time constant: 12 transient periods
    # (48 s) leave e^-9 of it, far below the 0.2 % tolerance.
    return design_multisine(
        period_s=4.0,
        band_hz=(0.5, 20.0),
        periods=1,
        transient_periods=12,
        phase_method="schroeder",
        fade_s=2.0,
    )


@pytest.mark.parametrize("name", CASES)
def test_inner_loop_frf_matches_independent_python_control_model(name, position_multisine):
    ms = position_multisine
    rig = load_rig(name)
    run = simulate(rig, ms, noise=False)
    measured = steady_frf(run.log, ms, "x_p", "x_cmd")
    reference = outer_rate_inner_loop(rig, ms.frequencies_hz)
    # Issue 3's target: 0.2 % and 0.2 deg over 0.5-20 Hz.  The exact ZOH model agrees to
    # ~1e-4 (16-bit ADC on x_p); anything near the tolerance is a modelling mismatch.
    assert np.max(np.abs(np.abs(measured / reference) - 1)) < 2e-3
    assert np.max(np.abs(np.degrees(np.angle(measured / reference)))) < 0.2
    # the simulator's own analytic FRF is the same discrete system, to rounding
    np.testing.assert_allclose(inner_loop_frf(rig, ms.frequencies_hz), reference, rtol=1e-9)


def variant(name, controller=None, **sensors):
    rig = load_rig(name)
    if controller:
        rig = dataclasses.replace(rig, controller=dataclasses.replace(rig.controller, **controller))
    for ch, f_hz in sensors.items():
        s = dataclasses.replace(getattr(rig.sensors, ch), filter_hz=f_hz)
        rig = dataclasses.replace(rig, sensors=dataclasses.replace(rig.sensors, **{ch: s}))
    return rig


VARIANTS = {
    "PID(F)": dict(controller=dict(kp=1200.0, ki=3e4, kd=2.0, derivative_filter_s=2e-4)),
    "PD, no transport delay": dict(controller=dict(kd=0.5, transport_delay_samples=0)),
    "PI, 2 samples, LVDT filter": dict(
        controller=dict(kp=1000.0, ki=5e4, transport_delay_samples=2), x_p=800.0
    ),
}


@pytest.mark.parametrize("label", VARIANTS)
def test_controller_variants_and_lvdt_filter_match_the_independent_model(label):
    rig = variant("paper-case1", **VARIANTS[label])
    f = np.linspace(0.5, 20.0, 40)
    np.testing.assert_allclose(inner_loop_frf(rig, f), outer_rate_inner_loop(rig, f), rtol=1e-9)
    # and the time-domain run reproduces it at the lines (integral and derivative states,
    # the delay line and the filter states stepping sample by sample)
    ms = design_multisine(
        period_s=2.0, band_hz=(0.5, 20.0), periods=1, transient_periods=24,
        phase_method="schroeder", fade_s=2.0,
    )  # fmt: skip
    run = simulate(fine_adcs(rig), ms, noise=False)
    h = steady_frf(run.log, ms, "x_p", "x_cmd")
    np.testing.assert_allclose(h, outer_rate_inner_loop(rig, ms.frequencies_hz), rtol=2e-3)


def test_conditioning_filter_is_a_butterworth_on_the_channel():
    rig = variant("paper-case2", x_st=50.0, f=200.0)
    f = np.linspace(0.5, 40.0, 80)
    for ch, f_c in (("x_st", 50.0), ("f", 200.0)):
        s = 1j * f / f_c
        butter = 1 / (s * s + np.sqrt(2) * s + 1)
        ratio = position_frf(rig, f, f"meas_{ch}") / position_frf(rig, f, ch)
        # The sampled output of the analogue filter, up to aliasing: x_p carries the images
        # of the 1024 Hz command hold (relative size ~ (pi f / f_outer) |IL(f_outer - f)|,
        # ~2e-5), which the filter passes differently from the line itself.
        np.testing.assert_allclose(ratio, butter, rtol=1e-4)


def test_physics_md_anchors_of_the_plant():
    """physics.md section 3, from the continuous model with a 1 ms delay."""
    f = np.linspace(0.5, 20.0, 3901)
    w = 2 * np.pi * f
    for name in CASES:
        rig = load_rig(name)
        ev = np.linalg.eigvals(plant_model(rig).a)
        oil = ev[np.argmax(np.abs(ev))]
        assert abs(oil) / (2 * np.pi) == pytest.approx(486, abs=1)
        assert -oil.real / abs(oil) == pytest.approx(0.07, abs=0.002)
        il = continuous_inner_loop(rig, f, 1e-3)
        mag, ph = np.abs(il), np.unwrap(np.angle(il))
        assert -ph[0] / w[0] == pytest.approx(5.65e-3, abs=0.015e-3)
        assert -np.sum(w * ph) / np.sum(w * w) == pytest.approx(5.84e-3, abs=0.01e-3)
        if name == "paper-case2":
            assert np.all(np.abs(mag - 1) < 0.005)
        else:
            assert mag.min() - 1 == pytest.approx(-0.035, abs=0.001)
            assert mag.max() - 1 == pytest.approx(0.033, abs=0.001)
            assert 3.8 < f[mag.argmin()] < 4.0 and 3.8 < f[mag.argmax()] < 4.0


def test_discrete_rig_delays_are_the_physics_plus_the_multirate_hold():
    """The discrete rig's inner loop keeps the 5.65 ms low-frequency delay (it is set by the
    loop gain: 1/(kp gamma2 K_v / A_p)); the logged x_p/x_cmd adds the outer-rate command
    hold, (R - 1)/2 inner samples = 0.366 ms."""
    rig = load_rig("paper-case2")
    f = np.array([0.5])
    w = 2 * np.pi * f[0]
    inner = inner_closed_loop(rig)
    low_inner = -np.angle(complex(inner(np.exp(1j * w / 4096.0)))) / w
    low_outer = -np.angle(inner_loop_frf(rig, f)[0]) / w
    assert low_inner == pytest.approx(1 / (1500 * rig.velocity_gain), rel=0.005)
    assert low_outer - low_inner == pytest.approx(1.5 / 4096, rel=0.01)
    # the README's table of the simulated rig
    f = np.linspace(0.5, 20.0, 391)
    w = 2 * np.pi * f
    for name, lo, hi in (("paper-case1", -0.0352, 0.0295), ("paper-case2", -0.0031, 0.0078)):
        il = inner_loop_frf(name, f)
        mag, ph = np.abs(il), np.unwrap(np.angle(il))
        assert mag.min() - 1 == pytest.approx(lo, abs=5e-4)
        assert mag.max() - 1 == pytest.approx(hi, abs=5e-4)
        assert -ph[0] / w[0] == pytest.approx(6.02e-3, abs=0.01e-3)
        assert -np.sum(w * ph) / np.sum(w * w) == pytest.approx(6.22e-3, abs=0.01e-3)


def test_force_mode_with_c2_one_matches_the_closed_loop_prediction():
    for name, expected in (("paper-case1", 0.21), ("paper-case2", 0.82)):
        rig = load_rig(name)
        # 150 N peak: the load cell's 0.3 N ADC step is negligible at every line, and the
        # stroke (x_cmd = f_des / k_LC + x_st) stays within the interlock.
        ms = design_multisine(
            kind="force", peak=150.0, period_s=4.0, band_hz=(0.5, 20.0), periods=1,
            transient_periods=12, phase_method="schroeder", fade_s=2.0,
        )  # fmt: skip
        run = simulate(rig, ms, mode="force", noise=False)
        assert run.interlock is None
        h = steady_frf(run.log, ms, "f", "f_des")
        f = ms.frequencies_hz
        il = inner_loop_frf(rig, f)
        s = 1 / (
            rig.structure.m_st * (2j * np.pi * f) ** 2
            + rig.structure.c_st * 2j * np.pi * f
            + rig.structure.k_st
        )
        predicted = il / (1 + rig.compliance.k_lc * s * (1 - il))
        assert np.max(np.abs(h / predicted - 1)) < 0.01
        # physics.md's 0.21 / 0.82 assume a continuous loop with a 1 ms delay; the discrete
        # rig's 4-sample transport delay, inner ZOH and 1024 Hz command hold add 0.37 ms of
        # delay, which lowers |f/f_des| at 3 Hz to 0.201 / 0.807 (in the prediction too).
        i3 = np.argmin(np.abs(f - 3.0))
        assert abs(h[i3]) == pytest.approx(expected, abs=0.015)
        log = run.log
        assert log.mode == "force" and "f_des" in log.signals
        coeffs = json.loads(log.attachments[COEFFICIENTS_ATTACHMENT])
        assert coeffs == c2_one(rig.compliance.k_lc, 1024.0).to_dict()


def settle(rig, level, mode="position", hold_s=40.0):
    fs = rig.controller.outer_rate_hz
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(int(fs)) / fs)
    drive = level * np.concatenate([ramp, np.ones(int(hold_s * fs))])
    return simulate(rig, drive, mode=mode, noise=False).log


@pytest.mark.parametrize("name", CASES)
def test_constant_command_settles_to_the_series_spring_force(name):
    rig = fine_adcs(load_rig(name))
    x_cmd = 5e-3
    log = settle(rig, x_cmd)
    f = log.signal("f").values[-1024:].mean()
    x_st = log.signal("x_st").values[-1024:].mean()
    k_series = rig.k_series
    # A P controller with leakage gamma1 holds the piston short of x_cmd by the error
    # that opens the valve enough to feed the leakage at the static pressure:
    # x_p = x_cmd / (1 + gamma1 k_series / (A_p gamma2 K_v kp)) (0.15 % on the paper rig).
    droop = 1 + rig.actuator.gamma1 * k_series / (
        rig.actuator.a_p * rig.servovalve.gamma2 * rig.servovalve.k_v * rig.controller.kp
    )
    assert f == pytest.approx(k_series * x_cmd / droop, rel=2e-5)
    assert f == pytest.approx(k_series * x_cmd, rel=2e-3)
    assert x_st == pytest.approx(f / rig.structure.k_st, rel=2e-5)


def test_seeds_repeat_and_differ(position_multisine):
    ms = design_multisine(
        period_s=1.0, band_hz=(1, 20), periods=1, phase_method="schroeder", fade_s=0.5
    )
    a = simulate("paper-case1", ms, seed=7).log
    b = simulate("paper-case1", ms, seed=7).log
    c = simulate("paper-case1", ms, seed=8).log
    for name in ("x_p", "x_st", "f", "u", "x_cmd", "dp"):
        np.testing.assert_array_equal(a.signal(name).values, b.signal(name).values)
    assert not np.array_equal(a.signal("x_st").values, c.signal("x_st").values)
    assert not np.array_equal(a.signal("x_p").values, c.signal("x_p").values)
    np.testing.assert_array_equal(a.signal("x_cmd").values, c.signal("x_cmd").values)


def test_noise_rms_is_as_configured():
    rig = fine_adcs(load_rig("paper-case2"))
    ms = design_multisine(
        period_s=4.0, band_hz=(1, 20), periods=3, phase_method="schroeder", fade_s=1.0
    )
    noisy = simulate(rig, ms, seed=1).log
    clean = simulate(rig, ms, noise=False).log
    n = noisy.signal("x_p").n
    # RMS of n samples of white noise scatters by 1/sqrt(2 n) (0.5 % here): 3 % is > 5 sigma.
    tol = 3 / np.sqrt(2 * n) * 2
    for name in ("x_st", "f"):
        # not fed back in position mode: the difference is the sensor noise itself
        sigma = getattr(rig.sensors, name).noise_rms
        d = noisy.signal(name).values - clean.signal(name).values
        assert np.std(d) == pytest.approx(sigma, rel=tol)
        assert abs(np.mean(d)) < 5 * sigma / np.sqrt(n)
    # x_p's noise also drives the inner loop: logged x_p - clean = (1 - T) w, whose RMS is
    # sigma sqrt(1 + sum t_n^2) with t the inner loop's impulse response (inner rate).
    pulse = np.zeros(8192)
    pulse[0] = 1.0
    t = np.ravel(
        control.forced_response(inner_closed_loop(rig), T=np.arange(8192) / 4096.0, U=pulse).y
    )
    expected = rig.sensors.x_p.noise_rms * np.sqrt(1 + np.sum(t**2))
    d = noisy.signal("x_p").values - clean.signal("x_p").values
    assert np.std(d) == pytest.approx(expected, rel=tol)


def test_adc_quantisation_step_is_as_configured():
    ms = design_multisine(
        period_s=2.0, band_hz=(1, 20), periods=2, phase_method="schroeder", fade_s=0.5
    )
    rig16 = load_rig("paper-case1")
    rig32 = fine_adcs(rig16, 32)
    a = simulate(rig16, ms, noise=False).log
    b = simulate(rig32, ms, noise=False).log
    for name in ("x_p", "x_st", "f"):
        q = getattr(rig16.sensors, name).quantum
        x = a.signal(name).values
        codes = x / q
        np.testing.assert_allclose(codes, np.round(codes), atol=1e-6)
        err = x - b.signal(name).values  # position mode: quantisation is not fed back
        assert np.max(np.abs(err)) <= q / 2 * (1 + 1e-9) + getattr(rig32.sensors, name).quantum
        moving = np.abs(np.diff(b.signal(name).values, prepend=0)) > 0
        # error uniform over one step: RMS q / sqrt(12) (within 10 %: a few thousand samples)
        assert np.std(err[moving]) == pytest.approx(q / np.sqrt(12), rel=0.1)


def test_stroke_interlock_stops_the_run_and_says_when_and_why():
    rig = load_rig("paper-case2")
    fs = 1024
    drive = np.minimum(np.arange(3 * fs) / fs * 0.03, 0.06)  # 30 mm/s ramp towards 60 mm
    run = simulate(rig, drive, seed=0)
    x_p = run.log.signal("x_p").values
    assert run.interlock is not None and run.log.metadata["stopped"] == run.interlock.message
    assert abs(x_p[-1]) > 0.045 and np.all(np.abs(x_p[:-1]) <= 0.045)
    # the piston lags the ramp by ~6 ms, reaching 45 mm just after 1.5 s
    assert 1.5 < run.duration_s < 1.52
    t0 = run.log.signal("x_p").t0_ns
    assert run.interlock.time_ns == t0 + round((x_p.size - 1) * 1e9 / fs)
    assert "stroke interlock" in run.interlock.message and "run stopped" in run.interlock.message
    assert f"t = {(x_p.size - 1) / fs:.4f} s" in run.interlock.message
    kinds = [e.kind for e in run.events]
    assert "stroke" in kinds and "interlock" in kinds
    s = run.summary()
    assert s["stopped"] and s["interlock"] == run.interlock.message
    # force mode: a desired force the stroke cannot give trips it as well
    force = simulate(rig, np.full(2 * fs, 900.0), mode="force", seed=0)
    assert force.interlock is not None and force.log.signal("x_p").n < 2 * fs


def test_force_and_spool_limit_events_are_recorded():
    rig = load_rig("paper-case2")
    low = dataclasses.replace(rig, limits=dataclasses.replace(rig.limits, force=20.0))
    ms = design_multisine(
        period_s=2.0, band_hz=(1, 20), periods=1, phase_method="schroeder", fade_s=0.5
    )
    run = simulate(low, ms, noise=False)
    force = [e for e in run.events if e.kind == "force"]
    listed, rest = force[:-1], force[-1]
    assert len(listed) == 20  # MAX_PER_KIND, then one event counting the rest
    assert all(abs(e.value) > 20.0 and e.limit == 20.0 and e.signal == "f" for e in listed)
    assert "more f excursions beyond 20 N" in rest.message and rest.value is None
    assert "beyond the limit 20 N" in force[0].message
    f = run.log.signal("f").values
    first = int(np.argmax(np.abs(f) > 20.0))
    assert force[0].time_ns == run.log.signal("f").t0_ns + round(first * 1e9 / 1024)
    assert run.interlock is None
    # a fast 20 mm, 5-20 Hz multisine asks for more flow than the valve has
    fast = design_multisine(
        period_s=1.0, band_hz=(5, 20), periods=1, phase_method="schroeder", fade_s=0.5, peak=0.02
    )
    kinds = {e.kind for e in simulate(rig, fast, noise=False).events}
    assert {"spool_saturation", "valve", "velocity"} <= kinds


def test_log_layout_metadata_and_attachments(position_multisine):
    ms = design_multisine(
        period_s=1.0, band_hz=(1, 20), periods=1, phase_method="schroeder", fade_s=0.5
    )
    rig = load_rig("paper-case1")
    run = simulate(rig, ms, seed=5, start_time_ns=1_700_000_000_000_000_000)
    log = run.log
    assert set(log.signals) == {"x_cmd", "x_p", "f", "x_st", "u", "dp"}
    for name, sig in log.signals.items():
        assert sig.unit == SIGNALS[name][0] and sig.sample_rate_hz == 1024.0
        assert sig.n == ms.n_samples and sig.t0_ns == 1_700_000_000_000_000_000
    np.testing.assert_array_equal(log.signal("x_cmd").values, ms.signal())
    md = log.metadata
    assert all(isinstance(v, str) for v in md.values())
    assert md["mode"] == "position" and md["rig"] == "paper-case1"
    assert md["excitation_id"] == ms.id and float(md["sample_rate_hz"]) == 1024.0
    assert md["start_time"] == "2023-11-14T22:13:20.000Z" and md["seed"] == "5"
    assert md["model"] == "linear" and md["toolkit_version"]
    assert log.attachments[RIG_ATTACHMENT].decode() == rig.text
    assert log.excitation().id == ms.id and EXCITATION_ATTACHMENT in log.attachments
    assert run.duration_s == pytest.approx(ms.n_samples / 1024)
    assert run.realtime_factor > 1 and run.wall_s > 0


def test_bad_inputs_are_refused():
    ms = design_multisine(
        period_s=1.0, band_hz=(1, 20), periods=1, phase_method="schroeder", fade_s=0.5
    )
    at_2k = design_multisine(
        sample_rate_hz=2048.0,
        period_s=1.0,
        band_hz=(1, 20),
        periods=1,
        phase_method="schroeder",
        fade_s=0.5,
    )
    force = design_multisine(
        kind="force", period_s=1.0, band_hz=(1, 20), periods=1, phase_method="schroeder", fade_s=0.5
    )
    with pytest.raises(
        InputError, match=r"sampled at 2048 Hz but rig paper-case2 runs its outer loop at 1024 Hz"
    ):
        simulate("paper-case2", at_2k)
    with pytest.raises(InputError, match=r"is a force excitation .* --mode force"):
        simulate("paper-case2", force)
    with pytest.raises(InputError, match="is a position excitation"):
        simulate("paper-case2", ms, mode="force")
    with pytest.raises(InputError, match="only applies to force mode"):
        simulate("paper-case2", ms, coefficients=c2_one(19440.0, 1024.0))
    with pytest.raises(InputError, match="coefficients run at 2048 Hz"):
        simulate("paper-case2", force, mode="force", coefficients=c2_one(19440.0, 2048.0))
    with pytest.raises(InputError, match="unknown mode"):
        simulate("paper-case2", ms, mode="torque")
    with pytest.raises(InputError, match="unknown rig"):
        simulate("paper-case9", ms)


def test_position_frf_of_other_channels_is_consistent():
    """x_st / x_p from the lifted model is the physics P = k_LC S / (1 + k_LC S)."""
    rig = load_rig("paper-case1")
    f = np.linspace(0.5, 20, 40)
    s = 2j * np.pi * f
    st = rig.structure
    k = rig.compliance.k_lc
    p = k / (st.m_st * s**2 + st.c_st * s + st.k_st + k)
    ratio = position_frf(rig, f, "x_st") / position_frf(rig, f, "x_p")
    # sampling the continuous signals is exact up to aliasing of the hold's images (<1e-6)
    np.testing.assert_allclose(ratio, p, rtol=1e-5)
