"""The tune stage's classic forms on the paper rig's linear physics.

Today's predictive compensator and the paper's Smith predictor are candidates of every
design (:mod:`forcetune.compensator.classic`); here they are designed alone
(``form="predictive"`` or ``"smith"``) so that the physics.md anchors of their internal-delay
search, the stroke and stability checks and the options can be checked cheaply.  The robust
synthesis is ``tests/test_robust_design.py``.  A classic design on the lightly damped
case 1 misses the robust spec (physics.md section 6), so those designs are made with
``force``.
"""

from __future__ import annotations

import dataclasses
import math

import designs
import linear_rig as lr
import numpy as np
import pytest

from forcetune.compensator.classic import design_options
from forcetune.compensator.design import resolve_setting, spec_shortfall
from forcetune.compensator.drift import DriftRanges
from forcetune.compensator.levers import Lever
from forcetune.compensator.options import ClassicOptions, TuneOptions
from forcetune.compensator.prediction import Spec, force_ratio
from forcetune.compensator.predictor import design_compensator
from forcetune.compensator.stability import loop_is_stable, rig_plant
from forcetune.compensator.tune_result import SpecNotMet
from forcetune.compensator.tuning import predicted_tracking
from forcetune.compensator.uncertainty import draw_parameters, rig_ensemble
from forcetune.errors import InputError, Refused
from forcetune.excitation import design_multisine, periodic_signal
from forcetune.excitation.multisine import OVERSAMPLE
from forcetune.pipeline.tune import design
from forcetune.sysid.model import InnerLoopModel

#: No rig drift (the structure ranges still cover the fit's own uncertainty).
NO_DRIFT = DriftRanges(
    valve_bandwidth=0.0, transport_delay_s=0.0, loop_gain=0.0, k_st=0.0, m_st=0.0, c_st=0.0
)


def result(case: int):
    """The unequalised predictive design (``f/f_des = IL``: the physics.md anchors of the
    internal-delay search); ``tests/test_equaliser.py`` tests the equalised one."""
    return designs.classic(case, simulated=False, equalise="off")


def classic(**kw) -> TuneOptions:
    return designs.classic_options(**kw)


def other_internal_model(r, inner_loop: InnerLoopModel, form: str = "predictive"):
    """``f/f_des`` over ``r``'s band of today's ``form`` with another internal model (what
    the design's own search did not choose: the least-squares delay, the Smith form)."""
    d = r.chosen.classic.design
    opts = design_options(ClassicOptions(), form, float(r.f_hz[-1]), d.sample_rate_hz)
    other = design_compensator(d.structure, d.k_lc, inner_loop, d.sample_rate_hz, **opts)
    _, tracking = predicted_tracking(
        other, r.f_hz, r.inner_loop_measured, d.structure.compliance(r.f_hz), d.k_lc
    )
    return other, tracking


def test_case_1_optimised_internal_delay_beats_the_least_squares_fit():
    r = result(1)
    model = lr.identified_model(1)
    d = r.chosen.classic.design
    # physics.md: the best internal delay is 5.66 ms, not the 5.84 ms LS fit.
    assert model.inner_loop.tau_s == pytest.approx(5.84e-3, abs=0.01e-3)
    assert d.internal_delay_s == pytest.approx(5.66e-3, abs=0.02e-3)
    chosen = r.predictions["chosen"].tracking
    _, ls = other_internal_model(r, model.inner_loop)
    # "the difference between ~1 % and ~13 % error"
    assert chosen.error_max < 0.015
    assert 0.99 < chosen.magnitude_min and chosen.magnitude_max < 1.01
    assert chosen.phase_error_max_deg < 1.0
    assert ls.magnitude_max == pytest.approx(1.13, abs=0.01)
    assert ls.error_max > 0.12
    assert d.form == "predictive" and r.chosen.name == "predictive" and r.stability.stable


