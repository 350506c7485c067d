"""The inner-loop equaliser, its internal model, and today's predictive form on rigs far
from a delay.

Rigs: the bundled ``peaking-loop`` (x_p/x_cmd up to 1.19 at 17.4 Hz) and ``lagging-loop``
(0.31 at 20 Hz), and the paper rigs, each as identification would see it without noise
(:func:`linear_rig.simulated_model`); the "truth" is the simulator's exact linear
response of the coefficient file (:func:`forcetune.simulator.response.force_frf`).  The
predictive form is designed alone (``form="predictive"``; it is one candidate of tune's
default); where it misses the robust spec on the drifted rigs the design is forced.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import designs
import linear_rig as lr
import numpy as np
import pytest

from forcetune.compensator.classic import rolloff_grid
from forcetune.compensator.design import SpecNotMet, design, resolve_setting
from forcetune.compensator.drift import DriftRanges, vary_inner_loop
from forcetune.compensator.equaliser import (
    LOAD_ZERO_TOLERANCE,
    MIN_ZERO_DAMPING,
    Rolloff,
    design_equaliser,
    split_zeros,
    structure_on_spring,
)
from forcetune.compensator.options import ClassicOptions, TuneOptions
from forcetune.compensator.prediction import Spec, force_ratio, tracking_error
from forcetune.compensator.predictor import design_compensator
from forcetune.compensator.stability import closed_loop_poles, rig_plant, rig_plants
from forcetune.compensator.tuning import predicted_tracking
from forcetune.errors import InputError
from forcetune.rig import load_rig
from forcetune.simulator.response import force_frf, force_loop_poles, inner_loop_frf
from forcetune.sysid.loaded_inner_loop import fit_loaded_inner_loop
from forcetune.sysid.model import InnerLoopModel, StructureModel

F = lr.LINES_HZ
#: Inner-loop drift only (valve bandwidth and transport delay; the structure ranges still
#: cover the fit's uncertainty).
VALVE_AND_DELAY = DriftRanges(loop_gain=0.0, k_st=0.0, m_st=0.0, c_st=0.0)


@functools.cache
def model(name: str):
    return lr.simulated_model(name)


def classic(**kw) -> TuneOptions:
    return designs.classic_options(**kw)


@functools.cache
def tuned(name: str, **kw):
    """The predictive form (equaliser auto) with 100 drawn rigs, written whatever the
    checks say."""
    return design(model(name), classic(mc_draws=100, **kw), rig=name, force=True)


def true_tracking(name: str, coefficients, spec: Spec | None = None, tau_d=None):
    """What the simulated rig does with the coefficients, at the lines."""
    h = force_frf(load_rig(name), coefficients, F)["f"]
    return tracking_error(F, h, tau_d, spec or Spec())


def reference(name: str, options: TuneOptions | None = None) -> InnerLoopModel:
    """The inner-loop model a design's state-space checks use (the best-fitting one)."""
    return resolve_setting(model(name), options or TuneOptions(), load_rig(name)).reference


# -- the pieces ------------------------------------------------------------------------
@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_rolloff_is_a_butterworth_low_pass(order):
    r = Rolloff(order, 50.0)
    assert abs(r.response(np.array([0.0]))[0]) == pytest.approx(1.0)
    assert abs(r.response(np.array([50.0]))[0]) == pytest.approx(1 / math.sqrt(2))
    f = np.array([200.0, 400.0])
    # -20 dB/decade per order well above the corner.
    ratio = np.abs(r.response(f[1:]) / r.response(f[:1]))[0]
    assert ratio == pytest.approx(2.0**-order, rel=0.05)
    # Group delay at DC from the polynomial against the numerical phase slope.
    df = 1e-3
    slope = -np.angle(r.response(np.array([df]))[0]) / (2 * np.pi * df)
    assert r.group_delay_s() == pytest.approx(slope, rel=1e-5)


