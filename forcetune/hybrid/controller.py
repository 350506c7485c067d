"""The real-time step of a hybrid test: measured ``x_st`` in, interface force ``f_des`` out.

Each outer sample :meth:`HybridStep.step` does what :data:`ORDER` lists, in that order
(every sum left to right over its terms in the order listed, in double precision; the C
header of :mod:`forcetune.hybrid.export` performs the same operations in the same order,
so the two agree bit for bit).

``v_st`` is the second-order backward difference ``(3 x_st[k] - 4 x_st[k-1] + x_st[k-2])
/ (2 dt)`` (error ``dt^2 / 3`` of the third derivative); ``A*``, ``a*``: ``-M^-1 K_i``,
``-M^-1 C_i``, ``M^-1 e_i k_c``, ``M^-1 e_i c_c``, ``-r`` (:mod:`forcetune.hybrid.substructure`);
``D1``, ``D2``: the CR algorithm's gains (:mod:`forcetune.hybrid.integrator`); ``w*``: the
delay compensation (:mod:`forcetune.hybrid.prediction`).  The record's ground
acceleration is read up to ``L`` samples ahead.

The step is linear in its state and inputs; :meth:`HybridStep.state_space` reads its
matrices off the step itself (by stepping unit states), so the stability analysis
(:mod:`forcetune.hybrid.coupled`) is of exactly what runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.hybrid.integrator import CITATION, CRIntegrator
from forcetune.hybrid.prediction import (
    ForceWeights,
    current_force,
    interpolated_delay,
    lagrange_extrapolation,
    model_prediction,
)
from forcetune.hybrid.substructure import NumericalSubstructure

#: What the step does, in order.
ORDER = """\
    v_st   = d0 x_st + d1 x_st[k-1] + d2 x_st[k-2]                 rate of the measured x_st
    a_r    = sum_j Ax_rj x_j + sum_j Av_rj v_j + ax_r x_st + av_r v_st + ag_r a_g[k]
                                                                    the substructure's acceleration
    f_int  = k_c (x_i - x_st) + c_c (v_i - v_st) - m_e a_g[k]       the interface force now
    f_des  = sum wx_j x_j + sum wv_j v_j + wxs x_st + wvs v_st + wi f_int
             + sum wd_j f_des[k-1-j] + sum wf_j f_int[k-1-j] + sum wg_j a_g[k+j]
                                                                    the force to command
    x_r   <- (x_r + dt v_r) + sum_j D2_rj a_j                       CR step (dt^2 alpha)
    v_r   <- v_r + sum_j D1_rj a_j                                  CR step (dt alpha)
    shift the histories of x_st, f_des and f_int
