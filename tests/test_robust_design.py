"""The robust design (issue 20) on the paper rig's linear physics.

``tune``'s default (``form auto``) synthesises ``G_r``, ``G_y`` and, where it is needed,
``G_f`` on the identified rig and its drifted corners, against today's predictive form.
The designs are :mod:`designs`' session-cached ones (a robust design takes 6-40 s); the
synthesis's own guarantees are checked on a small plant set (the loop gain alone drifting),
which takes a second or two.

Physics (physics.md section 6): near the structure's resonance a relative error ``d`` of
the inner loop moves the force by about ``d k_lc / (c_st w_n)``: 35 on paper-case1, 2.1 on
paper-case2.
"""

from __future__ import annotations

import json
import math

import designs
import linear_rig as lr
import numpy as np
import pytest

from forcetune.compensator.candidate import MARGIN_TOLERANCE
from forcetune.compensator.coefficients import FORMAT, FORMAT_FORCE_FEEDBACK, Coefficients
from forcetune.compensator.design import design, resolve_setting
from forcetune.compensator.drift import DriftRanges
from forcetune.compensator.options import TuneOptions
from forcetune.compensator.plant_set import design_grid, plant_set
from forcetune.compensator.prediction import Spec, force_ratio, spec_use
from forcetune.compensator.robust_design import controller_bases, low_frequency_delay
from forcetune.compensator.stability import feedback_path, loop_stability, rig_plants
from forcetune.compensator.synthesis import Margins, Requirements, synthesise
from forcetune.compensator.tune_result import SpecNotMet
from forcetune.errors import InputError, Refused
from forcetune.fileio import jsonable

#: The drifts a robust design must report its sensitivity to (issue 20, item 3).
DRIFTS = {"valve_bandwidth", "transport_delay", "loop_gain", "k_st", "m_st", "c_st", "k_lc"}


def sensitivity_factor(case: int) -> float:
    """``k_lc / (c_st w_n)`` of a paper rig (physics.md section 6)."""
    w_n = math.sqrt(lr.K_ST / lr.M_ST)
    return lr.K_LC / (lr.c_st(case) * w_n)


def f_n_hz() -> float:
    """The structure's own resonance, Hz (3.0 Hz)."""
    return math.sqrt(lr.K_ST / lr.M_ST) / (2 * math.pi)


def the_rule_picked(r) -> None:
    """The choice's rule, restated: of the candidates that meet every requirement, one
    without force feedback where there is one, and of those the least robust fraction."""
    req = r.requirements
    meeting = [c for c in r.candidates if c.meets(req)]
    assert r.chosen in meeting
    if any(not c.force_feedback for c in meeting):
        assert not r.chosen.force_feedback
    same = [c for c in meeting if c.force_feedback == r.chosen.force_feedback]
    least = min(round(c.assessment.robust_fraction, 3) for c in same)
    assert round(r.chosen.assessment.robust_fraction, 3) == least
    assert r.coefficients.format == (FORMAT_FORCE_FEEDBACK if r.chosen.force_feedback else FORMAT)


def stated_corners(r, case: int):
    """The plant set ``r`` was designed on, rebuilt from the model and its drift."""
    model = designs.simulated_model(case)
    options = TuneOptions(spec=r.requirements.spec)
    reference = resolve_setting(model, options, lr.rig(case)).reference
    grid, _ = design_grid(model, None, r.coefficients.sample_rate_hz, reference)
    return plant_set(model, grid, r.drift)


# -- paper-case2: well damped ---------------------------------------------------------------
def test_case_2_meets_the_target_spec_and_the_robust_spec_on_every_stated_corner():
    r = designs.robust(2)
    req = r.requirements
    assert req.spec == Spec(0.01, 2.0) and req.robust_spec == Spec(0.05, 5.0)
    a = r.chosen.assessment
    assert r.chosen.meets(req) and r.spec_met and r.stability.stable
    assert designs.refusals(r) == []  # written without --force
    the_rule_picked(r)
    for role in ("nominal", "stated", "twice"):  # at every frequency, as each role asks
        assert a.margin_use[role] <= 1 + MARGIN_TOLERANCE, role
    # Every stated corner (2^3 inner-loop corners with 2^3 structure corners), each rig's
    # f/f_des recomputed from its inner loop, structure and spring: within the robust spec.
    plants = stated_corners(r, 2)
    stated = plants.indices("stated")
    assert stated.size == 64
    band = plants.grid.in_band
    f = plants.grid.f_hz[band]
    g_r, g_y, g_f = r.coefficients.response(f)
    for i in stated:
        ratio = force_ratio(g_r, g_y, plants.compliance[i, band], plants.k_lc[i],
                            plants.inner_loop[i, band], g_f)  # fmt: skip
        use = spec_use(f, ratio, r.designed_delay_s, req.robust_spec)
        assert np.max(use) <= 1.0, plants.labels[i]
    mc = r.monte_carlo
    assert mc.within_fraction >= 0.95 and mc.corners_stable and mc.stable_fraction == 1.0