def test_case_1_baselines_side_by_side():
    r = result(1)
    c2 = r.predictions["c2_one"].tracking
    assert c2.magnitude_min == pytest.approx(0.21, abs=0.005)
    assert c2.magnitude_min_hz == pytest.approx(3.0, abs=0.2)
    d = r.chosen.classic.design
    smith, tracking = other_internal_model(r, d.inner_loop, form="smith")
    # Same nominal closed loop as the predictive form, but its filters are unstable here.
    assert tracking.error_max == pytest.approx(r.predictions["chosen"].tracking.error_max, abs=1e-3)
    plant = rig_plant(d.structure.m_st, d.structure.c_st, d.structure.k_st, d.k_lc,
                      lr.identified_model(1).inner_loop, d.sample_rate_hz)  # fmt: skip
    assert not smith.is_stable() and loop_is_stable(smith.g_r, smith.g_y, plant) is False


def test_case_2_prediction_meets_the_targets_with_margin():
    r = result(2)
    t = r.predictions["chosen"].tracking
    # Issue 6 targets on the whole chain: +-1 % and +-2 deg; the linear prediction must be
    # well inside them to leave room for noise and identification error.
    assert 1 - t.magnitude_min < 0.01 and t.magnitude_max - 1 < 0.01
    assert t.phase_error_max_deg < 1.0
    assert r.predictions["c2_one"].tracking.magnitude_min == pytest.approx(0.82, abs=0.005)


def test_monte_carlo_is_seeded_and_brackets_the_nominal():
    model = lr.identified_model(1)
    a = design(model, classic(mc_draws=60).replace(seed=3), force=True)
    b = design(model, classic(mc_draws=60).replace(seed=3), force=True)
    c = design(model, classic(mc_draws=60).replace(seed=4), force=True)
    assert np.array_equal(a.monte_carlo.error_max, b.monte_carlo.error_max)
    assert not np.array_equal(a.monte_carlo.error_max, c.monte_carlo.error_max)
    mag = np.abs(a.predictions["chosen"].ratio)
    lo, hi = a.monte_carlo.magnitude_band
    # The draws are centred on the nominal model: the nominal sits inside the 95 % band
    # nearly everywhere (allow a few lines where the band is razor thin).
    assert np.mean((mag >= lo - 1e-9) & (mag <= hi + 1e-9)) > 0.9
    assert a.monte_carlo.stable_fraction == 1.0
    assert a.monte_carlo.to_dict()["error_max_p95"] >= a.predictions["chosen"].tracking.error_max * 0.9


def test_uncertainty_band_widens_with_the_covariance():
    base = lr.identified_model(1)
    wide = dataclasses.replace(base, covariance=16 * base.covariance)
    # No rig drift (what is drawn is the covariance, and the structure and delay ranges
    # that cover it), and the unequalised design whose error the delay dominates.
    still = classic(mc_draws=80, equalise="off").replace(drift=NO_DRIFT)
    narrow = design(base, still, force=True).monte_carlo.to_dict()["error_max_p95"]
    broad = design(wide, still, force=True).monte_carlo.to_dict()["error_max_p95"]
    # The error is dominated by tau: 4x the standard deviation, ~4x the spread.
    assert broad > 2 * narrow


def test_draws_respect_the_covariance():
    model = lr.identified_model(2)
    theta, rejected = draw_parameters(model, 4000, 0)
    assert rejected == 0
    std = np.sqrt(np.diag(model.covariance))
    # 4000 draws: the sample std is within ~5 % (3 sigma of its sampling error is 3.4 %).
    assert np.allclose(theta.std(axis=0), std, rtol=0.05)


def test_no_covariance_or_no_frf_is_reported_not_fatal():
    model = lr.identified_model(1)
    nocov = dataclasses.replace(model, covariance=np.full((5, 5), np.nan))
    r = design(nocov, classic(mc_draws=20), force=True)
    assert r.monte_carlo is None and any("covariance" in w for w in r.warnings)
    nofrf = dataclasses.replace(model, frf={})
    r = design(nofrf, classic(), force=True)
    assert any("no measured inner-loop FRF" in w for w in r.warnings)
    # Against its own pure-delay model the best internal delay is the fitted one.
    assert r.chosen.classic.design.internal_delay_s == pytest.approx(
        model.inner_loop.tau_s, abs=2e-7
    )


