"""Nonlinear mode: exact linear part, small-signal limit, convergence, friction, saturation, stops."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_simulator_linear import fine_adcs, steady_frf

from forcetune.errors import InputError
from forcetune.excitation import design_multisine
from forcetune.rig import load_rig
from forcetune.simulator import simulate
from forcetune.simulator.nonlinear import LAMINAR_RATIO, default_substeps, orifice_factor


def with_options(rig, **switches):
    return dataclasses.replace(rig, nonlinear=dataclasses.replace(rig.nonlinear, **switches))


NONE = {"orifice": False, "spool_saturation": False, "friction": False, "end_stops": False}


def short_multisine(peak=2e-3, band=(0.5, 20.0), period=2.0, kind="position", **kw):
    return design_multisine(
        period_s=period,
        band_hz=band,
        periods=1,
        phase_method="schroeder",
        fade_s=0.5,
        peak=peak,
        kind=kind,
        **kw,
    )


def test_paper_rigs_need_one_step_per_inner_sample():
    for name in ("paper-case1", "paper-case2"):
        assert default_substeps(load_rig(name)) == 1
    sticky = dataclasses.replace(
        load_rig("paper-case1"),
        nonlinear=dataclasses.replace(load_rig("paper-case1").nonlinear, friction_velocity=1e-3),
    )
    # F_c / (v_s m_p) h = 40 / (1e-3 * 2) / 4096 = 4.9  ->  10 steps keep |lambda h| <= 0.5
    assert default_substeps(sticky) == 10
    sharp = dataclasses.replace(
        sticky, nonlinear=dataclasses.replace(sticky.nonlinear, friction_velocity=1e-6)
    )
    with pytest.raises(
        InputError, match=r"friction_velocity_m_per_s = 1e-06 is too sharp.*>= 3.8e-05"
    ):
        simulate(sharp, short_multisine(), nonlinear=True)


@pytest.mark.parametrize("mode", ["position", "force"])
def test_with_every_nonlinearity_off_it_is_the_exact_linear_model(mode):
    """The exponential integrator's linear part is the exact ZOH: only rounding differs."""
    rig = with_options(fine_adcs(load_rig("paper-case1"), 32), **NONE)
    ms = short_multisine(peak=2e-3 if mode == "position" else 100.0, kind=mode)
    lin = simulate(rig, ms, mode=mode, seed=3).log
    non = simulate(rig, ms, mode=mode, seed=3, nonlinear=True).log
    for name in ("x_p", "x_st", "f", "dp", "u", "x_cmd"):
        a, b = lin.signal(name).values, non.signal(name).values
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9 * np.max(np.abs(a)))
    assert non.metadata["model"] == "nonlinear" and non.metadata["nonlinear"] == ""
    assert "ETD2" in non.metadata["integrator"]


def test_nonlinear_pid_and_filters_are_the_linear_ones():
    """The nonlinear loop's own PID(F), delay line and filter states against the linear model."""
    rig = dataclasses.replace(
        fine_adcs(load_rig("paper-case2"), 32),
        controller=dataclasses.replace(
            load_rig("paper-case2").controller, kp=1200.0, ki=3e4, kd=2.0, derivative_filter_s=2e-4
        ),
    )
    s = rig.sensors
    rig = dataclasses.replace(
        rig, sensors=dataclasses.replace(s, x_p=dataclasses.replace(s.x_p, filter_hz=800.0))
    )
    rig = with_options(rig, **NONE)
    ms = short_multisine()
    lin = simulate(rig, ms, seed=2).log
    non = simulate(rig, ms, seed=2, nonlinear=True).log
    for name in ("x_p", "u", "dp"):
        a, b = lin.signal(name).values, non.signal(name).values
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9 * np.max(np.abs(a)))


def test_small_signals_reduce_to_linear():
    rig = with_options(fine_adcs(load_rig("paper-case2"), 32), friction=False)
    dev = {}
    for peak in (1e-4, 1e-3):
        ms = short_multisine(peak=peak)
        lin = simulate(rig, ms, noise=False).log
        non = simulate(rig, ms, noise=False, nonlinear=True).log
        d = np.max(np.abs(non.signal("x_p").values - lin.signal("x_p").values)) / peak
        p_max = np.max(np.abs(non.signal("dp").values))
        # The orifice law is the linear flow law times sqrt(1 - sign(x_v) P / P_s)
        # ~ 1 - sign(x_v) P / (2 P_s): the relative error is bounded by P_max / (2 P_s).
        assert d < p_max / (2 * rig.servovalve.supply_pressure)
        dev[peak] = d
    # ... and it is a property of the signal level, not of the integrator: 10x the
    # amplitude gives ~10x the relative deviation.
    assert 5 < dev[1e-3] / dev[1e-4] < 15


