"""Multisine design: spectrum, periodicity, scaling, fades, crest factor, rig limits."""

from __future__ import annotations

import re

import numpy as np
import pytest

from forcetune.errors import InputError
from forcetune.excitation import (
    Multisine,
    RigLimits,
    check_limits,
    crest_factor,
    design_multisine,
    enforce_limits,
    line_bins,
    signal_extremes,
)
from forcetune.excitation.crest import clipping_phases, periodic_signal, schroeder_phases

REFERENCE = {"sample_rate_hz": 1024.0, "period_s": 8.0, "band_hz": (0.5, 20.0)}


@pytest.fixture(scope="module")
def reference() -> Multisine:
    return design_multisine(**REFERENCE)


@pytest.fixture(scope="module")
def random_odd() -> Multisine:
    return design_multisine(**REFERENCE, grid="random-odd")


@pytest.fixture(scope="module")
def quasi_log() -> Multisine:
    return design_multisine(
        sample_rate_hz=1024.0, period_s=8.0, band_hz=(0.125, 30.0), grid="quasi-log", ratio=1.25
    )


def test_reference_grid_has_157_lines(reference):
    assert reference.lines.size == 157
    assert reference.frequencies_hz[0] == pytest.approx(0.5)
    assert reference.frequencies_hz[-1] == pytest.approx(20.0)


@pytest.mark.parametrize("name", ["reference", "random_odd", "quasi_log"])
def test_energy_only_on_excited_lines(name, request):
    ms = request.getfixturevalue(name)
    x = ms.signal()
    for p in range(ms.periods):
        start = ms.measured_start + p * ms.period_samples
        spec = np.abs(np.fft.rfft(x[start : start + ms.period_samples]))
        others = np.delete(spec, ms.lines)
        assert others.max() < 1e-10 * spec[ms.lines].max()
        # and the excited lines carry exactly the designed amplitudes
        np.testing.assert_allclose(spec[ms.lines] * 2 / ms.period_samples, ms.amplitudes, rtol=1e-9)


def test_measured_periods_are_exactly_periodic(reference):
    ms = reference
    x = ms.signal()
    one = ms.periodic()
    for p in range(ms.periods):
        start = ms.measured_start + p * ms.period_samples
        np.testing.assert_allclose(x[start : start + ms.period_samples], one, rtol=0, atol=1e-15)
    # the transient period after the fade-in is the steady state too
    np.testing.assert_allclose(
        x[ms.fade_in_samples : ms.period_samples], one[ms.fade_in_samples :], rtol=0, atol=1e-15
    )


def test_scaled_to_requested_peak_and_rms():
    lines = dict(sample_rate_hz=256.0, period_s=4.0, band_hz=(1.0, 20.0), starts=4)
    ms = design_multisine(**lines, peak=3.5e-3)
    assert np.max(np.abs(ms.periodic())) == pytest.approx(3.5e-3, rel=1e-12)
    assert np.max(np.abs(ms.signal())) <= 3.5e-3 * (1 + 1e-12)
    ms = design_multisine(**lines, rms=120.0, kind="force")
    assert np.sqrt(np.mean(ms.periodic() ** 2)) == pytest.approx(120.0, rel=1e-12)
    assert ms.unit == "N" and ms.signal_name == "f_des"


def test_fades_start_and_end_at_zero_with_zero_slope(reference):
    ms = reference
    x = ms.signal()
    assert x[0] == 0.0 and x[-1] == 0.0
    ends = np.array([0.0, ms.duration_s])
    np.testing.assert_array_equal(ms.envelope(ends), [0.0, 0.0])
    np.testing.assert_allclose(ms.envelope(ends, derivative=1), [0.0, 0.0], atol=1e-12)
    # Raised cosine: w(dt) = sin^2(pi dt / 2T) <= (pi dt / 2T)^2, so the first step is tiny.
    bound = (np.pi / (2 * ms.fade_in_samples)) ** 2 * ms.peak_intersample
    assert abs(x[1] - x[0]) <= bound
    assert abs(x[-2] - x[-1]) <= (np.pi / (2 * ms.fade_out_samples)) ** 2 * ms.peak_intersample
    # and the envelope is monotone and smooth inside the fades
    w = ms.envelope(ms.time())
    assert np.all(np.diff(w[: ms.fade_in_samples + 1]) >= 0)
    assert np.all(np.diff(w[ms.measured_stop :]) <= 0)


