"""The added compliance ``k_LC`` from the measured ``f / (x_p - x_st)``.

The spring between piston and structure is a pure stiffness, ``f = k_lc (x_p - x_st)``:
a one-parameter relation fitted like the others
(:func:`~forcetune.sysid.relation.fit_relation`), from the linear least-squares start
``k = sum Re(conj(Z) F) / sum |Z|^2``.  The residual shows what a pure stiffness does not
explain (load-cell or transducer dynamics, a filter on one channel only).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from forcetune.errors import InputError
from forcetune.sysid.model import ComplianceModel
from forcetune.sysid.relation import RelationData, RelationFit, fit_relation


class Stiffness:
    """``f / (x_p - x_st) = k_lc`` with ``theta = (k_lc,)``."""

    names = ("k_lc",)

    def response(self, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        return np.full(s.shape, theta[0], dtype=complex)

    def jacobian(self, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        return np.ones((1, s.size), dtype=complex)


def linear_stiffness(data: Sequence[RelationData]) -> float:
    """Linear least-squares ``k = sum Re(conj(Z) F) / sum |Z|^2`` over every line, N/m
    (``Z`` the period-averaged input, ``F`` the output); NaN without input."""
    num = sum(float(np.sum(np.real(np.conj(d.u.mean(0)) * d.y.mean(0)))) for d in data)
    den = sum(float(np.sum(np.abs(d.u.mean(0)) ** 2)) for d in data)
    return num / den if den > 0 else float("nan")


def fit_compliance(
    data: Sequence[RelationData], transient_degree: int = 3
) -> tuple[ComplianceModel, RelationFit]:
    """Fit ``k_lc`` to the compliance relation of one or more logs.

    Parameters
    ----------
    data : sequence of RelationData
        ``input = x_p - x_st``, ``output = f`` per log.

    Returns
    -------
    ComplianceModel, RelationFit

    Raises
    ------
    InputError
        If the fitted stiffness is not positive.
    """
    k0 = linear_stiffness(data)
    if not (np.isfinite(k0) and k0 > 0):
        raise InputError(
            f"f / (x_p - x_st) does not look like a spring: least-squares k_lc = {k0:.4g} N/m"
        )
    fit = fit_relation(
        data,
        Stiffness(),
        np.array([k0]),
        transient_degree=transient_degree,
        bounds=(np.array([0.0]), np.array([np.inf])),
    )
    f = np.concatenate([d.f_hz for d in data])
    model = ComplianceModel(
        float(fit.theta[0]), float(fit.std[0]), (float(f.min()), float(f.max())), fit.residual
    )
    return model, fit
