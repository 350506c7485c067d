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

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np

from forcetune.compensator.prediction import Spec, spec_use
from forcetune.sysid.model import COVARIANCE_PARAMETERS, IdentifiedModel


def delay_std(model: IdentifiedModel) -> float:
    """Standard deviation of the inner loop's delay, s: the covariance's, or the
    delay-rational fit's where that is smaller.

    The pure delay's is scaled by its misfit (``sqrt(chi2)``): on an inner loop that is
    not a delay it says how badly a delay fits, not how well the measured phase is known
    (0.32 ms against 0.6 us for the delay-rational fit of a lag-dominated rig).
    """
    cov = np.asarray(model.covariance, dtype=float)
    tau_std = math.sqrt(cov[0, 0]) if cov.shape == (5, 5) and cov[0, 0] >= 0 else math.nan
    dyn = model.inner_loop_dynamic
    if dyn is not None and math.isfinite(dyn.tau_std_s) and dyn.tau_std_s > 0:
        tau_std = min(tau_std, dyn.tau_std_s) if math.isfinite(tau_std) else dyn.tau_std_s
    return float(tau_std)


def draw_parameters(model: IdentifiedModel, draws: int, seed: int) -> tuple[np.ndarray, int] | None:
    """Parameters ``(tau_s, m_st, c_st, k_st, k_lc)`` drawn from the model's covariance.

    The delay's variance (and its covariances, keeping the correlations) is that of
    :func:`delay_std`.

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
    if cov[0, 0] > 0:
        scale = np.ones(5)
        scale[0] = delay_std(model) / math.sqrt(cov[0, 0])
        if math.isfinite(scale[0]):
            cov = cov * np.outer(scale, scale)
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
    nominal : ndarray, shape (5,)
        The model's own ``(tau_s, m_st, c_st, k_st, k_lc)``.
    """

    f_hz: np.ndarray
    parameters: np.ndarray
    compliance: np.ndarray
    k_lc: np.ndarray
    inner_loop: np.ndarray
    seed: int
    rejected: int
    nominal: np.ndarray = field(default_factory=lambda: np.full(5, np.nan))

    def restrict(self, keep: np.ndarray) -> RigEnsemble:
        """The same rigs at a subset of the lines (boolean mask or indices)."""
        return dataclasses.replace(
            self,
            f_hz=self.f_hz[keep],
            compliance=self.compliance[:, keep],
            inner_loop=self.inner_loop[:, keep],
        )

    @property
    def size(self) -> int:
        """Number of rigs."""
        return int(self.parameters.shape[0])

    @property
    def nominal_compliance(self) -> np.ndarray:
        """Structure ``S`` of the nominal model at the lines, m/N."""
        _, m, c, k, _ = self.nominal
        s = 2j * np.pi * self.f_hz
        return 1.0 / (m * s**2 + c * s + k)

    @functools.cached_property
    def _loop_factors(self) -> tuple[np.ndarray, np.ndarray]:
        """``k_lc (1 - P) IL`` and ``P IL`` of every rig (what :func:`force_ratio` needs)."""
        ks = self.k_lc * self.compliance
        p = ks / (1 + ks)
        return self.k_lc * (1 - p) * self.inner_loop, p * self.inner_loop

    def force_ratio(self, g_r: np.ndarray, g_y: np.ndarray) -> np.ndarray:
        """``f/f_des`` of a compensator (responses at the lines) on every rig, shape (D, L).

        The same as :func:`~forcetune.compensator.prediction.force_ratio`, with the rigs'
        own factors computed once.
        """
        forward, loop = self._loop_factors
        return forward * g_r[None, :] / (1 - g_y[None, :] * loop)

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
    nominal = np.array([model.parameters()[k] for k in COVARIANCE_PARAMETERS])
    return RigEnsemble(
        np.asarray(f_hz, float), theta, compliance, klc, il, int(seed), rejected, nominal
    )
