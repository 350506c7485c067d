"""Thread control: the count, the limit, and results that do not depend on it."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from threadpoolctl import threadpool_info

import forcetune as ft
from forcetune.compensator.options import TuneOptions
from forcetune.errors import InputError
from forcetune.threads import ENV, LIBRARY_ENV, thread_count, thread_limit


def test_thread_count_from_option_environment_and_default(monkeypatch):
    monkeypatch.delenv(ENV, raising=False)
    assert thread_count() == 1
    monkeypatch.setenv(ENV, "3")
    assert thread_count() == 3
    assert thread_count("2") == 2  # the option wins over the environment
    for bad in ("0", "-1", "1.5", "two", "nan", "\u0663"):
        with pytest.raises(InputError, match="whole number"):
            thread_count(bad)
    monkeypatch.setenv(ENV, "many")
    with pytest.raises(InputError, match=ENV):
        thread_count()


def test_thread_limit_limits_loaded_libraries_and_restores_the_environment(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "7")
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    before = {name: os.environ.get(name) for name in LIBRARY_ENV}
    with thread_limit(1):
        assert all(os.environ[name] == "1" for name in LIBRARY_ENV)
        blas = [lib for lib in threadpool_info() if lib["user_api"] == "blas"]
        assert blas and all(lib["num_threads"] == 1 for lib in blas)
    assert {name: os.environ.get(name) for name in LIBRARY_ENV} == before


def test_cli_refuses_a_bad_thread_count(cli, monkeypatch):
    r = cli("--threads", "0", "rigs")
    assert r.code == 2 and "--threads" in r.err and "whole number" in r.err
    monkeypatch.setenv(ENV, "x")
    r = cli("rigs")
    assert r.code == 2 and ENV in r.err


def _chain():
    exc = ft.design_excitation(
        peak=0.002, period_s=2.0, periods=2, transient_periods=1, starts=2, seed=3
    )
    run = ft.simulate("paper-case1", exc, seed=2)
    model = ft.identify(run.log, excitation=exc)
    # Today's predictive form (forced: on case 1 it misses the robust spec).
    tuned = ft.tune(model, TuneOptions(form="predictive", mc_draws=0), rig="paper-case1",
                    force=True)  # fmt: skip
    return exc, model, tuned


def test_results_do_not_depend_on_the_thread_count():
    """Excitation phases, the identified model and the coefficients at 1 and 2 threads."""
    with thread_limit(1):
        exc1, model1, tuned1 = _chain()
    with thread_limit(2):
        exc2, model2, tuned2 = _chain()
    np.testing.assert_array_equal(exc1.phases, exc2.phases)
    assert _content(model1) == _content(model2)
    assert _content(tuned1.coefficients) == _content(tuned2.coefficients)


def _content(obj) -> str:
    """The file's content (NaN written as NaN) less when it was made."""

    def strip(doc):
        if isinstance(doc, dict):
            return {k: strip(v) for k, v in doc.items() if k != "created"}
        return [strip(v) for v in doc] if isinstance(doc, list) else doc

    return json.dumps(strip(obj.to_dict()), sort_keys=True)
