"""How well the actuator model predicts the inner loop on another spring.

For every bundled rig and the varied rigs of ``tests/inner_loop_rigs.py``, the actuator
model (:mod:`forcetune.sysid.actuator`) is identified on the rig's own spring ``k_lc``

* from an **identified model**: one simulated position-mode log (reference multisine,
  0.5-20 Hz, 8 s period, 2 transient + 4 measured periods, default sensor noise, seed 0)
  through ``identify`` (its structure and ``k_lc`` are the identified ones too); and
* from the **exact FRF**: the simulator's noise-free ``x_p / x_cmd`` with 1e-4 relative
  noise and the true structure (what is left is the model form's own error).

Then ``k_lc`` is changed in the rig (x0.25, x0.5, x2) and the predicted inner loop is
compared with the simulator's (:func:`forcetune.simulator.response.inner_loop_frf`) over
the band: the largest magnitude of ``IL_pred / IL_true - 1`` (%) and the largest phase
error (deg); next to it, the largest predicted standard deviation and how much the
spring change moves the loop at all (``IL_old / IL_new - 1``: the error of not
predicting).  ``carried`` is :meth:`~forcetune.sysid.actuator.ActuatorModel.predict_frf`
(the measured FRF times the model's spring factor).

Run: ``python benchmarks/spring_prediction.py [--rigs NAME ...]``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import inner_loop_rigs
import linear_rig

from forcetune import simulator
from forcetune.pipeline.identify import identify
from forcetune.simulator.response import inner_loop_frf
from forcetune.sysid.actuator import fit_actuator
from forcetune.sysid.model import FRF, StructureModel

FACTORS = (0.25, 0.5, 2.0)


def from_exact(rig):
    """``(actuator, structure, k_lc, measured FRF)`` from the exact FRF with 1e-4 noise."""
    f = linear_rig.LINES_HZ
    h = inner_loop_frf(rig, f)
    rng = np.random.default_rng(0)
    noise = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) / np.sqrt(2)
    frf = FRF(f, h * (1 + 1e-4 * noise), 1e-4 * np.abs(h), "x_cmd", "x_p", "m/m", None, 8)
    st = rig.structure
    cov = np.diag([(1e-4 * st.m_st) ** 2, (1e-3 * st.c_st) ** 2, (1e-4 * st.k_st) ** 2])
    structure = StructureModel(st.m_st, st.c_st, st.k_st, cov, (0.5, 20.0))
    return fit_actuator(frf, structure, rig.compliance.k_lc), structure, rig.compliance.k_lc, frf


def from_log(rig, ms):
    model = identify([simulator.simulate(rig, ms, seed=0).log]).model
    return model.actuator, model.structure, model.compliance.k_lc, model.frf["inner_loop"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rigs", nargs="*", help="rig names (default: all)")
    args = parser.parse_args()
    ms = inner_loop_rigs.reference_excitation()
    print(f"load average {os.getloadavg()[0]:.1f}")
    print(f"{'rig':30s} {'from':6s} {'form':22s} {'chi2':>6s}  k_lc   model: max |err| %, deg"
          "   (pred std %)  carried %  unchanged loop %")  # fmt: skip
    worst = {"log": 0.0, "exact": 0.0}
    for rig in inner_loop_rigs.all_rigs(args.rigs).values():
        for source, (act, st, k, frf) in (
            ("log", from_log(rig, ms)),
            ("exact", from_exact(rig)),
        ):
            f = frf.f_hz
            for factor in FACTORS:
                true = inner_loop_frf(inner_loop_rigs.with_spring(rig, factor * rig.compliance.k_lc), f)
                pred = act.inner_loop(f, st, factor * k)
                err = pred / true - 1
                sd = act.inner_loop_std(f, st, factor * k) / np.abs(pred)
                carried = act.predict_frf(frf, st, factor * k).h / true - 1
                moved = inner_loop_frf(rig, f) / true - 1
                worst[source] = max(worst[source], float(np.max(np.abs(err))))
                print(
                    f"{rig.name:30s} {source:6s} {'+'.join(act.form) or 'P':22s}"
                    f" {act.quality.chi2:6.3g}  x{factor:<4g}"
                    f" {100 * np.max(np.abs(err)):8.3g} %, {np.degrees(np.max(np.abs(np.angle(1 + err)))):7.3g} deg"
                    f"   ({100 * np.max(sd):6.2g})  {100 * np.max(np.abs(carried)):8.3g}"
                    f"   {100 * np.max(np.abs(moved)):8.3g}"
                )  # fmt: skip
    print(
        f"worst prediction error over all rigs and springs: {100 * worst['log']:.3g} % from"
        f" identified models, {100 * worst['exact']:.3g} % from exact FRFs"
    )


if __name__ == "__main__":
    main()
