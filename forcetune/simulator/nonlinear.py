"""Nonlinear mode: orifice flow, spool saturation, seal friction and end stops.

Integration scheme (exponential Adams-Bashforth 2, "ETD2" of Cox & Matthews 2002)
------------------------------------------------------------------------------------
The plant is split into its linear part ``A x + B u`` (the model of
:mod:`forcetune.simulator.plant`, with the viscous seal friction and, while the piston
is on an end stop, the stop's contact stiffness and damping) and a residual ``N(x)``:

- flow ``q = gamma2 x_v* sqrt(max(0, 1 - sign(x_v) P / P_s)) - gamma2 x_v``, with ``x_v*``
  the spool clipped to its travel (``q`` enters the pressure equation);
- force ``F = -F_c tanh(v_p / v_s)`` (the Coulomb part of the seal friction).

Over a step ``h`` the valve command ``u`` is constant (the controller's zero-order hold)
and ``N`` is extrapolated linearly from its last two values::

    x[n+1] = Phi x[n] + G0 (B_u u + N[n]) + G1 (N[n] - N[n-1])

with ``Phi = exp(A h)``, ``G0`` and ``G1`` the exact responses to a constant and to a
ramp input.  So the stiff linear dynamics (oil column ~490 Hz, end-stop contact at
~800 Hz, the spool) are integrated exactly whatever the step, and the scheme is second
order in the residual, which is smooth except at spool and end-stop contacts (first
order there).  The end stops switch between three exactly discretised linear models
(free, on the upper stop, on the lower stop) at the start of each step.  The spool stops
at its travel limit (the state is clipped after each step) and the valve command at
``+-limits.valve``.

The step is the inner sample divided by ``substeps``.  The residual is explicit, so it
must be resolved by the step: the default takes enough substeps that the friction's
largest slope ``F_c / v_s`` and the orifice's flow-pressure slope give ``|lambda h| <= 0.5``
(AB2 is stable for ``|lambda h| < 1`` on the negative real axis).  The paper rigs need
one.  ``tests/test_simulator_nonlinear.py`` checks the convergence with the step size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from forcetune.compensator import CompensatorFilter
from forcetune.rig import Rig
from forcetune.simulator.inner_loop import pid_coefficients
from forcetune.simulator.linear import OUTPUTS, Trajectory
from forcetune.simulator.plant import DP, V_P, X_P, X_V, F, Q, U, plant_model
from forcetune.simulator.sensors import ScalarAdc, SensorNoise

# The integration loop indexes the state with literals (faster than globals); check them.
assert (X_P, V_P, DP, X_V) == (0, 1, 2, 3)

#: Largest |lambda h| allowed for the explicit residual terms when choosing substeps.
STABLE_STEP = 0.5


def default_substeps(rig: Rig) -> int:
    """Substeps per inner sample that resolve the explicit residual terms of ``rig``."""
    nl, act, valve = rig.nonlinear, rig.actuator, rig.servovalve
    h = rig.controller.inner_dt
    rate = 0.0
    if nl.friction and act.friction_coulomb > 0:
        rate = max(rate, act.friction_coulomb / (nl.friction_velocity * act.m_p))
    if nl.orifice:
        c_oil = 2.0 * act.kappa / (act.a_p * act.half_stroke)
        rate = max(rate, c_oil * valve.gamma2 * valve.spool_limit / (2.0 * valve.supply_pressure))
    return max(1, math.ceil(rate * h / STABLE_STEP))


@dataclass(frozen=True)
class Integrator:
    """The integrator a nonlinear run used.

    Attributes
    ----------
    substeps : int
        Integration steps per inner sample.
    step_s : float
        Integration step, s.
    """

    substeps: int
    step_s: float

    def describe(self) -> str:
        """One line for the log's metadata."""
        return (
            f"exponential AB2 (ETD2), exact linear part, step {self.step_s * 1e6:.4g} us"
            f" ({self.substeps} per inner sample)"
        )


def _region_matrices(rig: Rig, h: float) -> tuple[list[np.ndarray], int]:
    """Update matrices ``[Phi | G0 u,q,F | G1 q,F | const]`` for free, +stop, -stop."""
    nl, act = rig.nonlinear, rig.actuator
    viscous = act.friction_viscous if nl.friction else 0.0
    mats = []
    n = None
    for side in (0, 1, -1):
        k_s = nl.end_stop_stiffness if side else 0.0
        c_s = nl.end_stop_damping if side else 0.0
        plant = plant_model(rig, viscous_friction=viscous, stop_stiffness=k_s, stop_damping=c_s)
        phi, g0, g1 = plant.discretise(h)
        n = plant.n
        const = g0[:, F] * (side * k_s * act.half_stroke)
        mats.append(np.column_stack([phi, g0[:, U], g0[:, Q], g0[:, F], g1[:, Q], g1[:, F], const]))
    return mats, n


