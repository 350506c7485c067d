"""The README's Python API section as a script: arrays in, a compensator out.

Excite, play the excitation on the simulated peaking-loop rig, take its signals as plain
arrays (what a rig's own logger gives), identify, tune, and look at the result as
python-control and scipy.signal objects.  Nothing is written to disk.  The warnings of
each step are issued through :mod:`warnings` (and kept in ``model.warnings`` and
``tuned.warnings``); run it with ``python examples/api_session.py`` (add ``--periods 2``
to see the data-quality warning of a short log).

The tests run :func:`session` end to end (``tests/test_api_examples.py``) and
type-check this file with ``mypy --strict``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import control  # type: ignore[import-untyped]  # python-control ships no type information
import numpy as np

import forcetune as ft
from forcetune.compensator.tune_result import TuneResult
from forcetune.sysid.model import IdentifiedModel

RIG = "peaking-loop"
#: Frequencies the responses are compared at, Hz.
F_HZ = np.array([0.5, 3.0, 10.0, 20.0])


@dataclass(frozen=True)
class Session:
    """What the session made, and how far python-control's view is from forcetune's."""

    model: IdentifiedModel
    tuned: TuneResult
    g_y_vs_control: float  # largest |H_control / H_forcetune - 1| of G_y over F_HZ
    inner_loop_vs_control: float  # the same of the continuous inner-loop model


def session(periods: int = 4, starts: int = 40, mc_draws: int = 40) -> Session:
    """excite -> simulate -> arrays -> identify -> tune, and python-control's view.

    Parameters
    ----------
    periods : int
        Measured periods of the excitation (2: the data-quality warning).
    starts : int
        Random starts of the crest-factor search.
    mc_draws : int
        Rigs drawn for the design's Monte Carlo check.
    """
    exc = ft.design_excitation(
        band_hz=(0.5, 20.0), peak=0.002, periods=periods, transient_periods=2, starts=starts
    )
    run = ft.simulate(RIG, exc, seed=1)
    # The rig's own arrays, one 1-D array per signal in SI units (here the simulator's).
    x_cmd, x_p, f, x_st = (run.log.signal(name).values for name in ("x_cmd", "x_p", "f", "x_st"))
    log = ft.log_from_arrays(exc.sample_rate_hz, x_cmd=x_cmd, x_p=x_p, f=f, x_st=x_st)
    model = ft.identify(log, excitation=exc)
    tuned = ft.tune(model, ft.TuneOptions(mc_draws=mc_draws), rig=RIG)

    # The filters as python-control systems: discrete, dt = 1 / 1024 s; python-control's
    # responses take rad/s, forcetune's Hz.
    coefficients = tuned.coefficients
    g_r, g_y, *g_f = coefficients.to_control()
    assert all(tf.dt == 1.0 / coefficients.sample_rate_hz for tf in (g_r, g_y, *g_f))
    h_control = control.frequency_response(g_y, 2 * np.pi * F_HZ).complex
    h_forcetune = coefficients.g_y.frequency_response(F_HZ)
    # ... and as scipy.signal systems (dt too), which round-trip.
    back = type(coefficients.g_r).from_scipy(coefficients.g_r.to_scipy(), "m/N")
    assert np.array_equal(back.den, coefficients.g_r.den) and back.dt == coefficients.g_r.dt

    inner_loop = model.inner_loop_dynamic or model.inner_loop
    il_control = control.frequency_response(inner_loop.to_control(), 2 * np.pi * F_HZ).complex
    return Session(
        model,
        tuned,
        float(np.max(np.abs(h_control / h_forcetune - 1))),
        float(np.max(np.abs(il_control / inner_loop.response(F_HZ) - 1))),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--periods", type=int, default=4, help="measured periods")
    args = parser.parse_args()
    s = session(periods=args.periods)
    il = s.model.inner_loop_dynamic or s.model.inner_loop
    print(f"inner loop: {il.kind}, tau = {1e3 * il.tau_s:.3f} ms")
    print(f"structure: m_st = {s.model.structure.m_st:.4g} kg, k_lc = {s.model.compliance.k_lc:.4g} N/m")
    print(f"design: {s.tuned.chosen.name}, spec met: {s.tuned.spec_met}")
    print(f"G_y from python-control vs forcetune: {s.g_y_vs_control:.2e}")
    print(f"inner loop (Pade delay) vs forcetune: {s.inner_loop_vs_control:.2e}")


if __name__ == "__main__":
    main()