def test_a_design_that_meets_every_requirement_is_not_refused_for_another_candidate():
    """On the continuous inner loop of case 2 both the synthesis and the predictive form
    meet every requirement, but the predictive one tracks worse than C2 = 1 by 0.63 % near
    10 Hz (which design refuses): the choice must not pick a candidate the checks after it
    refuse while another passes them (it did at a037d56: tune exited 1 on paper-case2)."""
    r = design(lr.identified_model(2), TuneOptions(spec=designs.TARGET_SPEC[2], mc_draws=0))
    assert r.chosen.meets(r.requirements) and designs.refusals(r) == []


# -- paper-case1: lightly damped, k_lc / (c w_n) = 35 -------------------------------------
def test_case_1_without_force_feedback_cannot_meet_both_specs():
    """A transport delay drift of one inner sample changes the inner loop by ``w_n dtau``
    at the resonance; times the factor 35 that moves the force by more than the robust spec
    and the spec together: no design without force feedback meets both, and tune says so
    (SpecNotMet, exit 1) with the lever that would (the band below the resonance)."""
    factor = sensitivity_factor(1)
    assert factor == pytest.approx(35, rel=0.05)  # physics.md
    dtau = 1.0 / lr.rig(1).controller.inner_rate_hz
    w_n = 2 * math.pi * f_n_hz()
    spec = designs.TARGET_SPEC[1]
    assert factor * w_n * dtau > TuneOptions().robust_spec.magnitude + spec.magnitude
    options = TuneOptions(spec=spec, force_feedback="off", mc_draws=0)
    with pytest.raises(SpecNotMet) as err:
        design(designs.simulated_model(1), options, rig=lr.rig(1))
    assert isinstance(err.value, Refused)  # exit 1
    a = err.value.attainability
    assert not a.met and a.limiting == "robustness" and "drifted rig" in a.reason
    # The nominal spec alone is met: what fails is the drifted rigs near the resonance.
    assert a.best.spec_ratio <= 1.0
    lo, hi = a.attainable_band_hz
    assert lo == 0.5 and hi < f_n_hz()
    # The levers that would meet both: force feedback (its design made for the refusal),
    # and the band below the resonance.
    feedback, band = err.value.levers
    assert feedback.kind == "force feedback" and feedback.option == "--force-feedback on"
    assert feedback.meets and feedback.predicted["robust_fraction"] <= 1.0
    assert "or feed back the measured force" in str(err.value)
    assert band.kind == "narrower band" and band.meets
    assert band.values["band_hz"] == [lo, hi] and band.option == f"--band {lo:g} {hi:g}"
    doc = json.loads(json.dumps(jsonable(err.value.details)))
    assert [lv["option"] for lv in doc["levers"]] == [feedback.option, band.option]
    assert doc["limiting_factor"] == "robustness"


def test_case_1_auto_feeds_back_the_force():
    r = designs.robust(1)
    req = r.requirements
    c = r.chosen
    assert c.force_feedback and c.name == "robust, force feedback"
    assert r.coefficients.format == FORMAT_FORCE_FEEDBACK and r.coefficients.g_f is not None
    assert c.meets(req) and r.spec_met and r.stability.stable
    assert designs.refusals(r) == []  # written without --force
    the_rule_picked(r)
    # Without force feedback the same synthesis cannot keep the drifted rigs in the spec.
    plain = next(x for x in r.candidates if x.name == "robust")
    assert not plain.meets(req)
    mc = r.monte_carlo
    assert mc.draws == designs.ROBUST_MC_DRAWS
    assert mc.within_fraction >= 0.95 and mc.corners_stable is True and mc.stable_fraction == 1.0
    assert any("forcetune.coefficients/2" in w for w in r.warnings)


