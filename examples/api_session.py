"""The README's Python API section as a script: arrays in, a compensator out.

Excite, play the excitation on the simulated peaking-loop rig, take its signals as plain
arrays (what a rig's own logger gives), identify, tune, and look at the filters as
python-control systems.  Nothing is written to disk.  Each step's warnings are issued
through :mod:`warnings` (and kept in ``model.warnings``, ``tuned.warnings``).  Run it with
``python examples/api_session.py``; with ``PERIODS = 2`` it shows the data-quality warning
of a short log.  Everything after this docstring is the README's snippet, verbatim
(``tests/test_api_examples.py`` checks it, runs it and type-checks it with mypy --strict).
"""

import control  # type: ignore[import-untyped]  # python-control ships no type information
import numpy as np

import forcetune as ft

RIG, PERIODS, STARTS, MC_DRAWS = "peaking-loop", 4, 40, 40  # a full test (2 periods: a warning)
F_HZ = np.array([0.5, 3.0, 10.0, 20.0])  # Hz

exc = ft.design_excitation(
    band_hz=(0.5, 20.0), peak=0.002, periods=PERIODS, transient_periods=2, starts=STARTS
)
run = ft.simulate(RIG, exc, seed=1)
# The rig's own arrays, one 1-D array per signal in SI units (here the simulator's):
x_cmd, x_p, f, x_st = (run.log.signal(name).values for name in ("x_cmd", "x_p", "f", "x_st"))
log = ft.log_from_arrays(exc.sample_rate_hz, x_cmd=x_cmd, x_p=x_p, f=f, x_st=x_st)
model = ft.identify(log, excitation=exc)  # an IdentifiedModel (warnings issued)
tuned = ft.tune(model, ft.TuneOptions(mc_draws=MC_DRAWS), rig=RIG)  # a TuneResult
il = model.inner_loop_dynamic or model.inner_loop
print(f"inner loop {il.kind}: tau = {1e3 * il.tau_s:.3f} ms; design {tuned.chosen.name}")

# The filters as python-control systems: discrete, dt = 1/1024 s.  python-control's
# responses take rad/s, forcetune's Hz.
g_r, g_y, *g_f = tuned.coefficients.to_control()
h_control = control.frequency_response(g_y, 2 * np.pi * F_HZ).complex
h_forcetune = tuned.coefficients.g_y.frequency_response(F_HZ)
print(f"G_y, python-control vs forcetune: {np.max(np.abs(h_control / h_forcetune - 1)):.1e}")
# The inner-loop model, continuous (its delay a Pade approximant), against forcetune's.
h_il = control.frequency_response(il.to_control(), 2 * np.pi * F_HZ).complex
print(f"inner loop, python-control vs forcetune: {np.max(np.abs(h_il / il.response(F_HZ) - 1)):.1e}")
