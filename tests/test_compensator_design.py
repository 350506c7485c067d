"""The compensator against the paper rig's linear physics (physics.md sections 2-4)."""

from __future__ import annotations

import dataclasses
import functools

import linear_rig as lr
import numpy as np
import pytest
from scipy import signal

from forcetune.compensator import c2_one
from forcetune.compensator.prediction import force_ratio, minimax_delay, tracking_error
from forcetune.compensator.predictor import (
    design_compensator,
    discretise_inner_loop,
    predictor_filter,
    with_delay,
)
from forcetune.compensator.stability import loop_stability, rig_plant
from forcetune.compensator.zpoly import bilinear
from forcetune.excitation import periodic_signal
from forcetune.sysid.model import InnerLoopModel, StructureModel

FS = 1024.0
#: A fine grid: the resonances of case 1 are 0.06 Hz wide (zeta 0.01 at 3 Hz).
FINE = np.arange(0.5, 20.0 + 1e-9, 0.005)
LINES = lr.LINES_HZ


@functools.cache
def rig(case: int, grid: str = "fine"):
    f = FINE if grid == "fine" else LINES
    return f, lr.inner_loop(case, f), lr.structure_compliance(case, f)


def structure(case: int, m=lr.M_ST, c=None, k=lr.K_ST) -> StructureModel:
    return StructureModel(m, lr.c_st(case) if c is None else c, k, np.zeros((3, 3)), (0.5, 20))


def delay_model(tau: float) -> InnerLoopModel:
    return InnerLoopModel("delay", tau, 0.0, 1.0, 0.0, (0.5, 20), 0.0)


def continuous_smith_ratio(case, tau, m=lr.M_ST, c=None, k=lr.K_ST, k_lc=lr.K_LC):
    """f/f_des of the continuous Smith predictor with the given models on the true rig."""
    f, il, s_true = rig(case)
    d = design_compensator(structure(case, m, c, k), k_lc, delay_model(tau), FS, form="smith")
    g_r, g_y = d.continuous_response(f, warp=False)
    return f, force_ratio(g_r, g_y, s_true, lr.K_LC, il)


# -- physics.md anchors ----------------------------------------------------------------
@pytest.mark.parametrize(("case", "anchor"), [(1, 0.21), (2, 0.82)])
def test_c2_one_anchor_at_3_hz(case, anchor):
    f, il, s = rig(case)
    base = c2_one(lr.K_LC, FS)
    g_r, g_y = base.g_r.frequency_response(f, FS), base.g_y.frequency_response(f, FS)
    h = force_ratio(g_r, g_y, s, lr.K_LC, il)
    # physics.md gives two digits.
    assert abs(h[np.argmin(np.abs(f - 3.0))]) == pytest.approx(anchor, abs=0.005)


@pytest.mark.parametrize(("case", "lo", "hi"), [(1, 0.9875, 1.0069), (2, 0.9975, 1.0027)])
def test_smith_predictor_with_exact_structure_anchor(case, lo, hi):
    _, h = continuous_smith_ratio(case, 5.65e-3)
    # physics.md quotes 4 digits computed on its own frequency grid; on a 0.005 Hz grid the
    # sharp 3.92 Hz peak of case 1 may come out a few 1e-4 higher.
    assert np.min(np.abs(h)) == pytest.approx(lo, abs=5e-4)
    assert np.max(np.abs(h)) == pytest.approx(hi, abs=5e-4)


def test_naive_delay_fit_peaks_near_1_13_in_case_1():
    f, h = continuous_smith_ratio(1, 5.84e-3)
    assert np.max(np.abs(h)) == pytest.approx(1.13, abs=0.01)
    assert 2.9 < f[np.argmax(np.abs(h))] < 3.1


def test_least_squares_delay_of_the_inner_loop_is_5_84_ms():
    f = LINES
    assert lr.ls_delay(f, lr.inner_loop(1, f)) == pytest.approx(5.84e-3, abs=0.01e-3)
    # The low-frequency equivalent delay is 1/(Kp Kv gamma2 / A_p) = 5.65 ms.
    w = 2 * np.pi * 0.01
    assert -np.angle(lr.inner_loop(2, [0.01]))[0] / w == pytest.approx(5.65e-3, abs=0.01e-3)


