"""MATLAB/Simulink export of a coefficient file (``.mat``, MATLAB 5 format).

A Simulink user wants ``tf`` objects, not JSON.  The file holds ``G_r_num``, ``G_r_den``,
``G_y_num``, ``G_y_den`` (and ``G_f_num``, ``G_f_den`` for force feedback) as row vectors in ascending powers of ``z^-1`` (the coefficient
file's layout) padded with trailing zeros to one length per filter, the sample time ``Ts``
and the law, so that

    c = load('coeffs.mat');
    Gr = tf(c.G_r_num, c.G_r_den, c.Ts, 'Variable', 'z^-1');
    Gy = tf(c.G_y_num, c.G_y_den, c.Ts, 'Variable', 'z^-1');

gives the designed filters as they are, and so does the plain ``tf(num, den, Ts)`` (powers
of ``z``, highest first): with both rows of one length ``n``, ``sum b_k z^-k / sum a_k z^-k``
and ``sum b_k z^(n-1-k) / sum a_k z^(n-1-k)`` are the same function.  (Unpadded, the plain
call reads rows of different lengths against different powers of ``z``: 18 % off on a
tuned case-1 compensator.)  ``model`` is a struct of the identified model it was designed
from (structure, ``k_lc``, inner loop), and ``designed_delay_s`` the delay the force is
designed to arrive with.  The JSON coefficient file stays the reference.
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np

from forcetune.compensator.coefficients import Coefficients


def padded(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``num`` and ``den`` (powers of ``z^-1``) with trailing zeros to one length."""
    n = max(num.size, den.size)
    return np.pad(num, (0, n - num.size)), np.pad(den, (0, n - den.size))


def tf_response(
    num: np.ndarray, den: np.ndarray, f_hz: np.ndarray, ts: float, variable: str = "z^-1"
) -> np.ndarray:
    """What MATLAB's ``tf(num, den, Ts, 'Variable', variable)`` evaluates to at ``f_hz``.

    ``variable`` ``'z^-1'``: rows in ascending powers of ``z^-1``; ``'z'`` (MATLAB's default):
    each row in descending powers of ``z``, highest first, of its own length.
    """
    z = np.exp(2j * np.pi * np.asarray(f_hz, dtype=float) * ts)
    num, den = np.asarray(num, dtype=float), np.asarray(den, dtype=float)
    if variable == "z^-1":
        return np.polyval(num[::-1], 1 / z) / np.polyval(den[::-1], 1 / z)
    if variable == "z":
        return np.polyval(num, z) / np.polyval(den, z)
    raise ValueError(f"unknown variable {variable!r}")


def _number(v: Any) -> float:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan


def _model_struct(model: dict[str, Any]) -> dict[str, Any]:
    """The parts of a recorded model a MATLAB user needs, as plain numbers and vectors."""
    if not isinstance(model, dict):
        return {}
    out: dict[str, Any] = {}
    st = model.get("structure") if isinstance(model.get("structure"), dict) else {}
    for key in ("m_st", "c_st", "k_st", "f_n_hz", "zeta"):
        out[key] = _number(st.get(key))
    comp = model.get("compliance") if isinstance(model.get("compliance"), dict) else {}
    out["k_lc"] = _number(comp.get("k_lc"))
    design = model.get("design") if isinstance(model.get("design"), dict) else {}
    il = design.get("internal_model") or (model.get("inner_loop") or {}).get("dynamic")
    il = il if isinstance(il, dict) else model.get("inner_loop") or {}
    out["inner_loop_kind"] = str(il.get("kind", ""))
    out["inner_loop_tau_s"] = _number(il.get("tau_s"))
    out["inner_loop_gain"] = _number(il.get("gain"))
    out["inner_loop_num_s"] = np.asarray(il.get("num", [1.0]), dtype=float)
    out["inner_loop_den_s"] = np.asarray(il.get("den", [1.0]), dtype=float)
    return out


def mat_bytes(coefficients: Coefficients, source: str = "") -> bytes:
    """The ``.mat`` file of a coefficient file (see the module docstring)."""
    from scipy.io import savemat

    from forcetune import __version__

    rows: dict[str, Any] = {}
    for name, tf in coefficients.filters().items():
        num, den = padded(tf.num, tf.den)
        rows[f"{name}_num"] = num[None, :]
        rows[f"{name}_den"] = den[None, :]
        rows[f"{name}_unit"] = tf.unit
    delay = coefficients.delay if isinstance(coefficients.delay, dict) else {}
    content = {
        **rows,
        "Ts": 1.0 / coefficients.sample_rate_hz,
        "sample_rate_hz": coefficients.sample_rate_hz,
        "law": coefficients.law,
        "format": coefficients.format,
        "designed_delay_s": _number(delay.get("designed_delay_s")),
        "model": _model_struct(coefficients.model),
        "source": f"forcetune {__version__}" + (f" from {source}" if source else ""),
    }
    buf = io.BytesIO()
    savemat(buf, content, do_compression=True, oned_as="row")
    return buf.getvalue()
