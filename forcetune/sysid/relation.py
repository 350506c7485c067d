"""Weighted (errors-in-variables maximum-likelihood) fit of a frequency-domain relation.

Every parametric fit of identification has the same form: at the excited lines ``k`` of one
or more logs, two measured spectra are related by a model,

    output_k = G(theta, s_k) input_k + T(s_k) + noise,        s_k = j omega_k,

where ``input`` and ``output`` are channels or combinations of them (``x_st`` and ``f`` for
the structure, ``x_cmd`` and ``x_p`` for the inner loop, ``x_p - x_st`` and ``f`` for the
added compliance), both noisy, and ``T`` is the leakage of the start-up transient that is
still present in the measured periods: a polynomial in ``s`` with real coefficients, the
exact leakage term of a relation such as ``f = (k + c s + m s^2) x_st`` (its degree 3
also takes up the difference between sampled and continuous-time leakage).

The cost is the errors-in-variables maximum-likelihood cost of Pintelon & Schoukens
(*System Identification: A Frequency Domain Approach*, 2nd ed., chapter 7)

    V(theta, t) = sum_k |e_k|^2 / v_k(theta),   e_k = G U_k - Y_k + T_k,
    v_k = |G|^2 var U_k + var Y_k - 2 Re(G cov(U_k, Y_k)),

with ``U``, ``Y`` the period-averaged spectra and their noise (co)variances from the
period-to-period scatter (:class:`NoiseModel`).  It is minimised
by :func:`scipy.optimize.least_squares` with the analytic Jacobian, from a start the caller
provides (a linear least-squares solution where the model is linear).

Uncertainty: to first order ``d(theta, t) = -H^-1 sum_k Re(g_k de_k)`` with ``H`` the
Gauss-Newton Hessian and ``de_k`` the noise of the averaged residual.  Its covariance is
computed from the per-period residuals of the relation itself (their scatter, with the
per-period transient polynomial removed), so it holds whatever the weights were and
whatever transient the channels carry; between two relations fitted on the same periods
the same formula gives their cross-covariance (:func:`joint_covariance`).  When the model
does not explain the data to within the noise (normalised cost ``chi2 > 1``), the covariance
is multiplied by ``chi2``: the scatter around the model then includes model error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np
from scipy.optimize import least_squares

from forcetune.sysid.frf import (
    PeriodicSpectra,
    noise_covariance,
    period_deviations,
    transient_basis,
)


class FrequencyModel(Protocol):
    """A parametric frequency response ``G(theta, s)``.

    A model may also have ``response_and_jacobian(theta, s)`` returning both at once
    (where they share their work); :func:`response_and_jacobian` uses it.
    """

    names: tuple[str, ...]

    def response(self, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """``G`` at ``s``, shape (L,)."""

    def jacobian(self, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        """``dG/dtheta``, shape (n, L)."""


def response_and_jacobian(
    model: FrequencyModel, theta: np.ndarray, s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``G`` and ``dG/dtheta`` at ``s``: shapes (L,) and (n, L)."""
    both = getattr(model, "response_and_jacobian", None)
    if both is not None:
        return both(theta, s)
    return model.response(theta, s), model.jacobian(theta, s)


@dataclass(frozen=True, eq=False)
class RelationData:
    """One log's spectra for ``output = G input``.

    Attributes
    ----------
    s : ndarray, shape (L,)
        ``j omega`` at the lines, rad/s.
    u, y : ndarray, shape (P, L)
        Per-period input and output spectra.
    lines : ndarray of int, shape (L,)
        Line indices (to match lines between relations).
    name : str
        The log it came from.
    noise_transient : str
        How transient leakage is removed from the per-period residuals before their
        scatter is taken as noise (``polynomial`` or ``lpm``; see
        :func:`~forcetune.sysid.frf.period_deviations`).
    """

    s: np.ndarray
    u: np.ndarray
    y: np.ndarray
    lines: np.ndarray
    name: str = "log"
    noise_transient: str = "polynomial"

    @property
    def periods(self) -> int:
        return int(self.u.shape[0])

    @property
    def f_hz(self) -> np.ndarray:
        return self.s.imag / (2 * np.pi)

    @cached_property
    def _covariances(self) -> dict[str, np.ndarray]:
        return {}

    def channel_covariance(self, smoothing: str = "local") -> np.ndarray:
        """Smoothed noise covariance of the averaged ``(U, Y)``, shape (L, 2, 2).

        ``smoothing``: ``local`` (running estimates over neighbouring lines) or
        ``global`` (one for the band); see :func:`~forcetune.sysid.frf.noise_covariance`.
        """
        if smoothing not in self._covariances:
            window = None if smoothing == "global" else 15
            self._covariances[smoothing] = noise_covariance([self.u, self.y], window)
        return self._covariances[smoothing]

    def residual_noise(self, g: np.ndarray, degree: int = 3) -> np.ndarray:
        """Per-period noise samples of ``G U_p - Y_p`` (transient removed), shape (P, L)."""
        return period_deviations(
            g * self.u - self.y, self.noise_transient, degree=max(degree, 0), s=self.s
        )