# -- sensitivity regression (physics.md section 4, case 1) -----------------------------
def _extremes(h, f, lo=0.5, hi=20.0):
    keep = (f >= lo) & (f <= hi)
    return np.min(np.abs(h[keep])), np.max(np.abs(h[keep]))


def test_sensitivity_to_the_internal_delay():
    f, h = continuous_smith_ratio(1, 1.05 * 5.65e-3)
    # "+23 % at 3 Hz" (physics.md rounds to whole percent and its base delay is 5.65-5.66 ms,
    # which moves the 3 Hz peak between +22 % and +23 %).
    assert 1.205 <= _extremes(h, f, 2.9, 3.1)[1] <= 1.235


@pytest.mark.parametrize(
    ("params", "low", "high"),
    [
        ({"m": 1.03 * lr.M_ST}, 0.78, 1.20),  # "3 % in m_st gives -22 %/+20 %"
        ({"k": 1.03 * lr.K_ST}, 0.87, 1.18),  # "3 % in k_st gives -13 %/+18 %"
        ({"k_lc": 1.03 * lr.K_LC}, 0.97, 1.09),  # "3 % in k_LC gives -3 %/+9 %"
    ],
)
def test_sensitivity_to_structure_errors(params, low, high):
    f, h = continuous_smith_ratio(1, 5.65e-3, **params)
    lo, hi = _extremes(h, f)
    # Tolerance: physics.md rounds these to whole percent; allow 1.5 percentage points.
    assert lo == pytest.approx(low, abs=0.015)
    assert hi == pytest.approx(high, abs=0.015)


def test_damping_errors_matter_little_and_case_2_is_ten_times_less_sensitive():
    f, h = continuous_smith_ratio(1, 5.65e-3, c=1.5 * lr.c_st(1))
    lo, hi = _extremes(h, f)
    assert max(1 - lo, hi - 1) < 0.05  # "+50 % in zeta gives +-2.5 %" (to the 3.92 Hz peak)
    dev = {}
    for case in (1, 2):
        f, h = continuous_smith_ratio(case, 5.65e-3, m=1.03 * lr.M_ST)
        lo, hi = _extremes(h, f)
        dev[case] = max(1 - lo, hi - 1)
    assert dev[2] < dev[1] / 8


# -- the discrete filters --------------------------------------------------------------
@pytest.mark.parametrize("form", ["smith", "predictive"])
@pytest.mark.parametrize("method", ["thiran", "lagrange", "pade"])
def test_discrete_filters_equal_the_continuous_formulas_up_to_the_delay_element(form, method):
    f = LINES
    d = design_compensator(
        structure(1), lr.K_LC, delay_model(5.66e-3), FS, form=form, delay_method=method
    )
    g_r, g_y = d.response(f)
    # 1) Same algebra: continuous formulas at the warped frequency, with the delay element's
    # own response in place of exp(-j w tau), give the discrete filters to rounding.
    c_r, c_y = d.continuous_response(f, warp=True, delay_response=d.delay.response(f, FS))
    algebra = max(np.max(np.abs(g_r / c_r - 1)), np.max(np.abs(g_y / c_y - 1)))
    assert algebra < 1e-7
    # 2) Against the ideal delay, the difference is the delay element's error times the
    # filter's sensitivity to the inner-loop model, |d ln G / d ln IL| (computed by perturbing
    # IL by a relative 1e-7).
    i_r, i_y = d.continuous_response(f, warp=True)
    eps = d.delay.relative_error(f, FS)
    ideal = np.exp(-2j * np.pi * f * d.internal_delay_s)
    p_r, p_y = d.continuous_response(f, warp=True, delay_response=ideal * (1 + 1e-7))
    sens_r, sens_y = np.abs(p_r / i_r - 1) / 1e-7, np.abs(p_y / i_y - 1) / 1e-7
    # Floor: the rounding seen in 1) (the order-3 Thiran error, ~1e-10, is near it).
    floor = 2 * algebra + 1e-12
    assert np.all(np.abs(g_r / i_r - 1) <= 1.01 * sens_r * np.abs(eps) + floor)
    assert np.all(np.abs(g_y / i_y - 1) <= 1.01 * sens_y * np.abs(eps) + floor)