def test_rolloff_and_zero_checks():
    with pytest.raises(InputError, match="roll-off order"):
        Rolloff(-1, 50.0)
    with pytest.raises(InputError, match="roll-off corner"):
        Rolloff(2, 0.0)
    with pytest.raises(InputError, match="vanishes at s = 0"):
        split_zeros(np.array([1.0, 0.0]))


def test_right_half_plane_zeros_are_mirrored_into_an_all_pass():
    # (1 - s/a): a non-minimum-phase zero at +a, and a lightly damped pair.
    a = 2 * np.pi * 40
    num = np.polymul([-1 / a, 1.0], [1 / (2 * np.pi * 30) ** 2, 0.0, 1.0])
    z = split_zeros(num)
    assert not z.load and z.mirrored == 1 and z.damped == 2
    assert np.all(np.roots(z.other_eq).real < 0)
    il = InnerLoopModel(
        "delay-rational", 1e-3, 0, 1.0, 0, (0.5, 20), 0, tuple(num), (1.0, 1.0, 1.0, 1.0)
    )
    eq = design_equaliser(il, Rolloff(3, 100.0))
    f = np.array([1.0, 5.0, 10.0])
    allpass = np.polyval(z.other, 2j * np.pi * f) / np.polyval(z.other_eq, 2j * np.pi * f)
    # Magnitude 1 away from the damped pair; its phase is a delay at low frequency.
    assert np.abs(allpass) == pytest.approx(1.0, rel=0.01)
    # 2/a from the mirrored zero, 2 zeta/w from the damping given to the undamped pair.
    w30 = 2 * np.pi * 30
    assert eq.allpass_delay_s() == pytest.approx(2 / a + 2 * MIN_ZERO_DAMPING / w30, rel=1e-6)
    assert any("mirrored" in n for n in eq.notes)


def test_load_zeros_are_the_structure_on_its_spring():
    m = model("peaking-loop")
    st, k = m.structure, m.compliance.k_lc
    dyn = m.inner_loop_dynamic
    z = split_zeros(np.asarray(dyn.num), st, k)
    # One of the free pairs is the load pair; the other zeros are those of the other pairs
    # (peaking-loop: a second pair, the closed loop's 23 Hz poles with zeros that hold
    # the delay inside the loop).
    pairs = dyn.factors.count("pair")
    assert z.load and z.other.size == 2 * (pairs - 1) + 1
    n_p = structure_on_spring(st, k)
    f_z = [v for key, v in dyn.params.items() if key.startswith("pair.f_z_hz")]
    f_load = np.sqrt(n_p[2] / n_p[0]) / (2 * np.pi)
    assert min(f_z, key=lambda v: abs(v - f_load)) == pytest.approx(f_load, rel=1e-3)
    # A structure 3 % stiffer than the load pair: no longer within the tolerance?
    off = StructureModel(
        st.m_st, st.c_st, st.k_st * (1 + 4 * LOAD_ZERO_TOLERANCE), st.covariance, st.band_hz
    )
    assert not split_zeros(np.asarray(dyn.num), off, k).load


@pytest.mark.parametrize("name", ["peaking-loop", "lagging-loop", "paper-case1", "paper-case2"])
def test_refit_with_load_zeros_fits_the_simulated_inner_loop(name):
    m = model(name)
    fit = fit_loaded_inner_loop(
        m.frf["inner_loop"], m.structure, m.compliance.k_lc, m.inner_loop_dynamic
    )
    n_p = structure_on_spring(m.structure, m.compliance.k_lc)
    # num is N_P / N_P(0), times the zeros of any other pair of the free fit: exactly.
    others = [f for f in fit.model.factors if f != "load"]
    assert fit.model.factors[-1] == "load"
    quotient, remainder = np.polydiv(np.asarray(fit.model.num), n_p / n_p[-1])
    assert np.max(np.abs(remainder)) < 1e-12 * np.max(np.abs(fit.model.num))
    assert quotient.size == 2 * others.count("pair") + 1
    # Two fewer parameters than the free fit, and still within 0.05 % / 0.05 deg of the
    # simulator's own loop (whose oil column and hold no low-order model holds exactly).
    assert fit.model.max_magnitude_error < 5e-4 and fit.model.max_phase_error_deg < 0.05
    assert fit.model.fits_data


