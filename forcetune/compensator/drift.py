"""Rig drift a compensator must survive: what no identification log of today can show.

Between the identification run and the force test (and over a day of testing) a rig
changes.  Inside the inner loop: a servovalve's bandwidth moves with oil temperature and
supply pressure, the transport delay of a digital controller by a sample, the loop gain
with the valve's flow gain.  Behind the spring: the specimen's stiffness and damping move
with amplitude and temperature (and its identified mass is only as good as the fit).
:class:`DriftRanges` holds these ranges; the design is asked to track within its robust
spec on every rig inside them (the *stated* ranges) and to stay stable on every rig inside
:attr:`DriftRanges.stability_factor` times them.

The inner-loop changes act inside the loop, not on its output: with ``IL`` the measured
(unity-feedback) position loop, its open loop is ``L = IL / (1 - IL)``, and a rig that
differs is

    L' = (1 + g) V(s) exp(-s dtau) L,    IL' = L' / (1 + L'),
    V(s) = (1 + s / w_v) / (1 + s / ((1 + dv) w_v))

for a valve of bandwidth ``w_v`` (the rig file's, when one is given).  This reproduces the
simulator's own inner loop with the valve bandwidth, transport delay and gain changed to
within 1-6 % of the change on the bundled rigs (``tests/test_equaliser.py``), without
needing the rig's hydraulics.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from forcetune.errors import InputError

#: Default ranges (fractions; the transport delay in inner samples of the rig).
DEFAULT_VALVE_BANDWIDTH = 0.10
DEFAULT_LOOP_GAIN = 0.03
DEFAULT_DELAY_SAMPLES = 1
DEFAULT_K_ST = 0.01
DEFAULT_M_ST = 0.01
DEFAULT_C_ST = 0.20
DEFAULT_STABILITY_FACTOR = 2.0
#: Transport-delay range without a rig file to give its inner rate, s.
DEFAULT_DELAY_RANGE_S = 1.0 / 4096.0

#: Names of the inner-loop changes, in the order of :meth:`DriftRanges.inner_loop_changes`.
INNER_LOOP_CHANGES = ("valve_bandwidth", "transport_delay", "loop_gain")
#: Names of the structure changes, in the order of :meth:`DriftRanges.structure_changes`.
STRUCTURE_CHANGES = ("m_st", "k_st", "c_st")


@dataclass(frozen=True)
class DriftRanges:
    """Ranges (uniform, +- each) of the rig changes a design must survive.

    Attributes
    ----------
    valve_bandwidth : float
        Relative change of the servovalve bandwidth (0.10: +-10 %).
    transport_delay_s : float or None
        Change of the transport delay inside the inner loop, s (None: one inner sample of
        the rig, see :func:`resolve_drift`).
    loop_gain : float
        Relative change of the inner loop's gain (0.03: +-3 %).
    k_st, m_st, c_st : float
        Relative changes of the structure's stiffness, mass and damping.
    k_lc : float
        Relative change of the added compliance.
    valve_hz : float or None
        Valve bandwidth the change is applied to, Hz (None: the rig's, see
        :func:`resolve_drift`).
    valve_source : str
        Where ``valve_hz`` came from (for people).
    stability_factor : float
        The design stays stable on rigs within this many times the ranges.
    """

    valve_bandwidth: float = DEFAULT_VALVE_BANDWIDTH
    transport_delay_s: float | None = None
    loop_gain: float = DEFAULT_LOOP_GAIN
    k_st: float = DEFAULT_K_ST
    m_st: float = DEFAULT_M_ST
    c_st: float = DEFAULT_C_ST
    k_lc: float = 0.0
    valve_hz: float | None = None
    valve_source: str = "given"
    stability_factor: float = DEFAULT_STABILITY_FACTOR

    def __post_init__(self) -> None:
        names = ["valve_bandwidth", "loop_gain", "k_st", "m_st", "c_st", "k_lc"]
        if self.transport_delay_s is not None:
            names.append("transport_delay_s")
        for name in names:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f"drift range {name} must be a non-negative number, got {v!r}")
        f = self.stability_factor
        if not (math.isfinite(f) and 1.0 <= f <= 5.0):
            raise InputError(f"stability factor must be between 1 and 5, got {f!r}")
        for name in ("valve_bandwidth", "loop_gain", "k_st", "m_st", "c_st", "k_lc"):
            if f * getattr(self, name) >= 1.0:
                raise InputError(
                    f"drift range {name} = {getattr(self, name):g} times the stability factor"
                    f" {f:g} reaches 100 %: not a rig drifting between runs"
                )
        if self.transport_delay_s is not None and f * self.transport_delay_s > 0.02:
            raise InputError(
                f"a transport delay drift of {self.transport_delay_s:g} s (times {f:g}) is not a"
                " rig changing between runs (at most 20 ms in all)"
            )
        if self.valve_hz is not None and not (
            isinstance(self.valve_hz, int | float) and math.isfinite(self.valve_hz)
            and self.valve_hz > 0
        ):  # fmt: skip
            raise InputError(f"valve bandwidth must be positive, got {self.valve_hz!r} Hz")

    @property
    def resolved(self) -> bool:
        """Every range is a number (the transport delay and the valve bandwidth given)."""
        return self.transport_delay_s is not None and self.valve_hz is not None

    @property
    def inner_loop_scale(self) -> np.ndarray:
        """``(dv, dtau, g)`` at the ends of the ranges."""
        tau = (
            self.transport_delay_s if self.transport_delay_s is not None else DEFAULT_DELAY_RANGE_S
        )
        return np.array([self.valve_bandwidth, tau, self.loop_gain])

    @property
    def structure_scale(self) -> np.ndarray:
        """``(dm, dk, dc)`` at the ends of the ranges (relative)."""
        return np.array([self.m_st, self.k_st, self.c_st])

    @property
    def none(self) -> bool:
        """All ranges are zero."""
        return not (np.any(self.inner_loop_scale) or np.any(self.structure_scale) or self.k_lc)

    def inner_loop_corners(self, factor: float = 1.0) -> np.ndarray:
        """Corners of the inner-loop ranges (times ``factor``), shape (C, 3); C = 0 to 8."""
        return _corners(self.inner_loop_scale * factor)

    def structure_corners(self, factor: float = 1.0) -> np.ndarray:
        """Corners of the structure ranges (times ``factor``), shape (C, 3); C = 0 to 8."""
        return _corners(self.structure_scale * factor)

    def draw(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` uniform draws: inner-loop changes (n, 3) and structure changes (n, 3)."""
        u = rng.uniform(-1.0, 1.0, (n, 6))
        return u[:, :3] * self.inner_loop_scale, u[:, 3:] * self.structure_scale

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "valve_bandwidth": self.valve_bandwidth,
            "transport_delay_s": self.transport_delay_s,
            "loop_gain": self.loop_gain,
            "k_st": self.k_st,
            "m_st": self.m_st,
            "c_st": self.c_st,
            "k_lc": self.k_lc,
            "valve_hz": self.valve_hz,
            "valve_source": self.valve_source,
            "stability_factor": self.stability_factor,
        }

    def describe(self) -> str:
        """One line for people."""
        of = "" if self.valve_hz is None else f" (of {self.valve_hz:.3g} Hz)"
        parts = [
            f"valve bandwidth +-{100 * self.valve_bandwidth:g} %{of}",
            f"transport delay +-{1e3 * self.inner_loop_scale[1]:.3g} ms",
            f"loop gain +-{100 * self.loop_gain:g} %",
        ]
        if np.any(self.structure_scale):
            parts.append(
                f"structure k_st +-{100 * self.k_st:g} %, m_st +-{100 * self.m_st:g} %,"
                f" c_st +-{100 * self.c_st:g} %"
            )
        if self.k_lc:
            parts.append(f"k_LC +-{100 * self.k_lc:g} %")
        return ", ".join(parts)


