"""Identification building blocks on synthetic data of the paper rig (tests/synthetic.py).

Noise levels are the rig file's defaults (1 um on x_p and x_st, 1 N on f, 16-bit ADCs);
with the reference multisine (2 mm peak, 157 lines, 4 periods of 8 s) the per-line,
per-period noise of a displacement is 2 sigma / sqrt(N) = 2.2e-8 m against line
amplitudes of ~1.5e-4 m, and of the force 0.022 N against ~4 N.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from synthetic import CASE1, CASE2, excitation, responses, synthetic_log

from forcetune.errors import InputError
from forcetune.sysid.compliance import fit_compliance
from forcetune.sysid.frf import (
    locate_excitation,
    nonlinear_distortion,
    periodic_spectra,
    transient_check,
)
from forcetune.sysid.inner_loop import fit_delay_rational, fit_pure_delay, pure_delay_valid_to_hz
from forcetune.sysid.relation import fit_relation, joint_covariance, relation_data
from forcetune.sysid.structure import DynamicStiffness, fit_structure, linear_start

CHANNELS = ["x_cmd", "x_p", "x_st", "f"]


@pytest.fixture(scope="module")
def ms():
    return excitation()


@pytest.fixture(scope="module")
def clean(ms):
    return {1: responses(CASE1, ms), 2: responses(CASE2, ms)}


def spectra_of(log, ms):
    _, _, values = log.aligned(CHANNELS)
    sig = dict(zip(CHANNELS, values, strict=True))
    start = locate_excitation(sig["x_cmd"], ms).start
    return periodic_spectra(sig, ms, start)


def test_excitation_is_located_with_offset_idle_time_and_late_start(ms, clean):
    x = clean[2]["x_cmd"]  # 1 s of rest before the file
    found = locate_excitation(x + 0.01, ms)  # mid-stroke offset of 10 mm
    assert found.start == 1024 and (found.first_period, found.periods) == (0, 4)
    assert found.correlation > 0.999999 and found.scale == pytest.approx(1, abs=1e-9)
    # A log that starts 3 s into the file (inside the transient period) still works.
    late = locate_excitation(x[4096:], ms)
    assert late.start == 1024 - 4096 and late.periods == 4 and late.missing_start == 3072
    other = excitation(seed=7, band=(0.6, 20.0))
    with pytest.raises(InputError, match="not found in x_cmd"):
        locate_excitation(x, other)
    # 19.5 s: the file's first measured period (9-17 s) and half of the second.
    with pytest.raises(InputError, match=r"holds 1 whole measured period.*ends 18\.531 s into"):
        locate_excitation(x[:20000], ms)


def test_a_log_shorter_than_its_excitation_is_found_where_it_starts(ms, clean):
    """Lag 0 and lags that leave the file's end outside the log are tried: a log cut short
    is never matched one period early (the transient period taken for a measured one)."""
    x = clean[1]["x_cmd"][1024:]  # the log starts with the file, as a rig logger's does
    n_per = ms.period_samples
    cut = locate_excitation(x[:34000], ms)  # head -n 34001 of a CSV export
    assert cut.start == 0 and (cut.first_period, cut.periods) == (0, 3)
    assert cut.missing_end == ms.measured_stop - 34000 and cut.missing_start == 0
    assert "ends 33.203 s into the excitation, 6.797 s before" in cut.describe_missing(ms)
    # Started late, inside the first measured period: the next three are whole.
    late = locate_excitation(x[10000:], ms)
    assert late.start == -10000 and (late.first_period, late.periods) == (1, 3)
    # Neither end of the file in the log: every whole-period shift fits as well.
    with pytest.raises(InputError, match="cannot be told from x_cmd: it fits as well"):
        locate_excitation(x[11000:32000], ms)
    with pytest.raises(InputError, match=r"is 15\.625 s long: 2 whole measured periods"):
        locate_excitation(x[:16000], ms)
    assert locate_excitation(x[: 2 * n_per + ms.measured_start], ms).periods == 2


def test_noise_free_frfs_equal_the_true_responses(ms, clean):
    # Case 2 decays within the transient period (zeta 0.17: 0.32 s time constant), so
    # noise-free ratios of averaged spectra are exact to rounding.
    ps = spectra_of(synthetic_log(CASE2, ms, noise=False, quantise=False, clean=clean[2]), ms)
    f = ps.f_hz
    il = ps.frf("x_p", "x_cmd", "m/m")
    st = ps.frf("x_st", "f", "m/N")
    co = ps.frf("f", "x_p-x_st", "N/m")
    np.testing.assert_allclose(il.h, CASE2.inner_loop(f), rtol=1e-9)
    np.testing.assert_allclose(st.h, CASE2.structure(f), rtol=1e-9)
    np.testing.assert_allclose(co.h, CASE2.k_lc, rtol=1e-9)
    assert np.all(il.coherence > 1 - 1e-12)


def test_frf_standard_deviation_matches_the_scatter(ms, clean):
    """Reported per-line variance vs the Monte Carlo scatter of the estimate.

    30 seeds x 157 lines: the mean of the variance ratio is accurate to about
    sqrt(1/30 + 1/(30*3)) / sqrt(157) ~ 2 %; 15 % is a generous bound that still fails
    for a variance off by a factor P or (P - 1).
    """
    f = ms.frequencies_hz
    truth = {"il": CASE2.inner_loop(f), "st": CASE2.structure(f)}
    err = {k: [] for k in truth}
    var = {k: [] for k in truth}
    for seed in range(30):
        ps = spectra_of(synthetic_log(CASE2, ms, seed, clean=clean[2]), ms)
        for key, frf in (("il", ps.frf("x_p", "x_cmd", "m/m")), ("st", ps.frf("x_st", "f", "m/N"))):
            err[key].append(np.abs(frf.h - truth[key]) ** 2)
            var[key].append(frf.std**2)
    for key in truth:
        ratio = np.mean(np.mean(err[key], axis=0) / np.mean(var[key], axis=0))
        assert ratio == pytest.approx(1.0, abs=0.15), key


def test_transient_is_detected_and_the_transient_term_removes_its_bias(ms, clean):
    # Case 1 (zeta 0.01, 5.3 s decay) still rings in the measured periods after one
    # transient period.
    log = synthetic_log(CASE1, ms, noise=False, quantise=False, clean=clean[1])
    ps = spectra_of(log, ms)
    tc = transient_check(ps, "x_st")
    assert tc.significant and tc.level > 0.01
    data = [relation_data(ps, "x_st", "f")]
    truth = np.array([CASE1.m_st, CASE1.c_st, CASE1.k_st])
    without = fit_relation(data, DynamicStiffness(), truth, transient_degree=-1).theta
    with_term = fit_relation(data, DynamicStiffness(), truth, transient_degree=3).theta
    assert abs(without[2] / truth[2] - 1) > 5e-4  # 0.1 % bias on k_st without it
    # With it: exact to the difference between sampled and continuous leakage (1e-9).
    np.testing.assert_allclose(with_term, truth, rtol=1e-7)
    noisy = spectra_of(synthetic_log(CASE2, ms, 1, clean=clean[2]), ms)
    assert not transient_check(noisy, "x_st").significant


@pytest.mark.parametrize("case", [1, 2])
def test_structure_and_compliance_recovered_within_4_sigma(ms, clean, case):
    rig = CASE1 if case == 1 else CASE2
    ps = spectra_of(synthetic_log(rig, ms, 3, clean=clean[case]), ms)
    st, st_fit = fit_structure([relation_data(ps, "x_st", "f")])
    co, co_fit = fit_compliance([relation_data(ps, "x_p-x_st", "f")])
    sd = st.std
    for name in ("m_st", "c_st", "k_st"):
        assert abs(getattr(st, name) - getattr(rig, name)) < 4 * sd[name], name
    assert abs(co.k_lc - rig.k_lc) < 4 * co.k_lc_std
    # The targets with a wide margin: 0.3 % (m, k), 0.5 % (k_lc).
    assert sd["m_st"] / st.m_st < 1e-3 and sd["k_st"] / st.k_st < 1e-3
    assert co.k_lc_std / co.k_lc < 1e-3
    # A correct model explains the data to within the noise: chi2 ~ 1 (+- 0.1 for 300 dof).
    assert 0.7 < st_fit.chi2 < 1.3 and 0.7 < co_fit.chi2 < 1.3
    # Residuals are noise: normalised by their std, complex Gaussian, median sqrt(ln 2).
    b = st_fit.blocks[0]
    rel_std = np.sqrt(b.residual_variance) / np.abs(b.g * b.data.u.mean(axis=0))
    assert np.median(np.abs(st_fit.relative_errors()) / rel_std) < 1.2


def test_linear_start_is_close_and_ml_refines(ms, clean):
    ps = spectra_of(synthetic_log(CASE2, ms, 5, clean=clean[2]), ms)
    data = [relation_data(ps, "x_st", "f")]
    start = linear_start(data)
    truth = np.array([CASE2.m_st, CASE2.c_st, CASE2.k_st])
    np.testing.assert_allclose(start, truth, rtol=0.01)
    st, _ = fit_structure(data)
    assert abs(st.k_st - CASE2.k_st) <= abs(start[2] - CASE2.k_st) + 4 * st.std["k_st"]


def test_reported_std_is_honest_monte_carlo(ms, clean):
    """z = (estimate - truth) / std over 24 seeds, m, c, k, k_lc and both cases.

    192 z-values: their RMS is within ~5 % of 1 for honest standard deviations (sample
    standard error 1/sqrt(2 * 192)); [0.8, 1.25] fails for a factor 1.25 either way.
    """
    z = []
    for case, rig in ((1, CASE1), (2, CASE2)):
        truth = np.array([rig.m_st, rig.c_st, rig.k_st, rig.k_lc])
        for seed in range(24):
            ps = spectra_of(synthetic_log(rig, ms, 100 + seed, clean=clean[case]), ms)
            st, _ = fit_structure([relation_data(ps, "x_st", "f")])
            co, _ = fit_compliance([relation_data(ps, "x_p-x_st", "f")])
            est = np.array([st.m_st, st.c_st, st.k_st, co.k_lc])
            sd = np.array([st.std["m_st"], st.std["c_st"], st.std["k_st"], co.k_lc_std])
            z.append((est - truth) / sd)
    rms = float(np.sqrt(np.mean(np.square(z))))
    assert 0.8 < rms < 1.25


@pytest.mark.parametrize("case", [1, 2])
def test_inner_loop_models(ms, clean, case):
    rig = CASE1 if case == 1 else CASE2
    ps = spectra_of(synthetic_log(rig, ms, 2, clean=clean[case]), ms)
    data = [relation_data(ps, "x_cmd", "x_p", "lpm")]
    pure = fit_pure_delay(data)
    f = ps.f_hz
    true = rig.inner_loop(f)
    # It does not fit to the noise (chi2 >> 1), so its std is scaled up by sqrt(chi2).
    assert pure.fit.chi2 > 100
    assert pure.model.tau_std_s > 1e-6
    # The pure delay is the weighted LS fit: physics.md's phase-slope value, 5.84 ms (the
    # misfit makes it depend on the noise weights, within its scaled std).
    assert abs(pure.model.tau_s - 5.84e-3) < 4 * pure.model.tau_std_s + 5e-6
    dyn = fit_delay_rational(data, pure)
    assert dyn is not None and dyn.structure[-1] == "pair"
    ratio = dyn.model.response(f) / true
    # Per-line FRF noise is ~7e-5 relative (2.2e-8 m / (2 * 1.5e-4 m)); a 9-parameter model
    # averages it down, so 10x that is a safe bound (the target is 1 % / 1 deg).
    assert np.max(np.abs(np.abs(ratio) - 1)) < 7e-4
    assert np.max(np.degrees(np.abs(np.angle(ratio)))) < 0.04
    lf = dyn.model.params["low_frequency_delay_s"]
    assert lf == pytest.approx(-np.angle(rig.inner_loop(0.01))[0] / (2 * np.pi * 0.01), rel=2e-3)
    valid = pure_delay_valid_to_hz(data)
    if case == 2:
        assert valid == pytest.approx(20.0)  # within 0.5 % and 0.8 deg everywhere
    else:
        assert 2.0 < valid < 3.9  # the loop's wiggle at 3.9 Hz breaks the pure delay


def test_joint_covariance_is_consistent(ms, clean):
    ps = spectra_of(synthetic_log(CASE2, ms, 4, clean=clean[2]), ms)
    pure = fit_pure_delay([relation_data(ps, "x_cmd", "x_p", "lpm")])
    _, st = fit_structure([relation_data(ps, "x_st", "f")])
    _, co = fit_compliance([relation_data(ps, "x_p-x_st", "f")])
    cov = joint_covariance([pure.fit, st, co])
    np.testing.assert_allclose(cov[2:5, 2:5], st.covariance, rtol=1e-12)
    np.testing.assert_allclose(cov[5, 5], co.covariance[0, 0], rtol=1e-12)
    np.testing.assert_allclose(cov, cov.T, rtol=0, atol=0)
    corr = cov / np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    assert np.all(np.linalg.eigvalsh(corr) > -1e-9)
    # f is in both the structure and the compliance relation: their noise is shared.
    assert np.max(np.abs(corr[5, 2:5])) > 0.01


def test_random_odd_grid_detects_nonlinear_distortion():
    # Random-odd: even non-excited lines see even-order distortion, the dropped odd lines
    # odd-order distortion.
    ms = excitation(grid="random-odd", periods=4)
    sig = responses(CASE2, ms)
    log = synthetic_log(CASE2, ms, 0, clean=sig)
    ps = spectra_of(log, ms)
    quiet = nonlinear_distortion(ps, "f")
    assert quiet["odd_relative"] is None and quiet["even_relative"] is None
    # A load cell with a 1 % quadratic and 0.5 % cubic term (relative to 5 N).
    f = log.signals["f"].values
    distorted = f + 0.01 * f**2 / 5.0 + 0.005 * f**3 / 25.0
    from synthetic import with_signal

    ps2 = spectra_of(with_signal(log, "f", distorted), ms)
    d = nonlinear_distortion(ps2, "f")
    assert d["even_db"] is not None and d["odd_db"] is not None
    assert -60 < d["even_db"] < -10 and -60 < d["odd_db"] < -10
    assert d["even_lines"] > 50 and d["odd_lines"] > 20


def test_too_few_periods_and_short_logs_are_refused(clean, ms):
    sig = clean[2]
    with pytest.raises(InputError, match="at least 2 are needed"):
        periodic_spectra(sig, ms, 1024, drop_periods=3)
    short = {k: v[: 1024 + ms.measured_stop - 10] for k, v in sig.items()}
    with pytest.raises(InputError, match="shorter than the excitation"):
        periodic_spectra(short, ms, 1024)


def test_errors_in_variables_no_noise_bias(ms, clean):
    """Noisy input: H1 (cross over auto spectrum) is biased low, our fit is not.

    With 1 mm of displacement noise the per-period power SNR of x_p - x_st is ~10 per line
    (line amplitude ~1e-4 m, noise 2 sqrt(2) sigma / sqrt(N) = 3e-5 m), so H1 of
    f / (x_p - x_st) is low by about 1 / (1 + 1/SNR) - 1 ~ -9 % (its mean over 157 lines
    is good to ~1 %); the ratio of averaged spectra and the EIV weights remove that.
    """
    rig = dataclasses.replace(CASE2, noise_x=1e-3)
    ps = spectra_of(synthetic_log(rig, ms, 9, clean=clean[2]), ms)
    z, f = ps.channel("x_p-x_st"), ps.channel("f")
    h1 = np.sum(np.conj(z) * f, axis=0) / np.sum(np.abs(z) ** 2, axis=0)
    co, _ = fit_compliance([relation_data(ps, "x_p-x_st", "f")])
    assert np.mean(h1.real) / CASE2.k_lc - 1 < -0.04  # the classical bias (-6 %)
    assert abs(co.k_lc - CASE2.k_lc) < 4 * co.k_lc_std
    assert co.k_lc_std / co.k_lc < 0.01