def test_unstable_design_is_refused_unless_forced():
    model = lr.identified_model(1)
    with pytest.raises(Refused, match=r"unstable design.*outside the unit circle"):
        design(model, classic(form="smith"))
    r = design(model, classic(form="smith"), force=True)
    assert not r.stability.stable and not r.stability.filters_stable
    assert any(w.startswith("written despite: unstable") for w in r.warnings)
    # Case 2 has enough damping for the paper's form.
    assert design(lr.identified_model(2), classic(form="smith"), force=True).stability.stable


def test_over_stroke_is_refused_for_a_peak_force():
    """Issue 23 item 2: a refusal names the limits exceeded and only those (value, limit,
    margin), and the largest peak force that meets every limit given: here the stroke is
    within its limit and the velocity is not; at that force the design passes."""
    model = lr.identified_model(1)
    limits = classic().replace(stroke=1.0, velocity=1.2)
    with pytest.raises(Refused, match="over-velocity: ") as err:
        design(model, limits.replace(peak_force=200.0))
    msg = str(err.value)
    assert "over-stroke" not in msg
    assert "m/s of piston velocity against a limit of 1.2 m/s (margin -" in msg
    assert "of stroke" not in msg
    largest = float(msg.split("(peak force ")[1].split(" N")[0])
    assert "scale the force by at most" in msg and "needing most" not in msg
    d = err.value.details
    [vel] = d["limits_exceeded"]
    assert vel["quantity"] == "velocity" and vel["limit"] == 1.2 and vel["unit"] == "m/s"
    assert vel["margin"] == pytest.approx(1 - vel["value"] / 1.2) and vel["margin"] < 0
    assert d["peak"] == 200.0 and d["largest_passing_peak"] == pytest.approx(largest, rel=1e-3)
    # (forced: a classic design on case 1 misses the robust spec, not the stroke)
    r = design(model, limits.replace(peak_force=0.999 * largest), force=True)
    assert r.stroke.ok and r.stroke.velocity_peak_m_per_s == pytest.approx(1.2, rel=2e-3)
    assert not any("over-" in w for w in r.warnings)
    # A sine at the structure's 3 Hz with ~1 % error: x_st = f/(c w).
    assert r.stroke.worst_hz == pytest.approx(3.0, abs=0.2)
    f = r.stroke.peak_force_n
    assert r.stroke.required_m == pytest.approx(f / (lr.c_st(1) * 2 * np.pi * 3), rel=0.03)


def test_a_stroke_check_names_only_what_it_exceeds():
    from forcetune.compensator.stroke import StrokeCheck

    over_both = StrokeCheck("a 200 N sine", 0.3, 0.31, 0.31, 0.05, 3.0, 6.0, 1.2, 200.0)
    assert over_both.exceeded == ["stroke", "velocity"] and over_both.limiting == "stroke and velocity"
    assert over_both.largest_peak_force_n == pytest.approx(200 * 0.05 / 0.31)
    assert ("310 mm of stroke against a limit of 50 mm (margin -520.0 %; at 3 Hz, the line of"
            " the band that needs the most stroke)") in over_both.describe()  # fmt: skip
    # the case: 37.22 mm against 70 mm is within; 2.02 m/s against 1.2 m/s is not
    vel = StrokeCheck("a 500 N sine", 0.03722, 0.03722, 0.03722, 0.07, 3.0, 2.02, 1.2, 500.0)
    text = vel.describe()
    assert vel.exceeded == ["velocity"] and "stroke" not in text
    assert "2.02 m/s of piston velocity against a limit of 1.2 m/s (margin -68.3 %)" in text
    from forcetune.rig.limits import at_most  # rounded down: what is printed passes

    assert (f"scale the force by at most {at_most(1.2 / 2.02):.4g} (peak force"
            f" {at_most(500 * 1.2 / 2.02):.4g} N)") in text  # fmt: skip
    assert vel.refusal().details()["limits_exceeded"][0]["quantity"] == "velocity"
    ok = StrokeCheck("a 50 N sine", 0.01, 0.01, 0.01, None, 3.0, 0.2, None, 50.0)
    assert ok.ok is None and ok.largest_scale is None and "margin" not in ok.describe()


