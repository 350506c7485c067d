"""The simulator's exact linear ``f/f_des``, at the measured lines and between them.

Next to the measurement, this tells a failure apart from noise (the measurement's
deviation from it, in standard deviations) and from a resonance between the lines.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from forcetune.compensator import Coefficients
from forcetune.compensator.prediction import Spec, TrackingError, tracking_error
from forcetune.excitation import Multisine
from forcetune.rig import Rig
from forcetune.simulator import force_frf, force_loop_poles
from forcetune.verify.check import ForceRun

#: Points of the exact linear response per line spacing, between the measured lines.
DENSE = 8


def exact_response(
    rig: Rig,
    coefficients: Coefficients,
    baseline: Coefficients,
    ms: Multisine,
    band: tuple[float, float],
    tau_d: float | None,
    spec: Spec,
    measured: ForceRun,
) -> dict[str, Any]:
    """The simulator's exact linear f/f_des at the lines and between them, and its poles."""
    f = ms.frequencies_hz
    f = f[(f >= band[0] * (1 - 1e-12)) & (f <= band[1] * (1 + 1e-12))]
    out: dict[str, Any] = {}
    for label, c in (("compensated", coefficients), ("baseline", baseline)):
        h = force_frf(rig, c, f)["f"]
        out[label] = _tracking_dict(tracking_error(f, h, tau_d, spec))
        if label == "compensated" and measured.frf is not None:
            dev = measured.frf.h / h - 1.0
            out["measured_deviation_max"] = float(np.max(np.abs(dev)))
            out["measured_deviation_max_sigma"] = float(
                np.max(np.abs(measured.frf.h - h) / np.maximum(measured.frf.std, 1e-300))
            )
    poles = force_loop_poles(rig, coefficients)
    filters = [tf.poles() for tf in coefficients.filters().values()]
    out["max_pole_radius"] = float(
        max(np.max(np.abs(poles)), *(np.max(np.abs(p), initial=0.0) for p in filters))
    )
    out["stable"] = out["max_pole_radius"] < 1.0
    step = ms.frequency_resolution_hz / DENSE
    dense = np.arange(band[0], band[1] + 0.5 * step, step)
    dense = dense[dense <= band[1] * (1 + 1e-12)]
    out["between_lines"] = _tracking_dict(
        tracking_error(dense, force_frf(rig, coefficients, dense)["f"], tau_d, spec)
    )
    out["between_lines"]["points"] = int(dense.size)
    return out


def _tracking_dict(t: TrackingError) -> dict[str, Any]:
    d = t.to_dict()
    d.pop("spec")
    return d
