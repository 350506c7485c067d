"""The structure: mass, damping and stiffness from the measured ``x_st / f``.

The single-degree-of-freedom structure obeys ``f = (k_st + c_st s + m_st s^2) x_st``: its
dynamic stiffness is linear in the parameters.  :func:`fit_structure` starts from the
linear least-squares solution of that relation at the excited lines (with the transient
polynomial of :mod:`forcetune.sysid.relation` as extra unknowns), re-weights it once with
the errors-in-variables noise variance, and refines it by the maximum-likelihood fit of
:func:`~forcetune.sysid.relation.fit_relation`.  Both ``f`` and ``x_st`` are noisy
measurements; the ML weights take both into account.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from forcetune.errors import InputError
from forcetune.sysid.frf import transient_basis
from forcetune.sysid.model import StructureModel
from forcetune.sysid.relation import RelationData, RelationFit, fit_relation, noise_model


class DynamicStiffness:
    """``f / x_st = k + c s + m s^2`` with ``theta = (m_st, c_st, k_st)``."""

    names = ("m_st", "c_st", "k_st")

    def response(self, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        m, c, k = theta
        return k + c * s + m * s**2

    def jacobian(self, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        return np.vstack([s**2, s, np.ones_like(s)])


def linear_start(
    data: Sequence[RelationData], transient_degree: int = 3, theta: np.ndarray | None = None
) -> np.ndarray:
    """Linear least-squares ``(m, c, k)`` from ``F = (k + c s + m s^2) X + T``.

    Without ``theta`` the equations are unweighted; with ``theta`` each line is divided
    by the standard deviation of its equation error at ``theta`` (one re-weighting step).
    """
    rows, rhs = [], []
    n_t = transient_degree + 1
    n_blocks = len(data)
    model = DynamicStiffness()
    for i, d in enumerate(data):
        x, f = d.u.mean(axis=0), d.y.mean(axis=0)
        a = np.zeros((d.s.size, 3 + n_blocks * n_t), dtype=complex)
        a[:, 0], a[:, 1], a[:, 2] = d.s**2 * x, d.s * x, x
        a[:, 3 + i * n_t : 3 + (i + 1) * n_t] = transient_basis(d.s, transient_degree)
        w = np.ones(d.s.size)
        if theta is not None:
            g = model.response(theta, d.s)
            w = 1 / np.sqrt(noise_model(d).variance(g))
        rows.append(a * w[:, None])
        rhs.append(f * w)
    a, b = np.vstack(rows), np.concatenate(rhs)
    a_real = np.vstack([a.real, a.imag])
    norm = np.linalg.norm(a_real, axis=0)
    norm[norm == 0] = 1.0
    sol, *_ = np.linalg.lstsq(a_real / norm, np.concatenate([b.real, b.imag]), rcond=None)
    return (sol / norm)[:3]


def fit_structure(
    data: Sequence[RelationData], transient_degree: int = 3
) -> tuple[StructureModel, RelationFit]:
    """Fit ``m_st, c_st, k_st`` to the structure relation of one or more logs.

    Parameters
    ----------
    data : sequence of RelationData
        ``input = x_st``, ``output = f`` per log.
    transient_degree : int
        Degree of the transient polynomial per log.

    Returns
    -------
    StructureModel, RelationFit

    Raises
    ------
    InputError
        If the lines cannot determine three parameters, or the fit gives a non-positive
        mass or stiffness.
    """
    n_lines = sum(d.s.size for d in data)
    if 2 * n_lines < 3 + len(data) * (transient_degree + 1) + 2:
        raise InputError(
            f"{n_lines} excited line(s) in the band cannot determine m_st, c_st, k_st and"
            " the transient; widen the band"
        )
    theta = linear_start(data, transient_degree)
    theta = linear_start(data, transient_degree, theta)
    if not (theta[0] > 0 and theta[2] > 0):
        raise InputError(
            f"the structure FRF x_st/f does not look like a mass-spring-damper: linear fit"
            f" gives m_st = {theta[0]:.4g} kg, k_st = {theta[2]:.4g} N/m"
        )
    lower = np.array([0.0, -np.inf, 0.0])
    fit = fit_relation(
        data,
        DynamicStiffness(),
        theta,
        transient_degree=transient_degree,
        bounds=(lower, np.full(3, np.inf)),
    )
    m, c, k = fit.theta
    if not (m > 0 and k > 0) or not np.all(np.isfinite(fit.theta)):
        raise InputError(
            f"the structure fit failed: m_st = {m:.4g} kg, c_st = {c:.4g} N s/m, k_st = {k:.4g} N/m"
        )
    f = np.concatenate([d.f_hz for d in data])
    rel = 1.0 / (fit.relative_errors() + 1.0) - 1.0  # x_st/f measured over model, minus 1
    model = StructureModel(
        float(m),
        float(c),
        float(k),
        fit.covariance,
        (float(f.min()), float(f.max())),
        float(np.sqrt(np.mean(np.abs(rel) ** 2))),
    )
    return model, fit
