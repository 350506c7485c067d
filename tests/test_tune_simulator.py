"""End to end on the simulator: the tuned coefficients do on the simulated rig what tune
predicted (linear model, no sensor noise; the ADCs still quantise)."""

from __future__ import annotations

import functools

import linear_rig as lr
import numpy as np
import pytest

from forcetune.errors import InputError, Refused
from forcetune.excitation import design_multisine
from forcetune.pipeline.tune import design
from forcetune.simulator import simulate
from forcetune.simulator.response import inner_loop_frf

#: Measured periods come after this many transient ones: the slowest closed-loop pole is the
#: structure's (time constant 5.3 s in case 1, 0.31 s in case 2); the residual transient
#: exp(-T/tau) must be well below the 1e-3 agreement asked for.
TRANSIENT_PERIODS = {1: 6, 2: 1}


@functools.cache
def tuned(case: int):
    rig = lr.rig(case)
    # The inner loop as the simulator's logs measure it (4096 Hz PID, 4-sample transport
    # delay, zero-order hold from 1024 Hz): what identification would hand to tune.
    il = inner_loop_frf(rig, lr.LINES_HZ)
    model = lr.identified_model(case, inner_loop_h=il)
    return design(model, rig=rig, mc_draws=50)


@functools.cache
def measured(case: int):
    r = tuned(case)
    ms = design_multisine(
        kind="force",
        peak=100.0,
        periods=1,
        transient_periods=TRANSIENT_PERIODS[case],
        starts=2,
        seed=4,
    )
    sim = simulate(lr.rig(case), ms, mode="force", coefficients=r.coefficients, noise=False)
    assert sim.interlock is None
    a, b = ms.measured_start, ms.measured_stop
    f = np.fft.rfft(sim.log.signal("f").values[a:b])[ms.lines]
    f_des = np.fft.rfft(sim.log.signal("f_des").values[a:b])[ms.lines]
    return ms.frequencies_hz, f / f_des


@pytest.mark.parametrize("case", [1, 2])
def test_simulated_force_tracking_matches_the_prediction(case):
    r = tuned(case)
    f, h = measured(case)
    at_lines = np.isin(r.f_hz, f)  # the prediction also holds points between the lines
    assert r.lines == f.size and np.allclose(f, r.f_hz[at_lines])
    # Load-cell ADC: 16 bits over +-10 kN is a 0.31 N step; over a 8192-sample period its
    # error on a 2.5 N line is ~1e-4 relative.  Residual transient: < 2e-4 (case 1).
    assert np.max(np.abs(h / r.chosen.ratio[at_lines] - 1)) < 2e-3


@pytest.mark.parametrize(("case", "mag", "phase"), [(1, 0.02, 3.0), (2, 0.01, 2.0)])
def test_simulated_rig_meets_the_issue_targets(case, mag, phase):
    r = tuned(case)
    f, h = measured(case)
    tau_d = r.coefficients.delay["designed_delay_s"]
    assert r.rig == f"paper-case{case}" and r.stroke is None  # no excitation/peak given
    assert np.max(np.abs(np.abs(h) - 1)) < mag
    assert np.degrees(np.max(np.abs(np.angle(h * np.exp(2j * np.pi * f * tau_d))))) < phase


def test_rig_supplies_the_stroke_limit_and_the_rate():
    rig = lr.rig(1)
    model = lr.identified_model(1, inner_loop_h=inner_loop_frf(rig, lr.LINES_HZ))
    r = design(model, rig=rig, peak_force=5.0, mc_draws=0)
    assert r.stroke.limit_m == rig.limits.stroke == 0.045 and r.stroke.ok
    with pytest.raises(Refused, match="over-stroke"):
        design(model, rig="paper-case1", peak_force=200.0, mc_draws=0)
    with pytest.raises(InputError, match="differs from rig paper-case1's outer rate"):
        design(model, rig=rig, sample_rate_hz=2048.0, mc_draws=0)
