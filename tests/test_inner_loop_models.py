"""Inner-loop models that fit the data (issue 20 item 5), on exact FRFs of varied rigs.

Each rig's inner loop is the simulator's noise-free ``x_p / x_cmd``
(:func:`forcetune.simulator.response.inner_loop_frf`) at the lines of the reference
multisine, with 1e-4 relative noise per line (:func:`linear_rig.inner_loop_relation`):
what a quiet test measures.  The rigs are in :mod:`inner_loop_rigs`.
"""

from __future__ import annotations

import functools

import inner_loop_rigs as rigs
import linear_rig as lr
import numpy as np
import pytest

from forcetune.simulator.response import inner_loop_frf
from forcetune.sysid.inner_loop import (
    LoadResonance,
    factors_of,
    fit_delay_rational,
    fit_pure_delay,
)
from forcetune.sysid.loaded_inner_loop import fit_loaded_inner_loop
from forcetune.sysid.model import FRF, FitQuality, InnerLoopModel, StructureModel

F = lr.LINES_HZ

#: What identification fitted before issue 20: one actuator factor, at most one pair.
ONE_PAIR = (("lag",), ("lowpass2",), ("lag", "pair"), ("lowpass2", "pair"))


def structure_of(rig) -> StructureModel:
    st = rig.structure
    return StructureModel(st.m_st, st.c_st, st.k_st, np.diag([1e-4, 1e-4, 1e-2]), (0.5, 20.0))


@functools.cache
def measured(name: str):
    """``(rig, exact FRF, relation data, pure-delay fit)`` of a rig."""
    rig = rigs.variant(name)
    h = inner_loop_frf(rig, F)
    data = lr.inner_loop_relation(h, F, 1e-4)
    return rig, h, data, fit_pure_delay(data)


@functools.cache
def fitted(name: str, one_pair: bool = False):
    rig, _, data, pure = measured(name)
    if one_pair:
        return fit_delay_rational(data, pure, ONE_PAIR, transient_degree=-1)
    load = LoadResonance.of(structure_of(rig), rig.compliance.k_lc)
    return fit_delay_rational(data, pure, transient_degree=-1, load=load)


def _pair_zeros_hz(model: InnerLoopModel) -> list[float]:
    return [v for k, v in model.params.items() if k.startswith("pair.f_z_hz")]


def test_rths_benchmark_rig_gets_its_load_pair():
    """The outside tester's rig: one pair went above the band and missed the load pair at
    the coupled resonance by 100x the noise; now the fit is inside the noise with a pair
    there."""
    rig = rigs.variant("rths-benchmark")
    f_load, _ = structure_of(rig).coupled_resonance(rig.compliance.k_lc)
    assert f_load == pytest.approx(4.59, abs=0.01)
    before = fitted("rths-benchmark", one_pair=True).model
    assert before.quality.chi2 > 100 and not before.fits_data
    assert abs(before.quality.f_hz - f_load) < 0.3 and before.quality.error > 0.01
    assert min(abs(f - f_load) for f in _pair_zeros_hz(before)) > 1.0
    after = fitted("rths-benchmark").model
    assert after.fits_data and after.quality.chi2 < 1.5
    # The load pair, and the oil column's resonance at 68.6 Hz (a lowpass2 or a pair).
    assert "pair" in after.factors and len(after.factors) >= 3
    assert min(abs(f / f_load - 1) for f in _pair_zeros_hz(after)) < 1e-3
    _, h, _, _ = measured("rths-benchmark")
    assert np.max(np.abs(after.response(F) / h - 1)) < 3e-4


