"""The inner loop refitted with its load zeros where the physics puts them.

The actuator under position control is driven by the command and loaded by the force in
the added compliance, ``x_p = H_c x_cmd - H_f f``; the structure on its spring makes
``f = k_lc M / N_P x_p`` with ``M = m s^2 + c s + k_st`` and
``N_P = M + k_lc``.  So the measured inner loop is

    x_p / x_cmd = H_c N_P / (N_P + k_lc H_f M):

its zeros are exactly the poles of the structure on its spring (where the load vanishes),
and its poles near them are the loaded actuator's.  The free ``pair`` factor of
:mod:`forcetune.sysid.inner_loop` finds these zeros from the inner-loop FRF alone, and
absorbs into them whatever the low-order actuator factor leaves (0.04 % in frequency and
1 % in damping on the paper rig, case 2).  Fixing them at the structure model's
``N_P`` (identified from ``x_st/f`` and ``f/(x_p - x_st)``, to 0.01 %) and refitting
the rest gives the model the equaliser needs (:mod:`forcetune.compensator.equaliser`):
its load zeros cancel exactly against the compensator's own ``1/k_lc + S``.

The refit is a weighted nonlinear least-squares fit to the measured FRF (weights
``1/std`` per line) of ``K exp(-s tau) N_P(s)/N_P(0) / (A(s) L(s))`` with ``A`` the
actuator factor of the free fit (``lag`` or ``lowpass2``) and ``L`` the loaded
actuator's second-order poles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from forcetune.sysid.model import FRF, InnerLoopModel, StructureModel

#: Actuator factors the refit knows, with their parameter names.
ACTUATOR_FACTORS = {"lag": ("f_c_hz",), "lowpass2": ("f_c_hz", "zeta")}


@dataclass(frozen=True)
class LoadedFit:
    """An inner-loop model with its zeros at the structure on its spring.

    Attributes
    ----------
    model : InnerLoopModel
        Kind ``delay-rational``; ``num`` is ``N_P / N_P(0)``.
    actuator : str
        The actuator factor (``lag`` or ``lowpass2``).
    chi2 : float
        Mean squared weighted residual (1: the model fits to within the noise).
    """

    model: InnerLoopModel
    actuator: str
    chi2: float


def _quad(f_hz: float, zeta: float) -> np.ndarray:
    w = 2 * math.pi * f_hz
    return np.array([1 / w**2, 2 * zeta / w, 1.0])


def _actuator_poly(kind: str, p: np.ndarray) -> np.ndarray:
    if kind == "lag":
        return np.array([1 / (2 * math.pi * p[0]), 1.0])
    return _quad(p[0], p[1])


def _starts(start: InnerLoopModel | None, f_hi: float) -> list[tuple[str, np.ndarray]]:
    """``(actuator, actuator parameters)`` to start from."""
    params = {} if start is None else start.params
    for kind, names in ACTUATOR_FACTORS.items():
        if all(f"{kind}.{n}" in params for n in names):
            return [(kind, np.array([params[f"{kind}.{n}"] for n in names]))]
    return [("lag", np.array([2.0 * f_hi])), ("lowpass2", np.array([2.5 * f_hi, 0.7]))]


def fit_loaded_inner_loop(
    frf: FRF,
    structure: StructureModel,
    k_lc: float,
    start: InnerLoopModel | None = None,
) -> LoadedFit | None:
    """Refit the inner loop with its zeros at ``m s^2 + c s + k_st + k_lc = 0``.

    Parameters
    ----------
    frf : FRF
        Measured ``x_p / x_cmd`` with standard deviations.
    structure : StructureModel
    k_lc : float
        Added compliance, N/m.
    start : InnerLoopModel, optional
        The free fit to start from (its gain, delay, actuator factor and ``pair`` poles).

    Returns
    -------
    LoadedFit or None
        None when the FRF has too few lines or no start converges.
    """
    f = np.asarray(frf.f_hz, dtype=float)
    h = np.asarray(frf.h, dtype=complex)
    ok = np.isfinite(h) & np.isfinite(frf.std) & (f > 0)
    f, h, sd = f[ok], h[ok], np.asarray(frf.std, dtype=float)[ok]
    if f.size < 8:
        return None
    floor = 1e-3 * float(np.median(sd[sd > 0])) if np.any(sd > 0) else 1e-9
    wt = 1.0 / np.maximum(sd, floor)
    s = 2j * np.pi * f
    n_p = np.array([structure.m_st, structure.c_st, structure.k_st + k_lc])
    n_p = n_p / n_p[-1]
    num_s = np.polyval(n_p, s)
    f_load = math.sqrt((structure.k_st + k_lc) / structure.m_st) / (2 * math.pi)
    zeta_load = structure.c_st / (2 * math.sqrt(structure.m_st * (structure.k_st + k_lc)))
    gain0 = start.gain if start is not None else float(np.abs(h[0]))
    tau0 = start.tau_s if start is not None else 0.0
    fp0, zp0 = f_load, zeta_load
    if start is not None and "pair.f_p_hz" in start.params:
        fp0, zp0 = start.params["pair.f_p_hz"], start.params["pair.zeta_p"]
    f_hi = float(f.max())
    best: LoadedFit | None = None
    for kind, act0 in _starts(start, f_hi):
        n_act = act0.size

        def response(theta: np.ndarray, kind: str = kind, n_act: int = n_act) -> np.ndarray:
            den = np.polymul(_actuator_poly(kind, theta[2 : 2 + n_act]), _quad(*theta[2 + n_act :]))
            return theta[0] * np.exp(-s * theta[1]) * num_s / np.polyval(den, s)

        def residual(theta: np.ndarray, response=response) -> np.ndarray:
            r = (response(theta) - h) * wt
            return np.concatenate([r.real, r.imag])

        theta0 = np.concatenate([[gain0, tau0], act0, [fp0, max(zp0, 1e-3)]])
        lower = np.concatenate([[0.0, -1.0], np.full(n_act, 1e-4), [1e-3 * f_hi, 1e-5]])
        upper = np.concatenate([[np.inf, 1.0], np.full(n_act, np.inf), [1e3 * f_hi, 20.0]])
        if n_act == 2:
            lower[3], upper[3] = 1e-4, 20.0
            lower[2] = 1e-3 * f_hi
        else:
            lower[2] = 1e-3 * f_hi
        theta0 = np.clip(theta0, lower + 1e-12, upper - 1e-12)
        try:
            sol = least_squares(
                residual, theta0, bounds=(lower, upper), x_scale=np.abs(theta0) + 1e-12,
                xtol=1e-12, ftol=1e-12, max_nfev=400,
            )  # fmt: skip
        except (ValueError, np.linalg.LinAlgError):
            continue
        if not np.all(np.isfinite(sol.x)):
            continue
        res = sol.fun
        n_dof = max(res.size - sol.x.size, 1)
        chi2 = float(np.sum(res**2) / n_dof)
        if best is not None and chi2 >= best.chi2:
            continue
        theta = sol.x
        try:
            cov = np.linalg.pinv(sol.jac.T @ sol.jac) * max(chi2, 1.0)
            std = np.sqrt(np.clip(np.diag(cov), 0, None))
        except np.linalg.LinAlgError:
            std = np.full(theta.size, np.nan)
        ratio = h / response(theta)
        den = np.polymul(_actuator_poly(kind, theta[2 : 2 + n_act]), _quad(*theta[2 + n_act :]))
        names = [f"{kind}.{n}" for n in ACTUATOR_FACTORS[kind]] + ["load.f_p_hz", "load.zeta_p"]
        params = dict(zip(names, theta[2:].tolist(), strict=True))
        params_std = dict(zip(names, std[2:].tolist(), strict=True))
        params.update({"load.f_z_hz": f_load, "load.zeta_z": zeta_load})
        model = InnerLoopModel(
            kind="delay-rational",
            tau_s=float(theta[1]),
            tau_std_s=float(std[1]),
            gain=float(theta[0]),
            gain_std=float(std[0]),
            band_hz=(float(f.min()), float(f.max())),
            residual=float(np.sqrt(np.mean(np.abs(ratio - 1.0) ** 2))),
            num=tuple(float(v) for v in n_p),
            den=tuple(float(v) for v in den / den[-1]),
            params=params,
            params_std=params_std,
            max_magnitude_error=float(np.max(np.abs(np.abs(ratio) - 1.0))),
            max_phase_error_deg=float(np.degrees(np.max(np.abs(np.angle(ratio))))),
        )
        best = LoadedFit(model, kind, chi2)
    return best
