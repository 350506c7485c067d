"""The actuator under position control: identified on one spring, it predicts the inner
loop on another (issue 20 item 4).

Fits on exact FRFs of varied rigs (the simulator's ``x_p / x_cmd`` with 1e-4 relative
noise, as in :mod:`test_inner_loop_models`); the prediction for a spring ``k_lc'`` is
compared with the simulator's own inner loop of the rig on that spring.
"""

from __future__ import annotations

import dataclasses
import functools

import inner_loop_rigs as rigs
import linear_rig as lr
import numpy as np
import pytest

from forcetune.errors import InputError
from forcetune.simulator.response import inner_loop_frf
from forcetune.sysid.actuator import ActuatorModel, _LoopModel, fit_actuator, load_impedance
from forcetune.sysid.model import FRF, StructureModel

F = lr.LINES_HZ
SPRINGS = (0.25, 0.5, 2.0)


def structure_of(rig) -> StructureModel:
    st = rig.structure
    cov = np.diag([(1e-4 * st.m_st) ** 2, (1e-3 * st.c_st) ** 2, (1e-4 * st.k_st) ** 2])
    return StructureModel(st.m_st, st.c_st, st.k_st, cov, (0.5, 20.0))


@functools.cache
def identified(name: str):
    """``(rig, measured FRF, actuator model)``: the FRF with 1e-4 relative noise."""
    rig = rigs.variant(name)
    h = inner_loop_frf(rig, F)
    rng = np.random.default_rng(3)
    noise = (rng.standard_normal(F.size) + 1j * rng.standard_normal(F.size)) / np.sqrt(2)
    frf = FRF(F, h * (1 + 1e-4 * noise), 1e-4 * np.abs(h), "x_cmd", "x_p", "m/m", None, 8)
    return rig, frf, fit_actuator(frf, structure_of(rig), rig.compliance.k_lc)


@pytest.mark.parametrize(
    "name", ["paper-case1", "rths-benchmark", "paper-case1+pi-controller", "peaking-loop"]
)
def test_predicts_the_inner_loop_on_other_springs(name):
    rig, frf, act = identified(name)
    assert act.quality.fits_data and act.quality.chi2 < 1.5
    st, k = structure_of(rig), rig.compliance.k_lc
    # On its own spring it is the measured loop.
    np.testing.assert_allclose(act.inner_loop(F, st, k), frf.h, rtol=6e-4)
    for factor in SPRINGS:
        true = inner_loop_frf(rigs.with_spring(rig, factor * k), F)
        moved = np.max(np.abs(frf.h / true - 1))  # what the spring does to the loop
        assert moved > 0.01
        pred = act.inner_loop(F, st, factor * k)
        err = np.abs(pred / true - 1)
        assert np.max(err) < 1e-3, (factor, np.max(err))
        assert np.max(err) < 0.02 * moved
        # Its standard deviation covers the error (4 sigma, plus the 1e-4 noise floor).
        sd = act.inner_loop_std(F, st, factor * k) / np.abs(pred)
        assert np.all(err < 4 * sd + 2e-4)
        # The measured FRF carried to the new spring: as good, up to the measurement's noise.
        carried = act.predict_frf(frf, st, factor * k)
        assert np.max(np.abs(carried.h / true - 1)) < 1e-3


def test_pi_controller_is_found_and_p_stays_p():
    assert identified("paper-case1+pi-controller")[2].form == ("integral",)
    rig, _, act = identified("paper-case1")
    assert act.form == ()
    # Effective parameters of a sampled loop, but the physics shows: the oil column's
    # stiffness 2 kappa A / L and the velocity-loop gain gamma2 K_v kp / A to 10 %.
    a, v, c = rig.actuator, rig.servovalve, rig.controller
    assert act.params["oil_stiffness_n_per_m"] == pytest.approx(a.oil_stiffness, rel=0.1)
    assert act.params["velocity_gain_per_s"] == pytest.approx(
        v.gamma2 * v.k_v * c.kp / a.a_p, rel=0.1
    )