def test_stroke_of_a_force_excitation():
    model = lr.identified_model(2)
    ms = design_multisine(kind="force", peak=200.0, band_hz=(0.5, 20.0), starts=2, seed=1)
    options = classic().replace(stroke=0.05)
    r = design(model, options, excitation=ms, force=True)
    st = r.stroke
    assert st.ok is True and st.limit_m == 0.05
    # Independent steady-state computation of x_p = (1/k_lc + S) f, f = (f/f_des) f_des,
    # with the identified inner-loop model the check uses (the one that fits best).
    f = ms.frequencies_hz
    g_r, g_y, g_f = r.coefficients.response(f)
    il = resolve_setting(model, options, None).reference.response(f)
    s = model.structure.compliance(f)
    x = (1 / lr.K_LC + s) * force_ratio(g_r, g_y, s, lr.K_LC, il, g_f)
    xp = periodic_signal(
        ms.lines, ms.amplitudes * np.abs(x), ms.phases + np.angle(x), ms.period_samples * OVERSAMPLE
    )
    assert st.x_p_peak_m == pytest.approx(np.max(np.abs(xp)), rel=1e-9)
    tight = design(model, options.replace(stroke=0.5 * st.required_m), excitation=ms, force=True)
    assert tight.stroke.ok is False
    with pytest.raises(InputError, match="force excitation"):
        design(model, classic(), excitation=design_multisine(kind="position", starts=2))


@pytest.mark.parametrize(
    ("options", "match"),
    [
        (lambda: TuneOptions(band_hz=(5.0, 2.0)), "increasing"),
        (lambda: TuneOptions(form="pid"), "unknown form 'pid'"),
        (lambda: ClassicOptions(delay_method="sinc"), "unknown delay method"),
        (lambda: TuneOptions(stroke=-1.0), "stroke"),
        (lambda: TuneOptions(peak_force=-5.0), "peak force"),
        (lambda: ClassicOptions(objective="best"), "unknown objective"),
        (lambda: ClassicOptions(equalise="maybe"), "equalise"),
        (lambda: TuneOptions(max_command_gain=0.5), "command-gain limit"),
    ],
)
def test_bad_options(options, match):
    with pytest.raises(InputError, match=match):
        options()


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"band_hz": (0.1, 20.0)}, "outside the model's band"),
        ({"band_hz": (0.5, 25.0)}, "outside the model's band"),
        ({"classic": ClassicOptions(inner_loop="delay-rational")}, "no delay-rational"),
        ({"classic": ClassicOptions(prewarp_hz=600.0)}, "prewarp frequency 600 Hz is not below"),
    ],
)
def test_options_the_model_cannot_take(changes, match):
    with pytest.raises(InputError, match=match):
        design(lr.identified_model(2), classic().replace(**changes), force=True)


def test_narrower_band_uses_fewer_lines():
    r = design(lr.identified_model(2), classic().replace(band_hz=(1.0, 10.0)), force=True)
    assert r.f_hz[0] == 1.0 and r.f_hz[-1] == 10.0 and r.lines == 73
    # The predictor's corner: twice the higher of the band's top and three times the
    # structure's resonance on its spring (3.92 Hz on case 2).
    st, k_lc = r.coefficients.model["structure"], lr.K_LC
    coupled = math.sqrt((st["k_st"] + k_lc) / st["m_st"]) / (2 * math.pi)
    assert r.chosen.classic.design.predictor_corner_hz == pytest.approx(2 * 3 * coupled)
    wide = design(lr.identified_model(2), classic(), force=True)
    assert wide.chosen.classic.design.predictor_corner_hz == 40.0


def test_delay_rational_candidate_is_searched_and_the_better_one_kept():
    model = lr.identified_model(1)
    # A delay plus a first-order lag (what identification might fit): 1 ms + 1/(1 + s/w_c).
    dyn = InnerLoopModel(
        "delay-rational", 0.5e-3, 1e-5, 1.0, 0.0, (0.5, 20.0), 0.0, num=(1.0,), den=(1 / 180.0, 1.0)
    )
    r = design(dataclasses.replace(model, inner_loop_dynamic=dyn), classic(equalise="off"),
               force=True)  # fmt: skip
    choice = r.chosen.classic.choice
    assert set(choice.searches) == {"delay", "delay-rational"}
    assert {c.candidate.label for c in choice.scored} == {"delay", "delay-rational"}
    for c in choice.scored:  # no covariance draws: the objective is the nominal spec score
        assert c.value == pytest.approx(choice.searches[c.candidate.label].error, rel=1e-9)
    # The rule: the least designed delay of those using at most half the spec, else the
    # best objective.
    good = [c for c in choice.scored if c.margin <= 0.5]
    pick = (
        min(good, key=lambda c: c.tracking.designed_delay_s)
        if good
        else min(choice.scored, key=lambda c: c.value)
    )
    assert r.chosen.classic.design is pick.design