# -- the equalised design --------------------------------------------------------------
@pytest.mark.parametrize("name", ["peaking-loop", "lagging-loop", "paper-case2"])
def test_equalised_force_is_the_designed_delay_with_exact_models(name):
    """With the internal model as the rig's inner loop, f/f_des = exp(-s tau) R exactly (the
    continuous formulas), and the discrete filters equal them up to the delay element."""
    m = model(name)
    fit = fit_loaded_inner_loop(
        m.frf["inner_loop"], m.structure, m.compliance.k_lc, m.inner_loop_dynamic
    )
    ro = Rolloff(3, 60.0)
    d = design_compensator(
        m.structure, m.compliance.k_lc, fit.model, 1024.0, rolloff=ro, predictor_corner_hz=40.0
    )
    il = d.inner_loop.response(F)
    g_r, g_y = d.continuous_response(F, warp=False)
    ratio = force_ratio(g_r, g_y, m.structure.compliance(F), m.compliance.k_lc, il)
    target = np.exp(-2j * np.pi * F * d.inner_loop.tau_s) * ro.response(F)
    assert np.max(np.abs(ratio / target - 1)) < 1e-9
    # Discrete against continuous (bilinear warping of the rational parts, with the ideal
    # delay replaced by the delay element's response): the same to 1e-6, 1e-5 where the
    # internal model has a pair above the band (lagging-loop: zeros and poles near 112 Hz,
    # zeta 0.2, whose inverse makes G_r two orders higher: its direct form agrees to 4e-6).
    fd = d.delay.response(F, 1024.0)
    gc_r, gc_y = d.continuous_response(
        F, warp=True, delay_response=d.inner_loop.gain * fd / d.inner_loop.gain
    )
    g_d_r, g_d_y = d.response(F)
    tol = 1e-5 if "pair" in fit.model.factors else 1e-6
    assert np.max(np.abs(g_d_r / gc_r - 1)) < tol and np.max(np.abs(g_d_y / gc_y - 1)) < tol


@pytest.mark.parametrize("name", ["peaking-loop", "paper-case1"])
def test_equalised_g_r_holds_only_well_conditioned_poles(name):
    """The structure-on-spring pair cancels analytically: G_r's poles are the structure's,
    the predictor's, the roll-off's and the delay element's, and the direct form
    reproduces the design to 1e-5 in double precision on these lightly damped rigs (the
    unequalised G_r times the equaliser holds both pairs and is off by 0.2 % and more)."""
    m = model(name)
    fit = fit_loaded_inner_loop(
        m.frf["inner_loop"], m.structure, m.compliance.k_lc, m.inner_loop_dynamic
    )
    d = design_compensator(
        m.structure,
        m.compliance.k_lc,
        fit.model,
        1024.0,
        rolloff=Rolloff(3, 60.0),
        predictor_corner_hz=40.0,
    )
    # M, Q, R, the delay element and the other zeros of the internal model (the inverse
    # of a second free pair, where the free fit has one)
    other = split_zeros(np.asarray(fit.model.num), m.structure, m.compliance.k_lc).other
    assert d.g_r.den.size - 1 == 2 + 3 + 3 + d.delay.order + (other.size - 1)
    assert d.conditioning(F)["double"] < 1e-5
    # The load pair (its zeros) is not among G_r's poles.
    n_p = structure_on_spring(m.structure, m.compliance.k_lc)
    z_load = np.exp(np.roots(n_p) / 1024.0)
    poles = d.g_r.poles()
    assert np.min(np.abs(poles[:, None] - z_load[None, :])) > 1e-3
    assert d.is_stable()