def run(
    rig: Rig,
    mode: str,
    drive: np.ndarray,
    noise: SensorNoise,
    compensator: CompensatorFilter | None = None,
    substeps: int | None = None,
) -> tuple[Trajectory, Integrator]:
    """Nonlinear run, integrated in scalar Python one step at a time.

    Parameters
    ----------
    rig : Rig
    mode : {"position", "force"}
    drive : ndarray, shape (n,)
        ``x_cmd`` (m) in position mode, ``f_des`` (N) in force mode, at the outer rate.
    noise : SensorNoise
    compensator : CompensatorFilter, optional
        Force mode's outer loop.
    substeps : int, optional
        Integration steps per inner sample (default :func:`default_substeps`).

    Returns
    -------
    Trajectory, Integrator
    """
    ctl, act, valve, nl = rig.controller, rig.actuator, rig.servovalve, rig.nonlinear
    m = substeps or default_substeps(rig)
    if m < 1:
        raise ValueError("substeps must be at least 1")
    h = ctl.inner_dt / m
    mats, ns = _region_matrices(rig, h)
    m_free, m_hi, m_lo = mats
    plant = plant_model(rig)
    rows = np.vstack([plant.outputs[name] if name != "u" else np.zeros(ns) for name in OUTPUTS])
    i_meas = int(np.argmax(plant.outputs["meas_x_p"]))
    row_xst = plant.outputs["meas_x_st"]
    n = drive.size
    y_all = np.zeros((n, len(OUTPUTS)))
    u_log = np.zeros(n)
    x_cmd = np.zeros(n)

    kp, ki = ctl.kp, ctl.ki
    a_d, b_d, t = pid_coefficients(rig)
    has_d = ctl.kd != 0.0
    d = ctl.transport_delay_samples
    line = [0.0] * d
    pos = 0
    integ = der = e_prev = 0.0
    u_lim = rig.limits.valve if nl.spool_saturation else math.inf
    spool = valve.spool_limit if nl.spool_saturation else math.inf
    g2, p_s = valve.gamma2, valve.supply_pressure
    orifice = nl.orifice
    f_c = act.friction_coulomb if nl.friction else 0.0
    v_s = nl.friction_velocity
    stops = nl.end_stops
    half = act.half_stroke
    ratio = ctl.ratio
    stroke = rig.limits.stroke
    adc_xp, adc_xst = ScalarAdc(rig.sensors.x_p), ScalarAdc(rig.sensors.x_st)
    w_xp = noise.x_p.tolist()
    w_xst = noise.x_st.tolist()
    drive_l = drive.tolist()
    force = mode == "force"
    step = compensator.step if compensator is not None else None
    sqrt, tanh = math.sqrt, math.tanh

    s = [0.0] * ns
    q_prev = f_prev = 0.0
    stopped = None
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(n):
            sv = np.array(s)
            y_all[k] = rows @ sv
            w_k = w_xp[k]
            xp_meas = adc_xp(s[i_meas] + w_k[0])
            if force:
                r = step(drive_l[k], adc_xst(float(row_xst @ sv) + w_xst[k]))
            else:
                r = drive_l[k]
            x_cmd[k] = r
            if not abs(xp_meas) <= stroke:
                stopped = k
            for j in range(ratio):
                e = r - (s[i_meas] + w_k[j])
                v = kp * e
                if ki:
                    integ += t * e
                    v += ki * integ
                if has_d:
                    der = a_d * der + b_d * (e - e_prev)
                    e_prev = e
                    v += der
                if d:
                    u = line[pos]
                    line[pos] = v
                    pos += 1
                    if pos == d:
                        pos = 0
                else:
                    u = v
                if u > u_lim:
                    u = u_lim
                elif u < -u_lim:
                    u = -u_lim
                if j == 0:
                    u_log[k] = u
                for _ in range(m):
                    xv = s[3]
                    if xv > spool:
                        xs_ = spool
                    elif xv < -spool:
                        xs_ = -spool
                    else:
                        xs_ = xv
                    if orifice:
                        p = s[2]
                        ratio_p = 1.0 - p / p_s if xv >= 0.0 else 1.0 + p / p_s
                        q = g2 * (xs_ * sqrt(ratio_p) if ratio_p > 0.0 else 0.0) - g2 * xv
                    else:
                        q = g2 * (xs_ - xv)
                    fr = -f_c * tanh(s[1] / v_s) if f_c else 0.0
                    x = s[0]
                    mat = m_free
                    if stops:
                        if x > half:
                            mat = m_hi
                        elif x < -half:
                            mat = m_lo
                    s = mat.dot([*s, u, q, fr, q - q_prev, fr - f_prev, 1.0]).tolist()
                    q_prev, f_prev = q, fr
                    xv = s[3]
                    if xv > spool:
                        s[3] = spool
                    elif xv < -spool:
                        s[3] = -spool
                if stopped is not None:
                    break
            if stopped is not None:
                break
    done = n if stopped is None else stopped + 1
    outputs = {name: y_all[:done, i].copy() for i, name in enumerate(OUTPUTS)}
    outputs["u"] = u_log[:done].copy()
    return Trajectory(x_cmd[:done].copy(), outputs, stopped), Integrator(m, h)