def test_case_1_summary_states_the_robustness_in_the_users_terms():
    r = designs.robust(1)
    s = json.loads(json.dumps(jsonable(r.summary())))
    assert s["format"] == FORMAT_FORCE_FEEDBACK and s["force_feedback"] is True
    assert s["form"] == "robust, force feedback" and s["spec_met"] is True
    rob = s["robustness"]
    assert rob["drift"] == jsonable(r.drift.to_dict())
    assert rob["drift"]["stability_factor"] == 2.0 and rob["drift"]["valve_source"] == "rig paper-case1"
    margins = Margins()
    assert rob["margins_required"] == {"nominal": margins.nominal, "stated": margins.stated,
                                       "twice": margins.twice, "band": margins.band}  # fmt: skip
    assert all(u <= 1 + MARGIN_TOLERANCE for u in rob["margin_use"].values())
    m = rob["least_distance_to_minus_one"]
    least = min(margins.nominal, margins.band)
    assert m >= (1 - MARGIN_TOLERANCE) * least and f"{m:.2g} from -1" in rob["meaning"]
    # How much each drift alone moves |f/f_des| and the phase, and where.
    assert set(rob["sensitivity"]) == DRIFTS
    for name, v in rob["sensitivity"].items():
        assert 0.5 <= v["at_hz"] <= 20.0 and v["magnitude_error_max"] >= 0, name
        # the change from the identified rig's f/f_des, not the drifted rig's whole error:
        # within the robust spec (+-5 % / 5 deg) that the design meets on every drift
        assert 0 < v["magnitude_change_max"] < 0.05 and 0 < v["phase_change_max_deg"] < 5, name
    assert s["levers"] == [] and s["attainability"]["met"] is True
    names = [c["name"] for c in s["choice"]["candidates"]]
    assert names[:2] == ["robust", "robust, force feedback"] and "predictive" in names
    assert s["synthesis"]["force_feedback"] is True
    assert set(s["predicted"]) >= {"chosen", "c2_one", *names}


# -- the synthesis's own guarantees, on a small plant set ---------------------------------
@pytest.mark.parametrize(("case", "force_feedback"), [(1, True), (2, False)])
def test_synthesis_keeps_its_margins_and_the_state_space_loop_agrees(case, force_feedback):
    """The loop gain alone drifting (+-3 % stated, +-6 % for stability), no covariance: five
    rigs.  On the design grid every rig keeps the least distance to -1 its role asks at each
    frequency (``Margins.required``: the role's margin, at most ``Margins.band`` inside the
    band), within the grid's resolution (MARGIN_TOLERANCE).  The state-space loop of the
    identified model (every frequency, not the grid's) is stable at each rig with those
    margins, and loop_margins' least distance is the minimum of |1 + L| on a dense grid."""
    model = lr.identified_model(case, covariance=np.zeros((5, 5)))
    il, fs = model.inner_loop, 1024.0
    grid, _ = design_grid(model, None, fs, il)
    drift = DriftRanges(valve_bandwidth=0.0, transport_delay_s=0.0, loop_gain=0.03, k_st=0.0,
                        m_st=0.0, c_st=0.0, valve_hz=80.0)  # fmt: skip
    plants = plant_set(model, grid, drift)
    assert plants.roles == ("nominal", "stated", "stated", "twice", "twice")
    req = Requirements(margins=Margins())
    tau = low_frequency_delay(il)
    tau_d = tau + 1e-3
    s = synthesise(plants, controller_bases(model.structure, plants, tau_d, tau, force_feedback),
                   req, tau_d)  # fmt: skip
    assert s.force_feedback is force_feedback and s.robust_fraction <= 1.0
    g_r, g_y, g_f = s.filters()
    c = Coefficients(fs, g_r, g_y, delay={"designed_delay_s": tau_d}, g_f=g_f)
    assert c.is_stable()
    # On the grid, from the filters' responses and each rig's H_x, H_f.
    _, ry, rf = c.response(grid.f_hz)
    loop = np.abs(1 - ry * plants.x_st_per_x_cmd - rf * plants.force_per_x_cmd)
    for p, role in enumerate(plants.roles):
        need = req.margins.required(role, grid.in_band)
        assert np.all(loop[p] >= (1 - MARGIN_TOLERANCE) * need), plants.labels[p]
    # On the state-space model.
    st, k_lc = model.structure, model.compliance.k_lc
    for gain, role in zip((0.0, -0.03, 0.03, -0.06, 0.06), plants.roles, strict=True):
        change = None if gain == 0 else np.array([0.0, 0.0, gain])
        x_plant, f_plant = rig_plants(st.m_st, st.c_st, st.k_st, k_lc, il, fs, "thiran", 3,
                                      drift.valve_hz, change)  # fmt: skip
        ls = loop_stability(g_r, g_y, x_plant, fs, g_f, f_plant)
        least = min(req.margins.of(role), req.margins.band)
        assert ls.stable and ls.stability_margin >= (1 - MARGIN_TOLERANCE) * least, gain
        if role != "nominal":
            continue
        f, d = dense_distance(feedback_path(g_y, x_plant, g_f, f_plant), fs)
        # The same function minimised two ways: they agree to the refinement's resolution.
        assert ls.stability_margin == pytest.approx(d.min(), rel=1e-5)
        in_band = (f >= grid.band_hz[0]) & (f <= grid.band_hz[1])
        assert np.all(d >= (1 - MARGIN_TOLERANCE) * req.margins.required(role, in_band))


