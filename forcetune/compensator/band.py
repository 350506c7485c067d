"""The frequencies a compensator is predicted and scored at.

The measured inner-loop FRF is known at the excited lines of the band; between them, the
force response of a lightly damped structure can be sharper than the line spacing, so
points are added around its resonances where the inner loop is the identified model
times the measured-over-model ratio, interpolated.
"""

from __future__ import annotations

import math

import numpy as np

from forcetune.errors import InputError
from forcetune.sysid.model import IdentifiedModel


def band_lines(
    model: IdentifiedModel, band_hz: tuple[float, float] | None, fs: float, source: str
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Lines of the band and the inner-loop FRF there (measured, or the model's)."""
    notes: list[str] = []
    frf = model.frf.get("inner_loop")
    if frf is not None and frf.f_hz.size:
        lo, hi = float(frf.f_hz.min()), float(frf.f_hz.max())
    else:
        lo, hi = (float(v) for v in model.inner_loop.band_hz)
    if band_hz is None:
        band_hz = (lo, hi)
    f_lo, f_hi = (float(v) for v in band_hz)
    if not (math.isfinite(f_lo) and math.isfinite(f_hi) and 0 <= f_lo < f_hi):
        raise InputError(f"band {f_lo:g}-{f_hi:g} Hz is not an increasing pair of frequencies")
    tol = 1e-9 * max(1.0, hi)
    if f_lo < lo - tol or f_hi > hi + tol:
        raise InputError(
            f"band {f_lo:g}-{f_hi:g} Hz is outside the model's band {lo:g}-{hi:g} Hz ({source})"
        )
    if f_hi >= fs / 2:
        raise InputError(f"band top {f_hi:g} Hz is not below Nyquist ({fs / 2:g} Hz)")
    if frf is not None and frf.f_hz.size:
        keep = (frf.f_hz >= f_lo - tol) & (frf.f_hz <= f_hi + tol)
        f, il = frf.f_hz[keep], frf.h[keep]
        if not np.all(np.isfinite(il)) or np.any(np.abs(il) == 0):
            raise InputError(f"{source}: the measured inner-loop FRF has non-finite or zero values")
    else:
        f = np.linspace(f_lo, f_hi, 157)
        il = model.inner_loop.response(f)
        notes.append(
            "the model has no measured inner-loop FRF: the prediction assumes the fitted"
            " inner-loop model is exact, so the internal delay cannot be optimised against it"
        )
    if f.size < 3:
        raise InputError(f"band {f_lo:g}-{f_hi:g} Hz holds {f.size} measured lines; need 3")
    order = np.argsort(f)
    return f[order], il[order], notes


#: Half-width of the dense grid around each resonance, in half-power bandwidths, and its
#: step in bandwidths.
RESONANCE_SPAN = 8.0
RESONANCE_STEP = 1.0 / 6.0


def between_lines(
    model: IdentifiedModel, f: np.ndarray, il: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Add frequencies between the measured lines where the force response is sharp.

    A lightly damped structure's resonances (``sqrt(k_st/m_st)``, where ``|1 + k_lc S|``
    amplifies every model error, and ``sqrt((k_st + k_lc)/m_st)``, where the structure on
    its spring loads the inner loop) are narrower than the line spacing of a usual period
    (half-power bandwidth 0.06 Hz on case 1 against 0.125 Hz lines), so the worst tracking
    error falls between the lines.  There the inner loop is the identified model times the
    measured-over-model ratio, interpolated (cubic in frequency; the ratio is smooth once
    the model carries the resonance).

    Returns
    -------
    f_hz, inner_loop : ndarray
        The measured lines plus the added frequencies, sorted.
    """
    from scipy.interpolate import CubicSpline

    st, k_lc = model.structure, model.compliance.k_lc
    il_model = model.inner_loop_dynamic or model.inner_loop
    extra = []
    for k in (st.k_st, st.k_st + k_lc):
        f_r = math.sqrt(k / st.m_st) / (2 * math.pi)
        bw = max(st.c_st / (2 * math.pi * st.m_st), 1e-3)  # 2 zeta f_r, Hz
        grid = f_r + bw * np.arange(-RESONANCE_SPAN, RESONANCE_SPAN + 1e-9, RESONANCE_STEP)
        extra.append(grid[(grid > f[0]) & (grid < f[-1])])
    added = np.setdiff1d(np.concatenate(extra), f)
    if added.size == 0 or f.size < 4:
        return f, il
    ratio = il / il_model.response(f)
    interp = CubicSpline(f, np.column_stack([ratio.real, ratio.imag]))(added)
    il_added = il_model.response(added) * (interp[:, 0] + 1j * interp[:, 1])
    order = np.argsort(np.concatenate([f, added]))
    return np.concatenate([f, added])[order], np.concatenate([il, il_added])[order]