def test_peaking_rig_is_tracked_to_the_spec_from_identified_models():
    r = tuned("peaking-loop")
    d = r.chosen.classic.design
    assert d.equaliser is not None and r.chosen.assessment.nominal_met
    t = true_tracking("peaking-loop", r.coefficients, tau_d=r.designed_delay_s)
    assert 0.98 < t.magnitude_min and t.magnitude_max < 1.02 and t.phase_error_max_deg < 3.0
    # Today's compensator (no equaliser) follows the inner loop's peak.
    choice = r.chosen.classic.choice
    plain = min((s for s in choice.scored if s.design.equaliser is None), key=lambda s: s.value)
    _, unequalised = predicted_tracking(plain.design, r.f_hz, r.inner_loop_measured,
                                        model("peaking-loop").structure.compliance(r.f_hz),
                                        model("peaking-loop").compliance.k_lc)  # fmt: skip
    assert unequalised.magnitude_max > 1.10
    assert choice.chosen.command_gain <= 4.0 + 1e-9  # the search's limit on |G_r k_lc|
    assert r.monte_carlo.stable_fraction == 1.0 and r.monte_carlo.corners_stable


def test_lagging_rig_needs_more_command_gain_for_the_whole_band():
    """|x_p/x_cmd| falls to 0.307 at 20 Hz: equalising it needs 3.3 times the command
    there, over the limit of 4 once the roll-off is allowed for; at 8 the nominal spec is
    met over 0.5-20 Hz.  Either way the drifted rigs miss the robust spec at the
    structure's resonance, and the band that meets both is named."""
    with pytest.raises(SpecNotMet) as err:
        design(model("lagging-loop"), classic(), rig="lagging-loop")
    a = err.value.attainability
    assert not a.met and a.best.spec_ratio > 1.0 and a.best.magnitude_min < 0.98
    lo, hi = a.attainable_band_hz
    f_st = math.sqrt(model("lagging-loop").structure.k_st / model("lagging-loop").structure.m_st)
    assert lo == 0.5 and hi < f_st / (2 * math.pi)
    assert [lv.option for lv in err.value.levers] == [f"--band {lo:g} {hi:g}"]
    wide = design(model("lagging-loop"), classic().replace(max_command_gain=8.0),
                  rig="lagging-loop", force=True)  # fmt: skip
    assert wide.chosen.assessment.nominal_met
    assert wide.chosen.classic.choice.chosen.command_gain > 4.0
    assert wide.chosen.classic.design.equaliser is not None


def test_the_band_lever_is_what_a_design_for_that_band_delivers():
    """The band tune names on lagging-loop (below the structure's 3.08 Hz, where the
    design made for 0.5-20 Hz meets both specs) is designed for before it is offered: the
    lever's numbers and its ``meets`` are that design's.  Over that band today's form
    tracks the simulator's rig to 0.02 % (the predictor's corner held above the coupled
    resonance, classic.PREDICTOR_RESONANCE_FACTOR) but keeps only 0.18 from -1 (0.3
    asked): the lever says so instead of promising the band."""
    with pytest.raises(SpecNotMet) as err:
        design(model("lagging-loop"), classic(), rig="lagging-loop")
    (lever,) = [lv for lv in err.value.levers if lv.kind == "narrower band"]
    lo, hi = lever.values["band_hz"]
    assert lo == 0.5 and hi < 3.08
    again = design(model("lagging-loop"), classic().replace(band_hz=(lo, hi)),
                   rig="lagging-loop", force=True, find_levers=False)  # fmt: skip
    assert lever.meets == again.control_met
    a = again.chosen.assessment
    assert lever.predicted == {
        "nominal_fraction": a.nominal_fraction, "robust_fraction": a.robust_fraction
    }  # fmt: skip
    assert again.spec_met and not again.chosen.margins_met(again.requirements)
    assert not lever.meets and "least distance to -1" in lever.text
    f = F[F <= hi]
    h = force_frf(load_rig("lagging-loop"), again.coefficients, f)["f"]
    t = tracking_error(f, h, again.designed_delay_s)
    assert 0.98 < t.magnitude_min and t.magnitude_max < 1.02 and t.phase_error_max_deg < 3.0