def dense_distance(path, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """``|1 + L|`` (``L = -path``) on 2000 log-spaced points to Nyquist and a fine linear
    grid around the smallest: (frequencies Hz, distances)."""
    f = np.geomspace(1e-3, 0.4999 * fs, 2000)
    d = np.abs(1.0 - path.frequency_response(f, fs))
    j = int(np.argmin(d))
    fine = np.linspace(f[max(j - 1, 0)], f[min(j + 1, f.size - 1)], 501)
    f = np.concatenate([f, fine])
    d = np.concatenate([d, np.abs(1.0 - path.frequency_response(fine, fs))])
    return f, d


# -- options --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("make", "names"),
    [
        (lambda: TuneOptions(form="optimal"), "form 'optimal'"),
        (lambda: TuneOptions(force_feedback="maybe"), "force-feedback option 'maybe'"),
        (lambda: DriftRanges(loop_gain=0.6), "drift range loop_gain = 0.6"),
        (lambda: DriftRanges(c_st=0.5), "drift range c_st = 0.5 times the stability factor 2"),
        (lambda: DriftRanges(valve_bandwidth=1.2, stability_factor=1.0), "valve_bandwidth"),
        (lambda: DriftRanges(k_st=float("nan")), "drift range k_st"),
        (lambda: DriftRanges(transport_delay_s=0.05), "transport delay drift"),
        (lambda: DriftRanges(stability_factor=float("nan")), "stability factor"),
        (lambda: Margins(stated=float("nan")), "modulus margin stated"),
        (lambda: Margins(nominal=1.5), "modulus margin nominal"),
        (lambda: TuneOptions(max_noise_gain=float("nan")), "noise-gain limit"),
        (lambda: TuneOptions(sample_rate_hz=float("nan")), "sample rate"),
        (lambda: TuneOptions(peak_force=float("inf")), "peak force"),
        (lambda: Spec(float("nan"), 3.0), "spec magnitude"),
        (lambda: TuneOptions(mc_draws=-1), "Monte Carlo draws"),
        (lambda: TuneOptions(robust_spec=Spec(0.01, 5.0)), "robust spec"),
        (lambda: TuneOptions(drift={"loop_gain": 0.03}), "drift must be a DriftRanges"),
    ],
)
def test_bad_options_are_input_errors_naming_the_option(make, names):
    with pytest.raises(InputError, match=names.replace("(", r"\(")) as err:
        make()
    assert "\n" not in str(err.value)


# -- refusals -------------------------------------------------------------------------------
def test_a_design_short_of_the_robust_spec_is_refused_with_its_levers_with_the_monte_carlo_on():
    """With the Monte Carlo on (tune's default) a design that misses the robust spec is
    still refused as SpecNotMet with the attainability and its levers (at a037d56 the
    Monte Carlo's 95 % rule raised a plain Refused first, naming no lever): today's
    predictive form on paper-case1 as identification sees the simulated rig."""
    model = lr.simulated_model("paper-case1")
    with pytest.raises(SpecNotMet) as err:
        design(model, designs.classic_options(mc_draws=20), rig="paper-case1")
    assert err.value.attainability.limiting == "robustness" and err.value.levers
    assert all(lv.option for lv in err.value.levers)


