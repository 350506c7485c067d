"""How any compensator does on a set of rigs: tracking, margins, command and noise gains.

Every candidate of a design (the robust synthesis, today's predictive and Smith forms,
``C2 = 1``) is judged the same way, on the same grid and rigs
(:mod:`forcetune.compensator.plant_set`): the nominal tracking against the spec, the
worst drifted rig against the robust spec (both as the spec's box: the magnitude error
over its tolerance and the phase error over its tolerance, the larger of the two), the
least distance of each rig's loop to -1 up to Nyquist, and the closed-loop command and
noise gains above the band.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from forcetune.compensator.coefficients import Coefficients
from forcetune.compensator.plant_set import PlantSet
from forcetune.compensator.prediction import Spec, TrackingError, spec_use, tracking_error
from forcetune.compensator.synthesis import Margins


@dataclass(frozen=True, eq=False)
class Assessment:
    """A compensator on a plant set.

    Attributes
    ----------
    designed_delay_s : float
        ``tau_d`` the tracking is judged against, s.
    tracking : TrackingError
        The nominal rig over the band.
    nominal_fraction : float
        Fraction of the spec the nominal rig uses (at most 1: met).
    robust_fraction : float
        Fraction of the robust spec the worst stated-range rig uses.
    worst_rig : str
        The stated-range rig that uses most, and ``worst_hz`` where.
    worst_hz : float
    margins : dict of str to float
        Least ``|1 + L|`` up to Nyquist by rig role (``nominal``, ``stated``, ``twice``).
    margin_use : dict of str to float
        Largest ratio of the margin a role asks for at a frequency
        (:meth:`~forcetune.compensator.synthesis.Margins.required`) to the rig's
        ``|1 + L|`` there (at most 1: every margin kept).
    margin_hz : float
        Where the nominal rig's is, Hz.
    command_gain : float
        Largest closed-loop ``|k_lc x_cmd / f_des|`` above the band (nominal rig).
    x_st_noise_gain, f_noise_gain : float
        Largest closed-loop ``|x_cmd / n_x_st|`` and ``|k_lc x_cmd / n_f|`` above the band.
    loop : ndarray of complex, shape (P, F)
        ``1 + L`` of each rig.
    ratio : ndarray of complex, shape (P, F)
        ``f / f_des`` of each rig.
    """

    designed_delay_s: float
    tracking: TrackingError
    nominal_fraction: float
    robust_fraction: float
    worst_rig: str
    worst_hz: float
    margins: dict[str, float]
    margin_use: dict[str, float]
    margin_hz: float
    command_gain: float
    x_st_noise_gain: float
    f_noise_gain: float
    loop: np.ndarray
    ratio: np.ndarray

    @property
    def nominal_met(self) -> bool:
        """The nominal rig tracks within the spec over the band."""
        return self.nominal_fraction <= 1.0

    @property
    def robust_met(self) -> bool:
        """Every stated-range rig tracks within the robust spec over the band."""
        return self.robust_fraction <= 1.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "designed_delay_s": self.designed_delay_s,
            "nominal_fraction": self.nominal_fraction,
            "robust_fraction": self.robust_fraction,
            "worst_rig": self.worst_rig,
            "worst_hz": self.worst_hz,
            "margins": dict(self.margins),
            "margin_use": dict(self.margin_use),
            "margin_hz": self.margin_hz,
            "command_gain": self.command_gain,
            "x_st_noise_gain": self.x_st_noise_gain,
            "f_noise_gain": self.f_noise_gain,
        }


def assess(
    coefficients: Coefficients,
    plants: PlantSet,
    spec: Spec,
    robust_spec: Spec,
    designed_delay_s: float | None = None,
    margins_asked: Margins | None = None,
) -> Assessment:
    """Judge ``coefficients`` on ``plants``.

    Parameters
    ----------
    coefficients : Coefficients
        At the grid's rate.
    plants : PlantSet
    spec, robust_spec : Spec
    margins_asked : Margins, optional
        What each role must keep (default :class:`Margins`'s defaults).
    designed_delay_s : float, optional
        Default the minimax phase delay of the nominal rig's ``f/f_des`` over the band.
    """
    grid = plants.grid
    f = grid.f_hz
    g_r, g_y, g_f = coefficients.response(f)
    hx, hf = plants.x_st_per_x_cmd, plants.force_per_x_cmd
    loop = 1.0 - g_y[None, :] * hx - g_f[None, :] * hf
    ratio = hf * g_r[None, :] / loop
    band = grid.in_band
    fb = f[band]
    tracking = tracking_error(fb, ratio[0, band], designed_delay_s, spec)
    tau = tracking.designed_delay_s
    stated = plants.indices("stated")
    robust, worst_rig, worst_hz = 0.0, "", math.nan
    if stated.size:
        use = spec_use(fb, ratio[np.ix_(stated, np.flatnonzero(band))], tau, robust_spec)
        i, j = np.unravel_index(int(np.argmax(use)), use.shape)
        robust = float(use[i, j])
        worst_rig, worst_hz = plants.labels[stated[i]], float(fb[j])
    margins, margin_use = {}, {}
    asked = margins_asked or Margins()
    for role in ("nominal", "stated", "twice"):
        idx = plants.indices(role)
        if idx.size:
            d = np.abs(loop[idx])
            margins[role] = float(np.min(d))
            with np.errstate(divide="ignore"):
                margin_use[role] = float(np.max(asked.required(role, grid.in_band) / d))
    above = grid.above_band
    k0 = float(plants.k_lc[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        command = np.abs(k0 * g_r[above] / loop[0, above])
        x_noise = np.abs(g_y[above] / loop[0, above])
        f_noise = np.abs(k0 * g_f[above] / loop[0, above])
    return Assessment(
        designed_delay_s=tau,
        tracking=tracking,
        nominal_fraction=tracking.spec_ratio,
        robust_fraction=robust,
        worst_rig=worst_rig,
        worst_hz=worst_hz,
        margins=margins,
        margin_use=margin_use,
        margin_hz=float(f[int(np.argmin(np.abs(loop[0])))]),
        command_gain=float(command.max()) if command.size else 0.0,
        x_st_noise_gain=float(x_noise.max()) if x_noise.size else 0.0,
        f_noise_gain=float(f_noise.max()) if f_noise.size else 0.0,
        loop=loop,
        ratio=ratio,
    )


def worse_than(
    a: Assessment, baseline: Assessment, plants: PlantSet, tolerance: float = 0.0
) -> tuple[float, float] | None:
    """Where ``a`` tracks the nominal rig worse than ``baseline`` (e.g. ``C2 = 1``).

    Each is judged against its own designed delay: ``|f/f_des exp(j w tau_d) - 1|``.
    Returns ``(frequency Hz, how much worse)`` of the worst line, or None if nowhere worse
    than ``tolerance``.
    """
    band = plants.grid.in_band
    f = plants.grid.f_hz[band]

    def err(x: Assessment) -> np.ndarray:
        return np.abs(x.ratio[0, band] * np.exp(2j * np.pi * f * x.designed_delay_s) - 1.0)

    excess = err(a) - err(baseline)
    i = int(np.argmax(excess))
    return (float(f[i]), float(excess[i])) if excess[i] > tolerance else None
