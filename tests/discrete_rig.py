"""An independent model of the simulated rig's linear inner loop, built with python-control.

Nothing here uses ``forcetune.simulator``: the plant is written out again from
``physics.md`` section 2, discretised with ``control.sample_system`` (zero-order hold),
and closed with the discrete PID(F), ``z^-d`` and ``control.feedback``.  The multirate
part is accounted for exactly: the outer-rate command is held for ``R`` inner samples
(upsampling by ``R`` followed by the hold ``1 + z^-1 + ... + z^-(R-1)``) and the logged
``x_p`` is every ``R``-th inner sample, so an outer-rate sinusoid at ``f`` sees::

    IL(f) = (1/R) sum_{m=0}^{R-1} Hold(z_m) T(z_m),   z_m = exp(j 2 pi (f + m f_outer) / f_inner)
"""

from __future__ import annotations

import control
import numpy as np


def continuous_plant(rig) -> control.StateSpace:
    """physics.md eq. (4): states x_p, v_p, P, x_v, x_st, v_st; input u (V); output x_p (m),
    through the LVDT's conditioning filter if the rig has one."""
    act, valve, st, k_lc = rig.actuator, rig.servovalve, rig.structure, rig.compliance.k_lc
    c = 2 * act.kappa / (act.a_p * act.half_stroke)
    tau_v = 1 / (2 * np.pi * valve.bandwidth_hz)
    a = [
        [0, 1, 0, 0, 0, 0],
        [-k_lc / act.m_p, 0, act.a_p / act.m_p, 0, k_lc / act.m_p, 0],
        [0, -c * act.a_p, -c * act.gamma1, c * valve.gamma2, 0, 0],
        [0, 0, 0, -1 / tau_v, 0, 0],
        [0, 0, 0, 0, 0, 1],
        [k_lc / st.m_st, 0, 0, 0, -(st.k_st + k_lc) / st.m_st, -st.c_st / st.m_st],
    ]
    b = [[0], [0], [0], [valve.k_v / tau_v], [0], [0]]
    plant = control.ss(a, b, [[1, 0, 0, 0, 0, 0]], [[0]])
    f_hz = rig.sensors.x_p.filter_hz
    if f_hz is None:
        return plant
    # the LVDT's conditioning filter: 2nd-order Butterworth, analogue, in series
    w = 2 * np.pi * f_hz
    return control.series(plant, control.ss(control.tf([w * w], [1, np.sqrt(2) * w, w * w])))


def discrete_pid(rig) -> control.TransferFunction:
    """kp + ki T z/(z-1) + kd (z-1)/((T+Tf) z - Tf): backward Euler at the inner rate."""
    c = rig.controller
    t, tf = 1 / c.inner_rate_hz, c.derivative_filter_s
    pid = control.tf([c.kp], [1], t)
    if c.ki:
        pid = pid + control.tf([c.ki * t, 0], [1, -1], t)
    if c.kd:
        pid = pid + control.tf([c.kd, -c.kd], [t + tf, -tf], t)
    return pid


def inner_closed_loop(rig) -> control.StateSpace:
    """x_cmd -> x_p at the inner rate: feedback(P_d z^-d C, 1) (state space: a 10th-order
    transfer function of the lightly damped case 1 would lose digits)."""
    c = rig.controller
    t = 1 / c.inner_rate_hz
    plant = control.sample_system(continuous_plant(rig), t, method="zoh")
    delay = control.ss(control.tf([1], [1] + [0] * c.transport_delay_samples, t))
    return control.feedback(plant * delay * control.ss(discrete_pid(rig)), 1)


def outer_rate_inner_loop(rig, f_hz: np.ndarray) -> np.ndarray:
    """x_p / x_cmd at the outer rate (command held R inner samples, x_p sampled every R)."""
    c = rig.controller
    r = round(c.inner_rate_hz / c.outer_rate_hz)
    loop = inner_closed_loop(rig)
    held = loop * control.ss(control.tf([1] * r, [1] + [0] * (r - 1), 1 / c.inner_rate_hz))
    f_hz = np.asarray(f_hz, dtype=float)
    total = np.zeros(f_hz.shape, dtype=complex)
    for m in range(r):
        # images above the inner Nyquist frequency: evaluate at z directly
        z = np.exp(2j * np.pi * (f_hz + m * c.outer_rate_hz) / c.inner_rate_hz)
        total += np.array([complex(held(zi)) for zi in z.ravel()]).reshape(f_hz.shape)
    return total / r


def continuous_inner_loop(rig, f_hz: np.ndarray, delay_s: float) -> np.ndarray:
    """physics.md's reference: kp exp(-s delay) G(s) in closed loop, continuous time."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    g = continuous_plant(rig).frequency_response(w).complex.ravel()
    open_loop = rig.controller.kp * np.exp(-1j * w * delay_s) * g
    return open_loop / (1 + open_loop)
