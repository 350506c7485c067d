"""Nonlinear mode: orifice flow, spool saturation, seal friction and end stops.

Integration scheme (exponential Adams-Bashforth 2, "ETD2" of Cox & Matthews 2002)
------------------------------------------------------------------------------------
The plant is split into its linear part ``A x + B u`` (the model of
:mod:`forcetune.simulator.plant`, with the viscous seal friction and, while the piston
is on an end stop, the stop's contact stiffness and damping) and a residual ``N(x)``:

- flow ``q = gamma2 x_v* phi(1 - sign(x_v) P / P_s) - gamma2 x_v`` into the pressure
  equation, with ``x_v*`` the spool clipped to its travel and ``phi(r) = sqrt(r)`` (the
  orifice law), blended C1 into laminar flow ``phi(r) = r (3 - r/r_t) / (2 sqrt(r_t))``
  below ``r_t =`` :data:`LAMINAR_RATIO` so its slope stays finite at stall, and 0 for
  ``r <= 0``;
- force ``F = -F_c tanh(v_p / v_s)`` (the Coulomb part of the seal friction).

Over a step ``h`` the valve command ``u`` is constant (the controller's zero-order hold)
and ``N`` is extrapolated linearly from its last two values::

    x[n+1] = Phi x[n] + G0 (B_u u + N[n]) + G1 (N[n] - N[n-1]) h / h_prev

with ``Phi = exp(A h)``, ``G0`` and ``G1`` the exact responses to a constant and to a
ramp input.  So the stiff linear dynamics (oil column ~490 Hz, end-stop contact at
~800 Hz, the spool) are integrated exactly whatever the step, and the scheme is second
order in the residual, which is smooth except at spool and end-stop contacts (first
order there).  The end stops switch between three exactly discretised linear models
(free, on the upper stop, on the lower stop) at the start of each step.  The spool stops
at its travel limit (the state is clipped after each step) and the valve command at
``+-limits.valve``.

Step size.  The residual is explicit, so its slopes must be resolved: AB2 is stable for
``|lambda h| < 1`` on the negative real axis, and the step keeps ``|lambda h| <=``
:data:`STABLE_STEP`.  The base step (:func:`default_substeps` per inner sample; one for the
paper rigs) covers the friction's largest slope ``F_c / (v_s m_p)`` and the orifice at
zero load.  The orifice's pressure slope ``(2 kappa / (A_p L)) gamma2 |x_v*| phi'(r) / P_s``
grows without bound as the load pressure nears the supply pressure (stall: against an end
stop or a very stiff load), so each inner sample whose slope needs it is divided further
(up to :data:`MAX_SUBSTEPS`).  ``tests/test_simulator_nonlinear.py`` checks the
convergence with the step size and the static balance at stall.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from forcetune.compensator import CompensatorFilter
from forcetune.errors import InputError
from forcetune.rig import Rig
from forcetune.simulator.force_command import GIVEN_FORCE, ForceCommand
from forcetune.simulator.inner_loop import pid_coefficients
from forcetune.simulator.plant import DP, V_P, X_P, X_V, F, Q, U, plant_model
from forcetune.simulator.sensors import ScalarAdc, SensorNoise
from forcetune.simulator.trajectory import OUTPUTS, Trajectory

# The integration loop indexes the state with literals (faster than globals); check them.
assert (X_P, V_P, DP, X_V) == (0, 1, 2, 3)

#: Largest |lambda h| allowed for the explicit residual terms when choosing substeps.
STABLE_STEP = 0.5

#: Pressure-drop ratio ``1 - sign(x_v) P / P_s`` below which the orifice flow is laminar.
LAMINAR_RATIO = 1e-3

#: Most integration steps per inner sample.
MAX_SUBSTEPS = 256


def orifice_factor(r: float) -> tuple[float, float]:
    """``phi(r)`` and ``phi'(r)``: the orifice law's pressure factor and its slope.

    ``sqrt(r)`` above :data:`LAMINAR_RATIO`, the C1 laminar blend below it, 0 at and below 0
    (no flow back through the valve; the slope is then that at 0).
    """
    rt = LAMINAR_RATIO
    if r >= rt:
        root = math.sqrt(r)
        return root, 0.5 / root
    srt = math.sqrt(rt)
    if r > 0.0:
        return r * (3.0 - r / rt) / (2.0 * srt), (3.0 - 2.0 * r / rt) / (2.0 * srt)
    return 0.0, 1.5 / srt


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
        Base integration steps per inner sample.
    step_s : float
        Base integration step, s.
    refined : int
        Inner samples that were divided further (orifice near stall).
    max_substeps : int
        Most steps taken in one inner sample.
    """

    substeps: int
    step_s: float
    refined: int = 0
    max_substeps: int = 0

    def describe(self) -> str:
        """One line for the log's metadata."""
        text = (
            f"exponential AB2 (ETD2), exact linear part, step {self.step_s * 1e6:.4g} us"
            f" ({self.substeps} per inner sample)"
        )
        if self.refined:
            text += (
                f"; {self.refined} inner samples near stall refined to up to"
                f" {self.max_substeps} steps"
            )
        return text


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
    command: ForceCommand = GIVEN_FORCE,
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
    command : ForceCommand
        Force mode: what sets ``f_des`` each sample from the drive sample and the
        measured signals (:mod:`forcetune.simulator.force_command`; by default the drive
        is ``f_des``).

    Returns
    -------
    Trajectory, Integrator
    """
    runner = NonlinearRun(rig, mode, compensator, substeps, command)
    (traj,) = runner.pieces([(drive, noise)])
    return traj, runner.integrator


class NonlinearRun:
    """A nonlinear run integrated a piece at a time (:meth:`pieces`): the plant, the
    controller, the delay line and the integrator's history carry over between pieces,
    so the pieces together are the run of :func:`run`, bit for bit.

    Parameters
    ----------
    rig : Rig
    mode : {"position", "force"}
    compensator : CompensatorFilter, optional
        Force mode's outer loop.
    substeps : int, optional
        Integration steps per inner sample (default :func:`default_substeps`).
    command : ForceCommand
        Force mode: what sets ``f_des`` each sample (see :func:`run`).

    Raises
    ------
    InputError
        If the integrator would need more than :data:`MAX_SUBSTEPS` steps per inner sample.
    """

    def __init__(
        self,
        rig: Rig,
        mode: str,
        compensator: CompensatorFilter | None = None,
        substeps: int | None = None,
        command: ForceCommand = GIVEN_FORCE,
    ):
        ctl, act, nl = rig.controller, rig.actuator, rig.nonlinear
        base = substeps or default_substeps(rig)
        if base < 1:
            raise InputError(f"substeps must be at least 1, got {base}")
        if base > MAX_SUBSTEPS:
            v_min = (
                rig.actuator.friction_coulomb
                * ctl.inner_dt
                / (STABLE_STEP * MAX_SUBSTEPS * act.m_p)
            )
            raise InputError(
                f"rig {rig.name}: the nonlinear integrator would need {base} steps per inner"
                f" sample (more than {MAX_SUBSTEPS}); [nonlinear] friction_velocity_m_per_s ="
                f" {nl.friction_velocity!r} is too sharp for the friction_coulomb_n ="
                f" {act.friction_coulomb!r} on a {act.m_p!r} kg piston (use >= {v_min:.2g})"
            )
        self.rig, self.mode, self.compensator, self.base = rig, mode, compensator, base
        self.command = command
        self.refined = 0
        self.max_substeps = base

    @property
    def integrator(self) -> Integrator:
        """What the run used so far."""
        rig, base = self.rig, self.base
        refined = self.refined
        return Integrator(
            base, rig.controller.inner_dt / base, refined, self.max_substeps if refined else 0
        )

    def pieces(self, pieces) -> Iterator[Trajectory]:
        """Integrate the run a piece at a time.

        Parameters
        ----------
        pieces : iterable of (ndarray, SensorNoise)
            The drive and noise of consecutive pieces of the run.

        Yields
        ------
        Trajectory
            Of each piece; ``stopped_at`` counts from the run's first sample.  After the
            piece in which the interlock tripped (it ends at that sample), nothing more.
        """
        rig, mode, compensator, base = self.rig, self.mode, self.compensator, self.base
        ctl, act, valve, nl = rig.controller, rig.actuator, rig.servovalve, rig.nonlinear
        cache: dict[int, list[np.ndarray]] = {}

        def matrices(m: int) -> list[np.ndarray]:
            if m not in cache:
                cache[m] = _region_matrices(rig, ctl.inner_dt / m)[0]
            return cache[m]

        m_free, m_hi, m_lo = matrices(base)
        plant = plant_model(rig)
        ns = plant.n
        rows = np.vstack([plant.outputs[name] if name != "u" else np.zeros(ns) for name in OUTPUTS])
        i_meas = int(np.argmax(plant.outputs["meas_x_p"]))
        row_xst = plant.outputs["meas_x_st"]
        row_f = plant.outputs["meas_f"]

        kp, ki = ctl.kp, ctl.ki
        a_d, b_d, t = pid_coefficients(rig)
        has_d = ctl.kd != 0.0
        d = ctl.transport_delay_samples
        line = [0.0] * d
        pos = 0
        integ = der = e_prev = 0.0
        v_lim = rig.limits.valve
        clip = nl.spool_saturation
        k_v = valve.k_v
        u_spool = valve.spool_limit / k_v  # command that asks for the full spool travel
        u_check = min(v_lim, u_spool)
        spool = valve.spool_limit if nl.spool_saturation else math.inf
        g2, p_s = valve.gamma2, valve.supply_pressure
        orifice = nl.orifice
        # |lambda h| of the orifice's pressure slope per unit |x_v*| phi'(r), at the base step
        c_oil = 2.0 * act.kappa / (act.a_p * act.half_stroke)
        k_lam = c_oil * g2 / p_s * ctl.inner_dt / base
        factor = orifice_factor
        f_c = act.friction_coulomb if nl.friction else 0.0
        v_s = nl.friction_velocity
        stops = nl.end_stops
        half = act.half_stroke
        ratio = ctl.ratio
        stroke = rig.limits.stroke
        adc_xp, adc_xst = ScalarAdc(rig.sensors.x_p), ScalarAdc(rig.sensors.x_st)
        adc_f = ScalarAdc(rig.sensors.f)
        force = mode == "force"
        feedback = compensator is not None and compensator.force_feedback
        step = compensator.step if compensator is not None else None
        command = self.command
        measure_f = feedback or command.uses_force
        tanh, ceil = math.tanh, math.ceil

        s = [0.0] * ns
        q_prev = f_prev = 0.0
        m_now = base  # steps per inner sample in use
        scale = 1.0  # h / h_prev for the extrapolation after a change of step
        refined = 0
        m_max = base
        done_before = 0
        for drive, noise in pieces:
            n = drive.size
            y_all = np.zeros((n, len(OUTPUTS)))
            u_log = np.zeros(n)
            valve_peak = np.zeros(n)
            spool_peak = np.zeros(n)
            x_cmd = np.zeros(n)
            f_des = np.zeros(n) if force else None
            w_xp = noise.x_p.tolist()
            w_xst = noise.x_st.tolist()
            w_f = noise.f.tolist()
            drive_l = drive.tolist()
            stopped = None
            with np.errstate(over="ignore", invalid="ignore"):
                for k in range(n):
                    sv = np.array(s)
                    y_all[k] = rows @ sv
                    w_k = w_xp[k]
                    xp_meas = adc_xp(s[i_meas] + w_k[0])
                    if force:
                        xst = adc_xst(float(row_xst @ sv) + w_xst[k])
                        fm = adc_f(float(row_f @ sv) + w_f[k]) if measure_f else 0.0
                        fd = command(drive_l[k], xst, fm)
                        f_des[k] = fd
                        r = step(fd, xst, fm)
                    else:
                        r = drive_l[k]
                    x_cmd[k] = r
                    if not abs(xp_meas) <= stroke:
                        stopped = k
                    v_pk = s_pk = 0.0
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
                        au = u if u >= 0.0 else -u
                        if au >= u_check:
                            applied = au
                            if au > v_lim:
                                if au > v_pk:
                                    v_pk = au
                                if clip:
                                    u = v_lim if u > 0.0 else -v_lim
                                    applied = v_lim
                            # the spool is driven to its travel: record what the controller
                            # asked for
                            if applied >= u_spool and k_v * au > s_pk:
                                s_pk = k_v * au
                        if j == 0:
                            u_log[k] = u
                        m = base
                        if orifice:
                            xv = s[3]
                            axs = xv if xv >= 0.0 else -xv
                            if axs > spool:
                                axs = spool
                            rp = 1.0 - s[2] / p_s if xv >= 0.0 else 1.0 + s[2] / p_s
                            lam = k_lam * axs * factor(rp)[1]
                            if lam > STABLE_STEP:
                                m = min(MAX_SUBSTEPS, base * ceil(lam / STABLE_STEP))
                                refined += 1
                                if m > m_max:
                                    m_max = m
                        if m != m_now:
                            m_free, m_hi, m_lo = matrices(m)
                            scale = m_now / m
                            m_now = m
                        for _ in range(m):
                            xv = s[3]
                            if xv > spool:
                                xs_ = spool
                            elif xv < -spool:
                                xs_ = -spool
                            else:
                                xs_ = xv
                            if orifice:
                                rp = 1.0 - s[2] / p_s if xv >= 0.0 else 1.0 + s[2] / p_s
                                q = g2 * (xs_ * factor(rp)[0] - xv)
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
                            s = mat.dot(
                                [*s, u, q, fr, (q - q_prev) * scale, (fr - f_prev) * scale, 1.0]
                            ).tolist()
                            scale = 1.0
                            q_prev, f_prev = q, fr
                            xv = s[3]
                            if xv > spool:
                                s[3] = spool
                            elif xv < -spool:
                                s[3] = -spool
                        if stopped is not None:
                            break
                    valve_peak[k] = v_pk
                    spool_peak[k] = s_pk
                    if stopped is not None:
                        break
            self.refined, self.max_substeps = refined, m_max
            done = n if stopped is None else stopped + 1
            outputs = {name: y_all[:done, i].copy() for i, name in enumerate(OUTPUTS)}
            outputs["u"] = u_log[:done].copy()
            saturation = {"valve": valve_peak[:done].copy(), "spool": spool_peak[:done].copy()}
            yield Trajectory(
                x_cmd[:done].copy(),
                outputs,
                None if stopped is None else done_before + stopped,
                saturation,
                None if f_des is None else f_des[:done].copy(),
            )
            if stopped is not None:
                return
            done_before += n
