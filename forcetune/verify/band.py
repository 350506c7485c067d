"""What a verification is judged against, from the coefficient file: its band, designed delay and C2 = 1.

A coefficient file records the model it was designed from (its band, ``k_lc``, the rig
it was identified on) and the delay it was designed for; the check uses them rather than
guessing, and says so when one is missing.
"""

from __future__ import annotations

import math
from typing import Any

from forcetune.compensator import Coefficients, c2_one
from forcetune.errors import InputError
from forcetune.rig import Rig

DEFAULT_BAND_HZ = (0.5, 20.0)


def _model_bands(coefficients: Coefficients) -> tuple[tuple | None, tuple | None]:
    """(model band, design band) recorded in a coefficient file, Hz (None if absent)."""
    m = coefficients.model if isinstance(coefficients.model, dict) else {}

    def pair(v: Any) -> tuple[float, float] | None:
        try:
            lo, hi = (float(x) for x in v)
        except (TypeError, ValueError):
            return None
        return (lo, hi) if math.isfinite(lo) and math.isfinite(hi) and lo < hi else None

    prov = m.get("provenance") if isinstance(m.get("provenance"), dict) else {}
    il = m.get("inner_loop") if isinstance(m.get("inner_loop"), dict) else {}
    design = m.get("design") if isinstance(m.get("design"), dict) else {}
    model_band = pair(prov.get("band_hz")) or pair(il.get("band_hz"))
    design_band = pair(design.get("band_hz"))
    return model_band, design_band


def verification_band(
    coefficients: Coefficients,
    band_hz: tuple[float, float] | None,
    sample_rate_hz: float,
    source: str,
) -> tuple[tuple[float, float], list[str]]:
    """The band to verify over and notes on how it was chosen.

    Default: the band the coefficients were designed over, else the model's band, else
    :data:`DEFAULT_BAND_HZ`.  A band given must lie within the model's band (a
    compensator says nothing outside the band its model was identified on).

    Raises
    ------
    InputError
        A band that is not increasing and positive, reaches Nyquist, or leaves the
        model's band.
    """
    notes: list[str] = []
    model_band, design_band = _model_bands(coefficients)
    if band_hz is None:
        band = design_band or model_band
        if band is None:
            band = DEFAULT_BAND_HZ
            notes.append(
                f"{source} records no model or design band: verified over"
                f" {band[0]:g}-{band[1]:g} Hz"
            )
    else:
        band = (float(band_hz[0]), float(band_hz[1]))
    lo, hi = band
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise InputError(f"band {lo:g}-{hi:g} Hz is not an increasing pair of positive frequencies")
    if hi >= sample_rate_hz / 2:
        raise InputError(f"band top {hi:g} Hz is not below Nyquist ({sample_rate_hz / 2:g} Hz)")
    if band_hz is not None and model_band is not None:
        m_lo, m_hi = model_band
        tol = 1e-9 * max(1.0, m_hi)
        if lo < m_lo - tol or hi > m_hi + tol:
            raise InputError(
                f"band {lo:g}-{hi:g} Hz is outside the band of the model {source} was"
                f" designed from ({m_lo:g}-{m_hi:g} Hz)"
            )
    return (float(lo), float(hi)), notes


def designed_delay(coefficients: Coefficients) -> float | None:
    """``delay.designed_delay_s`` of a coefficient file, s (None if absent or invalid)."""
    v = coefficients.delay.get("designed_delay_s") if isinstance(coefficients.delay, dict) else None
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) and v >= 0 else None


def designed_k_lc(coefficients: Coefficients) -> float | None:
    comp = coefficients.model.get("compliance") if isinstance(coefficients.model, dict) else None
    try:
        k = float(comp["k_lc"])  # type: ignore[index]
    except (TypeError, KeyError, ValueError):
        return None
    return k if math.isfinite(k) and k > 0 else None


def baseline_law(coeffs: Coefficients, rig: Rig, source: str, warnings: list[str]) -> Coefficients:
    """``C2 = 1`` with the k_lc the coefficients were designed with (else the rig's)."""
    k_lc = designed_k_lc(coeffs)
    if k_lc is None:
        k_lc = rig.compliance.k_lc
        warnings.append(
            f"{source} records no k_lc: the C2 = 1 baseline uses rig {rig.name}'s ({k_lc:g} N/m)"
        )
    prov = coeffs.model.get("provenance") if isinstance(coeffs.model, dict) else None
    designed_on = prov.get("rig") if isinstance(prov, dict) else None
    if designed_on and designed_on != rig.name:
        warnings.append(
            f"{source} was designed from logs of rig {designed_on!r}; verifying on {rig.name}"
        )
    return c2_one(k_lc, rig.controller.outer_rate_hz, {"compliance": {"k_lc": k_lc}})
