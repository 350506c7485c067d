"""Weighted nonlinear least squares of a parametric model to a measured FRF.

Where only the measured FRF and its standard deviation are left (a model file holds
them; the periods' spectra are gone), a model ``G(theta, s)`` is fitted by minimising

    sum_k |G(theta, s_k) - H_k|^2 / sigma_k^2

over the lines ``k``, with ``sigma_k`` the FRF's standard deviation smoothed across lines
(:func:`frf_noise_std`: a running median, as the relation fits smooth their noise, so
that the 2 (P - 1) degrees of freedom of each line's own estimate do not make a few
lines count ten times more than their neighbours).  ``chi2`` is that cost over its
expectation for a model that holds the FRF exactly (about 1 when the model explains the
FRF to within its noise) and the parameter covariance is the Gauss-Newton one, scaled by
``max(1, chi2)``.  Used by :mod:`forcetune.sysid.loaded_inner_loop` and
:mod:`forcetune.sysid.actuator`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from forcetune.sysid.frf import running_variance
from forcetune.sysid.model import FRF, FitQuality
from forcetune.sysid.relation import FrequencyModel, response_and_jacobian

#: Lines on each side of the running median of :func:`frf_noise_std`.
NOISE_WINDOW = 15


def frf_noise_std(frf: FRF, window: int = NOISE_WINDOW) -> np.ndarray:
    """The FRF's standard deviation smoothed across lines (a running median of the
    variance over ``2 window + 1`` lines, in frequency order).

    Lines without a positive standard deviation (a noise-free FRF) get ``1e-3`` of the
    median of the others, or ``1e-9 |H|`` if there are none.

    Returns
    -------
    ndarray, shape (L,)
    """
    sd = np.asarray(frf.std, dtype=float)
    good = np.isfinite(sd) & (sd > 0)
    if not np.any(good):
        return np.maximum(1e-9 * np.abs(frf.h), 1e-300)
    order = np.argsort(frf.f_hz)
    var = np.where(good, sd, np.nan)[order] ** 2
    var = np.where(np.isfinite(var), var, np.nanmedian(var))
    smooth = np.empty_like(var)
    if frf.periods >= 2:
        smooth[order] = running_variance(var, frf.periods, window)
    else:
        kernel = np.ones(2 * window + 1)
        num = np.convolve(var, kernel, mode="same")
        smooth[order] = num / np.convolve(np.ones_like(var), kernel, mode="same")
    floor = 1e-3 * float(np.median(sd[good]))
    return np.sqrt(np.maximum(smooth, floor**2))


@dataclass(frozen=True, eq=False)
class FrfFit:
    """Result of :func:`fit_frf`.

    Attributes
    ----------
    theta : ndarray, shape (n,)
    covariance : ndarray, shape (n, n)
        Gauss-Newton covariance scaled by ``max(1, chi2)``.
    chi2 : float
        ``cost / (L - n / 2)``: about 1 when the model explains the FRF to within its noise.
    cost : float
        ``sum |H_model - H|^2 / sigma^2`` over the ``L`` lines.
    quality : FitQuality
    f_hz : ndarray, shape (L,)
        Lines fitted, Hz.
    model_h : ndarray of complex, shape (L,)
        The model at the lines.
    success : bool
    """

    theta: np.ndarray
    covariance: np.ndarray
    chi2: float
    cost: float
    quality: FitQuality
    f_hz: np.ndarray
    model_h: np.ndarray
    success: bool

    @property
    def std(self) -> np.ndarray:
        """Standard deviations of :attr:`theta`."""
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))


def usable_lines(frf: FRF) -> FRF:
    """The lines of ``frf`` with a finite response and standard deviation above 0 Hz."""
    ok = np.isfinite(frf.h) & np.isfinite(frf.std) & (frf.f_hz > 0)
    return FRF(
        frf.f_hz[ok],
        frf.h[ok],
        frf.std[ok],
        frf.input,
        frf.output,
        frf.unit,
        None if frf.coherence is None else frf.coherence[ok],
        frf.periods,
    )


def fit_frf(
    frf: FRF,
    model: FrequencyModel,
    theta0: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
    *,
    sigma: np.ndarray | None = None,
    max_nfev: int = 200,
) -> FrfFit | None:
    """Fit ``model`` to the lines of ``frf`` by weighted nonlinear least squares.

    Parameters
    ----------
    frf : FRF
        The measured response (its usable lines: :func:`usable_lines`).
    model : FrequencyModel
        ``response(theta, s)`` and ``jacobian(theta, s)`` (shape (n, L)).
    theta0 : ndarray, shape (n,)
        Start (clipped into the bounds).
    bounds : (ndarray, ndarray)
    sigma : ndarray, shape (L,), optional
        Standard deviation of each line (default :func:`frf_noise_std`).
    max_nfev : int

    Returns
    -------
    FrfFit or None
        None when the optimiser fails or gives non-finite parameters.
    """
    f = np.asarray(frf.f_hz, dtype=float)
    h = np.asarray(frf.h, dtype=complex)
    s = 2j * np.pi * f
    sd = frf_noise_std(frf) if sigma is None else np.asarray(sigma, dtype=float)
    lower, upper = (np.asarray(b, dtype=float) for b in bounds)
    x0 = np.clip(np.asarray(theta0, dtype=float), np.nextafter(lower, np.inf),
                 np.nextafter(upper, -np.inf))  # fmt: skip

    def residual(theta: np.ndarray) -> np.ndarray:
        r = (model.response(theta, s) - h) / sd
        return np.concatenate([r.real, r.imag])

    def jacobian(theta: np.ndarray) -> np.ndarray:
        j = response_and_jacobian(model, theta, s)[1] / sd  # (n, L)
        return np.vstack([j.real.T, j.imag.T])

    try:
        sol = least_squares(
            residual, x0, jac=jacobian, bounds=(lower, upper), x_scale="jac",
            xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=max_nfev,
        )  # fmt: skip
    except (ValueError, np.linalg.LinAlgError):
        return None
    theta = sol.x
    if not np.all(np.isfinite(theta)):
        return None
    # sum |e_k|^2 / sigma_k^2 has expectation L - n/2 (a complex residual of variance
    # sigma^2 has two real parts of sigma^2 / 2 each).
    cost = float(np.sum(sol.fun**2))
    chi2 = cost / max(f.size - 0.5 * theta.size, 0.5)
    # Each real part of a weighted residual has variance 1/2.
    jac = sol.jac
    cov = 0.5 * np.linalg.pinv(jac.T @ jac, rcond=1e-14, hermitian=True) * max(chi2, 1.0)
    g = model.response(theta, s)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = h / g - 1
    quality = FitQuality.from_residuals(f, rel, np.abs(g - h) / sd, chi2)
    return FrfFit(theta, 0.5 * (cov + cov.T), chi2, cost, quality, f, g, bool(sol.success))
