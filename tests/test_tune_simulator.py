"""End to end on the simulator: the tuned coefficients do on the simulated rig what tune
predicted (linear model, no sensor noise; the ADCs still quantise).

The designs are tune's default (``tests/designs.py``: the robust synthesis against today's
predictive form, against the issue's target spec of each case) on what a noise-free
identification of the simulated rig gives: on case 1 the robust design with force feedback
(``G_f`` fed with the measured force), on case 2 the robust design without it; and today's
predictive form on case 2 (a candidate of that design).
"""

from __future__ import annotations

import functools

import designs
import linear_rig as lr
import numpy as np
import pytest

from forcetune.compensator.options import TuneOptions
from forcetune.errors import InputError, Refused
from forcetune.excitation import design_multisine
from forcetune.pipeline.tune import design
from forcetune.simulator import simulate

#: Measured periods come after this many transient ones: the slowest closed-loop pole is the
#: structure's (time constant 5.3 s in case 1, 0.31 s in case 2); the residual transient
#: exp(-T/tau) must be well below the 1e-3 agreement asked for.
TRANSIENT_PERIODS = {1: 6, 2: 1}
#: (case, candidate): the written design of each case, and case 2's predictive candidate.
RUNS = [(1, "chosen"), (2, "chosen"), (2, "predictive")]


def tuned(case: int):
    return designs.robust(case)


def coefficients(case: int, candidate: str):
    r = tuned(case)
    if candidate == "chosen":
        return r.coefficients
    return next(c for c in r.candidates if c.name == candidate).coefficients


@functools.cache
def measured(case: int, candidate: str = "chosen"):
    ms = design_multisine(
        kind="force",
        peak=100.0,
        periods=1,
        transient_periods=TRANSIENT_PERIODS[case],
        starts=2,
        seed=4,
    )
    c = coefficients(case, candidate)
    sim = simulate(lr.rig(case), ms, mode="force", coefficients=c, noise=False)
    assert sim.interlock is None
    a, b = ms.measured_start, ms.measured_stop
    f = np.fft.rfft(sim.log.signal("f").values[a:b])[ms.lines]
    f_des = np.fft.rfft(sim.log.signal("f_des").values[a:b])[ms.lines]
    return ms.frequencies_hz, f / f_des


@pytest.mark.parametrize(("case", "candidate"), RUNS)
def test_simulated_force_tracking_matches_the_prediction(case, candidate):
    r = tuned(case)
    f, h = measured(case, candidate)
    at_lines = np.isin(r.f_hz, f)  # the prediction also holds points between the lines
    assert r.lines == f.size and np.allclose(f, r.f_hz[at_lines])
    # Load-cell ADC: 16 bits over +-10 kN is a 0.31 N step; over a 8192-sample period its
    # error on a 2.5 N line is ~1e-4 relative.  Residual transient: < 2e-4 (case 1).
    predicted = r.predictions[candidate].ratio
    assert np.max(np.abs(h / predicted[at_lines] - 1)) < 2e-3


def test_the_designs_are_those_the_physics_asks_for():
    """Force feedback where k_lc / (c w_n) = 35 (case 1), none where it is 2.1 (case 2)."""
    assert tuned(1).chosen.force_feedback and tuned(1).coefficients.g_f is not None
    assert not tuned(2).chosen.force_feedback and tuned(2).chosen.name == "robust"


@pytest.mark.parametrize("case", [1, 2])
def test_simulated_rig_meets_the_issue_targets(case):
    r = tuned(case)
    spec = designs.TARGET_SPEC[case]
    f, h = measured(case)
    tau_d = r.coefficients.delay["designed_delay_s"]
    assert r.rig == f"paper-case{case}" and r.stroke is None  # no excitation/peak given
    assert np.max(np.abs(np.abs(h) - 1)) < spec.magnitude
    phase = np.degrees(np.max(np.abs(np.angle(h * np.exp(2j * np.pi * f * tau_d)))))
    assert phase < spec.phase_deg


def test_rig_supplies_the_stroke_limit_and_the_rate():
    rig = lr.rig(1)
    model = designs.simulated_model(1)
    # Today's predictive form (the limits are the rig's whatever the form; forced: it misses
    # the robust spec on case 1).
    options = designs.classic_options()
    r = design(model, options.replace(peak_force=5.0), rig=rig, force=True)
    assert r.stroke.limit_m == rig.limits.stroke == 0.045 and r.stroke.ok
    assert r.stroke.velocity_limit_m_per_s == rig.limits.velocity
    with pytest.raises(Refused, match="over-stroke"):
        design(model, options.replace(peak_force=200.0), rig="paper-case1")
    with pytest.raises(InputError, match="differs from rig paper-case1's outer rate"):
        design(model, TuneOptions(sample_rate_hz=2048.0, mc_draws=0), rig=rig)