def resolve_drift(
    drift: DriftRanges,
    inner_rate_hz: float | None,
    rig_valve_hz: float | None,
    rig_name: str | None,
    inner_loop_params: dict[str, float] | None,
    band_top_hz: float,
) -> DriftRanges:
    """``drift`` with its transport-delay range and valve bandwidth filled in.

    The delay range defaults to one inner sample of the rig (``1 / inner_rate_hz``; 1/4096 s
    without a rig file).  The valve bandwidth is the one given, else the rig file's
    servovalve, else inferred from the inner-loop model: a position loop around an
    integrating actuator with a first-order valve closes as
    ``1 / (1 + 2 zeta s / w_n + s^2 / w_n^2)`` with ``w_v = 2 zeta w_n``; without such a
    factor, four times the band's top.
    """
    import dataclasses

    tau = drift.transport_delay_s
    if tau is None:
        tau = 1.0 / inner_rate_hz if inner_rate_hz else DEFAULT_DELAY_RANGE_S
    valve, source = drift.valve_hz, drift.valve_source
    if valve is None and rig_valve_hz is not None:
        valve, source = float(rig_valve_hz), f"rig {rig_name}"
    params = inner_loop_params or {}
    if valve is None and "lowpass2.f_c_hz" in params:
        valve = 2 * params["lowpass2.zeta"] * params["lowpass2.f_c_hz"]
        source = "inferred from the inner loop's second-order factor (2 zeta f_c)"
    if valve is None or not (math.isfinite(valve) and valve > 0):
        valve, source = 4.0 * band_top_hz, "assumed: four times the band's top"
    return dataclasses.replace(
        drift, transport_delay_s=float(tau), valve_hz=float(valve), valve_source=source
    )