def relation_data(
    ps: PeriodicSpectra, input: str, output: str, noise_transient: str = "polynomial"
) -> RelationData:
    """The spectra of ``output = G input`` from one log's :class:`PeriodicSpectra`."""
    return RelationData(
        ps.s, ps.channel(input), ps.channel(output), ps.lines, ps.source, noise_transient
    )


@dataclass(frozen=True, eq=False)
class NoiseModel:
    """Noise variance of the averaged residual ``G U - Y`` as a function of ``G``.

    ``v_k(G) = |G|^2 a_k + b_k - 2 Re(G c_k)`` with ``a = var U``, ``b = var Y``,
    ``c = cov(U, Y)`` of the averaged spectra, from the channels' period-to-period scatter
    (:func:`~forcetune.sysid.frf.noise_covariance`).  How the noise splits between input
    and output decides the errors-in-variables weighting: all of it on the input would
    turn the fit into the reverse regression.  ``v`` never falls below
    ``|G|^2 a_floor + b_floor``, a relative noise floor of 1e-10 of each signal's level, so
    that noise-free data still give finite weights.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    a_floor: float = 0.0
    b_floor: float = 1e-300

    def variance(self, g: np.ndarray) -> np.ndarray:
        g2 = np.abs(g) ** 2
        v = g2 * self.a + self.b - 2 * np.real(g * self.c)
        return np.maximum(v, g2 * self.a_floor + self.b_floor)

    def derivative(self, g: np.ndarray, dg: np.ndarray) -> np.ndarray:
        """``dv/dtheta`` given ``dG/dtheta`` (shape (n, L))."""
        return 2 * np.real(np.conj(g) * dg) * self.a - 2 * np.real(dg * self.c)


def noise_model(data: RelationData, smoothing: str = "local") -> NoiseModel:
    """The :class:`NoiseModel` of ``data`` (``smoothing``: see
    :meth:`RelationData.channel_covariance`)."""
    cov = data.channel_covariance(smoothing)
    floors = [
        1e-20 * float(np.mean(np.abs(x.mean(axis=0)) ** 2)) + 1e-300 for x in (data.u, data.y)
    ]
    return NoiseModel(cov[:, 0, 0].real, cov[:, 1, 1].real, cov[:, 0, 1], *floors)


@dataclass(eq=False)
class BlockResult:
    """What a fit found on one log (:class:`RelationData`)."""

    data: RelationData
    g: np.ndarray  # model G at the lines
    e: np.ndarray  # averaged residual G U - Y + T
    transient: np.ndarray  # T at the lines
    v: np.ndarray  # weight variance used
    influence: np.ndarray  # (n_full, L) complex: d x = -H^-1 sum Re(influence * de)
    noise: np.ndarray  # (P, L) per-period residual noise samples (deviations)

    @property
    def measured(self) -> np.ndarray:
        """Transient-corrected measured ratio ``(Y - T) / U`` at the lines."""
        um = self.data.u.mean(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return (self.data.y.mean(axis=0) - self.transient) / um

    @property
    def residual_variance(self) -> np.ndarray:
        """Noise variance of ``e`` at each line (raw, ``P - 1`` degrees of freedom)."""
        p = self.data.periods
        return np.sum(np.abs(self.noise) ** 2, axis=0) / (p * (p - 1))


@dataclass(eq=False)
class RelationFit:
    """Result of :func:`fit_relation`.

    Attributes
    ----------
    names : tuple of str
        Model parameter names.
    theta : ndarray, shape (n,)
        Estimates.
    covariance : ndarray, shape (n, n)
        Their covariance (scaled by ``scale``).
    chi2 : float
        Normalised cost: weighted residual power over what noise alone explains
        (about 1 when the model fits to within the noise).
    scale : float
        Factor applied to the covariance, ``max(1, chi2)``.
    residual : float
        RMS over lines of ``|H_measured / H_model - 1|``.
    blocks : list of BlockResult
    hessian_inv : ndarray, shape (n_full, n_full)
        Inverse Gauss-Newton Hessian of all parameters (model and transient).
    n_full : int
        Number of all parameters.
    success : bool
    message : str
    cost : float
        Final ML cost ``sum |e|^2 / v``.
    """

    names: tuple[str, ...]
    theta: np.ndarray
    covariance: np.ndarray
    chi2: float
    scale: float
    residual: float
    blocks: list[BlockResult]
    hessian_inv: np.ndarray
    n_full: int
    success: bool = True
    message: str = ""
    cost: float = float("nan")

    @property
    def std(self) -> np.ndarray:
        """Standard deviations of :attr:`theta`."""
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    @property
    def n_lines(self) -> int:
        return sum(b.data.s.size for b in self.blocks)

    def relative_errors(self) -> np.ndarray:
        """``H_measured / H_model - 1`` over all lines (blocks concatenated)."""
        return np.concatenate([b.measured / b.g - 1 for b in self.blocks])

    def f_hz(self) -> np.ndarray:
        """Line frequencies of all blocks, concatenated, Hz."""
        return np.concatenate([b.data.f_hz for b in self.blocks])


def fit_relation(
    data: Sequence[RelationData],
    model: FrequencyModel,
    theta0: np.ndarray,
    *,
    transient_degree: int = 3,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    passes: int = 2,
    max_nfev: int = 200,
    tol: float = 1e-12,
    smoothing: str = "local",
) -> RelationFit:
    """Errors-in-variables ML fit of ``output = G(theta) input + T`` over several logs.

    Parameters
    ----------
    data : sequence of RelationData
        One item per log; the model is shared, each log has its own transient term.
    model : FrequencyModel
    theta0 : ndarray, shape (n,)
        Starting parameters.
    transient_degree : int
        Degree of the transient polynomial (-1: none).
    bounds : (lower, upper), optional
        Bounds on ``theta``.
    passes : int
        Times the optimiser is restarted from its last estimate (a restart resets the
        trust region of a fit that stopped on its tolerances far from the start).
    max_nfev : int
        Evaluation budget of the optimiser per pass.
    tol : float
        ``ftol``, ``xtol`` and ``gtol`` of :func:`scipy.optimize.least_squares`.
    smoothing : {"local", "global"}
        How the noise (co)variances behind the weights are smoothed across lines.

    Returns
    -------
    RelationFit
    """
    theta0 = np.asarray(theta0, dtype=float)
    n = theta0.size
    data = list(data)
    bases = [transient_basis(d.s, transient_degree) for d in data]
    nts = [b.shape[1] for b in bases]
    um = [d.u.mean(axis=0) for d in data]
    ym = [d.y.mean(axis=0) for d in data]
    # Start of the transient coefficients: linear LS given theta0.
    t0 = []
    for d, b, u, y in zip(data, bases, um, ym, strict=True):
        if b.shape[1]:
            e = model.response(theta0, d.s) * u - y
            a = np.vstack([b.real, b.imag])
            t0.append(np.linalg.lstsq(a, -np.concatenate([e.real, e.imag]), rcond=None)[0])
        else:
            t0.append(np.zeros(0))
    x = np.concatenate([theta0, *t0])
    n_full = x.size

    def split(x):
        out, i = [], n
        for nt in nts:
            out.append(x[i : i + nt])
            i += nt
        return x[:n], out

    def parts(x, noise):
        theta, ts = split(x)
        res, jacs, vs = [], [], []
        col = n
        for d, b, u, y, nm, t, nt in zip(data, bases, um, ym, noise, ts, nts, strict=True):
            g, dg = response_and_jacobian(model, theta, d.s)  # (L,), (n, L)
            e = g * u - y + b @ t
            v = nm.variance(g)
            sq = np.sqrt(v)
            jac = np.zeros((d.s.size, n_full), dtype=complex)
            dv = nm.derivative(g, dg)  # (n, L)
            jac[:, :n] = (dg * u / sq - e * dv / (2 * v * sq)).T
            jac[:, col : col + nt] = b / sq[:, None]
            col += nt
            res.append(e / sq)
            jacs.append(jac)
            vs.append(v)
        return res, jacs, vs

    lb = np.full(n_full, -np.inf)
    ub = np.full(n_full, np.inf)
    if bounds is not None:
        lb[:n], ub[:n] = bounds
    x = np.clip(x, np.nextafter(lb, np.inf), np.nextafter(ub, -np.inf))
    sol = None
    noise = [noise_model(d, smoothing) for d in data]
    for _ in range(max(1, passes)):
        cache: dict[bytes, tuple] = {}

        def evaluate(x, noise=noise, cache=cache):
            key = x.tobytes()
            if key not in cache:
                cache.clear()
                res, jacs, _ = parts(x, noise)
                r, j = np.concatenate(res), np.vstack(jacs)
                cache[key] = (np.concatenate([r.real, r.imag]), np.vstack([j.real, j.imag]))
            return cache[key]

        def fun(x, evaluate=evaluate):
            return evaluate(x)[0]

        def jac(x, evaluate=evaluate):
            return evaluate(x)[1]

        sol = least_squares(
            fun,
            x,
            jac=jac,
            bounds=(lb, ub),
            method="trf",
            x_scale="jac",
            ftol=tol,
            xtol=tol,
            gtol=tol,
            max_nfev=max_nfev,
        )
        x = sol.x
    theta, ts = split(x)
    _, jacs, vs = parts(x, noise)
    jr = np.vstack([np.vstack(jacs).real, np.vstack(jacs).imag])
    h_inv = np.linalg.pinv(jr.T @ jr, rcond=1e-14, hermitian=True)
    blocks = []
    for d, b, u, y, t, jc, v in zip(data, bases, um, ym, ts, jacs, vs, strict=True):
        g = model.response(theta, d.s)
        tr = b @ t
        e = g * u - y + tr
        infl = np.conj(jc).T / np.sqrt(v)  # (n_full, L)
        blocks.append(BlockResult(d, g, e, tr, v, infl, d.residual_noise(g, transient_degree)))
    fit = RelationFit(
        names=tuple(model.names),
        theta=theta,
        covariance=np.zeros((n, n)),
        chi2=float("nan"),
        scale=1.0,
        residual=float("nan"),
        blocks=blocks,
        hessian_inv=h_inv,
        n_full=n_full,
        success=bool(sol.success),
        message=str(sol.message),
        cost=float(2 * sol.cost),
    )
    # Goodness of fit with the relation's own (transient-free) noise.
    num = sum(float(np.sum(np.abs(bk.e) ** 2 / bk.v)) for bk in blocks)
    den = sum(float(np.sum(bk.residual_variance / bk.v)) for bk in blocks)
    two_l = 2 * fit.n_lines
    chi2_ = num / (den * max(1.0 - n_full / two_l, 1e-3)) if den > 0 else float("inf")
    fit.chi2 = chi2_
    fit.scale = max(1.0, chi2_) if math.isfinite(chi2_) else 1.0
    own = _cross(fit, fit)[:n, :n] * fit.scale
    fit.covariance = 0.5 * (own + own.T)
    rel = fit.relative_errors()
    fit.residual = float(np.sqrt(np.mean(np.abs(rel) ** 2)))
    return fit


def _cross(a: RelationFit, b: RelationFit) -> np.ndarray:
    """Unscaled covariance of the full parameter vectors of two fits on the same logs."""
    m = np.zeros((a.n_full, b.n_full))
    for ba in a.blocks:
        for bb in b.blocks:
            if ba.data.name != bb.data.name or ba.data.periods != bb.data.periods:
                continue
            common, ia, ib = np.intersect1d(ba.data.lines, bb.data.lines, return_indices=True)
            if common.size == 0:
                continue
            p = ba.data.periods
            # E[de_a de_b^*] of the averaged residuals, line by line.
            c = np.sum(ba.noise[:, ia] * np.conj(bb.noise[:, ib]), axis=0) / (p * (p - 1))
            ga, gb = ba.influence[:, ia], bb.influence[:, ib]
            m += 0.5 * np.real((ga * c) @ np.conj(gb).T)
    return a.hessian_inv @ m @ b.hessian_inv


def joint_covariance(fits: Sequence[RelationFit]) -> np.ndarray:
    """Covariance of all fits' parameters together, with their cross-covariances.

    Fits share noise where they use the same periods of the same log (``f`` is in the
    structure and the compliance relations, ``x_p`` in the inner loop and the
    compliance).  Each block is scaled by ``sqrt(scale_i scale_j)``.

    Returns
    -------
    ndarray, shape (sum n_i, sum n_i)
    """
    sizes = [f.theta.size for f in fits]
    out = np.zeros((sum(sizes), sum(sizes)))
    offs = np.concatenate([[0], np.cumsum(sizes)])
    for i, fa in enumerate(fits):
        for j, fb in enumerate(fits):
            if j < i:
                continue
            if i == j:
                block = fa.covariance
            else:
                block = _cross(fa, fb)[: sizes[i], : sizes[j]] * math.sqrt(fa.scale * fb.scale)
            out[offs[i] : offs[i + 1], offs[j] : offs[j + 1]] = block
            out[offs[j] : offs[j + 1], offs[i] : offs[i + 1]] = block.T
    return out
