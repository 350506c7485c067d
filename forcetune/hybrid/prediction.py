"""Delay compensation: the interface force predicted ahead from the models' own state.

With a tuned compensator the measured force follows the desired one a designed delay
``tau_d`` late (``f(t) = f_des(t - tau_d)``), so a force computed from this sample's
state reaches the physical mass ``tau_d`` after the state it was computed for: inside the
coupled loop that is a delay, and it feeds energy into the coupled modes
(physics.md section 7).  The force commanded now must be the one the interface will need
``tau_d`` from now.

Everything needed to predict it is known at the sample (``t_k``):

- the numerical substructure's state ``x[k], v[k]``, exactly (it is the integrator's);
- the physical DOF's state: the measured ``x_st[k]`` and its rate ``v_st[k]`` (a
  second-order backward difference of the measured ``x_st``);
- the force the physical mass receives over the next ``tau_d``: the ``f_des`` already
  commanded over the last ``tau_d`` (linear between samples);
- the ground acceleration over the next ``tau_d`` (the record is known in advance).

:func:`model_prediction` integrates the whole structure over ``[t_k, t_k + h]`` exactly
(the matrix exponential, the inputs linear between their samples), the physical DOF as
identified, driven by the committed force, and the numerical DOFs driven by it through
the interface; the interface force at ``t_k + h`` is a fixed linear combination of those
numbers, which is what the real-time step evaluates.  Where ``h`` reaches into the force
being commanded now (the last ``dt`` of the horizon, for ``h > tau_d - dt``), the
combination holds ``f_des[k]`` itself, and is solved for it.

:func:`lagrange_extrapolation` is the model-free alternative (Horiuchi et al.'s
polynomial extrapolation, here of the interface force from its last four samples), and
:func:`interpolated_delay` delays the force instead (``h < 0``: a sweep of an added
delay, to check the stability prediction).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from forcetune.hybrid.substructure import NumericalSubstructure
from forcetune.simulator.plant import exact_discretisation

#: Breakpoints closer than this fraction of a sample are one.
_SNAP = 1e-9


@dataclass(frozen=True, eq=False)
class ForceWeights:
    """``f_des[k]`` as a linear combination of what the step knows.

    Attributes
    ----------
    x, v : ndarray, shape (n,)
        On the numerical displacements (N/m) and velocities (N s/m).
    x_st, v_st : float
        On the measured structure displacement and its rate.
    f_int : float
        On this sample's interface force (the one for ``t_k``).
    f_des_past : ndarray, shape (D,)
        On ``f_des[k-1] ... f_des[k-D]``.
    f_int_past : ndarray, shape (J,)
        On ``f_int[k-1] ... f_int[k-J]``.
    a_g : ndarray, shape (L + 1,)
        On ``a_g[k] ... a_g[k+L]`` (N per m/s^2).
    """

    x: np.ndarray
    v: np.ndarray
    x_st: float
    v_st: float
    f_int: float
    f_des_past: np.ndarray
    f_int_past: np.ndarray
    a_g: np.ndarray

    @property
    def history(self) -> tuple[int, int, int]:
        """``(D, J, L)``: past ``f_des`` and ``f_int`` samples and ``a_g`` samples ahead."""
        return self.f_des_past.size, self.f_int_past.size, self.a_g.size - 1


def _zeros(n: int) -> np.ndarray:
    return np.zeros(n)


def current_force(n: int) -> ForceWeights:
    """No compensation: ``f_des[k] = f_int[k]``."""
    return ForceWeights(_zeros(n), _zeros(n), 0.0, 0.0, 1.0, _zeros(0), _zeros(0), _zeros(1))


def _interp(q: float, size: int) -> np.ndarray:
    """Weights of linear interpolation at fractional index ``q >= 0`` on ``size`` samples."""
    w = np.zeros(size)
    lo = math.floor(q + _SNAP)
    frac = q - lo
    if abs(frac) < _SNAP:
        frac = 0.0
    w[lo] += 1.0 - frac
    if frac:
        w[lo + 1] += frac
    return w


def lagrange_extrapolation(n: int, horizon_s: float, dt: float, order: int = 3) -> ForceWeights:
    """``f_des[k]`` extrapolated ``horizon_s`` ahead by the polynomial of degree ``order``
    through ``f_int[k] ... f_int[k - order]`` (Lagrange form)."""
    p = horizon_s / dt
    nodes = -np.arange(order + 1, dtype=float)
    w = np.ones(order + 1)
    for j in range(order + 1):
        for m in range(order + 1):
            if m != j:
                w[j] *= (p - nodes[m]) / (nodes[j] - nodes[m])
    return ForceWeights(_zeros(n), _zeros(n), 0.0, 0.0, float(w[0]), _zeros(0), w[1:],
                        _zeros(1))  # fmt: skip


def interpolated_delay(n: int, delay_s: float, dt: float) -> ForceWeights:
    """``f_des[k] = f_int(t_k - delay_s)``, linear between the interface force's samples."""
    q = delay_s / dt
    w = _interp(q, math.floor(q + _SNAP) + 2)
    last = int(np.flatnonzero(w)[-1]) + 1
    w = w[:last]
    return ForceWeights(_zeros(n), _zeros(n), 0.0, 0.0, float(w[0]), _zeros(0), w[1:], _zeros(1))