"""

#: Delay compensation methods.
COMPENSATIONS = ("model", "extrapolation", "off")

FORMAT = "forcetune.hybrid_step/1"


@dataclass(frozen=True)
class Compensation:
    """How the force path's delay is compensated.

    Attributes
    ----------
    method : {"model", "extrapolation", "off"}
        ``model``: the interface force predicted from the models' state
        (:func:`~forcetune.hybrid.prediction.model_prediction`); ``extrapolation``: the
        cubic through its last four samples; ``off``: the force of this sample.
    delay_s : float
        The force path's delay (the compensator's designed delay), s.
    added_delay_s : float
        Of that delay, how much is left uncompensated (the horizon is
        ``delay_s - added_delay_s``; beyond ``delay_s`` the force is delayed), s.  0 in a
        test; a sweep of it checks the stability prediction.
    """

    method: str = "model"
    delay_s: float = 0.0
    added_delay_s: float = 0.0

    def __post_init__(self) -> None:
        if self.method not in COMPENSATIONS:
            raise ValueError(f"unknown delay compensation {self.method!r}")
        for name in ("delay_s", "added_delay_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a non-negative time, got {v!r}")

    @property
    def horizon_s(self) -> float:
        """How far ahead the force is predicted, s (negative: delayed)."""
        base = self.delay_s if self.method != "off" else 0.0
        return base - self.added_delay_s

    def describe(self) -> str:
        """One line for people."""
        h = self.horizon_s
        if self.method == "off" or self.delay_s == 0.0:
            text = "none (the interface force of the sample)"
        elif self.method == "model":
            text = (
                f"interface force predicted {1e3 * max(h, 0.0):.3g} ms ahead from the models' state"
            )
        else:
            text = f"interface force extrapolated {1e3 * max(h, 0.0):.3g} ms ahead (cubic)"
        if self.added_delay_s:
            text += f", {1e3 * self.added_delay_s:.3g} ms of the loop's delay left in (added delay)"
        return text


@dataclass(frozen=True, eq=False)
class HybridStep:
    """Everything the real-time step needs: the coefficients of :meth:`step`.

    Attributes
    ----------
    dt : float
        Step, s.
    n : int
        Numerical DOFs.
    interface : int
        The interface DOF (0-based).
    k_c, c_c : float
        Coupling stiffness (N/m) and damping (N s/m).
    effective_mass : float
        Mass of the effective force on the physical DOF, kg.
    rate : ndarray, shape (3,)
        ``d0, d1, d2`` of the ``x_st`` rate (1/s).
    acc_x, acc_v : ndarray, shape (n, n)
        ``-M^-1 K_i`` (1/s^2), ``-M^-1 C_i`` (1/s).
    acc_x_st, acc_v_st, acc_a_g : ndarray, shape (n,)
    vel_gain, disp_gain : ndarray, shape (n, n)
        ``dt alpha`` (s), ``dt^2 alpha`` (s^2).
    weights : ForceWeights
    compensation : Compensation
    substructure : NumericalSubstructure
    physical : (float, float, float)
        The physical DOF's ``m_st, c_st, k_st`` the prediction assumes.
    """

    dt: float
    n: int
    interface: int
    k_c: float
    c_c: float
    effective_mass: float
    rate: np.ndarray
    acc_x: np.ndarray
    acc_v: np.ndarray
    acc_x_st: np.ndarray
    acc_v_st: np.ndarray
    acc_a_g: np.ndarray
    vel_gain: np.ndarray
    disp_gain: np.ndarray
    weights: ForceWeights
    compensation: Compensation
    substructure: NumericalSubstructure
    physical: tuple[float, float, float]
    _lists: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def history(self) -> tuple[int, int, int]:
        """``(D, J, L)`` (:attr:`ForceWeights.history`)."""
        return self.weights.history

    @property
    def lookahead(self) -> int:
        """Samples of the ground acceleration read ahead of the current one (``L``)."""
        return self.history[2]

    @property
    def state_size(self) -> int:
        """Numbers in the step's state: ``x, v`` (2n), two past ``x_st``, ``D`` past
        ``f_des`` and ``J`` past ``f_int``."""
        d, j, _ = self.history
        return 2 * self.n + 2 + d + j

    def new_state(self) -> list[float]:
        """The state at rest: ``[x (n), v (n), x_st[k-1], x_st[k-2], f_des past (D),
        f_int past (J)]``."""
        return [0.0] * self.state_size

    def _coefficient_lists(self) -> dict[str, Any]:
        if not self._lists:
            w = self.weights
            self._lists.update(
                rate=[float(v) for v in self.rate],
                acc=[
                    [float(v) for v in (*self.acc_x[r], *self.acc_v[r])]
                    + [float(self.acc_x_st[r]), float(self.acc_v_st[r]), float(self.acc_a_g[r])]
                    for r in range(self.n)
                ],
                force=[float(v) for v in (*w.x, *w.v, w.x_st, w.v_st, w.f_int)],
                past_f_des=[float(v) for v in w.f_des_past],
                past_f_int=[float(v) for v in w.f_int_past],
                ground=[float(v) for v in w.a_g],
                d2=[[float(v) for v in row] for row in self.disp_gain],
                d1=[[float(v) for v in row] for row in self.vel_gain],
            )
        return self._lists

    def step(self, state: list[float], x_st: float, a_g: list[float]) -> tuple[float, float]:
        """Advance one sample (in place).

        Parameters
        ----------
        state : list of float
            :meth:`new_state`'s layout; updated.
        x_st : float
            Measured structure displacement of this sample, m.
        a_g : list of float
            Ground acceleration from this sample on, at least ``L + 1`` values, m/s^2.

        Returns
        -------
        f_des, f_int : float
            The force to command and the interface force of this sample, N.
        """
        c = self._coefficient_lists()
        n, i = self.n, self.interface
        d, j_past, _big_l = self.history
        d0, d1, d2 = c["rate"]
        v_st = d0 * x_st + d1 * state[2 * n] + d2 * state[2 * n + 1]
        ag0 = a_g[0]
        two_n = 2 * n
        acc = []
        for row in c["acc"]:
            s = row[0] * state[0]
            for j in range(1, two_n):
                s += row[j] * state[j]
            s += row[two_n] * x_st
            s += row[two_n + 1] * v_st
            s += row[two_n + 2] * ag0
            acc.append(s)
        f_int = self.k_c * (state[i] - x_st) + self.c_c * (state[n + i] - v_st)
        f_int = f_int - self.effective_mass * ag0
        fw = c["force"]
        s = fw[0] * state[0]
        for j in range(1, two_n):
            s += fw[j] * state[j]
        s += fw[two_n] * x_st
        s += fw[two_n + 1] * v_st
        s += fw[two_n + 2] * f_int
        o = two_n + 2
        for j, w in enumerate(c["past_f_des"]):
            s += w * state[o + j]
        o += d
        for j, w in enumerate(c["past_f_int"]):
            s += w * state[o + j]
        for j, w in enumerate(c["ground"]):
            s += w * a_g[j]
        f_des = s
        dt = self.dt
        x_new = []
        v_new = []
        for r in range(n):
            row2, row1 = c["d2"][r], c["d1"][r]
            xs = state[r] + dt * state[n + r]
            vs = state[n + r]
            for j in range(n):
                xs += row2[j] * acc[j]
                vs += row1[j] * acc[j]
            x_new.append(xs)
            v_new.append(vs)
        state[:n] = x_new
        state[n:two_n] = v_new
        state[two_n + 1] = state[two_n]
        state[two_n] = x_st
        o = two_n + 2
        if d:
            state[o + 1 : o + d] = state[o : o + d - 1]
            state[o] = f_des
        o += d
        if j_past:
            state[o + 1 : o + j_past] = state[o : o + j_past - 1]
            state[o] = f_int
        return f_des, f_int

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The step as ``s[k+1] = a s[k] + b x_st[k]``, ``f_des[k] = c s[k] + d x_st[k]``
        (ground acceleration zero), read off :meth:`step` with unit states and inputs.

        Returns
        -------
        a : ndarray, shape (S, S)
        b, c : ndarray, shape (S,)
        d : float
        """
        size = self.state_size
        zero = [0.0] * (self.lookahead + 1)
        a = np.zeros((size, size))
        c = np.zeros(size)
        for j in range(size):
            s = [0.0] * size
            s[j] = 1.0
            c[j], _ = self.step(s, 0.0, zero)
            a[:, j] = s
        s = [0.0] * size
        d, _ = self.step(s, 1.0, zero)
        return a, np.array(s), c, float(d)

    @classmethod
    def from_dict(cls, d: dict[str, Any], substructure: NumericalSubstructure,
                  source: str = "integrator") -> HybridStep:  # fmt: skip
        """The step a ``forcetune.hybrid_step/1`` file holds, coefficient for coefficient
        (JSON numbers read back as the doubles written), for ``substructure``.

        Raises
        ------
        InputError
            Another format, a missing or malformed entry, or another substructure's step.
        """
        from forcetune.errors import InputError
        from forcetune.fileio import json_array, json_number

        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise InputError(f"{source}: not a {FORMAT} file")
        try:
            n = int(d["dofs"])
            if n != substructure.n or int(d["interface_dof"]) != substructure.interface + 1:
                raise InputError(
                    f"{source}: a step of {n} DOFs at interface DOF {d['interface_dof']}, not"
                    f" of {substructure.name} ({substructure.n} DOFs)"
                )
            w = d["weights"]
            comp = d["compensation"]
            weights = ForceWeights(
                json_array(w, "x"), json_array(w, "v"), json_number(w, "x_st"),
                json_number(w, "v_st"), json_number(w, "f_int"),
                json_array(w, "f_des_past").reshape(-1),
                json_array(w, "f_int_past").reshape(-1),
                json_array(w, "a_g"),
            )  # fmt: skip
            phys = d["physical"]
            step = cls(
                dt=json_number(d, "dt_s"),
                n=n,
                interface=int(d["interface_dof"]) - 1,
                k_c=json_number(d, "coupling_stiffness_N_per_m"),
                c_c=json_number(d, "coupling_damping_N_s_per_m"),
                effective_mass=json_number(d, "effective_mass_kg"),
                rate=json_array(d, "rate"),
                acc_x=json_array(d, "acc_x").reshape(n, n),
                acc_v=json_array(d, "acc_v").reshape(n, n),
                acc_x_st=json_array(d, "acc_x_st"),
                acc_v_st=json_array(d, "acc_v_st"),
                acc_a_g=json_array(d, "acc_a_g"),
                vel_gain=json_array(d, "vel_gain").reshape(n, n),
                disp_gain=json_array(d, "disp_gain").reshape(n, n),
                weights=weights,
                compensation=Compensation(
                    comp["method"], float(comp["delay_s"]), float(comp["added_delay_s"])
                ),
                substructure=substructure,
                physical=(float(phys["m_st"]), float(phys["c_st"]), float(phys["k_st"])),
            )
        except KeyError as exc:
            raise InputError(f"{source}: missing key {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise InputError(f"{source}: invalid value ({exc})") from None
        if weights.x.size != n or weights.v.size != n or step.rate.size != 3:
            raise InputError(f"{source}: the weights do not match {n} DOFs")
        arrays = [step.acc_x, step.acc_v, step.vel_gain, step.disp_gain, weights.a_g]
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise InputError(f"{source}: a coefficient is not finite")
        return step

    def with_compensation(self, compensation: Compensation) -> HybridStep:
        """The same step with another delay compensation."""
        return hybrid_step(self.substructure, self.physical, self.effective_mass, self.dt,
                           compensation)  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        """The step's coefficients, JSON-ready (``forcetune.hybrid_step/1``)."""
        d, j, big_l = self.history
        w = self.weights
        return {
            "format": FORMAT,
            "integrator": "CR (Chen & Ricles), explicit, unconditionally stable",
            "citation": CITATION,
            "sample_rate_hz": 1.0 / self.dt,
            "dt_s": self.dt,
            "dofs": self.n,
            "labels": list(self.substructure.labels),
            "interface_dof": self.interface + 1,
            "coupling_stiffness_N_per_m": self.k_c,
            "coupling_damping_N_s_per_m": self.c_c,
            "effective_mass_kg": self.effective_mass,
            "physical": dict(zip(("m_st", "c_st", "k_st"), self.physical, strict=True)),
            "compensation": {
                "method": self.compensation.method,
                "delay_s": self.compensation.delay_s,
                "added_delay_s": self.compensation.added_delay_s,
                "horizon_s": self.compensation.horizon_s,
                "description": self.compensation.describe(),
            },
            "state": {
                "size": self.state_size,
                "layout": [
                    "x (n, m)",
                    "v (n, m/s)",
                    "x_st[k-1] (m)",
                    "x_st[k-2] (m)",
                    f"f_des[k-1..k-{d}] (N)",
                    f"f_int[k-1..k-{j}] (N)",
                ],
                "past_f_des": d,
                "past_f_int": j,
            },
            "lookahead_samples": big_l,
            "rate": self.rate.tolist(),
            "acc_x": self.acc_x.tolist(),
            "acc_v": self.acc_v.tolist(),
            "acc_x_st": self.acc_x_st.tolist(),
            "acc_v_st": self.acc_v_st.tolist(),
            "acc_a_g": self.acc_a_g.tolist(),
            "disp_gain": self.disp_gain.tolist(),
            "vel_gain": self.vel_gain.tolist(),
            "weights": {
                "x": w.x.tolist(),
                "v": w.v.tolist(),
                "x_st": w.x_st,
                "v_st": w.v_st,
                "f_int": w.f_int,
                "f_des_past": w.f_des_past.tolist(),
                "f_int_past": w.f_int_past.tolist(),
                "a_g": w.a_g.tolist(),
            },
            "order": ORDER,
        }


def force_weights(
    sub: NumericalSubstructure,
    physical: tuple[float, float, float],
    effective_mass: float,
    dt: float,
    compensation: Compensation,
) -> ForceWeights:
    """The delay compensation's weights (:mod:`forcetune.hybrid.prediction`)."""
    n, h = sub.n, compensation.horizon_s
    if h < 0:
        return interpolated_delay(n, -h, dt)
    if h == 0:
        return current_force(n)
    if compensation.method == "extrapolation":
        return lagrange_extrapolation(n, h, dt)
    return model_prediction(sub, physical, effective_mass, dt, h, compensation.delay_s)


def hybrid_step(
    sub: NumericalSubstructure,
    physical: tuple[float, float, float],
    effective_mass: float,
    dt: float,
    compensation: Compensation | None = None,
) -> HybridStep:
    """The real-time step of ``sub`` at step ``dt`` (s).

    Parameters
    ----------
    sub : NumericalSubstructure
    physical : (float, float, float)
        ``m_st`` (kg), ``c_st`` (N s/m), ``k_st`` (N/m): the physical DOF as identified
        (used by the delay compensation only).
    effective_mass : float
        Mass of the effective force ``-m a_g`` on the physical DOF, kg.
    dt : float
    compensation : Compensation, optional
        Default: none.
    """
    compensation = compensation or Compensation("off")
    integ = CRIntegrator.of(sub.mass, sub.damping, sub.stiffness, dt)
    m_inv, i = integ.m_inv, sub.interface
    return HybridStep(
        dt=float(dt),
        n=sub.n,
        interface=i,
        k_c=sub.coupling_stiffness,
        c_c=sub.coupling_damping,
        effective_mass=float(effective_mass),
        rate=np.array([3.0, -4.0, 1.0]) / (2.0 * dt),
        acc_x=-m_inv @ sub.stiffness,
        acc_v=-m_inv @ sub.damping,
        acc_x_st=m_inv[:, i] * sub.coupling_stiffness,
        acc_v_st=m_inv[:, i] * sub.coupling_damping,
        acc_a_g=-sub.influence.copy(),
        vel_gain=integ.velocity_gain,
        disp_gain=integ.displacement_gain,
        weights=force_weights(sub, physical, effective_mass, dt, compensation),
        compensation=compensation,
        substructure=sub,
        physical=tuple(float(v) for v in physical),
    )
