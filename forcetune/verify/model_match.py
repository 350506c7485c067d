"""Is the simulated rig the rig the coefficients were designed for?

``verify`` simulates the rig file it is given, not the model the compensator came from.
When the two differ by more than the model's own uncertainty, the verdict is about
another rig: a compensator tuned on a 150 kg structure says nothing about a 77 kg one.
:func:`rig_model_mismatch` compares the rig's true parameters (those identification
would find on it, :func:`forcetune.simulator.response.true_parameters`) and its exact
inner-loop FRF with what the coefficient file records of its model, and returns one
warning line per difference.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from forcetune.rig import Rig
from forcetune.simulator.response import inner_loop_frf, true_parameters

#: A parameter differs when it is this many of the model's standard deviations away...
SIGMAS = 3.0
#: ... and at least this far, relative (identification's own bias is smaller).
RELATIVE_FLOOR = 0.005
#: The inner loop differs when the model misses the rig's FRF by more than this
#: (relative, complex) at some line, beyond three times the model's own residual.
INNER_LOOP_FLOOR = 0.01

_STRUCTURE = (("m_st", "kg"), ("c_st", "N s/m"), ("k_st", "N/m"))


def _num(d: Any, key: str) -> float | None:
    v = d.get(key) if isinstance(d, dict) else None
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    return float(v) if math.isfinite(v) else None


def _differs(true: float, value: float, std: float | None) -> bool:
    diff = abs(true - value)
    limit = max(SIGMAS * (std or 0.0), RELATIVE_FLOOR * abs(value))
    return diff > limit


def _inner_loop_response(model: dict[str, Any], f_hz: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The response and residual of the recorded inner-loop model that fits best.

    The identified models (the dynamic one and the delay-rational one), the model the
    design was judged on (the best fit to the measured FRF) and the design's internal model
    are candidates; the one with the least residual is the model's view of the inner loop
    (the internal model is a design choice, e.g. a pure delay).
    """
    from forcetune.errors import InputError
    from forcetune.sysid.model import InnerLoopModel

    design = model.get("design") if isinstance(model.get("design"), dict) else {}
    il = model.get("inner_loop") if isinstance(model.get("inner_loop"), dict) else {}
    best = None
    recorded = ("reference_inner_loop", "internal_model")
    for cand in (il.get("dynamic"), il, *(design.get(k) for k in recorded)):
        if not isinstance(cand, dict) or "kind" not in cand:
            continue
        try:
            m = InnerLoopModel.from_dict(cand)
            m.validate()
        except (InputError, KeyError, TypeError, ValueError):
            continue
        res = m.residual if math.isfinite(m.residual) else math.inf
        if best is None or res < best[1]:
            best = (m, res)
    if best is None:
        return None
    m, res = best
    return m.response(f_hz), (res if math.isfinite(res) else 0.0)


def rig_model_mismatch(
    rig: Rig, model: dict[str, Any], band_hz: tuple[float, float], source: str = "coefficients"
) -> list[str]:
    """Warnings where ``rig`` differs from the model a coefficient file records.

    Parameters
    ----------
    rig : Rig
        The simulated rig.
    model : dict
        The coefficient file's ``model`` section (a ``forcetune.model/1`` summary).
    band_hz : (float, float)
        The verification band, Hz (where the inner loops are compared).
    source : str
        The coefficient file's name, for the messages.

    Returns
    -------
    list of str
        Empty when the rig agrees with the model (or the file records no model).
    """
    if not isinstance(model, dict) or not model:
        return []
    lo, hi = band_hz
    f = np.linspace(lo, hi, 64)
    truth = true_parameters(rig, f)
    found = []
    st = model.get("structure")
    for name, unit in _STRUCTURE:
        value, std = _num(st, name), _num(st, f"{name}_std")
        if value is not None and _differs(truth[name], value, std):
            found.append(f"{name} {truth[name]:.5g} {unit} against {value:.5g} {unit}")
    k_lc, k_std = _num(model.get("compliance"), "k_lc"), _num(model.get("compliance"), "k_lc_std")
    if k_lc is not None and _differs(truth["k_lc"], k_lc, k_std):
        found.append(f"k_lc {truth['k_lc']:.5g} N/m against {k_lc:.5g} N/m")
    il = _inner_loop_response(model, f)
    if il is not None:
        h_model, residual = il
        h_rig = inner_loop_frf(rig, f)
        err = np.abs(h_rig / h_model - 1.0)
        i = int(np.argmax(err))
        if err[i] > max(INNER_LOOP_FLOOR, 3.0 * residual):
            found.append(
                f"the inner loop x_p/x_cmd {abs(h_rig[i]):.4g} at {f[i]:.3g} Hz against"
                f" {abs(h_model[i]):.4g} ({100 * err[i]:.2g} % apart)"
            )
    if not found:
        return []
    return [
        f"rig {rig.name} differs from the model {source} was designed from by more than the"
        f" model's uncertainty: {'; '.join(found)}; the verdict is about this rig, not the one"
        " the coefficients were tuned for"
    ]
