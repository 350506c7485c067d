"""Rigs drawn from an identified model's uncertainty, for robust prediction.

Identification gives the joint covariance of ``(tau_s, m_st, c_st, k_st, k_lc)``.  A
seeded draw from it is a set of plausible *true* rigs; a compensator designed from the
nominal model has to work on all of them.  Each drawn rig has the structure
``(m_st, c_st, k_st)``, the compliance ``k_lc`` and the inner loop
``IL_measured exp(-j w (tau - tau_hat))``: the measured FRF with its delay moved by the
drawn deviation (the measured FRF carries the inner loop's real shape, the draw its
uncertainty).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forcetune.compensator.prediction import Spec, force_ratio, spec_use
from forcetune.sysid.model import COVARIANCE_PARAMETERS, IdentifiedModel


def draw_parameters(model: IdentifiedModel, draws: int, seed: int) -> tuple[np.ndarray, int] | None:
    """Parameters ``(tau_s, m_st, c_st, k_st, k_lc)`` drawn from the model's covariance.

    Returns
    -------
    (ndarray of shape (n, 5), int) or None
        The physical draws and how many were rejected; None when the covariance is not
        available (non-finite).  Negative damping draws are clipped to zero; draws with a
        non-positive mass, stiffness, k_lc or delay are rejected.
    """
    cov = np.asarray(model.covariance, dtype=float)
    if cov.shape != (5, 5) or not np.all(np.isfinite(cov)):
        return None
    cov = 0.5 * (cov + cov.T)
    lam, vec = np.linalg.eigh(cov)
    root = vec * np.sqrt(np.clip(lam, 0.0, None))
    nominal = np.array([model.parameters()[k] for k in COVARIANCE_PARAMETERS])
    rng = np.random.default_rng(seed)
    theta = nominal + rng.standard_normal((draws, 5)) @ root.T
    theta[:, 2] = np.clip(theta[:, 2], 0.0, None)
    ok = np.all(theta[:, [0, 1, 3, 4]] > 0, axis=1)
    return theta[ok], int(draws - ok.sum())


@dataclass(frozen=True, eq=False)
class RigEnsemble:
    """Drawn rigs evaluated at the lines of a band.

    Attributes
    ----------
    f_hz : ndarray, shape (L,)
    parameters : ndarray, shape (D, 5)
        ``(tau_s, m_st, c_st, k_st, k_lc)`` of each rig.
    compliance : ndarray of complex, shape (D, L)
        Structure ``S`` of each rig, m/N.
    k_lc : ndarray, shape (D, 1)
    inner_loop : ndarray of complex, shape (D, L)
    seed : int
    rejected : int
        Non-physical draws discarded.
    """

    f_hz: np.ndarray
    parameters: np.ndarray
    compliance: np.ndarray
    k_lc: np.ndarray
    inner_loop: np.ndarray
    seed: int
    rejected: int

    @property
    def size(self) -> int:
        """Number of rigs."""
        return int(self.parameters.shape[0])

    def force_ratio(self, g_r: np.ndarray, g_y: np.ndarray) -> np.ndarray:
        """``f/f_des`` of a compensator (responses at the lines) on every rig, shape (D, L)."""
        return force_ratio(g_r[None, :], g_y[None, :], self.compliance, self.k_lc, self.inner_loop)

    def spec_ratios(
        self, g_r: np.ndarray, g_y: np.ndarray, designed_delay_s: float, spec: Spec
    ) -> np.ndarray:
        """Fraction of ``spec`` each rig uses, shape (D,)."""
        return spec_use(self.f_hz, self.force_ratio(g_r, g_y), designed_delay_s, spec).max(axis=1)


def rig_ensemble(
    model: IdentifiedModel,
    f_hz: np.ndarray,
    inner_loop_measured: np.ndarray,
    draws: int,
    seed: int = 0,
) -> RigEnsemble | None:
    """Draw ``draws`` rigs from ``model``'s covariance (None without a usable covariance)."""
    drawn = draw_parameters(model, draws, seed)
    if drawn is None or drawn[0].shape[0] == 0:
        return None
    theta, rejected = drawn
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    tau, m, c, k, klc = (theta[:, i : i + 1] for i in range(5))
    s = 1j * w[None, :]
    compliance = 1.0 / (m * s**2 + c * s + k)
    il = inner_loop_measured[None, :] * np.exp(-1j * w[None, :] * (tau - model.inner_loop.tau_s))
    return RigEnsemble(np.asarray(f_hz, float), theta, compliance, klc, il, int(seed), rejected)