@pytest.mark.parametrize(
    "name",
    [
        "paper-case1",
        "lagging-loop",
        "stiff-spring",
        "paper-case1+slow-valve",
        "peaking-loop+heavy-structure",
        "paper-case1+pi-controller",
        "paper-case2+lvdt-filter",
    ],
)
def test_fits_are_inside_the_noise_on_varied_rigs(name):
    fit = fitted(name)
    q = fit.model.quality
    assert q.fits_data and q.chi2 < 1.5 and q.sigma < 4.5
    _, h, _, _ = measured(name)
    assert np.max(np.abs(fit.model.response(F) / h - 1)) < 4e-4
    # The description length stops at one pair where one is enough.
    if name in ("paper-case1", "paper-case1+slow-valve"):
        assert fit.model.factors == ("lowpass2", "pair")


def test_a_model_that_does_not_fit_says_where_and_by_how_much():
    _, h, data, pure = measured("rths-benchmark")
    lag = fit_delay_rational(data, pure, (("lag",),), transient_degree=-1).model
    q = lag.quality
    assert not lag.fits_data and q.chi2 > 1e3
    # The noise is 1e-4 of |h| at every line: the worst line in standard deviations is the
    # worst relative error (at the band's top, where the lag misses the oil column).
    ratio = np.abs(h / lag.response(F) - 1)
    i = int(np.argmax(ratio))
    assert q.f_hz == pytest.approx(F[i]) and q.error == pytest.approx(ratio[i], rel=1e-2)
    assert q.sigma == pytest.approx(ratio[i] / 1e-4, rel=0.3)
    assert "% at" in q.describe() and "its standard deviation" in q.describe()
    d = lag.to_dict()
    assert d["fits_data"] is False and d["chi2"] == q.chi2 and d["misfit"]["f_hz"] == q.f_hz
    again = InnerLoopModel.from_dict(d)
    assert again.quality == q and again.factors == ("lag",)


def test_old_model_files_still_load():
    """A delay-rational model written before fit quality and factors were recorded."""
    old = {
        "kind": "delay-rational",
        "tau_s": 0.005,
        "tau_std_s": 1e-6,
        "gain": 1.0,
        "gain_std": 1e-5,
        "band_hz": [0.5, 20.0],
        "residual": 1e-4,
        "num": [1.0],
        "den": [1e-4, 1e-2, 1.0],
        "params": {"lowpass2.f_c_hz": 15.9, "lowpass2.zeta": 0.8, "pair.f_z_hz": 3.9,
                   "pair.zeta_z": 0.01, "pair.f_p_hz": 3.91, "pair.zeta_p": 0.01},
    }  # fmt: skip
    m = InnerLoopModel.from_dict(old)
    assert m.quality is None and m.fits_data is None and m.factors == ()
    assert factors_of(m) == ("lowpass2", "pair")
    assert "fits_data" not in m.to_dict()
    two = {**old, "params": {"lag.f_c_hz": 9.0, "pair.f_z_hz_1": 4.6, "pair.zeta_z_1": 0.02,
                             "pair.f_p_hz_1": 4.6, "pair.zeta_p_1": 0.02, "pair.f_z_hz_2": 90.0,
                             "pair.zeta_z_2": 0.5, "pair.f_p_hz_2": 60.0, "pair.zeta_p_2": 0.1}}  # fmt: skip
    assert factors_of(InnerLoopModel.from_dict(two)) == ("lag", "pair", "pair")
    with pytest.raises(ValueError, match="chi2"):
        FitQuality.from_dict({"chi2": "high", "misfit": {}})


@pytest.mark.parametrize("name", ["rths-benchmark", "paper-case1+pi-controller"])
def test_loaded_refit_keeps_the_other_pair_and_fits(name):
    rig, h, data, _ = measured(name)
    dyn = fitted(name).model
    frf = FRF(F, data[0].y.mean(axis=0), 1e-4 * np.abs(h), "x_cmd", "x_p", "m/m", None, 8)
    fit = fit_loaded_inner_loop(frf, structure_of(rig), rig.compliance.k_lc, dyn)
    assert fit.model.factors[-1] == "load"
    assert fit.model.factors.count("pair") == dyn.factors.count("pair") - 1
    assert fit.model.fits_data and fit.chi2 < 1.5
    assert np.max(np.abs(fit.model.response(F) / h - 1)) < 4e-4