def test_step_size_convergence():
    """ETD2 is second order in the smooth residual (first order at spool/valve limits)."""
    rig = fine_adcs(load_rig("paper-case2"), 32)
    # 30 mm, 1-20 Hz: the valve saturates and the orifice law is far from linear.
    ms = short_multisine(peak=0.03, band=(1.0, 20.0), period=1.0)
    runs = {m: simulate(rig, ms, noise=False, nonlinear=True, substeps=m) for m in (1, 2, 4, 16)}
    assert {e.kind for e in runs[16].events} >= {"valve", "spool_saturation"}
    ref = runs[16].log
    err = {
        m: max(
            np.max(np.abs(runs[m].log.signal("x_p").values - ref.signal("x_p").values)) / 0.03,
            np.max(np.abs(runs[m].log.signal("dp").values - ref.signal("dp").values))
            / rig.servovalve.supply_pressure,
        )
        for m in (1, 2, 4)
    }
    assert err[1] < 5e-3  # one step per inner sample is already good to 0.5 %
    assert err[2] < err[1] / 2.5 and err[4] < err[2] / 2.5
    assert runs[2].log.metadata["integrator"].endswith("(2 per inner sample)")


def test_seal_friction_adds_the_leakage_lag_of_its_pressure():
    """Constant-velocity ramp: friction F needs a pressure F / A_p, whose leakage gamma1 F / A_p
    the valve must supply, so the P controller lags by gamma1 F / (A_p gamma2 K_v kp) more."""
    rig = with_options(fine_adcs(load_rig("paper-case2"), 32), **{**NONE, "friction": True})
    fs = 1024
    v = 0.02
    t = np.arange(int(1.6 * fs)) / fs
    drive = v * np.where(t < 0.1, t**2 / 0.2, t - 0.05)  # smooth start, then 20 mm/s
    lin = simulate(rig, drive, noise=False).log.signal("x_p").values
    non = simulate(rig, drive, noise=False, nonlinear=True).log.signal("x_p").values
    act, valve = rig.actuator, rig.servovalve
    friction = (
        act.friction_coulomb * np.tanh(v / rig.nonlinear.friction_velocity)
        + act.friction_viscous * v
    )
    lag = act.gamma1 * friction / (act.a_p * valve.gamma2 * valve.k_v * rig.controller.kp)
    d = (lin - non)[-fs // 4 :]
    assert d.mean() == pytest.approx(lag, rel=0.03)  # 5.5 um
    assert np.ptp(d) < 0.01 * lag  # steady


def test_spool_and_valve_saturate_at_their_limits():
    rig = load_rig("paper-case2")
    fast = short_multisine(peak=0.02, band=(5.0, 20.0), period=1.0)
    non = simulate(rig, fast, noise=False, nonlinear=True)
    lin = simulate(rig, fast, noise=False)
    listed = [e for e in non.events if e.value is not None]
    spool = [e for e in listed if e.kind == "spool_saturation"]
    valve = [e for e in listed if e.kind == "valve"]
    # the controller asks for more than 10 V; the valve gets 10 V = full spool (K_v 0.1/V)
    assert valve and all(e.value > rig.limits.valve for e in valve)
    assert spool and all(e.value > rig.servovalve.spool_limit for e in spool)
    assert [e.time_ns for e in spool] == [e.time_ns for e in valve]
    u = non.log.signal("u").values
    assert np.max(np.abs(u)) == rig.limits.valve and np.sum(np.abs(u) == rig.limits.valve) > 10
    # a valve range beyond full spool (15 V) leaves the spool itself to hit its stop first
    wide = dataclasses.replace(rig, limits=dataclasses.replace(rig.limits, valve=15.0))
    events = simulate(wide, fast, noise=False, nonlinear=True).events
    first = {
        kind: min(e.time_ns for e in events if e.kind == kind)
        for kind in ("spool_saturation", "valve")
    }
    assert first["spool_saturation"] < first["valve"]
    # a valve range short of full spool (8 V = 80 % flow) limits the flow, not the spool
    narrow = dataclasses.replace(rig, limits=dataclasses.replace(rig.limits, valve=8.0))
    run = simulate(narrow, fast, noise=False, nonlinear=True)
    kinds = {e.kind for e in run.events}
    assert "valve" in kinds and "spool_saturation" not in kinds
    assert np.max(np.abs(run.log.signal("u").values)) == 8.0
    # with saturation switched off nothing is clipped, but the excursions are still reported
    free = simulate(with_options(rig, spool_saturation=False), fast, noise=False, nonlinear=True)
    assert {"valve", "spool_saturation"} <= {e.kind for e in free.events}
    assert np.max(np.abs(free.log.signal("u").values)) > rig.limits.valve
    # the linear model has no such limits: it flags the logged samples beyond them
    lin_valve = [e for e in lin.events if e.kind == "valve" and e.value is not None]
    assert lin_valve and max(abs(e.value) for e in lin_valve) > 1.2 * rig.limits.valve
    # rate limiting: the saturated valve cannot follow the command as the linear loop does
    assert np.std(non.log.signal("x_p").values) < np.std(lin.log.signal("x_p").values)


def test_end_stop_holds_the_piston_and_the_interlock_trips_at_contact():
    rig = fine_adcs(load_rig("paper-case2"), 24)
    wide = dataclasses.replace(
        rig.sensors, x_p=dataclasses.replace(rig.sensors.x_p, adc_range=0.06)
    )
    rig = dataclasses.replace(rig, sensors=wide)
    fs = 1024
    drive = np.minimum(np.arange(4 * fs) / fs * 0.03, 0.06)
    # A rig file's interlock sits inside the stops: the run stops as the piston gets there.
    at_stops = dataclasses.replace(rig, limits=dataclasses.replace(rig.limits, stroke=0.05))
    run = simulate(at_stops, drive, noise=False, nonlinear=True)
    assert run.interlock is not None
    x_p = run.log.signal("x_p").values
    assert 0.05 < x_p[-1] < 0.0502 and np.all(x_p[:-1] <= 0.05)
    assert [e.kind for e in run.events][-3:] == ["end_stop", "stroke", "interlock"]
    # With the interlock out of the way (a limit beyond the stops, which a rig file
    # refuses), the stop holds the piston: at rest k_s (x_p - L) = A_p P - k_LC (x_p - x_st).
    free = dataclasses.replace(rig, limits=dataclasses.replace(rig.limits, stroke=0.06))
    held = simulate(free, drive, noise=False, nonlinear=True)
    log = held.log
    # near stall the orifice's pressure slope is steep: those inner samples were refined
    # (without that, AB2 settles into a limit cycle that aliases to a wrong constant)
    assert "near stall refined" in held.integrator
    x_p, x_st, dp = (log.signal(n).values[-1] for n in ("x_p", "x_st", "dp"))
    k_s, half = rig.nonlinear.end_stop_stiffness, rig.actuator.half_stroke
    load = rig.actuator.a_p * dp - rig.compliance.k_lc * (x_p - x_st)
    assert k_s * (x_p - half) == pytest.approx(load, rel=0.01)
    # the valve is wide open against the stop; the pressure settles just below supply
    assert 0.95 * rig.servovalve.supply_pressure < dp < rig.servovalve.supply_pressure
    assert x_p - half < rig.actuator.a_p * rig.servovalve.supply_pressure / k_s


def test_orifice_factor_is_sqrt_blended_c1_into_laminar_flow():
    rt = LAMINAR_RATIO
    assert orifice_factor(0.25) == (0.5, 1.0)
    assert orifice_factor(0.0)[0] == 0.0 and orifice_factor(-0.1)[0] == 0.0
    below, above = orifice_factor(rt * (1 - 1e-9)), orifice_factor(rt * (1 + 1e-9))
    assert below[0] == pytest.approx(above[0], rel=1e-8)
    assert below[1] == pytest.approx(above[1], rel=1e-8)
    assert orifice_factor(rt / 2)[0] < np.sqrt(rt / 2)  # laminar: less than the sqrt law


def test_force_mode_small_signal_matches_linear():
    rig = with_options(load_rig("paper-case2"), friction=False)
    ms = design_multisine(
        kind="force", peak=100.0, period_s=2.0, band_hz=(0.5, 20.0), periods=1,
        transient_periods=3, phase_method="schroeder", fade_s=1.0,
    )  # fmt: skip
    lin = simulate(rig, ms, mode="force", noise=False).log
    non = simulate(rig, ms, mode="force", noise=False, nonlinear=True).log
    h_lin = steady_frf(lin, ms, "f", "f_des")
    h_non = steady_frf(non, ms, "f", "f_des")
    # orifice effect at ~100 N (P ~ 0.2 MPa): P / (2 P_s) ~ 0.5 %
    assert np.max(np.abs(h_non / h_lin - 1)) < 0.01


def test_nonlinear_seeds_repeat():
    ms = short_multisine(period=1.0, band=(1.0, 20.0))
    a = simulate("paper-case1", ms, seed=11, nonlinear=True).log
    b = simulate("paper-case1", ms, seed=11, nonlinear=True).log
    c = simulate("paper-case1", ms, seed=11).log
    for name in ("x_p", "f", "x_st", "u"):
        np.testing.assert_array_equal(a.signal(name).values, b.signal(name).values)
    # the same noise samples in linear mode: x_st's noise is identical, the physics is not
    d = a.signal("x_st").values - c.signal("x_st").values
    assert np.max(np.abs(d)) < 20e-6
