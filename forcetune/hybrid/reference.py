"""The reference solution: the whole structure under the ground motion, solved numerically.

What a hybrid test stands for: the physical DOF and the numerical substructure as one
structure (:meth:`~forcetune.hybrid.substructure.NumericalSubstructure.whole`), under the
record as played.  Solved exactly between samples (the matrix exponential, the ground
acceleration linear between its samples: a first-order hold), so its only error is the
record's own interpolation -- not the hybrid test's integrator, whose period error it
measures too.  Once with the physical DOF as identified, once as the simulator's truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forcetune.hybrid.substructure import NumericalSubstructure, WholeStructure
from forcetune.simulator.plant import exact_discretisation


@dataclass(frozen=True, eq=False)
class Reference:
    """The whole structure's response.

    Attributes
    ----------
    displacement : ndarray, shape (samples, n + 1)
        Of every DOF (the physical one first), m.
    interface_force : ndarray, shape (samples,)
        The force the physical DOF receives from the rest of the structure and the
        ground motion's effective force (what the actuator stands in for), N.
    whole : WholeStructure
    label : str
        Which physical DOF (``identified``, ``truth``).
    """

    displacement: np.ndarray
    interface_force: np.ndarray
    whole: WholeStructure
    label: str


def reference_response(
    whole: WholeStructure,
    a_g: np.ndarray,
    sample_rate_hz: float,
    *,
    physical: tuple[float, float, float],
    label: str,
) -> Reference:
    """The whole structure's response to ``a_g`` from rest.

    Parameters
    ----------
    whole : WholeStructure
    a_g : ndarray, shape (samples,)
        Ground acceleration, m/s^2.
    sample_rate_hz : float
    physical : (float, float, float)
        ``m_st, c_st, k_st`` of the physical DOF in ``whole`` (its interface force is
        ``f = m_st a_st + c_st v_st + k_st x_st``).
    label : str
    """
    a, b = whole.state_space()
    n = whole.n
    phi, g0, g1 = exact_discretisation(a, b[:, None], 1.0 / sample_rate_hz)
    g0, g1 = g0[:, 0], g1[:, 0]
    u = np.asarray(a_g, dtype=float)
    du = np.diff(u, append=u[-1] if u.size else 0.0)
    drive = np.outer(u, g0 - g1) + np.outer(u + du, g1)
    s = np.zeros(2 * n)
    out = np.empty((u.size, 2 * n))
    phi_t = phi.T.copy()
    for k in range(u.size):
        out[k] = s
        s = s @ phi_t + drive[k]
    x, v = out[:, :n], out[:, n:]
    acc = (x @ (-np.linalg.solve(whole.mass, whole.stiffness)).T
           + v @ (-np.linalg.solve(whole.mass, whole.damping)).T
           - np.outer(u, whole.influence))  # fmt: skip
    m_p, c_p, k_p = physical
    # The actuator stands in for the rest of the structure and the effective force:
    # m (a + a_g) + c v + k x = f_interface, f = f_interface - m a_g.
    force = m_p * acc[:, 0] + c_p * v[:, 0] + k_p * x[:, 0]
    return Reference(x, force, whole, label)


def references(
    sub: NumericalSubstructure,
    a_g: np.ndarray,
    sample_rate_hz: float,
    physical: dict[str, tuple[float, float, float]],
) -> dict[str, Reference]:
    """The reference solution for each physical DOF (``m_st, c_st, k_st`` by label)."""
    return {
        label: reference_response(sub.whole(*p), a_g, sample_rate_hz, physical=p, label=label)
        for label, p in physical.items()
    }
