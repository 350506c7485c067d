"""The notebook API: the main steps on arrays and dataclasses, and python-control objects."""

from __future__ import annotations

import functools
import re
import subprocess
import sys
import warnings

import control
import numpy as np
import pytest
import scipy.signal

import forcetune as ft
from forcetune.compensator.coefficients import (
    FORMAT,
    FORMAT_FORCE_FEEDBACK,
    DiscreteTF,
    c2_one,
)
from forcetune.compensator.options import TuneOptions
from forcetune.errors import DataQualityWarning, InputError, LimitsWarning, RobustnessWarning
from forcetune.surface import category_of, in_api_words, issue_warnings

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
    # forcetune.verify is the API's function whatever was imported first, and the
    # subpackage of the same name stays importable.
    code = (
        "import forcetune.verify.check; import forcetune as ft;"
        " import forcetune.verify.perturb as p; print(callable(ft.verify), p.__name__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "forcetune.verify.perturb"]
    with pytest.raises(InputError, match=r"verify\(\) has no parameter 'peak_froce'.*peak_force"):
        ft.verify("c.json", "peaking-loop", peak_froce=3.0)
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


Z = np.zeros(2048)


def _misuses():
    """Ten misuses of the API: (what, call, the parameter the message must name)."""
    exc = ft.design_excitation(peak=0.002, period_s=2.0, band_hz=(0.5, 20.0), periods=2,
                               starts=1)  # fmt: skip
    at_2048 = ft.design_excitation(sample_rate_hz=2048.0, period_s=2.0, periods=2, starts=1)
    return [
        ("shape (N, 1)", lambda: ft.log_from_arrays(1024.0, x_p=Z[:, None]), "x_p"),
        ("shape (N/2, 2)", lambda: ft.log_from_arrays(1024.0, x_p=Z.reshape(-1, 2)), "x_p"),
        ("length", lambda: ft.log_from_arrays(1024.0, x_p=Z, f=Z[:-1]), "f: 2047"),
        ("NaN", lambda: ft.log_from_arrays(1024.0, f=np.r_[Z, np.nan]), "f"),
        ("inf", lambda: ft.log_from_arrays(1024.0, x_st=np.r_[np.inf, Z]), "x_st"),
        ("rate as a string", lambda: ft.log_from_arrays("1024", x_p=Z), "sample_rate_hz"),
        ("rate of the excitation", lambda: ft.simulate("peaking-loop", at_2048),
         "sample_rate_hz"),
        ("unknown option", lambda: ft.tune("model.json", fs=1024.0), "fs"),
        ("wrong type", lambda: ft.tune("model.json", rig=3), "rig"),
        ("options as a dict", lambda: ft.tune("model.json", {"form": "robust"}), "options"),
        ("coefficients in position mode",
         lambda: ft.simulate("peaking-loop", exc, coefficients=c2_one(5e4, 1024.0)), "mode"),
        ("no excitation", lambda: ft.identify(ft.log_from_arrays(1024.0, x_cmd=Z, x_p=Z, f=Z,
                                                                 x_st=Z)), "excitation"),
    ]  # fmt: skip


def test_misuses_are_input_errors_in_the_apis_words():
    """Each misuse is an InputError naming the parameter (and its value or shape), never a
    bare TypeError, and no message names a command-line flag."""
    for what, call, parameter in _misuses():
        with pytest.raises(InputError) as err:
            call()
        message = str(err.value)
        assert parameter in message, (what, message)
        assert not re.search(r"--[a-z]", message), (what, message)
    shapes = [str(_raises(c)) for w, c, _ in _misuses() if w.startswith("shape")]
    assert "(2048, 1)" in shapes[0] and "(1024, 2)" in shapes[1]
    assert "inf" in str(_raises(_misuses()[4][1])) and "NaN" not in str(_raises(_misuses()[4][1]))
    assert "did you mean tune(..., options=TuneOptions(sample_rate_hz=...))" in str(
        _raises(_misuses()[7][1])
    )
    assert "design it with `design_excitation(sample_rate_hz=1024)`" in str(
        _raises(_misuses()[6][1])
    )


def _raises(call):
    with pytest.raises(InputError) as err:
        call()
    return err.value


def test_the_cli_keeps_its_flags():
    """The same domain message, on the command line's surface, keeps naming its flags."""
    from forcetune.pipeline.identify import identify as identify_logs

    log = ft.log_from_arrays(1024.0, x_cmd=Z, x_p=Z, f=Z, x_st=Z)
    with pytest.raises(InputError, match="--excitation FILE"):
        identify_logs([log])


def test_in_api_words():
    assert in_api_words("use --force to write it anyway", "tune") == "use force=True to write it anyway"
    assert in_api_words("(--band 0.5 16.625)", "tune") == "(options=TuneOptions(band_hz=(0.5, 16.625)))"
    assert in_api_words("verify with --transient-periods 3", "verify") == (
        "verify with transient_periods=3"
    )
    assert in_api_words("`forcetune excite --peak`, 2 x", "identify") == (
        "`design_excitation(peak=...)`, 2 x"
    )


def test_warning_categories():
    assert category_of("run.mcap: only 2 measured periods: ...", "identify") is DataQualityWarning
    assert category_of("the stroke 51 mm is over the limit", "tune") is LimitsWarning
    assert category_of("3.0 % of the rigs drawn ... are unstable", "tune") is RobustnessWarning
    assert issubclass(RobustnessWarning, ft.ForcetuneWarning)
    # Notes about a good result are not shortfalls: a script that stops on weak data
    # does not stop on them.
    note = "inner loop: a pure delay (phase-slope fit delay 11.16 ms) describes x_p/x_cmd to 1 %/1 deg only up"
    assert category_of(note, "identify") is ft.ForcetuneWarning
    assert category_of("this compensator feeds back the measured force (...)", "tune") is (
        ft.ForcetuneWarning
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        issue_warnings(["x: only 2 measured periods"], "identify")
    (w,) = caught
    assert w.category is DataQualityWarning and w.filename == __file__


def test_filters_carry_their_rate_and_round_trip():
    _, model, tuned = session()
    c = tuned.coefficients
    for tf in c.filters().values():
        assert tf.dt == 1 / 1024.0 and tf.sample_rate_hz == 1024.0
        for back in (DiscreteTF.from_control(tf.to_control(), tf.unit),
                     DiscreteTF.from_scipy(tf.to_scipy(), tf.unit)):  # fmt: skip
            assert back.dt == tf.dt and back.unit == tf.unit
            assert np.array_equal(back.num, tf.num) and np.array_equal(back.den, tf.den)
        _, h = scipy.signal.dfreqresp(tf.to_scipy(), 2 * np.pi * F / 1024.0)
        assert np.max(np.abs(h / tf.frequency_response(F) - 1)) < 1e-6
    unbound = DiscreteTF([1.0, 0.5], [1.0], "m/m")
    with pytest.raises(InputError, match="sample_rate_hz is needed"):
        unbound.frequency_response(F)
    assert unbound.at_rate(512.0).to_control().dt == 1 / 512.0
    # The discrete inner-loop model is public, bound to its rate, and is the system
    # to_control(fs) gives.
    dyn = model.inner_loop_dynamic
    disc = dyn.discrete(1024.0)
    assert disc.dt == 1 / 1024.0
    h = control.frequency_response(dyn.to_control(1024.0), 2 * np.pi * F).complex
    # The same coefficients, evaluated in powers of z and of z^-1: they round apart
    # (2e-9 at 5 Hz, poles near z = 1; DiscreteTF's notes).
    assert np.max(np.abs(h / disc.frequency_response(F) - 1)) < 1e-8
    _, hs = scipy.signal.freqresp(dyn.to_scipy(), 2 * np.pi * F)
    assert np.max(np.abs(hs / dyn.response(F) - 1)) < 1e-8
    st = model.structure
    for h in (control.frequency_response(st.to_control(), 2 * np.pi * F).complex,
              scipy.signal.freqresp(st.to_scipy(), 2 * np.pi * F)[1]):  # fmt: skip
        assert np.max(np.abs(h / st.compliance(F) - 1)) < 1e-12


def test_cli_prints_warnings_once_and_issues_none(cli, small_run, tmp_path):
    """The command line prints a stage's warnings as before and issues no Python warning
    (which would print them a second time on stderr)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = cli("identify", small_run / "run.mcap", "--out", tmp_path / "m.json", "--no-dynamic")
    assert r.code == 0
    assert r.out.count("only 2 measured periods") == 1
    assert "DataQualityWarning" not in r.err and "only 2 measured periods" not in r.err
    assert not [w for w in caught if issubclass(w.category, ft.ForcetuneWarning)]