@pytest.mark.parametrize(
    ("name", "spec"), [("paper-case1", Spec(0.02, 3.0)), ("paper-case2", Spec(0.01, 2.0))]
)
def test_paper_rigs_are_no_worse_than_without_the_equaliser(name, spec):
    r = design(model(name), classic().replace(spec=spec), rig=name, force=True)
    plain = design(model(name), classic(equalise="off").replace(spec=spec), rig=name, force=True)
    t = true_tracking(name, r.coefficients, spec, r.designed_delay_s)
    t0 = true_tracking(name, plain.coefficients, spec, plain.designed_delay_s)
    assert t.spec_ratio <= t0.spec_ratio + 1e-3 and t.spec_ratio < 0.5
    assert r.designed_delay_s <= plain.designed_delay_s + 1e-4


def test_equalise_off_on_and_the_rolloff_option():
    m = model("peaking-loop")
    off = design(m, classic(equalise="off"), rig="peaking-loop", force=True)
    assert off.chosen.classic.design.equaliser is None and not off.spec_met
    assert not off.chosen.assessment.nominal_met  # the inner loop's 19 % peak stays
    on = design(m, classic(equalise="on", rolloff=Rolloff(3, 50.0)), rig="peaking-loop",
                force=True)  # fmt: skip
    assert on.chosen.classic.design.equaliser.rolloff == Rolloff(3, 50.0)
    assert all(c.design.equaliser is not None for c in on.chosen.classic.choice.scored)
    with pytest.raises(InputError, match="equalise"):
        ClassicOptions(equalise="maybe")
    with pytest.raises(InputError, match="command-gain limit"):
        TuneOptions(max_command_gain=0.5)
    with pytest.raises(InputError, match="predictive form"):
        design_compensator(
            m.structure,
            m.compliance.k_lc,
            m.inner_loop,
            1024.0,
            form="smith",
            rolloff=Rolloff(2, 50.0),
        )


def test_rolloff_grid_is_one_lattice_for_every_band():
    """Corners on quarter-octaves of 10 Hz from 1.25 to 8 times the band's top: a narrower
    band tries the wider band's corners that fall in its own range (a rerun with the
    attainable band reproduces the choice)."""
    il = model("lagging-loop").inner_loop_dynamic
    wide = {(r.order, round(r.corner_hz, 9)) for r in rolloff_grid(il, 20.0, 1024.0)}
    narrow = {(r.order, round(r.corner_hz, 9)) for r in rolloff_grid(il, 15.0, 1024.0)}
    for _, c in wide | narrow:
        k = 4 * math.log2(c / 10.0)
        assert k == pytest.approx(round(k), abs=1e-9)
    assert min(c for _, c in narrow) >= 1.25 * 15.0 and max(c for _, c in narrow) <= 8 * 15.0
    assert {x for x in wide if x[1] <= 8 * 15.0} <= narrow
    assert {o for o, _ in wide} == {2, 3}  # the relative degree of lowpass2 and one more


# -- rig variation ---------------------------------------------------------------------
@pytest.mark.parametrize("name", ["peaking-loop", "lagging-loop", "paper-case1"])
@pytest.mark.parametrize(
    "change",
    [("valve", -0.1), ("valve", 0.1), ("delay", -1), ("delay", 1), ("gain", -0.03), ("gain", 0.03)],
)
def test_open_loop_proxy_reproduces_the_simulated_rig_change(name, change):
    """Valve bandwidth, transport delay and loop gain changed in the rig file against the
    same changes applied to the measured loop's open loop (IL / (1 - IL)): within 7 % of
    the change itself (1-6 % measured on the bundled rigs)."""
    rig = load_rig(name)
    what, amount = change
    if what == "valve":
        other = dataclasses.replace(
            rig,
            servovalve=dataclasses.replace(
                rig.servovalve, bandwidth_hz=rig.servovalve.bandwidth_hz * (1 + amount)
            ),
        )
        ch = [amount, 0.0, 0.0]
    elif what == "delay":
        c = rig.controller
        other = dataclasses.replace(
            rig,
            controller=dataclasses.replace(
                c, transport_delay_samples=c.transport_delay_samples + amount
            ),
        )
        ch = [0.0, amount / c.inner_rate_hz, 0.0]
    else:
        other = dataclasses.replace(
            rig, controller=dataclasses.replace(rig.controller, kp=rig.controller.kp * (1 + amount))
        )
        ch = [0.0, 0.0, amount]
    h0, h1 = inner_loop_frf(rig, F), inner_loop_frf(other, F)
    proxy = vary_inner_loop(h0[None, :], F, rig.servovalve.bandwidth_hz, np.array([ch]))[0]
    sim_change = h1 / h0 - 1
    assert np.max(np.abs(proxy / h0 - 1 - sim_change)) <= 0.07 * np.max(np.abs(sim_change))


