"""Stability of a compensator in closed loop with a rig model, and its margins.

The compensator ``x_cmd = G_r f_des + G_y x_st`` closes a loop through the plant
``x_st / x_cmd = P(z) IL(z)`` (structure on its spring times the inner loop, both
discretised at the compensator's rate).  It is *positive* feedback; in the usual
negative-feedback convention the loop transfer function is ``L = -G_y P IL`` and the
closed loop ``x_cmd / (G_r f_des) = 1 / (1 + L)``.

Because the contract realises ``G_r`` and ``G_y`` as two separate filters, ``G_r`` runs
open loop on ``f_des``: its own poles must be stable too, whatever the loop does.  A design
is stable when (1) all poles of ``G_r`` and ``G_y`` and (2) all roots of the closed-loop
characteristic polynomial ``den_y den_p - num_y num_p`` are strictly inside the unit circle.

Margins are python-control's ``stability_margins`` of ``L`` (discrete, frequencies in Hz
here).  Note that with the measured ``x_st`` fed back the closed loop has the structure's
own lightly damped poles (that is the physics of force control on a resonant structure),
so the stability margin (least distance of ``L`` to -1, ``1/max|1/(1+L)|``) is small on a
lightly damped structure even for a good design; it is reported, not judged.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from forcetune.compensator.coefficients import DiscreteTF
from forcetune.compensator.predictor import discretise_inner_loop
from forcetune.compensator.zpoly import bilinear, padd, pmul
from forcetune.sysid.model import InnerLoopModel


@dataclass(frozen=True)
class LoopStability:
    """Stability of a compensator with a plant model.

    Attributes
    ----------
    stable : bool
        Filters and closed loop stable.
    filters_stable : bool
        All poles of ``G_r`` and ``G_y`` inside the unit circle.
    closed_loop_stable : bool
        All closed-loop poles inside the unit circle.
    filter_max_pole_radius, closed_loop_max_pole_radius : float
        Largest ``|z|`` of the poles.
    slowest_time_constant_s : float
        ``-1 / (fs ln r)`` of the closed-loop or filter pole nearest the unit circle, s
        (negative: growth time of an unstable mode).
    gain_margin : float
        Factor on the loop gain that puts the Nyquist plot through -1: of all phase
        crossovers the one nearest to 1 in dB (below 1, a gain *reduction* destabilises;
        ``inf``: no phase crossover).
    gain_margin_hz : float
    phase_margin_deg : float
        Smallest phase rotation of the loop, either sign, at a gain crossover that puts it
        through -1, degrees (python-control reports it signed; with positive feedback
        through a resonant structure the sign only says from which side).
    phase_margin_hz : float
    stability_margin : float
        Least distance of ``L`` to -1.
    stability_margin_hz : float
    """

    stable: bool
    filters_stable: bool
    closed_loop_stable: bool
    filter_max_pole_radius: float
    closed_loop_max_pole_radius: float
    slowest_time_constant_s: float
    gain_margin: float
    gain_margin_hz: float
    phase_margin_deg: float
    phase_margin_hz: float
    stability_margin: float
    stability_margin_hz: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)

    def reason(self) -> str:
        """Why the design is unstable (empty when stable)."""
        parts = []
        if not self.filters_stable:
            parts.append(
                f"G_r/G_y have a pole at |z| = {self.filter_max_pole_radius:.6f} outside the"
                " unit circle (the filters diverge on their own"
                + (
                    f", growth time {-self.slowest_time_constant_s:.3g} s)"
                    if self.slowest_time_constant_s < 0
                    else ")"
                )
            )
        if not self.closed_loop_stable:
            parts.append(
                f"the closed loop with the identified model has a pole at"
                f" |z| = {self.closed_loop_max_pole_radius:.6f}"
            )
        return "; ".join(parts)


def plant_polynomials(
    m_st: float,
    c_st: float,
    k_st: float,
    k_lc: float,
    inner_loop: InnerLoopModel,
    sample_rate_hz: float,
    delay_method: str = "thiran",
    delay_order: int = 3,
) -> tuple[np.ndarray, np.ndarray]:
    """``x_st / x_cmd = P(z) IL(z)`` as polynomials in ``z^-1`` (bilinear, delay element)."""
    p_num, p_den = bilinear([k_lc], [m_st, c_st, k_st + k_lc], sample_rate_hz)
    l_num, l_den, _ = discretise_inner_loop(inner_loop, sample_rate_hz, delay_method, delay_order)
    return pmul(p_num, l_num), pmul(p_den, l_den)


def closed_loop_poles(g_y: DiscreteTF, plant_num: np.ndarray, plant_den: np.ndarray) -> np.ndarray:
    """Roots in z of ``den_y den_p - num_y num_p`` (positive feedback through ``G_y``)."""
    char = padd(pmul(g_y.den, plant_den), -pmul(g_y.num, plant_num))
    char = np.trim_zeros(char, "b")
    return np.roots(char) if char.size > 1 else np.array([], dtype=complex)


def loop_is_stable(
    g_r: DiscreteTF, g_y: DiscreteTF, plant_num: np.ndarray, plant_den: np.ndarray
) -> bool:
    """Filters and closed loop stable (the verdict of :func:`loop_stability`, without margins)."""
    cl = closed_loop_poles(g_y, plant_num, plant_den)
    return g_r.is_stable() and g_y.is_stable() and _radius(cl) < 1.0


def _radius(p: np.ndarray) -> float:
    return float(np.max(np.abs(p))) if p.size else 0.0


def _time_constant(r: float, fs: float) -> float:
    if r <= 0:
        return 0.0
    if r == 1.0:
        return math.inf
    return -1.0 / (fs * math.log(r))


def _to_tf(num: np.ndarray, den: np.ndarray, fs: float):
    import control  # deferred: python-control takes a second to import

    n = max(num.size, den.size)
    return control.tf(np.pad(num, (0, n - num.size)), np.pad(den, (0, n - den.size)), 1.0 / fs)


def _stability_margins(loop):
    import control

    return control.stability_margins(loop, returnall=True)


def loop_stability(
    g_r: DiscreteTF,
    g_y: DiscreteTF,
    plant_num: np.ndarray,
    plant_den: np.ndarray,
    sample_rate_hz: float,
) -> LoopStability:
    """Check a compensator against a discrete plant ``x_st / x_cmd``.

    Parameters
    ----------
    g_r, g_y : DiscreteTF
        The compensator.
    plant_num, plant_den : ndarray
        ``x_st / x_cmd`` in powers of ``z^-1`` (e.g. from :func:`plant_polynomials`).
    sample_rate_hz : float
    """
    fs = float(sample_rate_hz)
    filt = np.concatenate([g_r.poles(), g_y.poles()])
    cl = closed_loop_poles(g_y, plant_num, plant_den)
    r_f, r_cl = _radius(filt), _radius(cl)
    worst = max(r_f, r_cl)
    loop = _to_tf(-pmul(g_y.num, plant_num), pmul(g_y.den, plant_den), fs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, sm, wpc, wgc, wms = (
            np.atleast_1d(np.asarray(v, dtype=float)) for v in _stability_margins(loop)
        )
    hz = 1.0 / (2 * math.pi)
    # Gain margin: the crossing factor nearest to 1 in dB (below 1: a gain *reduction*).
    ig = int(np.argmin(np.abs(np.log(gm)))) if gm.size else -1
    # Phase margin: the smallest loop phase change, either sign, that reaches -1.
    ip = int(np.argmin(np.abs(pm))) if pm.size else -1
    i_s = int(np.argmin(sm)) if sm.size else -1
    return LoopStability(
        stable=bool(r_f < 1.0 and r_cl < 1.0),
        filters_stable=bool(r_f < 1.0),
        closed_loop_stable=bool(r_cl < 1.0),
        filter_max_pole_radius=r_f,
        closed_loop_max_pole_radius=r_cl,
        slowest_time_constant_s=_time_constant(worst, fs),
        gain_margin=float(gm[ig]) if ig >= 0 else math.inf,
        gain_margin_hz=float(wpc[ig]) * hz if ig >= 0 else math.nan,
        phase_margin_deg=float(abs(pm[ip])) if ip >= 0 else math.inf,
        phase_margin_hz=float(wgc[ip]) * hz if ip >= 0 else math.nan,
        stability_margin=float(sm[i_s]) if i_s >= 0 else math.inf,
        stability_margin_hz=float(wms[i_s]) * hz if i_s >= 0 else math.nan,
    )
