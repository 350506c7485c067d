"""The rig's digital inner loop in closed loop with the plant, and its lifting to the outer rate.

At every inner sample ``n`` (period ``T``) the controller samples the displacement
channel ``y[n]`` (the LVDT after its conditioning filter, plus sensor noise ``w[n]``),
computes the PID(F) output on ``e[n] = r[n] - y[n]`` (backward Euler)::

    I[n] = I[n-1] + T e[n]
    D[n] = (Tf D[n-1] + kd (e[n] - e[n-1])) / (Tf + T)
    v[n] = kp e[n] + ki I[n] + D[n]

and the valve receives ``u[n] = v[n - d]`` (``d`` = transport delay, whole inner
samples), held over ``[nT, (n+1)T)``.  The plant is discretised exactly for that hold.
The whole inner loop's lag is thus a result of PID, valve, oil column and transport
delay; nothing in it is a delay block standing for the inner loop.

The outer loop (compensator) and the logger run ``R = inner_rate / outer_rate`` times
slower.  The command ``r = x_cmd[k]`` is held for the ``R`` inner samples of outer
sample ``k``.  :func:`lift` turns the ``R`` inner steps of one outer step into one exact
linear map ``z[k+1] = A z[k] + b_r x_cmd[k] + B_w w[k]``, with ``w[k]`` the ``R``
displacement-noise samples the controller saw during that outer step.

The inner controller uses the conditioned analogue signal at full resolution (a rig
controller's high-resolution conditioner/ADC); only the logged channels and the
outer-loop feedback go through the logging ADC's quantisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forcetune.rig import Rig
from forcetune.simulator.plant import PlantModel, U, plant_model


@dataclass(frozen=True, eq=False)
class PidLayout:
    """Where the controller's states sit after the plant's in the closed-loop state.

    Attributes
    ----------
    n_plant : int
    i_int, i_der, i_eprev : int or None
        Integral, filtered derivative and previous error (``None`` if the gain is zero).
    i_delay : list of int
        Delay line, newest (``v[n-1]``) first.
    n : int
        Size of the closed-loop state.
    """

    n_plant: int
    i_int: int | None
    i_der: int | None
    i_eprev: int | None
    i_delay: list[int]
    n: int


def pid_layout(rig: Rig, n_plant: int) -> PidLayout:
    """State layout of the inner controller for ``rig``."""
    c = rig.controller
    i = n_plant
    i_int = i_der = i_eprev = None
    if c.ki:
        i_int, i = i, i + 1
    if c.kd:
        i_der, i_eprev, i = i, i + 1, i + 2
    delay = list(range(i, i + c.transport_delay_samples))
    return PidLayout(n_plant, i_int, i_der, i_eprev, delay, i + len(delay))


@dataclass(frozen=True, eq=False)
class InnerLoop:
    """The closed inner loop at the inner rate: ``z' = a z + b_r r + b_w w``.

    Attributes
    ----------
    a : ndarray, shape (n, n)
    b_r : ndarray, shape (n,)
        Command input (m).
    b_w : ndarray, shape (n,)
        Displacement-noise input of the controller's sample (m).
    outputs : dict of str to ndarray, shape (n,)
        Plant output rows extended to the closed-loop state, plus ``u`` (the valve command
        applied at this inner sample).
    u_feedthrough : (float, float)
        ``u``'s direct dependence on ``(r, w)``; nonzero only without transport delay.
    layout : PidLayout
    """

    a: np.ndarray
    b_r: np.ndarray
    b_w: np.ndarray
    outputs: dict[str, np.ndarray]
    u_feedthrough: tuple[float, float]
    layout: PidLayout


def pid_coefficients(rig: Rig) -> tuple[float, float, float]:
    """``(a_d, b_d, T)``: derivative filter pole, derivative gain per error step, period."""
    c = rig.controller
    t = c.inner_dt
    tf = c.derivative_filter_s
    return tf / (tf + t), c.kd / (tf + t), t


def inner_loop(rig: Rig, plant: PlantModel, phi: np.ndarray, gamma_u: np.ndarray) -> InnerLoop:
    """Close the discrete inner loop around the exactly discretised plant.

    Parameters
    ----------
    rig : Rig
    plant : PlantModel
    phi : ndarray, shape (np, np)
        Plant transition over one inner sample.
    gamma_u : ndarray, shape (np,)
        Plant response to the valve command held over one inner sample.

    Returns
    -------
    InnerLoop
    """
    c = rig.controller
    lay = pid_layout(rig, plant.n)
    n = lay.n
    a_d, b_d, t = pid_coefficients(rig)

    def unit(i: int) -> np.ndarray:
        row = np.zeros(n)
        row[i] = 1.0
        return row

    def ext(row: np.ndarray) -> np.ndarray:
        out = np.zeros(n)
        out[: plant.n] = row
        return out

    # e = r - y - w, as (row over z, coefficient of r, coefficient of w)
    e_z, e_r, e_w = -ext(plant.outputs["meas_x_p"]), 1.0, -1.0
    gain = c.kp + c.ki * t + b_d
    v_z = gain * e_z
    if lay.i_int is not None:
        v_z = v_z + c.ki * unit(lay.i_int)
    if lay.i_der is not None:
        v_z = v_z + a_d * unit(lay.i_der) - b_d * unit(lay.i_eprev)
    v_r, v_w = gain * e_r, gain * e_w
    if lay.i_delay:
        u_z, u_r, u_w = unit(lay.i_delay[-1]), 0.0, 0.0
    else:
        u_z, u_r, u_w = v_z, v_r, v_w

    a = np.zeros((n, n))
    b_r = np.zeros(n)
    b_w = np.zeros(n)
    g = np.zeros(n)
    g[: plant.n] = gamma_u
    a[: plant.n, : plant.n] = phi
    a += np.outer(g, u_z)
    b_r += g * u_r
    b_w += g * u_w
    if lay.i_int is not None:
        a[lay.i_int] = unit(lay.i_int) + t * e_z
        b_r[lay.i_int], b_w[lay.i_int] = t * e_r, t * e_w
    if lay.i_der is not None:
        a[lay.i_der] = a_d * unit(lay.i_der) + b_d * (e_z - unit(lay.i_eprev))
        b_r[lay.i_der], b_w[lay.i_der] = b_d * e_r, b_d * e_w
        a[lay.i_eprev] = e_z
        b_r[lay.i_eprev], b_w[lay.i_eprev] = e_r, e_w
    if lay.i_delay:
        first = lay.i_delay[0]
        a[first] = v_z
        b_r[first], b_w[first] = v_r, v_w
        for newer, older in zip(lay.i_delay[:-1], lay.i_delay[1:], strict=True):
            a[older] = unit(newer)
    outputs = {name: ext(row) for name, row in plant.outputs.items()}
    outputs["u"] = u_z
    return InnerLoop(a, b_r, b_w, outputs, (u_r, u_w), lay)


@dataclass(frozen=True, eq=False)
class LiftedLoop:
    """The inner loop over one outer sample: ``z[k+1] = a z[k] + b_r x_cmd[k] + b_w w[k]``.

    Attributes
    ----------
    a : ndarray, shape (n, n)
    b_r : ndarray, shape (n,)
    b_w : ndarray, shape (n, R)
        Column ``j``: the controller's displacement noise at inner sample ``j`` of the step.
    inner : InnerLoop
    ratio : int
        ``R``, inner samples per outer sample.
    """

    a: np.ndarray
    b_r: np.ndarray
    b_w: np.ndarray
    inner: InnerLoop
    ratio: int

    def output(self, name: str) -> np.ndarray:
        """Row of output ``name`` over the state at an outer sample."""
        return self.inner.outputs[name]

    def frequency_response(self, f_hz: np.ndarray, name: str, sample_rate_hz: float) -> np.ndarray:
        """Response of output ``name`` sampled at the outer rate to ``x_cmd``, at ``f_hz``.

        Parameters
        ----------
        f_hz : ndarray
            Frequencies, Hz, below the outer Nyquist frequency.
        name : str
            Output (``x_p``, ``x_st``, ``f``, ``meas_x_p``, ``u``, ...).
        sample_rate_hz : float
            Outer rate, Hz.

        Returns
        -------
        ndarray of complex, same shape as ``f_hz``
        """
        f_hz = np.atleast_1d(np.asarray(f_hz, dtype=float))
        c = self.output(name)
        d = self.inner.u_feedthrough[0] if name == "u" else 0.0
        eye = np.eye(self.a.shape[0])
        out = np.empty(f_hz.shape, dtype=complex)
        for i, f in enumerate(f_hz):
            z = np.exp(2j * np.pi * f / sample_rate_hz)
            out[i] = c @ np.linalg.solve(z * eye - self.a, self.b_r) + d
        return out


def lift(loop: InnerLoop, ratio: int) -> LiftedLoop:
    """Exact map of ``ratio`` inner samples with the command held constant."""
    n = loop.a.shape[0]
    powers = [np.eye(n)]
    for _ in range(ratio):
        powers.append(loop.a @ powers[-1])
    b_r = sum(powers[i] @ loop.b_r for i in range(ratio))
    b_w = np.column_stack([powers[ratio - 1 - j] @ loop.b_w for j in range(ratio)])
    return LiftedLoop(powers[ratio], b_r, b_w, loop, ratio)


def lifted_loop(rig: Rig, plant: PlantModel | None = None) -> LiftedLoop:
    """The linear rig's inner loop lifted to the outer rate."""
    plant = plant or plant_model(rig)
    phi, gamma0, _ = plant.discretise(rig.controller.inner_dt)
    return lift(inner_loop(rig, plant, phi, gamma0[:, U]), rig.controller.ratio)