def test_a_loosely_identified_structure_is_covered_to_a_physical_range_and_warned():
    """The structure ranges widen to 2.5 standard deviations of the fit, but never so far
    that twice them reaches 100 % (a soft spring's c_st known to +-36 % once widened to
    +-90 % and tune exited 2, "not a rig drifting between runs"): capped at 0.9 / the
    stability factor, with a warning naming the parameter and the remedy."""
    from dataclasses import replace

    from forcetune.compensator.plant_set import coverage_shortfalls, covered_drift

    model = lr.identified_model(1)
    st = model.structure
    cov = st.covariance.copy()
    cov[1, 1] = (0.36 * st.c_st) ** 2  # c_st known to +-36 %
    loose = replace(model, structure=replace(st, covariance=cov))
    drift = DriftRanges(transport_delay_s=1 / 4096)
    covered = covered_drift(loose, drift)
    assert covered.c_st == pytest.approx(0.45)  # 0.9 / the stability factor 2
    assert covered.k_st == covered_drift(model, drift).k_st  # the others as before
    assert covered_drift(model, drift).c_st == pytest.approx(drift.c_st)  # well identified
    (note,) = coverage_shortfalls(loose, drift)
    assert "c_st uncertain by +-36 %" in note and "--periods" in note
    assert coverage_shortfalls(model, drift) == []


def test_the_sensor_noise_through_the_design_is_what_the_simulator_runs():
    """tune's figure of what the sensors' noise alone makes the command do (the x_st and
    load-cell noise of the rig file through G_y, G_f and the closed loop) against the
    simulator's force-mode run of the same design with f_des = 0: the RMS of x_cmd agrees
    to its estimate's own scatter (16 s of samples); ten times the load cell's noise on a
    design that feeds it back uses more of the velocity limit than tune lets pass."""
    from dataclasses import replace

    from forcetune.compensator.design import (
        NOISE_REFUSE_FRACTION,
        Checks,
        drift_of,
        refusals,
        resolve_setting,
    )  # fmt: skip
    from forcetune.compensator.sensor_noise import command_noise
    from forcetune.simulator import simulate

    r = designs.robust(1)
    noise = r.sensor_noise
    assert noise is not None and noise.x_cmd_rms > 0 and r.summary()["sensor_noise"]["uses"]
    rig = lr.rig(1)
    run = simulate(rig, np.zeros(20 * 1024), mode="force", coefficients=r.coefficients, seed=3)
    x_cmd = run.log.signal("x_cmd").values[4 * 1024:]
    assert np.std(x_cmd) == pytest.approx(noise.x_cmd_rms, rel=0.05)
    # The load cell twenty times noisier (1 N -> 20 N RMS): the command noise, which is
    # mostly the load cell's through G_f, uses about the whole velocity limit: refused.
    loud_f = replace(rig.sensors.f, noise_rms=20 * rig.sensors.f.noise_rms)
    loud = replace(rig, sensors=replace(rig.sensors, f=loud_f))
    model = designs.simulated_model(1)
    options = TuneOptions(spec=designs.TARGET_SPEC[1])
    setting = resolve_setting(model, options, loud)
    grid, _ = design_grid(model, options.band_hz, setting.sample_rate_hz, setting.reference, "m")
    plants = plant_set(model, grid, drift_of(options, setting, grid.band_hz[1]))
    louder = command_noise(r.coefficients, plants, loud, setting.stroke, setting.velocity)
    assert louder.velocity_rms > 10 * noise.velocity_rms
    assert noise.uses()["velocity"] < 0.1 < NOISE_REFUSE_FRACTION < louder.uses()["velocity"]
    checks = Checks(r.stability, None, None, r.conditioning, None, r.chosen.assessment, r.drift,
                    louder)  # fmt: skip
    refused = [x for x in refusals(r.chosen, checks) if "sensors' noise alone" in x]
    assert refused and "--force-feedback off" in refused[0] and "of the velocity limit" in refused[0]
