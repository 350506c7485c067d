"""The inner loop refitted with its load zeros where the physics puts them.

The actuator under position control is driven by the command and loaded by the force in
the added compliance, ``x_p = H_c x_cmd - H_f f``; the structure on its spring makes
``f = k_lc M / N_P x_p`` with ``M = m s^2 + c s + k_st`` and
``N_P = M + k_lc``.  So the measured inner loop is

    x_p / x_cmd = H_c N_P / (N_P + k_lc H_f M):

its zeros are exactly the poles of the structure on its spring (where the load vanishes),
and its poles near them are the loaded actuator's (:mod:`forcetune.sysid.actuator` fits
this physics itself).  The free ``pair`` of :mod:`forcetune.sysid.inner_loop` finds these
zeros from the inner-loop FRF alone, and absorbs into them whatever the other factors
leave (0.04 % in frequency and 1 % in damping on the paper rig, case 2).  Fixing them at
the structure model's ``N_P`` (identified from ``x_st/f`` and ``f/(x_p - x_st)``, to
0.01 %) and refitting the rest gives the model the equaliser needs
(:mod:`forcetune.compensator.equaliser`): its load zeros cancel exactly against the
compensator's own ``1/k_lc + S``.

The refit keeps the structure of the free fit (:func:`~forcetune.sysid.inner_loop.
factors_of`) with its load pair (the ``pair`` whose zeros lie within
:data:`LOAD_PAIR_TOLERANCE` of the structure on its spring) replaced by a ``load``
factor, ``N_P(s)/N_P(0)`` over free poles; a free fit without such a pair gets one.
It also tries the free fit's actuator factors alone with the load factor (a second,
non-load pair may only have been the load pair's stand-in), and keeps the smaller
description length.  Both are weighted least-squares fits to the measured FRF
(:func:`~forcetune.sysid.frf_fit.fit_frf`), so they run from a model file alone.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from forcetune.sysid.frf_fit import FrfFit, fit_frf, usable_lines
from forcetune.sysid.inner_loop import (
    FACTORS,
    DelayRational,
    delay_rational_model,
    factors_of,
    theta_of,
)
from forcetune.sysid.model import FRF, InnerLoopModel, StructureModel
from forcetune.sysid.order import description_length

#: Relative distance (in frequency) within which a free pair's zeros are the load pair.
LOAD_PAIR_TOLERANCE = 0.05

#: Evaluations per refit (from a converged free fit it needs few; on a noise-free FRF the
#: optimiser would go on long after the fit is far inside the noise).
MAX_EVALUATIONS = 100

#: Actuator factors tried when the start has none (a pure delay, or no start).
DEFAULT_ACTUATORS = (("lag",), ("lowpass2",))


@dataclass(frozen=True)
class LoadedFit:
    """An inner-loop model with its zeros at the structure on its spring.

    Attributes
    ----------
    model : InnerLoopModel
        Kind ``delay-rational``; ``num`` is ``N_P / N_P(0)`` times the zeros of any other
        pair; its factors end with ``load``.
    actuator : str
        The other factors, e.g. ``lowpass2`` or ``lag+pair``.
    chi2 : float
        Mean squared weighted residual (1: the model fits to within the noise).
    """

    model: InnerLoopModel
    actuator: str
    chi2: float


def _load_pair_index(factors: tuple[str, ...], theta: np.ndarray, f_load: float) -> int | None:
    """Index in ``factors`` of the pair whose zeros are nearest ``f_load``, if within the
    tolerance."""
    best, dist = None, LOAD_PAIR_TOLERANCE
    i = 2
    for j, fac in enumerate(factors):
        if fac == "pair" and abs(theta[i] / f_load - 1) <= dist:
            best, dist = j, abs(theta[i] / f_load - 1)
        i += len(FACTORS[fac])
    return best


def _with_load(
    factors: tuple[str, ...], theta: np.ndarray, f_load: float, zeta_load: float
) -> tuple[tuple[str, ...], np.ndarray]:
    """``factors`` and ``theta`` with the load pair replaced by a ``load`` factor (its
    poles kept), or a ``load`` factor at the load resonance appended."""
    j = _load_pair_index(factors, theta, f_load)
    offsets = np.cumsum([2] + [len(FACTORS[f]) for f in factors])
    if j is None:
        return (*factors, "load"), np.concatenate([theta, [f_load, max(zeta_load, 1e-3)]])
    i = offsets[j]
    poles = theta[i + 2 : i + 4]
    rest = np.concatenate([theta[:i], theta[i + 4 :]])
    others = factors[:j] + factors[j + 1 :]
    return (*others, "load"), np.concatenate([rest, poles])


def _starts(start: InnerLoopModel | None, f_hi: float, gain0: float, f_load: float,
            zeta_load: float) -> list[tuple[tuple[str, ...], np.ndarray]]:  # fmt: skip
    """``(factors, theta0)`` to refit: the start's structure with its load pair fixed, and
    its actuator factors alone with the load factor."""
    out = []
    factors = factors_of(start) if start is not None else ()
    theta = theta_of(start, DelayRational(factors)) if factors else None
    if theta is not None:
        full = _with_load(factors, theta, f_load, zeta_load)
        out.append(full)
        actuator = tuple(f for f in factors if f != "pair")
        if actuator and actuator != full[0][:-1]:
            model = DelayRational(actuator)
            act_theta = theta_of(start, model)
            if act_theta is not None:
                poles = full[1][-2:]
                out.append(((*actuator, "load"), np.concatenate([act_theta, poles])))
        return out
    tau0 = start.tau_s if start is not None else 0.0
    gain0 = start.gain if start is not None else gain0
    for actuator, params in zip(DEFAULT_ACTUATORS, ([2.0 * f_hi], [2.5 * f_hi, 0.7]), strict=True):
        theta0 = np.array([gain0, tau0, *params, f_load, max(zeta_load, 1e-3)])
        out.append(((*actuator, "load"), theta0))
    return out


def _bounds(model: DelayRational, f_hi: float) -> tuple[np.ndarray, np.ndarray]:
    lower = np.full(len(model.names), 1e-3 * f_hi)
    upper = np.full(len(model.names), 1e3 * f_hi)
    lower[:2], upper[:2] = (0.0, -1.0), (np.inf, 1.0)
    for i, name in enumerate(model.names):
        if "zeta" in name:
            lower[i], upper[i] = 1e-5, 20.0
    return lower, upper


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
        The free fit to start from (its gain, delay, factors and the load pair's poles).

    Returns
    -------
    LoadedFit or None
        None when the FRF has too few lines or no start converges.
    """
    frf = usable_lines(frf)
    if frf.f_hz.size < 8:
        return None
    f_hi = float(frf.f_hz.max())
    n_p = np.array([structure.m_st, structure.c_st, structure.k_st + k_lc])
    f_load, zeta_load = structure.coupled_resonance(k_lc)
    n_lines = frf.f_hz.size
    best: tuple[float, LoadedFit] | None = None
    for factors, theta0 in _starts(start, f_hi, float(np.abs(frf.h[0])), f_load, zeta_load):
        model = DelayRational(factors, load_zeros=n_p)
        fit = fit_frf(frf, model, theta0, _bounds(model, f_hi), max_nfev=MAX_EVALUATIONS)
        if fit is None:
            continue
        criterion = description_length(fit.cost, fit.theta.size, n_lines)
        if best is not None and criterion >= best[0]:
            continue
        best = (criterion, _loaded_fit(model, fit, frf, f_load, zeta_load))
    return None if best is None else best[1]


def _loaded_fit(
    model: DelayRational, fit: FrfFit, frf: FRF, f_load: float, zeta_load: float
) -> LoadedFit:
    rel = frf.h / fit.model_h - 1
    inner = delay_rational_model(model, fit.theta, fit.std, frf.f_hz, rel, fit.quality)
    params = {**inner.params, "load.f_z_hz": f_load, "load.zeta_z": zeta_load}
    inner = dataclasses.replace(inner, params=params)
    actuator = "+".join(f for f in model.factors if f != "load")
    return LoadedFit(inner, actuator, fit.chi2)