def test_crest_factor_targets(reference, random_odd, quasi_log):
    assert reference.crest_factor <= 1.39
    assert reference.crest_factor_intersample <= 1.39
    assert random_odd.crest_factor_intersample <= 1.50
    assert quasi_log.lines.size == 22
    assert quasi_log.crest_factor_intersample <= 1.95


def test_crest_factor_beats_classical_phases(reference):
    ms = reference
    k, a = ms.lines, ms.amplitudes
    schroeder = crest_factor(periodic_signal(k, a, schroeder_phases(a), 16 * ms.period_samples))
    clipped = crest_factor(
        periodic_signal(
            k, a, clipping_phases(k, a, schroeder_phases(a), 200), 16 * ms.period_samples
        )
    )
    assert schroeder == pytest.approx(1.899, abs=0.01)  # the textbook value for 157 flat lines
    assert ms.crest_factor_intersample < clipped < schroeder


def test_generation_is_deterministic_for_a_seed():
    kw = dict(sample_rate_hz=256.0, period_s=4.0, band_hz=(1.0, 30.0), grid="random-odd", starts=4)
    a, b = design_multisine(**kw, seed=3), design_multisine(**kw, seed=3)
    np.testing.assert_array_equal(a.lines, b.lines)
    np.testing.assert_array_equal(a.phases, b.phases)
    assert a.id == b.id
    c = design_multisine(**kw, seed=4)
    assert c.id != a.id