def test_discrete_varied_plant_is_the_proxy_on_the_model():
    m = model("peaking-loop")
    fit = fit_loaded_inner_loop(
        m.frf["inner_loop"], m.structure, m.compliance.k_lc, m.inner_loop_dynamic
    ).model
    st, k = m.structure, m.compliance.k_lc
    f = np.array([1.0, 5.0, 10.0, 17.5])
    base = rig_plant(st.m_st, st.c_st, st.k_st, k, fit, 1024.0).frequency_response(f, 1024.0)
    for change in ([0.1, 0.0, 0.0], [-0.1, 1 / 8192, 0.03]):
        varied = rig_plant(
            st.m_st, st.c_st, st.k_st, k, fit, 1024.0, "thiran", 3, 30.0, np.array(change)
        )
        discrete = varied.frequency_response(f, 1024.0) / base
        il = fit.response(f)
        proxy = vary_inner_loop(il[None, :], f, 30.0, np.array([change]))[0] / il
        assert np.max(np.abs(discrete - proxy)) < 2e-3


@pytest.mark.parametrize("name", ["peaking-loop", "lagging-loop", "paper-case1", "paper-case2"])
def test_loop_poles_are_the_simulated_rigs(name):
    """The state-space loop of compensator and identified model has the poles of the
    simulator's own force loop (its physics, at 4096 or 8192 Hz inside), also with the
    valve bandwidth or the transport delay changed."""
    m, rig = model(name), load_rig(name)
    options = classic()
    r = design(m, options, rig=name, force=True)
    d = r.chosen.classic.design
    st, k = m.structure, m.compliance.k_lc
    for dv, dd in ((0, 0), (-1, 1), (1, -1)):
        valve = dataclasses.replace(
            rig.servovalve, bandwidth_hz=rig.servovalve.bandwidth_hz * (1 + 0.1 * dv)
        )
        ctl = dataclasses.replace(
            rig.controller, transport_delay_samples=rig.controller.transport_delay_samples + dd
        )
        sim = force_loop_poles(
            dataclasses.replace(rig, servovalve=valve, controller=ctl), r.coefficients
        )
        change = np.array([0.1 * dv, dd / rig.controller.inner_rate_hz, 0.0])
        plant = rig_plant(
            st.m_st,
            st.c_st,
            st.k_st,
            k,
            reference(name, options),
            1024.0,
            d.delay.method,
            max(d.delay.order, 1),
            rig.servovalve.bandwidth_hz,
            change,
        )
        assert np.max(np.abs(closed_loop_poles(d.g_y, plant))) == pytest.approx(
            np.max(np.abs(sim)), abs=2e-5
        )