def test_bilinear_warping_is_the_only_other_difference():
    d = design_compensator(structure(2), lr.K_LC, delay_model(5.66e-3), FS, form="smith")
    f = LINES
    g_r, _ = d.response(f)
    c_r, _ = d.continuous_response(f, warp=False)
    # Tustin maps w to w' = 2 fs tan(w T/2): relative shift (w T)^2/12 = 1.2e-3 at 20 Hz; the
    # response of smooth parts moves by about that much.
    assert np.max(np.abs(g_r / c_r - 1)) < 5e-3
    pre = design_compensator(
        structure(2), lr.K_LC, delay_model(5.66e-3), FS, form="smith", prewarp_hz=3.0
    )
    p_r, _ = pre.response(np.array([3.0]))
    c3, _ = pre.continuous_response(np.array([3.0]), warp=False)
    e3 = pre.delay.relative_error(np.array([3.0]), FS)
    assert abs(p_r[0] / c3[0] - 1) < 100 * abs(e3[0]) + 1e-9  # exact at the prewarp frequency


def test_smith_predictor_filters_are_unstable_on_case_1_and_stable_on_case_2():
    # D = 1 - P (1 - exp(-s tau)): zeros where m s^2 + c s + k_st + k_lc exp(-s tau) = 0; the
    # delayed k_lc acts as damping -k_lc tau = -110 N s/m > c_st = 29 N s/m in case 1.
    # Continuous estimate of the growth rate: (k_lc tau - c) / (2 m) = 0.52 1/s.
    d1 = design_compensator(structure(1), lr.K_LC, delay_model(5.65e-3), FS, form="smith")
    assert not d1.is_stable()
    growth = np.log(d1.max_pole_radius()) * FS
    assert growth == pytest.approx((lr.K_LC * 5.65e-3 - lr.c_st(1)) / (2 * lr.M_ST), rel=0.05)
    d2 = design_compensator(structure(2), lr.K_LC, delay_model(5.65e-3), FS, form="smith")
    assert d2.is_stable()


@pytest.mark.parametrize("case", [1, 2])
def test_predictive_filters_are_stable_and_poles_are_the_known_factors(case):
    d = design_compensator(structure(case), lr.K_LC, delay_model(5.66e-3), FS)
    assert d.is_stable()
    # Poles of G_r: structure S (bilinear), predictor (1 + s tau_f)^3, Thiran denominator.
    _, s_den = bilinear([1.0], [lr.M_ST, lr.c_st(case), lr.K_ST], FS)
    expected = np.roots(s_den)
    got = d.g_r.poles()
    assert min(np.min(np.abs(got - p)) for p in expected) < 1e-9


def test_smith_g_r_diverges_when_run_open_loop_on_case_1():
    d = design_compensator(structure(1), lr.K_LC, delay_model(5.65e-3), FS, form="smith")
    n = int(30 * FS)
    lines = np.arange(1, 41) * 4  # 0.5 ... 20 Hz lines of a 8 s period
    f_des = 100 * np.tile(periodic_signal(lines, np.ones(40), np.zeros(40), 8192), 4)[:n]
    r = signal.lfilter(d.g_r.num, d.g_r.den, f_des)
    early = np.max(np.abs(r[: int(2 * FS)]))
    late = np.max(np.abs(r[-int(FS) :]))
    # Growth exp(0.52 x 27 s) ~ 1e6: the open-loop G_r path runs away.
    assert late > 1e4 * early


def test_predictor_filter_inverts_the_inner_loop_to_its_order():
    il = delay_model(5.66e-3)
    for n in (1, 2, 3):
        qn, qd = predictor_filter(il, n, 40.0)
        s = 2j * np.pi * np.array([0.5, 1.0])
        w = 1 - np.polyval(qn, s) / np.polyval(qd, s) * np.exp(-s * il.tau_s)
        # 1 - Q IL = O(s^(n+1)): halving the frequency divides it by 2^(n+1).
        assert abs(w[1] / w[0]) == pytest.approx(2 ** (n + 1), rel=0.02)
    rational = InnerLoopModel(
        "delay-rational",
        5e-3,
        0.0,
        0.98,
        0.0,
        (0.5, 20),
        0.0,
        num=(1e-3, 1.0),
        den=(1e-6, 2e-3, 1.0),
    )
    qn, qd = predictor_filter(rational, 3, 40.0)
    s = 2j * np.pi * np.array([0.25, 0.5])
    w = 1 - np.polyval(qn, s) / np.polyval(qd, s) * rational.response(s.imag / (2 * np.pi))
    assert abs(w[1] / w[0]) == pytest.approx(16, rel=0.02)


