"""The rig model: what the simulator simulates and what the other stages check against.

A :class:`Rig` is a frozen dataclass made of one dataclass per part of the test setup
(:class:`Actuator`, :class:`Servovalve`, :class:`Controller`, :class:`Structure`,
:class:`Compliance`, :class:`Sensors`, :class:`Limits`, :class:`Nonlinear`).  Attribute
names follow ``physics.md`` (``a_p``, ``m_p``, ``kappa``, ``gamma1``, ``gamma2``, ``k_v``,
``tau_v``, ``m_st``, ``c_st``, ``k_st``, ``k_lc``); every value is in SI units.  Rigs are
read from TOML files by :func:`forcetune.rig.load_rig` (see :mod:`forcetune.rig.file` for
the keys and their units).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from forcetune.rig.limits import RigLimits


@dataclass(frozen=True)
class Actuator:
    """Double-ended hydraulic cylinder.

    Attributes
    ----------
    a_p : float
        Piston area ``A_p``, m^2.
    half_stroke : float
        ``L``, half the total stroke (mid-stroke to an end stop), m.
    m_p : float
        Moving mass of piston and rod ``m_p``, kg.
    kappa : float
        Oil bulk modulus, Pa.
    gamma1 : float
        Leakage (flow-pressure) coefficient, m^3/(s Pa).
    friction_coulomb : float
        Coulomb part of the seal friction, N (nonlinear mode only).
    friction_viscous : float
        Viscous part of the seal friction, N s/m (nonlinear mode only, with the Coulomb part).
    """

    a_p: float
    half_stroke: float
    m_p: float
    kappa: float
    gamma1: float
    friction_coulomb: float = 0.0
    friction_viscous: float = 0.0

    @property
    def oil_stiffness(self) -> float:
        """Hydraulic stiffness of the oil column at mid-stroke, ``2 kappa A_p / L``, N/m."""
        return 2.0 * self.kappa * self.a_p / self.half_stroke

    @property
    def oil_column_hz(self) -> float:
        """Oil-column frequency ``sqrt(2 kappa A_p / (L m_p)) / (2 pi)``, Hz."""
        return math.sqrt(self.oil_stiffness / self.m_p) / (2.0 * math.pi)


@dataclass(frozen=True)
class Servovalve:
    """Flow-control servovalve, spool position normalised to +-1 at full flow.

    Attributes
    ----------
    gamma2 : float
        Flow gain: no-load flow at full spool, m^3/s.
    k_v : float
        Spool position per volt of valve command ``K_v``, 1/V.
    bandwidth_hz : float
        Corner of the first-order spool dynamics, Hz (``tau_v = 1 / (2 pi bandwidth_hz)``).
    supply_pressure : float
        Supply pressure ``P_s``, Pa (orifice law in nonlinear mode).
    spool_limit : float
        Largest spool travel, normalised (1 = full-flow position; nonlinear mode).
    """

    gamma2: float
    k_v: float
    bandwidth_hz: float
    supply_pressure: float
    spool_limit: float = 1.0

    @property
    def tau_v(self) -> float:
        """Spool time constant, s."""
        return 1.0 / (2.0 * math.pi * self.bandwidth_hz)


@dataclass(frozen=True)
class Controller:
    """The rig's digital inner loop (PID(F) on ``x_cmd - x_p``) and the outer-loop rate.

    The inner controller runs at ``inner_rate_hz``.  Its output reaches the valve
    ``transport_delay_samples`` inner samples after the displacement it was computed from
    was sampled, and is then held for one inner sample.  In discrete form (backward Euler)::

        u = kp e + ki T sum(e) + D,   D[n] = (Tf D[n-1] + kd (e[n] - e[n-1])) / (Tf + T)

    with ``T = 1 / inner_rate_hz`` and ``Tf = derivative_filter_s``.

    Attributes
    ----------
    inner_rate_hz : float
        Inner-loop (PID) rate, Hz.
    outer_rate_hz : float
        Outer-loop (compensator) and logging rate, Hz; divides ``inner_rate_hz``.
    kp : float
        Proportional gain, V/m.
    ki : float
        Integral gain, V/(m s).
    kd : float
        Derivative gain, V s/m.
    derivative_filter_s : float
        Time constant of the derivative's first-order filter, s (0: none).
    transport_delay_samples : int
        Transport delay from sampling ``x_p`` to the valve, whole inner samples.
    """

    inner_rate_hz: float
    outer_rate_hz: float
    kp: float
    transport_delay_samples: int
    ki: float = 0.0
    kd: float = 0.0
    derivative_filter_s: float = 0.0

    @property
    def ratio(self) -> int:
        """Inner samples per outer sample."""
        return round(self.inner_rate_hz / self.outer_rate_hz)

    @property
    def inner_dt(self) -> float:
        """Inner sample period, s."""
        return 1.0 / self.inner_rate_hz

    @property
    def transport_delay_s(self) -> float:
        """Transport delay, s."""
        return self.transport_delay_samples / self.inner_rate_hz


@dataclass(frozen=True)
class Structure:
    """Single-degree-of-freedom test structure.

    Attributes
    ----------
    m_st : float
        Mass, kg.
    k_st : float
        Stiffness, N/m.
    c_st : float
        Viscous damping, N s/m.
    """

    m_st: float
    k_st: float
    c_st: float

    @property
    def f_n_hz(self) -> float:
        """Natural frequency ``sqrt(k_st / m_st) / (2 pi)``, Hz."""
        return math.sqrt(self.k_st / self.m_st) / (2.0 * math.pi)

    @property
    def zeta(self) -> float:
        """Damping ratio ``c_st / (2 sqrt(k_st m_st))``."""
        return self.c_st / (2.0 * math.sqrt(self.k_st * self.m_st))


@dataclass(frozen=True)
class Compliance:
    """The added compliance between piston and structure.

    Attributes
    ----------
    k_lc : float
        Spring stiffness, N/m.
    """

    k_lc: float


@dataclass(frozen=True)
class Sensor:
    """One measured channel: conditioning filter, white noise, then an ADC.

    Attributes
    ----------
    noise_rms : float
        RMS of white noise added at every sample, in the channel's unit (m, N or Pa).
    adc_bits : int
        ADC resolution, bits.
    adc_range : float
        ADC full scale +-``adc_range``, in the channel's unit.
    filter_hz : float, optional
        Corner of a 2nd-order Butterworth conditioning low-pass, Hz; ``None``: no filter.
    """

    noise_rms: float
    adc_bits: int
    adc_range: float
    filter_hz: float | None = None

    @property
    def quantum(self) -> float:
        """ADC step ``2 adc_range / 2**adc_bits``, channel unit."""
        return 2.0 * self.adc_range / 2.0**self.adc_bits


@dataclass(frozen=True)
class Sensors:
    """The measured channels.

    Attributes
    ----------
    x_p : Sensor
        Piston displacement (LVDT), m; feeds the inner controller and the log.
    x_st : Sensor
        Structure displacement, m; feeds the outer loop and the log.
    f : Sensor
        Load cell, N.
    dp : Sensor, optional
        Differential-pressure transducer, Pa; ``None``: ``dp`` is logged without noise or
        quantisation.
    """

    x_p: Sensor
    x_st: Sensor
    f: Sensor
    dp: Sensor | None = None

    def channels(self) -> dict[str, Sensor]:
        """The configured sensors by signal name."""
        out = {"x_p": self.x_p, "x_st": self.x_st, "f": self.f}
        if self.dp is not None:
            out["dp"] = self.dp
        return out


@dataclass(frozen=True)
class Limits(RigLimits):
    """The rig's limits; usable wherever a :class:`~forcetune.rig.limits.RigLimits` is.

    ``stroke`` (displacement from mid-stroke, m) trips the interlock that stops a run;
    ``force`` (N), ``velocity`` (m/s), the spool travel and ``valve`` (V) are recorded as
    limit events.  :meth:`given` lists the limits an excitation is checked against, so
    ``valve`` is not among them.

    Attributes
    ----------
    valve : float, optional
        Largest valve command, V (the controller's output range).
    """

    valve: float | None = None

    def given(self) -> dict[str, float]:
        """Stroke, velocity, acceleration and force limits that are set, by name."""
        d = asdict(self)
        d.pop("valve")
        return {k: v for k, v in d.items() if v is not None}

    def for_kind(self, kind: str) -> RigLimits:
        """The limits that apply to an excitation of ``kind`` (``position`` or ``force``)."""
        if kind == "force":
            return RigLimits(force=self.force)
        return RigLimits(stroke=self.stroke, velocity=self.velocity, acceleration=self.acceleration)


@dataclass(frozen=True)
class Nonlinear:
    """Which nonlinearities nonlinear mode simulates, and their parameters.

    Attributes
    ----------
    orifice : bool
        Orifice flow law ``Q = gamma2 x_v sqrt((P_s - sign(x_v) P) / P_s)``.
    spool_saturation : bool
        The spool stops at +-``spool_limit`` and the valve command at +-``limits.valve``.
    friction : bool
        Seal friction ``F_c tanh(v_p / friction_velocity) + c_v v_p``.
    end_stops : bool
        Stiff, damped stops at ``x_p = +-half_stroke``.
    friction_velocity : float
        Velocity scale of the smoothed Coulomb friction, m/s.
    end_stop_stiffness : float
        Contact stiffness of the end stops, N/m.
    end_stop_damping : float
        Contact damping of the end stops, N s/m.
    """

    orifice: bool = True
    spool_saturation: bool = True
    friction: bool = True
    end_stops: bool = True
    friction_velocity: float = 0.01
    end_stop_stiffness: float = 5.0e7
    end_stop_damping: float = 1.0e4


@dataclass(frozen=True)
class Rig:
    """A complete test rig.

    Attributes
    ----------
    name : str
    actuator : Actuator
    servovalve : Servovalve
    controller : Controller
    structure : Structure
    compliance : Compliance
    sensors : Sensors
    limits : Limits
    nonlinear : Nonlinear
    description : str
    source : str, optional
        Where the rig was read from (file path, or ``bundled:NAME``).
    text : str, optional
        The file text it was read from (kept so a log's attachment is the very file).
    """

    name: str
    actuator: Actuator
    servovalve: Servovalve
    controller: Controller
    structure: Structure
    compliance: Compliance
    sensors: Sensors
    limits: Limits
    nonlinear: Nonlinear = field(default_factory=Nonlinear)
    description: str = ""
    source: str | None = field(default=None, compare=False)
    text: str | None = field(default=None, compare=False, repr=False)

    @property
    def k_series(self) -> float:
        """Static stiffness the piston sees, ``k_LC k_st / (k_LC + k_st)``, N/m."""
        k_lc, k_st = self.compliance.k_lc, self.structure.k_st
        return k_lc * k_st / (k_lc + k_st)

    @property
    def velocity_gain(self) -> float:
        """No-load piston velocity per volt of valve command, ``gamma2 K_v / A_p``, m/(s V)."""
        return self.servovalve.gamma2 * self.servovalve.k_v / self.actuator.a_p

    def summary(self) -> dict[str, Any]:
        """The numbers that characterise the rig (JSON-ready, SI units)."""
        st, c, act = self.structure, self.controller, self.actuator
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "m_st": st.m_st,
            "c_st": st.c_st,
            "k_st": st.k_st,
            "f_n_hz": st.f_n_hz,
            "zeta": st.zeta,
            "k_lc": self.compliance.k_lc,
            "oil_column_hz": act.oil_column_hz,
            "inner_rate_hz": c.inner_rate_hz,
            "outer_rate_hz": c.outer_rate_hz,
            "kp": c.kp,
            "ki": c.ki,
            "kd": c.kd,
            "transport_delay_s": c.transport_delay_s,
            "stroke_m": self.limits.stroke,
            "force_n": self.limits.force,
        }

    def to_toml(self) -> str:
        """The rig file text: the file it was read from, or one generated from the values."""
        from forcetune.rig.file import dumps_rig, parse_rig

        if self.text is not None:
            try:
                if parse_rig(self.text, self.name) == self:
                    return self.text
            except ValueError:
                pass
        return dumps_rig(self)