def test_force_feedback_loop_poles_are_the_simulated_rigs():
    """The same for the robust design with force feedback on paper-case1 (its loop through
    the load cell as well as x_st): the design's own stability check is the simulator's."""
    r = designs.robust(1)
    c, rig = r.coefficients, lr.rig(1)
    assert c.g_f is not None
    m = designs.simulated_model(1)
    st, k = m.structure, m.compliance.k_lc
    il = resolve_setting(m, TuneOptions(), rig).reference
    for dv, dd in ((0, 0), (-1, 1), (1, -1)):
        valve = dataclasses.replace(
            rig.servovalve, bandwidth_hz=rig.servovalve.bandwidth_hz * (1 + 0.1 * dv)
        )
        ctl = dataclasses.replace(
            rig.controller, transport_delay_samples=rig.controller.transport_delay_samples + dd
        )
        sim = force_loop_poles(dataclasses.replace(rig, servovalve=valve, controller=ctl), c)
        change = np.array([0.1 * dv, dd / rig.controller.inner_rate_hz, 0.0])
        x_plant, f_plant = rig_plants(st.m_st, st.c_st, st.k_st, k, il, 1024.0, "thiran", 3,
                                      rig.servovalve.bandwidth_hz, change)  # fmt: skip
        ours = closed_loop_poles(c.g_y, x_plant, c.g_f, f_plant)
        assert np.max(np.abs(ours)) == pytest.approx(np.max(np.abs(sim)), abs=2e-5)


def test_monte_carlo_judges_stability_on_the_inner_loop_model_not_a_pure_delay():
    """Issue 11's bug: the draws' plants were built from the pure delay (gain 0.61 on the
    lagging rig) instead of the model of the nominal check, so a design stable on the
    identified model could be reported unstable on every draw."""
    m = model("lagging-loop")
    assert m.inner_loop.gain < 0.7
    tight = dataclasses.replace(m, covariance=1e-6 * m.covariance)  # draws ~ the nominal
    still = DriftRanges(valve_bandwidth=0.0, transport_delay_s=0.0, loop_gain=0.0, k_st=0.0,
                        m_st=0.0, c_st=0.0)  # fmt: skip
    options = classic(mc_draws=40, equalise="off").replace(band_hz=(0.5, 10.0), drift=still)
    r = design(tight, options, rig="lagging-loop", force=True)
    assert r.stability.stable and r.monte_carlo.stable_fraction == 1.0
    # The draws' loop is the nominal check's: the same poles for the nominal parameters.
    st = m.structure
    il = resolve_setting(tight, options, load_rig("lagging-loop")).reference
    assert il.kind == "delay-rational"  # not the pure delay
    nominal = rig_plant(st.m_st, st.c_st, st.k_st, m.compliance.k_lc, il, 1024.0)
    radius = np.max(np.abs(closed_loop_poles(r.chosen.classic.design.g_y, nominal)))
    assert radius == pytest.approx(r.stability.closed_loop_max_pole_radius, abs=1e-12)


def test_robustness_on_the_new_rigs_valve_and_delay():
    """Valve bandwidth +-10 % and transport delay +-1 inner sample (the rig's) keep 95 % of
    the draws stable and within the robust spec (+-5 %, 5 deg), and every corner of twice
    the ranges stable: peaking-loop over the whole band, lagging-loop over the band the
    predictive form meets both specs on."""
    for name, band in (("peaking-loop", None), ("lagging-loop", "attainable")):
        m = model(name)
        options = classic(mc_draws=200).replace(drift=VALVE_AND_DELAY)
        if band == "attainable":
            forced = design(m, classic(), rig=name, force=True)
            options = options.replace(band_hz=forced.attainability.attainable_band_hz)
        r = design(m, options, rig=name, force=True)
        mc = r.monte_carlo
        assert mc.drift.valve_hz == load_rig(name).servovalve.bandwidth_hz
        assert mc.drift.transport_delay_s == 1 / load_rig(name).controller.inner_rate_hz
        assert mc.corners_stable and mc.within_fraction >= 0.95, (name, mc.within_fraction)


def test_loop_gain_changes_are_named_as_the_main_cause():
    r = tuned("paper-case1")
    dom = r.monte_carlo.dominant()
    assert dom is not None and dom[0] == "loop_gain"
    # It hits at the structure's resonance (3 Hz), where x_st feedback amplifies it.
    assert dom[1]["at_hz"] == pytest.approx(3.0, abs=0.1)
    assert r.summary()["robustness"]["sensitivity"]["loop_gain"] == dom[1]
