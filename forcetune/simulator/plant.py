"""The continuous-time plant of ``physics.md`` section 2, and its exact discretisation.

States (SI units), in this order::

    x_p   piston displacement, m          v_p   piston velocity, m/s
    dp    differential pressure P, Pa     x_v   spool position (normalised)
    x_st  structure displacement, m       v_st  structure velocity, m/s

followed by two states (output and its rate) for every sensor with a conditioning
filter (2nd-order Butterworth low-pass on the transducer signal).  Inputs: the valve
command ``u`` (V), and two inputs the nonlinear integrator uses for what the linear model
leaves out: an extra flow into the cylinder ``q`` (m^3/s) and an extra force on the
piston ``F`` (N)::

    dx_p/dt  = v_p
    m_p dv_p/dt = A_p P - k_LC (x_p - x_st) - c_p v_p - k_s x_p - c_s v_p + F
    dP/dt    = (2 kappa / (A_p L)) (gamma2 x_v - A_p v_p - gamma1 P + q)
    dx_v/dt  = (K_v u - x_v) / tau_v
    dx_st/dt = v_st
    m_st dv_st/dt = -k_st x_st - c_st v_st + k_LC (x_p - x_st)

``c_p`` (viscous seal friction) and ``k_s, c_s`` (end-stop contact) are zero in the
linear model; the nonlinear integrator builds the variants it needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from forcetune.rig import Rig

#: Indices of the mechanical and hydraulic states.
X_P, V_P, DP, X_V, X_ST, V_ST = range(6)
STATE_NAMES = ("x_p", "v_p", "dp", "x_v", "x_st", "v_st")

#: Input columns of :attr:`PlantModel.b`.
U, Q, F = range(3)

#: Sensor channels in the order their filter states are appended.
CHANNELS = ("x_p", "x_st", "f", "dp")


@dataclass(frozen=True, eq=False)
class PlantModel:
    """A linear continuous-time plant ``dx/dt = a x + b [u, q, F]``.

    Attributes
    ----------
    a : ndarray, shape (n, n)
    b : ndarray, shape (n, 3)
        Columns: valve command ``u`` (V), extra flow ``q`` (m^3/s), extra piston force
        ``F`` (N).
    outputs : dict of str to ndarray of shape (n,)
        Rows giving, from the state, the true ``x_p, v_p, dp, x_v, x_st, v_st, f`` and,
        under ``meas_<channel>``, what each sensor's ADC sees (after its conditioning
        filter, before noise).
    """

    a: np.ndarray
    b: np.ndarray
    outputs: dict[str, np.ndarray]

    @property
    def n(self) -> int:
        """Number of states."""
        return self.a.shape[0]

    def discretise(self, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact discretisation over a step ``h`` (s).

        Returns
        -------
        phi : ndarray, shape (n, n)
            ``exp(a h)``.
        gamma0 : ndarray, shape (n, 3)
            Response to inputs held constant over the step (zero-order hold).
        gamma1 : ndarray, shape (n, 3)
            Response to inputs ramping linearly from 0 to 1 over the step, i.e.
            ``integral_0^h exp(a (h - t)) b (t / h) dt``.
        """
        return exact_discretisation(self.a, self.b, h)


def exact_discretisation(
    a: np.ndarray, b: np.ndarray, h: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact discretisation of ``dx/dt = a x + b u`` over a step ``h`` (s).

    Parameters
    ----------
    a : ndarray, shape (n, n)
    b : ndarray, shape (n, m)
    h : float

    Returns
    -------
    phi : ndarray, shape (n, n)
        ``exp(a h)``.
    gamma0 : ndarray, shape (n, m)
        Response to inputs held constant over the step (zero-order hold).
    gamma1 : ndarray, shape (n, m)
        Response to inputs ramping linearly from 0 to 1 over the step,
        ``integral_0^h exp(a (h - t)) b (t / h) dt``; so an input linear over the step
        from ``u0`` to ``u1`` gives ``x[k+1] = phi x[k] + gamma0 u0 + gamma1 (u1 - u0)``.
    """
    n, m = b.shape
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n] = a * h
    big[:n, n : n + m] = b * h
    big[n : n + m, n + m :] = np.eye(m)
    e = expm(big)
    return e[:n, :n], e[:n, n : n + m], e[:n, n + m :]


def plant_model(
    rig: Rig,
    *,
    viscous_friction: float = 0.0,
    stop_stiffness: float = 0.0,
    stop_damping: float = 0.0,
) -> PlantModel:
    """The plant of ``rig`` with its sensors' conditioning filters.

    Parameters
    ----------
    rig : Rig
    viscous_friction : float
        Viscous seal friction on the piston, N s/m (nonlinear mode).
    stop_stiffness, stop_damping : float
        End-stop contact stiffness (N/m) and damping (N s/m) acting on the piston; the
        offset of the stop's position enters through the force input (nonlinear mode).

    Returns
    -------
    PlantModel
    """
    act, valve, st = rig.actuator, rig.servovalve, rig.structure
    k_lc = rig.compliance.k_lc
    c_oil = 2.0 * act.kappa / (act.a_p * act.half_stroke)
    filters = [
        (ch, s.filter_hz) for ch, s in rig.sensors.channels().items() if s.filter_hz is not None
    ]
    n = 6 + 2 * len(filters)
    a = np.zeros((n, n))
    b = np.zeros((n, 3))
    a[X_P, V_P] = 1.0
    a[V_P, X_P] = -(k_lc + stop_stiffness) / act.m_p
    a[V_P, V_P] = -(viscous_friction + stop_damping) / act.m_p
    a[V_P, DP] = act.a_p / act.m_p
    a[V_P, X_ST] = k_lc / act.m_p
    b[V_P, F] = 1.0 / act.m_p
    a[DP, V_P] = -c_oil * act.a_p
    a[DP, DP] = -c_oil * act.gamma1
    a[DP, X_V] = c_oil * valve.gamma2
    b[DP, Q] = c_oil
    a[X_V, X_V] = -1.0 / valve.tau_v
    b[X_V, U] = valve.k_v / valve.tau_v
    a[X_ST, V_ST] = 1.0
    a[V_ST, X_P] = k_lc / st.m_st
    a[V_ST, X_ST] = -(st.k_st + k_lc) / st.m_st
    a[V_ST, V_ST] = -st.c_st / st.m_st

    def unit(i: int) -> np.ndarray:
        row = np.zeros(n)
        row[i] = 1.0
        return row

    outputs = {name: unit(i) for i, name in enumerate(STATE_NAMES)}
    outputs["f"] = k_lc * (unit(X_P) - unit(X_ST))
    for ch in CHANNELS:
        outputs[f"meas_{ch}"] = outputs[ch]
    for j, (ch, f_hz) in enumerate(filters):
        i = 6 + 2 * j
        w = 2.0 * np.pi * f_hz
        # y'' = w^2 (input - y) - sqrt(2) w y'   (Butterworth, unit DC gain)
        a[i, i + 1] = 1.0
        a[i + 1] = w * w * outputs[ch]
        a[i + 1, i] -= w * w
        a[i + 1, i + 1] = -np.sqrt(2.0) * w
        outputs[f"meas_{ch}"] = unit(i)
    return PlantModel(a, b, outputs)