def test_rths_benchmark_parameters_are_the_rig_file():
    """Where the oil column sits near the band (68.6 Hz), the fit finds the rig's own
    moving mass, oil stiffness and leakage."""
    rig, _, act = identified("rths-benchmark")
    a = rig.actuator
    p = act.params
    assert p["moving_mass_kg"] == pytest.approx(a.m_p, rel=0.05)
    assert p["oil_stiffness_n_per_m"] == pytest.approx(a.oil_stiffness, rel=0.02)
    assert p["leakage_per_s"] == pytest.approx(a.gamma1 * a.oil_stiffness / a.a_p**2, rel=0.1)


def test_paths_make_the_loop():
    """IL = H_c / (1 + H_l Z_L), and with no spring it is the command path."""
    rig, _, act = identified("rths-benchmark")
    st, k = structure_of(rig), rig.compliance.k_lc
    z = load_impedance(st, k, 2j * np.pi * F)
    h_c, h_l = act.command_path(F), act.load_path(F)
    np.testing.assert_allclose(act.inner_loop(F, st, k), h_c / (1 + h_l * z), rtol=1e-12)
    np.testing.assert_allclose(act.unloaded_inner_loop(F), h_c, rtol=0)
    np.testing.assert_allclose(act.inner_loop(F, st, 1e-9), h_c, rtol=1e-9)
    # The load path is a compliance of the loaded actuator: |H_l| ~ 1 / (K_v k_h) low down.
    p = act.params
    assert abs(h_l[0]) == pytest.approx(
        1 / p["oil_stiffness_n_per_m"] * abs(2j * np.pi * F[0] + p["leakage_per_s"])
        / p["velocity_gain_per_s"], rel=0.2)  # fmt: skip


@pytest.mark.parametrize("form", [(), ("valve2",), ("integral", "derivative")])
def test_jacobian_is_the_derivative(form):
    s = 2j * np.pi * np.array([0.5, 4.6, 20.0])
    model = _LoopModel(form, 1e4 * np.array([1 + 0.1j, 5 - 20j, 2 + 1j]))
    p = {"command_gain": 1.01, "command_delay_s": 3e-4, "velocity_gain_per_s": 160.0,
         "loop_delay_s": 1.5e-3, "valve_hz": 80.0, "oil_stiffness_n_per_m": 1.9e7,
         "leakage_per_s": 4.0, "moving_mass_kg": 2.0, "valve_zeta": 0.6, "integral_hz": 1.2,
         "derivative_hz": 30.0, "derivative_filter_hz": 300.0}  # fmt: skip
    x = model.vector({n: p[n] for n in model.names})
    jac = model.jacobian(x, s)
    for i in range(x.size):
        step = 1e-9 if model.names[i] in ("command_delay_s", "loop_delay_s") else 1e-6
        step *= max(1.0, abs(x[i]))
        hi, lo = x.copy(), x.copy()
        hi[i] += step
        lo[i] -= step
        num = (model.response(hi, s) - model.response(lo, s)) / (2 * step)
        assert np.max(np.abs(jac[i] - num)) < 1e-5 * np.max(np.abs(num)), model.names[i]


def test_round_trip_and_bad_values():
    _, _, act = identified("paper-case1")
    again = ActuatorModel.from_dict(act.to_dict())
    assert again.params == act.params and again.form == act.form
    np.testing.assert_allclose(again.covariance, act.covariance, rtol=0)
    assert again.quality == act.quality
    d = act.to_dict()
    assert d["fits_data"] is True and "law" in d and d["covariance_order"][0] == "command_gain"
    bad = {**d, "params": {**d["params"], "oil_stiffness_n_per_m": -1.0}}
    with pytest.raises(InputError, match=r"oil_stiffness_n_per_m = -1\.0 is not a physical value"):
        ActuatorModel.from_dict(bad)
    with pytest.raises(InputError, match="missing key 'k_lc'"):
        ActuatorModel.from_dict({k: v for k, v in d.items() if k != "k_lc"})
    with pytest.raises(InputError, match="unknown element"):
        ActuatorModel.from_dict({**d, "form": ["turbo"]})


