"""The notebook API: the main steps on arrays and dataclasses, and python-control objects."""

from __future__ import annotations

import functools
import subprocess
import sys

import control
import numpy as np
import pytest

import forcetune as ft
from forcetune.compensator.coefficients import FORMAT, FORMAT_FORCE_FEEDBACK
from forcetune.compensator.options import TuneOptions
from forcetune.errors import InputError

F = np.array([0.5, 2.0, 5.0, 12.0, 20.0])


@functools.cache
def session():
    """excite -> simulate -> arrays -> identify -> tune, as the README's notebook does (tune's
    default design, with 40 drawn rigs for its Monte Carlo check)."""
    exc = ft.design_excitation(peak=0.002, periods=3, transient_periods=2, starts=4, seed=2)
    run = ft.simulate("peaking-loop", exc, seed=1)
    arrays = {k: run.log.signal(k).values for k in ("x_cmd", "x_p", "f", "x_st")}
    model = ft.identify(ft.log_from_arrays(1024.0, **arrays), excitation=exc)
    return exc, model, ft.tune(model, TuneOptions(mc_draws=40), rig="peaking-loop")


def test_import_is_cheap_and_the_api_loads_on_first_use():
    code = "import sys, forcetune; print('forcetune.api' in sys.modules, 'numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
    assert callable(ft.tune) and "identify" in dir(ft)
    with pytest.raises(AttributeError):
        ft.no_such_thing  # noqa: B018


def test_identify_from_arrays_and_tune():
    _, model, tuned = session()
    assert model.structure.m_st == pytest.approx(150.0, rel=3e-3)
    assert model.compliance.k_lc == pytest.approx(50_000.0, rel=3e-3)
    # Written without --force: both specs met, nothing refused; the file's version is the
    # design's (force feedback: version 2).
    assert tuned.spec_met and not [w for w in tuned.warnings if w.startswith("written despite")]
    assert tuned.coefficients.format == (
        FORMAT_FORCE_FEEDBACK if tuned.chosen.force_feedback else FORMAT
    )


def test_python_control_objects_reproduce_forcetunes_responses():
    _, model, tuned = session()
    c = tuned.coefficients
    for tf, ours in zip(c.to_control(), c.filters().values(), strict=True):
        assert tf.dt == 1 / 1024.0
        h = control.frequency_response(tf, 2 * np.pi * F).complex
        assert np.max(np.abs(h / ours.frequency_response(F, 1024.0) - 1)) < 1e-6
    dyn = model.inner_loop_dynamic
    cont = control.frequency_response(dyn.to_control(), 2 * np.pi * F).complex
    assert np.max(np.abs(cont / dyn.response(F) - 1)) < 1e-8  # Pade order 6 of the delay
    disc = dyn.to_control(1024.0)
    h = control.frequency_response(disc, 2 * np.pi * F).complex
    # The discrete model: the bilinear transform's frequency warping of the 23 Hz
    # second-order factor (0.25 % at 20 Hz) and the Thiran element.
    assert np.max(np.abs(h / dyn.response(F) - 1)) < 5e-3
    assert model.inner_loop.to_control().dt == 0


def test_bad_arrays_are_input_errors():
    with pytest.raises(InputError, match="differ in length"):
        ft.log_from_arrays(1024.0, x_p=np.zeros(10), f=np.zeros(11))
    with pytest.raises(InputError, match="unknown signal"):
        ft.log_from_arrays(1024.0, force=np.zeros(10))
    with pytest.raises(InputError, match="sample rate"):
        ft.log_from_arrays(float("nan"), x_p=np.zeros(10))