def test_grids():
    fs, n = 1024.0, 8192
    odd = line_bins(fs, n, (0.5, 20.0), "odd")
    assert np.all(odd % 2 == 1) and odd.size == 78
    ro = line_bins(fs, n, (0.5, 20.0), "random-odd", rng=np.random.default_rng(1))
    assert np.all(np.isin(ro, odd)) and ro.size == 52
    # exactly one of each complete block of three odd lines is missing
    blocks = odd[: 3 * (odd.size // 3)].reshape(-1, 3)
    assert all(np.isin(b, ro).sum() == 2 for b in blocks)
    ql = line_bins(fs, n, (0.125, 30.0), "quasi-log", ratio=1.25)
    assert ql[0] == 1 and np.all(np.diff(ql) >= 1)
    r = ql[1:] / ql[:-1]
    assert np.all(r[ql[:-1] >= 10] < 1.25 + 0.5 / 10)


def test_shapes_scale_per_line():
    kw = dict(sample_rate_hz=256.0, period_s=4.0, band_hz=(1.0, 8.0), starts=2)
    vel = design_multisine(**kw, shape="velocity")
    np.testing.assert_allclose(
        vel.amplitudes * vel.frequencies_hz, vel.amplitudes[0] * vel.frequencies_hz[0]
    )
    acc = design_multisine(**kw, shape="acceleration")
    np.testing.assert_allclose(
        acc.amplitudes * acc.frequencies_hz**2, (acc.amplitudes * acc.frequencies_hz**2)[0]
    )
    user = design_multisine(**kw, shape=np.array([[1.0, 1.0], [8.0, 8.0]]))
    np.testing.assert_allclose(user.amplitudes / user.amplitudes[-1], user.frequencies_hz / 8.0)


def test_limit_extremes_match_numerical_derivatives(reference):
    ms = reference
    ext = signal_extremes(ms)
    # Independent estimate: finite differences of a 16x oversampled reconstruction of the file.
    t = np.arange(16 * (ms.n_samples - 1) + 1) / (16 * ms.sample_rate_hz)
    one = ms.periodic(16)
    x = one[np.arange(t.size) % one.size] * ms.envelope(t)
    dt = t[1] - t[0]
    v = np.gradient(x, dt)
    a = np.gradient(v, dt)
    assert ext["value"] == pytest.approx(np.abs(x).max(), rel=1e-9)
    assert ext["rate"] == pytest.approx(np.abs(v).max(), rel=1e-3)
    assert ext["rate2"] == pytest.approx(np.abs(a).max(), rel=1e-3)


@pytest.mark.parametrize("quantity", ["stroke", "velocity", "acceleration"])
def test_limit_check_refuses_over_and_passes_just_inside(reference, quantity):
    value = {c.quantity: c.value for c in check_limits(reference, RigLimits(1, 1, 1))}[quantity]
    inside = enforce_limits(reference, RigLimits(**{quantity: value * 1.001}))
    assert inside[0].ok and inside[0].margin == pytest.approx(1 - 1 / 1.001)
    with pytest.raises(InputError, match=rf"{quantity} .* vs limit .* \(margin -"):
        enforce_limits(reference, RigLimits(**{quantity: value * 0.999}))


def test_a_limit_refusal_names_only_the_limits_exceeded_and_the_level_that_passes(reference):
    """Issue 23 item 2: every limit exceeded (and only those) with value, limit and margin,
    and the largest factor at which the same signal passes every limit."""
    ext = {c.quantity: c.value for c in check_limits(reference, RigLimits(1, 1, 1))}
    limits = RigLimits(stroke=0.9 * ext["stroke"], velocity=2 * ext["velocity"],
                       acceleration=0.5 * ext["acceleration"])  # fmt: skip
    with pytest.raises(InputError) as err:
        enforce_limits(reference, limits)
    msg = str(err.value)
    assert "velocity" not in msg
    # worst first, lengths in mm as the other refusals print them
    assert re.search(r"acceleration .* \(margin -100\.0 %\); stroke 2 mm vs limit 1\.8 mm \(margin -11\.1 %\)", msg)
    scale = float(re.search(r"; scale the signal by at most ([0-9.e+-]+) \(peak ", msg)[1])
    assert scale == pytest.approx(0.5, rel=1e-3)
    peak_mm = float(re.search(r"\(peak ([0-9.]+) mm\) to pass every limit \(--peak", msg)[1])
    assert peak_mm == pytest.approx(1e3 * 0.5 * reference.peak, rel=1e-3)  # rounded down
    # the same, as the --json error document's keys (forcetune.rig.limits.LimitRefusal)
    d = err.value.details
    assert [e["quantity"] for e in d["limits_exceeded"]] == ["acceleration", "stroke"]
    acc = d["limits_exceeded"][0]
    assert acc["limit"] == limits.acceleration and acc["unit"] == "m/s^2"
    assert acc["value"] == pytest.approx(ext["acceleration"]) and acc["margin"] == pytest.approx(-1.0)
    assert d["scale_factor"] == pytest.approx(scale, rel=1e-3) and d["scaled"] == "the signal"
    assert d["peak"] == reference.peak and d["peak_unit"] == "m"
    assert d["largest_passing_peak"] == pytest.approx(d["scale_factor"] * reference.peak, rel=1e-3)
    assert d["largest_passing_peak"] < 0.5 * reference.peak  # rounded down, strictly
    from dataclasses import replace

    scaled = replace(reference, amplitudes=reference.amplitudes * scale * 0.9999)
    assert all(c.ok for c in enforce_limits(scaled, limits))


def test_force_limit_applies_to_force_signals_only(reference):
    with pytest.raises(InputError, match="does not apply"):
        check_limits(reference, RigLimits(force=100.0))
    ms = design_multisine(
        sample_rate_hz=256.0, period_s=4.0, band_hz=(1.0, 8.0), kind="force", peak=150.0, starts=2
    )
    [c] = enforce_limits(ms, RigLimits(force=151.0))
    assert c.value == pytest.approx(150.0, rel=1e-3)
    with pytest.raises(InputError, match="force"):
        enforce_limits(ms, RigLimits(force=149.0))
    with pytest.raises(InputError, match="does not apply"):
        check_limits(ms, RigLimits(stroke=0.05))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"band_hz": (0.5, 600.0)}, "Nyquist"),
        ({"band_hz": (3.01, 3.1)}, "no line"),
        ({"band_hz": (0.05, 20.0)}, "below the first line"),
        ({"band_hz": (4.0, 4.1), "grid": "odd"}, "no line left"),
        ({"grid": "spiral"}, "unknown grid"),
        ({"shape": np.array([1.0, -1.0])}, "amplitude array has 2"),
        ({"period_s": 8.0001}, "whole number of samples"),
        ({"peak": -1.0}, "positive"),
        ({"peak": 1.0, "rms": 1.0}, "not both"),
        ({"fade_s": 20.0}, "longer than"),
        ({"transient_periods": 0}, "transient period"),
    ],
)
def test_bad_input_is_refused(kwargs, message):
    with pytest.raises(InputError, match=message):
        design_multisine(**{**REFERENCE, "starts": 1, **kwargs})