def test_fixed_internal_delay_and_other_delay_elements():
    model = lr.identified_model(1)
    given = classic(internal_delay_s=5.84e-3)
    r = design(model, given, force=True)
    assert r.chosen.classic.design.internal_delay_s == 5.84e-3
    assert r.chosen.classic.choice is None and r.chosen.classic.how == "given internal delay"
    assert r.predictions["chosen"].tracking.magnitude_max == pytest.approx(1.13, abs=0.01)
    # Off the spec (13 % at the resonance), and worse than no compensation near the
    # resonance (C2 = 1 is judged against its own designed delay): refused.
    assert not r.spec_met
    with pytest.raises(Refused, match=r"tracks worse than no compensation \(C2 = 1\)"):
        design(model, given)
    for method in ("lagrange", "pade"):
        rm = design(model, classic(delay_method=method, equalise="off"), force=True)
        assert rm.chosen.classic.design.delay.method == method
        # Same optimum within the element's error (its phase error is 1e-3 deg or less).
        assert rm.chosen.classic.design.internal_delay_s == pytest.approx(5.66e-3, abs=0.03e-3)
        assert rm.predictions["chosen"].tracking.error_max < 0.015


def test_robust_objective_minimises_the_mean_spec_use_over_the_draws():
    model = lr.identified_model(1)
    # The unequalised search, its objective averaged over 100 rigs drawn from the model's
    # covariance (seed 5).
    still = classic(mc_draws=100, equalise="off").replace(seed=5, drift=NO_DRIFT)
    robust = design(model, still, force=True)
    nominal = design(model, still.replace(classic=ClassicOptions(equalise="off", objective="spec")),
                     force=True)  # fmt: skip
    ens = rig_ensemble(model, robust.f_hz, robust.inner_loop_measured, 100, 5)

    def mean_use(r) -> float:
        g_r, g_y = r.chosen.classic.design.response(r.f_hz)
        return float(np.mean(ens.spec_ratios(g_r, g_y, r.designed_delay_s, Spec())))

    # Same draws: the robust choice cannot be worse on average than the nominal choice;
    # the prediction it reports is still the nominal one.
    assert mean_use(robust) <= mean_use(nominal) + 1e-9
    for s in robust.chosen.classic.choice.scored:  # the mean over the draws, not the nominal
        assert s.value != pytest.approx(s.tracking.score("spec"), rel=1e-6)
    assert robust.chosen.classic.design.internal_delay_s == pytest.approx(5.66e-3, abs=0.02e-3)
    # Without draws the robust objective falls back to the nominal spec score.
    fallback = design(model, classic(equalise="off"), force=True)
    for s in fallback.chosen.classic.choice.scored:
        assert s.value == pytest.approx(s.tracking.score("spec"), rel=1e-9)


def test_complex_objective_and_spec_options():
    model = lr.identified_model(2)
    r = design(model, classic(objective="complex"), force=True)
    t = r.predictions["chosen"].tracking
    # Complex error bounds both: | |H| - 1 | <= e and |phase| <= asin(e).
    assert max(1 - t.magnitude_min, t.magnitude_max - 1) <= t.error_max + 1e-12
    assert np.radians(t.phase_error_max_deg) <= np.arcsin(t.error_max) + 1e-9
    for s in r.chosen.classic.choice.scored:  # what the search minimised
        assert s.value == pytest.approx(s.tracking.score("complex"), rel=1e-9)
    tight_spec = classic(equalise="off").replace(spec=Spec(0.001, 0.1))
    tight = design(model, tight_spec, force=True)
    assert tight.predictions["chosen"].tracking.spec_ratio > 1  # the inner loop's own phase shape
    assert not tight.spec_met and tight.attainability.limiting is not None
    # The equaliser could remove that shape only with an inner-loop model that has it: the
    # refit with the load zeros does not fit this model's measured loop (chi2 far over
    # LOADED_FIT_CHI2), so it is not used and the equalised candidates lose the choice.
    from forcetune.compensator.design import LOADED_FIT_CHI2, resolve_setting

    assert resolve_setting(model, TuneOptions(), None).loaded.chi2 > LOADED_FIT_CHI2
    eq = design(model, classic().replace(spec=Spec(0.001, 0.1)), force=True)
    assert eq.chosen.classic.design.equaliser is None and not eq.chosen.assessment.nominal_met
    with pytest.raises(InputError, match="spec magnitude"):
        Spec(0.0, 1.0)


