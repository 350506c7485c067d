"""The best estimate of the inner loop ``x_p / x_cmd`` at any frequency.

Where the inner loop was measured (the excited lines of the identification test) it is
the measured FRF; between the lines and outside the band it needs a model.  The model is
the inner loop refitted with its zeros at the structure on its spring
(:func:`forcetune.sysid.loaded_inner_loop.fit_loaded_inner_loop`, what ``tune``'s
equaliser uses): those zeros make ``(1/k_lc + S) / IL`` cancel the spring's resonance
exactly, and the narrow features of the loaded loop (half-power bandwidth 0.06 Hz on
paper-case1, under the line spacing) come from physics rather than from interpolating
between lines.  Without a measured FRF (or if the refit fails) the identified
delay-rational model is used, else the pure delay.

The estimate is ``IL_model(f) C(f)``: ``C`` is the measured-over-model ratio at the lines,
interpolated between them (a cubic spline of its real and imaginary parts, smooth because
the model carries the resonances), and brought to 1 outside the measured band by raised
cosines (to 0 Hz below it, over half the band's top above it), so that the stable model
alone holds there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from forcetune.sysid.loaded_inner_loop import fit_loaded_inner_loop
from forcetune.sysid.model import IdentifiedModel, InnerLoopModel

#: Width of the blend of the measured correction into the model above the band, as a
#: fraction of the band's top.
BLEND_ABOVE = 0.5


@dataclass(frozen=True, eq=False)
class InnerLoopEstimate:
    """Measured inner loop where measured, a stable model elsewhere.

    Attributes
    ----------
    model : InnerLoopModel
        The stable model.
    model_name : str
        ``loaded refit``, ``delay-rational`` or ``delay``.
    f_hz : ndarray, shape (L,)
        Measured lines, Hz (empty without a measured FRF).
    ratio : ndarray of complex, shape (L,)
        Measured over model at the lines.
    chi2 : float or None
        The refit's mean squared weighted residual (1: fits to within the noise).
    """

    model: InnerLoopModel
    model_name: str
    f_hz: np.ndarray
    ratio: np.ndarray
    chi2: float | None = None

    def correction(self, f_hz: np.ndarray) -> np.ndarray:
        """``C(f)``, the measured-over-model ratio blended to 1 outside the band."""
        f = np.asarray(f_hz, dtype=float)
        c = np.ones(f.shape, dtype=complex)
        if self.f_hz.size < 4:
            return c
        lo, hi = float(self.f_hz[0]), float(self.f_hz[-1])
        spline = CubicSpline(self.f_hz, np.column_stack([self.ratio.real, self.ratio.imag]))
        inside = (f >= lo) & (f <= hi)
        v = spline(f[inside])
        c[inside] = v[:, 0] + 1j * v[:, 1]
        below = f < lo
        w = 0.5 * (1 - np.cos(np.pi * f[below] / lo))
        c[below] = 1 + (self.ratio[0] - 1) * w
        width = BLEND_ABOVE * hi
        above = (f > hi) & (f < hi + width)
        w = 0.5 * (1 + np.cos(np.pi * (f[above] - hi) / width))
        c[above] = 1 + (self.ratio[-1] - 1) * w
        return c

    def response(self, f_hz: np.ndarray) -> np.ndarray:
        """``IL(j 2 pi f)``: the model times the correction."""
        return self.model.response(f_hz) * self.correction(f_hz)

    def describe(self) -> dict:
        """JSON-ready summary."""
        return {
            "model_name": self.model_name,
            "model": self.model.to_dict(),
            "measured_lines": int(self.f_hz.size),
            "band_hz": [float(self.f_hz[0]), float(self.f_hz[-1])] if self.f_hz.size else None,
            "max_correction": float(np.max(np.abs(self.ratio - 1))) if self.ratio.size else 0.0,
            "refit_chi2": self.chi2,
        }


def inner_loop_estimate(model: IdentifiedModel) -> InnerLoopEstimate:
    """The best inner-loop estimate an identified model allows (module docstring)."""
    frf = model.frf.get("inner_loop")
    base = model.inner_loop_dynamic or model.inner_loop
    name = base.kind
    chi2 = None
    if frf is not None and frf.f_hz.size:
        fit = fit_loaded_inner_loop(frf, model.structure, model.compliance.k_lc, base)
        if fit is not None:
            base, name, chi2 = fit.model, "loaded refit", fit.chi2
        ok = np.isfinite(frf.h) & (np.abs(frf.h) > 0)
        f, h = frf.f_hz[ok], frf.h[ok]
        order = np.argsort(f)
        f, h = f[order], h[order]
        return InnerLoopEstimate(base, name, f, h / base.response(f), chi2)
    return InnerLoopEstimate(base, name, np.zeros(0), np.zeros(0, dtype=complex), chi2)