def test_too_few_lines_give_no_model():
    rig, frf, _ = identified("paper-case1")
    short = frf.band(0.5, 1.5)
    assert fit_actuator(short, structure_of(rig), rig.compliance.k_lc) is None


def test_identify_writes_both_models_from_a_short_log(tmp_path):
    """One short simulated log of the large-delay rig end to end: identify fits the load
    pair, writes the actuator with its fit quality, and the file reads back (and without
    the new keys, as an older file, too)."""
    import json

    from forcetune.excitation import design_multisine
    from forcetune.pipeline.identify import identify
    from forcetune.simulator import simulate
    from forcetune.sysid.model import load_model

    rig = rigs.variant("rths-benchmark")
    ms = design_multisine(
        sample_rate_hz=1024.0, period_s=4.0, band_hz=(0.5, 20.0), periods=3,
        transient_periods=2, phase_method="schroeder", peak=2e-3,
    )  # fmt: skip
    out = tmp_path / "model.json"
    identify([simulate(rig, ms, seed=2).log], out=out)
    model = load_model(out)
    dyn = model.inner_loop_dynamic
    f_load, _ = model.structure.coupled_resonance(model.compliance.k_lc)
    assert dyn.fits_data and dyn.factors.count("pair") >= 1
    zeros = [v for k, v in dyn.params.items() if k.startswith("pair.f_z_hz")]
    assert min(abs(z / f_load - 1) for z in zeros) < 2e-3
    act = model.actuator
    assert act is not None and act.quality.fits_data
    assert model.quality["chi2"]["actuator"] == act.quality.chi2
    f = model.frf["inner_loop"].f_hz
    for factor in (0.5, 2.0):
        true = inner_loop_frf(rigs.with_spring(rig, factor * rig.compliance.k_lc), f)
        pred = act.inner_loop(f, model.structure, factor * model.compliance.k_lc)
        sd = act.inner_loop_std(f, model.structure, factor * model.compliance.k_lc)
        assert np.max(np.abs(pred / true - 1)) < 2e-3
        assert np.all(np.abs(pred - true) < 4 * sd + 3e-4 * np.abs(true))
    d = json.loads(out.read_text())
    assert d["inner_loop"]["dynamic"]["fits_data"] is True and "misfit" in d["inner_loop"]
    assert d["actuator"]["form"] == list(act.form) and d["actuator"]["k_lc"] > 0
    for key in ("chi2", "chi2_limit", "fits_data", "misfit", "factors"):
        d["inner_loop"].pop(key, None)
        d["inner_loop"]["dynamic"].pop(key, None)
    del d["actuator"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(d))
    again = load_model(old)
    assert again.actuator is None and again.inner_loop_dynamic.fits_data is None
    assert again.inner_loop_dynamic.num == dyn.num


def test_a_damaged_actuator_in_a_model_file_is_one_line():
    from forcetune.sysid.model import IdentifiedModel

    _, _, act = identified("paper-case1")
    d = dataclasses.replace(lr.identified_model(2), actuator=act).to_dict()
    assert IdentifiedModel.from_dict(d).actuator.params == act.params
    bad = {**d, "actuator": {**d["actuator"], "params": {**act.params, "valve_hz": "fast"}}}
    with pytest.raises(InputError) as err:
        IdentifiedModel.from_dict(bad, "m.json")
    assert str(err.value) == "m.json: actuator: invalid value (valve_hz = 'fast' is not a number)"
    with pytest.raises(InputError, match=r"m\.json: actuator is not an object"):
        IdentifiedModel.from_dict({**d, "actuator": [1, 2]}, "m.json")