def test_prediction_covers_the_resonances_between_the_lines():
    """Case 1's resonances are narrower (half-power bandwidth 2 zeta f = 0.06 Hz) than the
    0.125 Hz line spacing: the prediction adds points there, at a sixth of a bandwidth."""
    model = lr.identified_model(1)
    r = result(1)
    st, k_lc = model.structure, model.compliance.k_lc
    bw = st.c_st / (2 * np.pi * st.m_st)
    for k in (st.k_st, st.k_st + k_lc):
        f_r = np.sqrt(k / st.m_st) / (2 * np.pi)
        near = r.f_hz[np.abs(r.f_hz - f_r) < bw]
        assert near.size >= 12 and np.max(np.diff(near)) <= bw / 6 + 1e-12
    assert r.f_hz.size > r.lines == 157


def test_the_spec_not_met_refusal_names_its_levers():
    """A classic design on case 1 misses the robust spec on the drifted rigs: the
    attainability says so and the levers name a narrower band, designed for (forced: on
    this model today's form is also 0.5 % worse than C2 = 1 at 5.5 Hz, a refusal no lever
    lifts, which tune raises first)."""
    r = design(lr.identified_model(1), classic(), force=True)
    a = r.attainability
    assert not a.met and a.limiting == "robustness"
    assert any("worse than no compensation" in w for w in r.warnings)
    (band,) = r.levers
    assert band.kind == "narrower band" and band.option.startswith("--band 0.5 ")
    assert set(band.predicted) == {"nominal_fraction", "robust_fraction"}
    # Unforced, the one line names the refusal no lever lifts and then what is not met,
    # what limits it and the levers (once it named only the first); the error carries the
    # attainability and the levers.
    with pytest.raises(SpecNotMet) as err:
        design(lr.identified_model(1), classic())
    msg = str(err.value)
    assert msg.startswith("the design tracks worse than no compensation (C2 = 1)")
    assert "; the design is not robust over 0.5-20 Hz" in msg and "limited by robustness" in msg
    assert msg.endswith("; or use --force to write this design")
    assert err.value.details["levers"][0]["kind"] == "narrower band"
    assert err.value.details["attainability"]["limiting_factor"] == "robustness"
    # A lever that would not meet both specs is not offered as a way out.
    short = Lever("softer spring", "fit a softer spring, k_LC = 1 N/m", "", meets=False)
    meets = dataclasses.replace(short, text="feed back the force", meets=True)
    line = spec_shortfall(a, [short, meets])
    assert "; not enough either: fit a softer spring" in line
    assert "; or feed back the force" in line and "; or fit" not in line
    assert r.summary()["levers"][0]["option"] == band.option


def test_margins_in_words_say_when_a_loop_has_no_crossover():
    """A loop whose |L| never reaches 1 has no phase margin: said so, not "inf deg at nan
    Hz" (an outside pass, on a lightly damped rig)."""
    from forcetune.compensator.stability import LoopStability

    st = LoopStability(True, True, True, 0.99, 0.995, 1.0, 14.1, 15.96, math.inf, math.nan,
                       0.925, 18.31)  # fmt: skip
    text = st.margins_text()
    assert text.startswith("gain margin 14.1 at 15.96 Hz, no phase margin to state")
    assert "nan" not in text and "inf" not in text
    assert text.endswith("least distance to -1 0.925 at 18.31 Hz")
    finite = dataclasses.replace(st, phase_margin_deg=30.8, phase_margin_hz=4.1)
    assert "phase margin 30.8 deg at 4.1 Hz" in finite.margins_text()