def model_prediction(
    sub: NumericalSubstructure,
    physical: tuple[float, float, float],
    effective_mass_kg: float,
    dt: float,
    horizon_s: float,
    delay_s: float,
) -> ForceWeights:
    """The interface force at ``t_k + horizon_s`` predicted from the models' state.

    Parameters
    ----------
    sub : NumericalSubstructure
    physical : (float, float, float)
        ``m_st`` (kg), ``c_st`` (N s/m), ``k_st`` (N/m) of the physical DOF (as
        identified).
    effective_mass_kg : float
        The mass of the effective force ``-m a_g`` on the physical DOF, kg.
    dt : float
        Step, s.
    horizon_s : float
        How far ahead, s (``0 <= horizon_s <= delay_s``).
    delay_s : float
        How late the measured force follows ``f_des`` (the compensator's designed delay), s.

    Returns
    -------
    ForceWeights
    """
    if not 0.0 <= horizon_s <= delay_s + _SNAP * dt:
        raise ValueError("the horizon must be between 0 and the force path's delay")
    n, i = sub.n, sub.interface
    if horizon_s < _SNAP * dt:
        return current_force(n)
    h, tau = float(horizon_s), float(delay_s)
    big_d = math.ceil(tau / dt - _SNAP)  # f_des[k-1 .. k-D]
    big_l = math.ceil(h / dt - _SNAP)  # a_g[k .. k+L]
    # Parameters p: [x (n), v (n), x_st, v_st, f_des[k], f_des[k-1..k-D], a_g[k..k+L]]
    o_x, o_v, o_st = 0, n, 2 * n
    o_fd = o_st + 2
    o_ag = o_fd + 1 + big_d
    n_p = o_ag + big_l + 1
    a, b = _whole_dynamics(sub, physical)
    n_s = a.shape[0]
    state = np.zeros((n_s, n_p))
    state[: 2 * n + 2, : 2 * n + 2] = np.eye(2 * n + 2)

    def inputs(sigma: float) -> np.ndarray:
        """Rows of ``f`` and ``a_g`` at ``t_k + sigma`` over the parameters."""
        u = np.zeros((2, n_p))
        u[0, o_fd : o_fd + 1 + big_d] = _interp((tau - sigma) / dt, big_d + 1)
        u[1, o_ag:] = _interp(sigma / dt, big_l + 1)
        return u

    cuts = {0.0, h}
    cuts |= {tau - j * dt for j in range(big_d + 1) if 0.0 < tau - j * dt < h}
    cuts |= {j * dt for j in range(1, big_l + 1) if j * dt < h}
    points = sorted(cuts)
    merged = [points[0]]
    for p in points[1:]:
        if p - merged[-1] > _SNAP * dt:
            merged.append(p)
    merged[-1] = h
    for s0, s1 in itertools.pairwise(merged):
        phi, g0, g1 = exact_discretisation(a, b, s1 - s0)
        u0, u1 = inputs(s0), inputs(s1)
        state = phi @ state + g0 @ u0 + g1 @ (u1 - u0)
    kc, cc = sub.coupling_stiffness, sub.coupling_damping
    row = (
        kc * (state[o_x + i] - state[o_st])
        + cc * (state[o_v + i] - state[o_st + 1])
        - effective_mass_kg * inputs(h)[1]
    )
    own = row[o_fd]
    if abs(own) >= 0.5:
        raise ValueError("the prediction depends on the force being commanded more than half")
    row = row / (1.0 - own)
    # The prediction starts from the velocity at t_k; the CR integrator's velocity state
    # is the one half a step earlier (its displacement update is a midpoint rule:
    # v[k] = v(t_k - dt/2) to second order), so v(t_k) = v[k] + (dt/2) a[k], with a[k]
    # the step's acceleration of (x, v, x_st, v_st, a_g[k]).
    wv = row[o_v : o_v + n].copy()
    m_inv = np.linalg.inv(sub.mass)
    half = 0.5 * dt
    row[o_x : o_x + n] += half * (-m_inv @ sub.stiffness).T @ wv
    row[o_v : o_v + n] += half * (-m_inv @ sub.damping).T @ wv
    row[o_st] += half * kc * float(m_inv[:, i] @ wv)
    row[o_st + 1] += half * cc * float(m_inv[:, i] @ wv)
    row[o_ag] += half * float(-sub.influence @ wv)
    return ForceWeights(
        x=row[o_x : o_x + n].copy(),
        v=row[o_v : o_v + n].copy(),
        x_st=float(row[o_st]),
        v_st=float(row[o_st + 1]),
        f_int=0.0,
        f_des_past=row[o_fd + 1 : o_fd + 1 + big_d].copy(),
        f_int_past=_zeros(0),
        a_g=row[o_ag:].copy(),
    )


def _whole_dynamics(
    sub: NumericalSubstructure, physical: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """``ds/dt = a s + b [f, a_g]`` of the whole structure with the physical DOF driven
    by the actuator's force ``f``; ``s = [x (n), v (n), x_st, v_st]``."""
    n, i = sub.n, sub.interface
    m_p, c_p, k_p = physical
    m_inv = np.linalg.inv(sub.mass)
    kc, cc = sub.coupling_stiffness, sub.coupling_damping
    a = np.zeros((2 * n + 2, 2 * n + 2))
    a[:n, n : 2 * n] = np.eye(n)
    a[n : 2 * n, :n] = -m_inv @ sub.stiffness
    a[n : 2 * n, n : 2 * n] = -m_inv @ sub.damping
    a[n : 2 * n, 2 * n] = m_inv[:, i] * kc
    a[n : 2 * n, 2 * n + 1] = m_inv[:, i] * cc
    a[2 * n, 2 * n + 1] = 1.0
    a[2 * n + 1, 2 * n] = -k_p / m_p
    a[2 * n + 1, 2 * n + 1] = -c_p / m_p
    b = np.zeros((2 * n + 2, 2))
    b[2 * n + 1, 0] = 1.0 / m_p
    b[n : 2 * n, 1] = -sub.influence
    return a, b