# -- predictions -------------------------------------------------------------------------
@pytest.mark.parametrize("case", [1, 2])
def test_predictive_form_is_exact_when_the_models_are(case):
    # The rig *is* the internal model (delay inner loop, identified structure): f/f_des must
    # be IL = exp(-j w tau) up to the fractional-delay error and the bilinear warping of S.
    # With W = 1 - Q IL the residual is f/f_des / IL - 1 = k (S_d - S) W / (1 + k S W):
    # the warping error of S only enters through the predictor's residual W.
    f = LINES
    tau = 5.66e-3
    d = design_compensator(structure(case), lr.K_LC, delay_model(tau), FS)
    g_r, g_y = d.response(f)
    il = np.exp(-2j * np.pi * f * tau)
    s_true = lr.structure_compliance(case, f)
    h = force_ratio(g_r, g_y, s_true, lr.K_LC, il)
    s_num, s_den = d.parts["S"]
    zi = np.exp(-2j * np.pi * f / FS)
    s_d = np.polyval(s_num[::-1], zi) / np.polyval(s_den[::-1], zi)
    w = 1 - g_y * il
    bound = np.abs(lr.K_LC * (s_d - s_true) * w / (1 + lr.K_LC * s_true * w))
    err = np.abs(h / il - 1)
    assert np.all(err <= 1.05 * bound + 1e-7)
    assert np.max(err) < 2e-5


def test_predictive_form_is_robust_to_structure_errors_where_smith_is_not():
    f, il, s = rig(1, "lines")
    worst = {}
    for form in ("smith", "predictive"):
        devs = []
        for m, k in ((1.03, 1), (0.97, 1), (1, 1.03), (1, 0.97)):
            d = design_compensator(
                structure(1, m * lr.M_ST, None, k * lr.K_ST),
                lr.K_LC,
                delay_model(5.66e-3),
                FS,
                form=form,
            )
            h = force_ratio(*d.response(f), s, lr.K_LC, il)
            devs.append(np.max(np.abs(np.abs(h) - 1)))
        worst[form] = max(devs)
    # physics.md: 3 % in m_st or k_st moves the Smith predictor by ~20 %; the predictor form
    # only lets the structure model fill the O(s^4) residual of Q, so ~1 %.
    assert worst["smith"] > 0.15
    assert worst["predictive"] < 0.02


def test_tracking_error_definition():
    f = LINES
    tau = 6e-3
    h = 1.01 * np.exp(-2j * np.pi * f * tau)
    t = tracking_error(f, h)
    assert t.designed_delay_s == pytest.approx(tau, abs=1e-9)
    assert t.error_max == pytest.approx(0.01, abs=1e-9)
    assert t.magnitude_min == pytest.approx(1.01) and t.phase_error_max_deg < 1e-6
    assert minimax_delay(f, h) == pytest.approx(tau, abs=1e-9)
    fixed = tracking_error(f, h, designed_delay_s=tau + 1e-4)
    assert fixed.phase_error_max_deg == pytest.approx(np.degrees(2 * np.pi * 20 * 1e-4), rel=1e-6)