def _corners(scale: np.ndarray) -> np.ndarray:
    """Corners of the box ``+-scale`` over its non-zero axes (zero axes stay at 0)."""
    axes = [(-s, s) if s else (0.0,) for s in scale]
    out = np.array(list(itertools.product(*axes)), dtype=float)
    return out if np.any(scale) else np.zeros((0, scale.size))


def vary_inner_loop(
    inner_loop: np.ndarray, f_hz: np.ndarray, valve_hz: float, changes: np.ndarray
) -> np.ndarray:
    """The inner-loop FRF of rigs changed by ``changes`` (see the module docstring).

    Parameters
    ----------
    inner_loop : ndarray of complex, shape (..., L)
        ``IL`` at ``f_hz`` (one FRF, or one per draw).
    f_hz : ndarray, shape (L,)
    valve_hz : float
    changes : ndarray, shape (D, 3)
        ``(dv, dtau, g)`` per draw.

    Returns
    -------
    ndarray of complex, shape (D, L)
    """
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)[None, :]
    changes = np.atleast_2d(changes)
    dv, dtau, g = (changes[:, i : i + 1] for i in range(3))
    w_v = 2 * math.pi * valve_hz
    with np.errstate(divide="ignore", invalid="ignore"):
        loop = inner_loop / (1.0 - inner_loop)
        loop = loop * (1 + g) * (1 + s / w_v) / (1 + s / ((1 + dv) * w_v)) * np.exp(-s * dtau)
        out = loop / (1.0 + loop)
    # Where IL is exactly 1 (DC) the loop is infinite and the changed loop is 1 too.
    return np.where(np.isfinite(out), out, 1.0)


def load_pair_change(
    load_path: np.ndarray | None,
    f_hz: np.ndarray,
    nominal: tuple[float, float, float, float],
    changed: np.ndarray,
) -> np.ndarray:
    """How the inner loop changes when the load behind it does (its load pair moves).

    With the actuator model's load path ``H_l = -x_p / f``
    (:meth:`forcetune.sysid.actuator.ActuatorModel.load_path`) the inner loop is
    ``IL = H_c / (1 + H_l Z_L)``, ``Z_L = k_lc M / (M + k_lc)``: a structure drifting behind
    the spring, or another spring, multiplies it by ``(1 + H_l Z_L) / (1 + H_l Z_L')``.

    Parameters
    ----------
    load_path : ndarray of complex, shape (L,), or None
        ``H_l`` at ``f_hz`` (None: no actuator model; the factor is 1).
    f_hz : ndarray, shape (L,)
    nominal : (m_st, c_st, k_st, k_lc)
    changed : ndarray, shape (D, 4)
        The changed rigs' ``(m_st, c_st, k_st, k_lc)``.

    Returns
    -------
    ndarray of complex, shape (D, L)
    """
    changed = np.atleast_2d(np.asarray(changed, dtype=float))
    f_hz = np.asarray(f_hz, dtype=float)
    if load_path is None:
        return np.ones((changed.shape[0], f_hz.size), dtype=complex)
    s = 2j * np.pi * f_hz[None, :]

    def z_l(m, c, k, k_lc):
        mm = m * s**2 + c * s + k
        return k_lc * mm / (mm + k_lc)

    here = z_l(*(np.asarray(v, dtype=float) for v in nominal))
    there = z_l(*(changed[:, i : i + 1] for i in range(4)))
    return (1 + load_path[None, :] * here) / (1 + load_path[None, :] * there)


def vary_structure(
    m_st: float, c_st: float, k_st: float, f_hz: np.ndarray, changes: np.ndarray
) -> np.ndarray:
    """Compliance ``x_st / f`` of the structure changed by ``changes`` (rows ``dm, dk, dc``).

    Returns
    -------
    ndarray of complex, shape (D, L), m/N
    """
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)[None, :]
    changes = np.atleast_2d(changes)
    m = m_st * (1 + changes[:, 0:1])
    k = k_st * (1 + changes[:, 1:2])
    c = c_st * (1 + changes[:, 2:3])
    return 1.0 / (m * s**2 + c * s + k)