def test_negative_or_non_finite_user_amplitudes_are_refused():
    kw = dict(sample_rate_hz=256.0, period_s=4.0, band_hz=(1.0, 1.5), starts=1)
    with pytest.raises(InputError, match="negative"):
        design_multisine(**kw, shape=np.array([1.0, -0.5, 1.0]))
    with pytest.raises(InputError, match="finite"):
        design_multisine(**kw, shape=np.array([1.0, np.nan, 1.0]))


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("periods", 2.5, "periods = 2.5 is not a whole number"),
        ("sample_rate_hz", "1024", "sample_rate_hz = '1024' is not a number"),
        ("fade_in_samples", True, "fade_in_samples = True is not a number"),
    ],
)
def test_definition_numbers_are_json_numbers(key, value, message):
    d = design_multisine(period_s=1.0, band_hz=(1.0, 5.0), fade_s=0.5, starts=1).to_dict()
    assert Multisine.from_dict(dict(d)).id == d["id"]
    d[key] = value
    with pytest.raises(InputError, match=re.escape(message)):
        Multisine.from_dict(d)


def test_polish_linearises_a_bounded_number_of_peaks(monkeypatch):
    """A long period has hundreds of near-peak maxima; the polish's LP takes the largest
    POLISH_PEAKS of them (its cost grows with its rows: 20 s on a 625-line grid before).
    Here the cap is set below the 12 maxima a Schroeder signal has above 95 % of its peak."""
    import forcetune.excitation.crest as crest

    rows = []

    def recording(c, A_ub, b_ub, bounds, method):
        rows.append(A_ub.shape[0])
        return linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method=method)

    from scipy.optimize import linprog

    monkeypatch.setattr(crest, "linprog", recording)
    monkeypatch.setattr(crest, "POLISH_PEAKS", 5)
    lines = np.arange(4, 1254)
    phases = crest.schroeder_phases(np.ones(lines.size))
    grid = crest._Grid(lines, np.ones(lines.size), crest._grid_size(lines, 16))
    exact = crest._Grid(lines, np.ones(lines.size), crest._grid_size(lines, 64))
    _, cf = crest._polish(grid, exact, phases, 1)
    assert rows == [5]
    assert cf <= crest_factor(exact.signal(phases))


def test_what_a_limit_refusal_offers_as_passing_is_rounded_down():
    """An outside pass followed the printed "at most" figures and was refused again
    (35.0958 N printed as 35.1 N; "--peak 0.002" for a 2 mm limit): they are rounded down."""
    from forcetune.rig.limits import LimitExceeded, LimitRefusal, at_most

    assert at_most(35.0958) == 35.09 and at_most(0.00199999) == 0.001999
    assert at_most(500.0) == 499.9 and at_most(1.0) == 0.9999  # strictly below: a limit met
    r = LimitRefusal((LimitExceeded("stroke", 2.0e-3, 1.99999e-3, "m"),), 0.9999995, "the signal",
                     2.0e-3, "m")  # fmt: skip
    assert r.scale_factor <= 0.9999995 and r.largest_passing_peak <= 1.99999e-3
    assert "by at most 0.9999 (peak 1.999 mm)" in r.remedy()