# -- time domain: the file's coefficients reproduce the prediction ------------------------
def test_lfilter_loop_reproduces_the_predicted_force_ratio():
    case = 2  # closed-loop poles decay in 0.3 s, so 6 s of transient is plenty
    model = lr.identified_model(case)
    d = design_compensator(model.structure, lr.K_LC, with_delay(model.inner_loop, 5.66e-3), FS)
    coeffs = d.coefficients()
    # A discrete linear rig: the identified inner loop (delay, order-5 Thiran) and P.
    il_num, il_den, _ = discretise_inner_loop(model.inner_loop, FS, "thiran", 5)
    p_num, p_den = bilinear([lr.K_LC], [lr.M_ST, lr.c_st(case), lr.K_ST + lr.K_LC], FS)
    period = 2048  # 2 s, lines every 0.5 Hz
    lines = np.arange(1, 41)
    rng = np.random.default_rng(1)
    one = periodic_signal(lines, np.full(40, 5.0), rng.uniform(0, 2 * np.pi, 40), period)
    f_des = np.tile(one, 4)
    f = lr.simulate_force_loop(coeffs, il_num, il_den, p_num, p_den, lr.K_LC, f_des)
    spec = np.fft.rfft(f[-period:])[lines] / np.fft.rfft(one)[lines]
    fl = lines * FS / period
    il = il_num_den = np.polyval(il_num[::-1], np.exp(-2j * np.pi * fl / FS)) / np.polyval(
        il_den[::-1], np.exp(-2j * np.pi * fl / FS)
    )
    del il_num_den
    g_r, g_y = coeffs.g_r.frequency_response(fl, FS), coeffs.g_y.frequency_response(fl, FS)
    sd = np.polyval(p_num[::-1], np.exp(-2j * np.pi * fl / FS)) / np.polyval(
        p_den[::-1], np.exp(-2j * np.pi * fl / FS)
    )
    # P = k S / (1 + k S)  =>  S = P / (k (1 - P)).
    s_d = sd / (lr.K_LC * (1 - sd))
    predicted = force_ratio(g_r, g_y, s_d, lr.K_LC, il)
    # Residual transient after 6 s: exp(-6 / 0.31) ~ 4e-9; rounding is smaller still.
    assert np.max(np.abs(spec / predicted - 1)) < 1e-6


def test_loop_stability_margins_of_c2_one_follow_the_physics():
    model = lr.identified_model(1)
    st = model.structure
    plant = rig_plant(st.m_st, st.c_st, st.k_st, lr.K_LC, model.inner_loop, FS)
    base = c2_one(lr.K_LC, FS)
    s = loop_stability(base.g_r, base.g_y, plant, FS)
    assert s.stable
    # With C2 = 1 the loop L = -P IL passes -1 at the structure's 3 Hz with a phase
    # c w / k_lc + w tau = 0.028 + 0.11 rad ~ 7.9 deg (paper eq. 7b: the delay adds damping).
    assert s.phase_margin_hz == pytest.approx(3.0, abs=0.05)
    assert s.phase_margin_deg == pytest.approx(
        np.degrees(0.0282 + 2 * np.pi * 3 * 5.84e-3), abs=0.5
    )


def test_unstable_closed_loop_is_detected():
    # An internal delay far too long over-predicts x_st: the predictor then adds negative
    # damping to the structure (case 1 has only c w / k_lc = 1.6 deg of phase to spare).
    model = lr.identified_model(1)
    st = model.structure
    plant = rig_plant(st.m_st, st.c_st, st.k_st, lr.K_LC, model.inner_loop, FS)
    d = design_compensator(st, lr.K_LC, with_delay(model.inner_loop, 8.5e-3), FS)
    s = loop_stability(d.g_r, d.g_y, plant, FS)
    assert d.is_stable() and not s.closed_loop_stable and not s.stable
    assert "closed loop" in s.reason()
    ok = design_compensator(st, lr.K_LC, with_delay(model.inner_loop, 5.84e-3), FS)
    assert loop_stability(ok.g_r, ok.g_y, plant, FS).stable


def test_design_records_its_choices():
    d = design_compensator(
        structure(2), lr.K_LC, delay_model(5.7e-3), FS, predictor_order=2, predictor_corner_hz=50.0
    )
    info = d.describe()
    assert info["form"] == "predictive" and info["predictor_order"] == 2
    assert info["internal_delay_s"] == 5.7e-3
    c = d.coefficients({"x": 1}, {"designed_delay_s": 6e-3})
    assert c.delay["method"] == "thiran" and c.delay["order"] == 3
    assert c.delay["designed_delay_s"] == 6e-3 and c.model == {"x": 1}
    assert dataclasses.asdict(d.delay)["integer_samples"] == 3  # 5.84 samples = 3 + 2.84
