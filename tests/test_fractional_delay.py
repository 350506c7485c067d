"""Fractional-delay elements: accuracy, structure and stability."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import signal

from forcetune.compensator.fractional_delay import fractional_delay, lagrange, thiran
from forcetune.errors import InputError

FS = 1024.0
BAND = np.linspace(0.5, 20.0, 157)
#: The paper rig's inner-loop delay in samples at 1024 Hz (5.66 ms).
D = 5.66e-3 * FS


@pytest.mark.parametrize("method", ["thiran", "pade"])
def test_all_pass_elements_have_unit_magnitude_everywhere(method):
    fd = fractional_delay(D, method, 3)
    f = np.linspace(0, FS / 2, 513)
    # All-pass by construction: only rounding separates |F| from 1.
    assert np.max(np.abs(np.abs(fd.response(f, FS)) - 1)) < 1e-12


@pytest.mark.parametrize("method", ["thiran", "lagrange", "pade"])
def test_dc_group_delay_is_the_requested_delay(method):
    for d in (0.3, 1.0, 2.5, D, 17.25):
        fd = fractional_delay(d, method, 3)
        _, gd = signal.group_delay((fd.num, fd.den), w=[1e-6])
        # Every element is maximally flat (exact) at DC.
        assert gd[0] == pytest.approx(d, abs=1e-6)
        assert fd.integer_samples + fd.element_delay_samples == pytest.approx(d, abs=1e-12)


def test_thiran_error_falls_with_order_and_default_is_negligible_over_the_band():
    errors = [
        fractional_delay(D, "thiran", n).error(BAND, FS)["phase_error_max_deg"] for n in range(1, 5)
    ]
    assert all(a > 10 * b for a, b in itertools.pairwise(errors))
    e3 = fractional_delay(D, "thiran", 3).error(BAND, FS)
    # Inside the compensator an inner-loop phase error is amplified ~35x near the structure's
    # resonance (|1 + k_lc S| on the paper rig); 1e-6 deg (2e-8 rad) x 35 is far below 1e-4.
    assert e3["phase_error_max_deg"] < 1e-6
    assert e3["group_delay_error_max_samples"] < 1e-6
    assert e3["magnitude_error_max"] < 1e-12


def test_lagrange_is_fir_and_odd_orders_are_accurate():
    fd = fractional_delay(D, "lagrange", 3)
    assert fd.den.tolist() == [1.0]
    e = fd.error(BAND, FS)
    # FIR: magnitude is not exactly 1, but maximally flat at DC; at 20 Hz (w T = 0.12) the
    # order-3 residual is O((w T)^4) ~ 1e-5.
    assert 0 < e["magnitude_error_max"] < 1e-4
    assert e["phase_error_max_deg"] < 1e-3
    # Lagrange interpolates the integer-delay samples exactly.
    h, _ = lagrange(1.0, 3)
    assert np.allclose(h, [0, 1, 0, 0])


def test_pade_of_first_order_is_the_first_order_thiran():
    a = fractional_delay(D, "pade", 1)
    b = fractional_delay(D, "thiran", 1)
    assert np.allclose(a.num, b.num) and np.allclose(a.den, b.den)


def test_pade_error_is_bounded_by_bilinear_warping():
    # Pade + bilinear: the continuous approximant is exact to high order, the frequency
    # warping of the bilinear map is not: phase error ~ d_f (w T)^3 / 12 rad.
    e = fractional_delay(D, "pade", 3)
    err = e.error(BAND, FS)["phase_error_max_deg"]
    wt = 2 * np.pi * 20 / FS
    bound = np.degrees(1.5 * wt**3 / 12)
    assert err < bound


def test_thiran_poles_inside_unit_circle():
    for d in np.linspace(2.01, 9.0, 40):
        fd = fractional_delay(d, "thiran", 3)
        assert np.all(np.abs(np.roots(fd.den)) < 1)
    with pytest.raises(ValueError):
        thiran(1.5, 3)  # D <= N - 1 is unstable


def test_order_is_lowered_for_short_delays_and_order_zero_rounds():
    fd = fractional_delay(0.8, "thiran", 3)
    assert fd.order == 1 and fd.integer_samples == 0
    fd0 = fractional_delay(5.7, "thiran", 0)
    assert fd0.order == 0 and fd0.num.tolist() == [0, 0, 0, 0, 0, 0, 1.0]


@pytest.mark.parametrize(
    "args", [(5.0, "sinc", 3), (5.0, "thiran", -1), (-1.0, "thiran", 3), (float("nan"), "pade", 2)]
)
def test_bad_arguments(args):
    with pytest.raises(InputError):
        fractional_delay(*args)
