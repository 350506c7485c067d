"""The coupled loop of a hybrid test, analysed before the run from the identified models.

The loop: the measured ``x_st`` goes into the real-time step (:class:`~forcetune.hybrid.
controller.HybridStep`: the numerical substructure and the delay compensation), which
commands ``f_des``; the compensator ``x_cmd = G_r f_des + G_y x_st (+ G_f f)`` drives the
rig, whose structure (the physical substructure) moves ``x_st``.  Every piece is a
discrete linear system at the outer rate: the rig's ``x_st / x_cmd`` and ``f / x_cmd``
from the identified model (:func:`forcetune.compensator.stability.rig_plants`: the
structure on its spring behind the identified inner loop), the compensator's filters,
and the step, whose matrices are read off the step itself
(:meth:`~forcetune.hybrid.controller.HybridStep.state_space`).  Assembled in state space
(:class:`~forcetune.compensator.stability.StateSpace`), the loop's poles are
eigenvalues; the test is stable when all lie inside the unit circle.

What is reported (:class:`CoupledStability`):

- the closed loop's largest pole radius, and the coupled modes' damping ratios (the
  poles near the whole structure's modes) against the damping the structure itself has:
  a delay in the force path takes damping away;
- the *critical added delay*: the smallest extra pure delay in the force path (between
  the step and the compensator, a Thiran fractional delay) that makes the loop unstable,
  found on a grid and refined by bisection; and the critical delay *left
  uncompensated* (the step predicting ``tau - d`` ahead instead of ``tau``), which is
  what a sweep on the simulator changes;
- the least distance of the loop ``L = -H T`` (broken at ``f_des``) to -1, its gain
  and phase margins (:func:`forcetune.compensator.stability.loop_margins`);
- stability at the corners of the rig drift ranges ``tune`` uses
  (:class:`forcetune.compensator.drift.DriftRanges`: valve bandwidth, transport delay
  and loop gain inside the inner loop; the structure's mass, stiffness and damping), at
  the stated ranges and at the stability factor times them.  A corner where the rig's own
  position loop is unstable with no outer loop at all (a lightly damped oil column close
  to the inner loop's crossover) is reported and left out of the verdicts, as ``tune``
  leaves it out of its plant set: no compensator and no hybrid step is at fault there.

A test predicted unstable, nominally or at a corner of the stated ranges, is refused
(exit 1) unless forced.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from forcetune.compensator import Coefficients
from forcetune.compensator.drift import DriftRanges
from forcetune.compensator.fractional_delay import fractional_delay
from forcetune.compensator.stability import (
    StateSpace,
    inner_loop_stays_stable,
    loop_margins,
    rig_plants,
)
from forcetune.hybrid.controller import Compensation, HybridStep
from forcetune.sysid.model import IdentifiedModel

#: Longest added delay searched for the critical one, s.
MAX_ADDED_DELAY_S = 0.05
#: Grid step of that search, s (then bisection to :data:`DELAY_TOLERANCE_S`).
DELAY_GRID_S = 5e-4
DELAY_TOLERANCE_S = 5e-6


@dataclass(frozen=True)
class Corner:
    """Stability at one corner of the drift ranges.

    Attributes
    ----------
    change : dict
        ``valve_bandwidth``, ``transport_delay_s``, ``loop_gain``, ``m_st``, ``k_st``,
        ``c_st`` (relative changes; the delay in s).
    factor : float
        1 for the stated ranges, the stability factor beyond.
    max_pole_radius : float
    stable : bool
    rig_stable : bool
        The rig's own position loop (no outer loop) is stable at this corner
        (:func:`~forcetune.compensator.stability.inner_loop_stays_stable`).  Where it is
        not, no compensator or hybrid step is at fault: the corner is left out of the
        verdicts, as ``tune`` leaves it out of its plant set.
    """

    change: dict[str, float]
    factor: float
    max_pole_radius: float
    stable: bool
    rig_stable: bool = True


@dataclass(frozen=True)
class CoupledStability:
    """The coupled loop's stability and margins (see the module docstring).

    Attributes
    ----------
    stable : bool
        The nominal loop (identified models) is stable.
    max_pole_radius : float
    growth_time_s : float
        e-fold time of the least stable pole (negative: it grows), s.
    modes_hz, structure_damping, coupled_damping : list of float
        The whole structure's modes (physical DOF as identified), their damping ratio in
        the structure, and that of the coupled loop's pole nearest to each.
    critical_added_delay_s : float or None
        Smallest extra pure delay in the force path that destabilises the loop (None:
        none up to :data:`MAX_ADDED_DELAY_S`; 0: unstable already).
    critical_uncompensated_s : float or None
        Smallest part of the compensated delay left uncompensated that destabilises it.
    stability_margin, stability_margin_hz, gain_margin, gain_margin_hz, phase_margin_deg,
    phase_margin_hz : float
        Of ``L = -H T`` broken at ``f_des`` (:func:`loop_margins`).
    loop_delay_s : float
        The force path's own delay at the modes, predicted (phase of ``f / f_des``).
    corners : list of Corner
    drift : dict
        The ranges used.
    stable_within_ranges : bool
        Stable at every corner of the stated ranges where the rig's own position loop is.
    stable_within_factor : bool
        Stable at every corner of the stability factor times them where the rig's own
        position loop is.
    """

    stable: bool
    max_pole_radius: float
    growth_time_s: float
    modes_hz: list[float]
    structure_damping: list[float]
    coupled_damping: list[float]
    critical_added_delay_s: float | None
    critical_uncompensated_s: float | None
    stability_margin: float
    stability_margin_hz: float
    gain_margin: float
    gain_margin_hz: float
    phase_margin_deg: float
    phase_margin_hz: float
    loop_delay_s: float
    corners: list[Corner] = field(default_factory=list)
    drift: dict[str, Any] = field(default_factory=dict)
    stable_within_ranges: bool = True
    stable_within_factor: bool = True

    @property
    def refused(self) -> bool:
        """Predicted unstable: nominally, or at a corner of the stated ranges."""
        return not (self.stable and self.stable_within_ranges)

    def reason(self) -> str:
        """Why the test is predicted unstable (empty when it is not)."""
        if not self.stable:
            grows = (
                f", growing e-fold in {-self.growth_time_s:.3g} s" if self.growth_time_s < 0 else ""
            )
            return (
                f"the coupled loop is unstable with the identified models (a pole at |z| ="
                f" {self.max_pole_radius:.6f}{grows})"
            )
        if not self.stable_within_ranges:
            worst = max(
                (c for c in self.corners if c.factor == 1.0 and c.rig_stable),
                key=lambda c: c.max_pole_radius,
            )
            what = ", ".join(f"{k} {v:+.3g}" for k, v in worst.change.items() if v)
            return (
                f"the coupled loop is unstable at a corner of the stated drift ranges ({what}:"
                f" |z| = {worst.max_pole_radius:.6f})"
            )
        return ""

    @property
    def rig_unstable_corners(self) -> list[Corner]:
        """The corners where the rig's own position loop is unstable (left out)."""
        return [c for c in self.corners if not c.rig_stable]

    def rig_unstable_text(self) -> str:
        """What the corners left out mean, for people (empty when there are none)."""
        left = self.rig_unstable_corners
        if not left:
            return ""
        stated = sum(1 for c in left if c.factor == 1.0)
        u = min(left, key=lambda c: c.factor)
        what = ", ".join(
            f"{k} {v:+.3g}" for k, v in u.change.items() if v and k not in ("m_st", "k_st", "c_st")
        )
        return (
            f"the rig's own position loop (no outer loop) is unstable at {len(left)} of the"
            f" {len(self.corners)} drift corners ({stated} within the stated ranges; e.g. {what}):"
            " no compensator and no hybrid step is at fault there, and those corners are left"
            " out of the stability verdict; retune the position controller, or narrow the"
            " drift ranges to what the rig really sees"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        d = asdict(self)
        d["refused"] = self.refused
        return d


def rig_loop(
    model: IdentifiedModel,
    coefficients: Coefficients,
    change: np.ndarray | None = None,
    structure_change: np.ndarray | None = None,
    valve_hz: float | None = None,
) -> tuple[StateSpace, StateSpace]:
    """The rig with its compensator closed: ``x_st / f_des`` and ``f / f_des``.

    Parameters
    ----------
    model : IdentifiedModel
    coefficients : Coefficients
    change : ndarray, shape (3,), optional
        ``(dv, dtau, g)`` inside the inner loop (:mod:`forcetune.compensator.drift`).
    structure_change : ndarray, shape (3,), optional
        ``(dm, dk, dc)`` of the structure, relative.
    valve_hz : float, optional
        The valve bandwidth the change applies to, Hz.
    """
    s = model.structure
    dm, dk, dc = (0.0, 0.0, 0.0) if structure_change is None else structure_change
    fs = coefficients.sample_rate_hz
    delay = coefficients.delay
    p_x, p_f = rig_plants(
        s.m_st * (1 + dm), s.c_st * (1 + dc), s.k_st * (1 + dk), model.compliance.k_lc,
        model.inner_loop_dynamic or model.inner_loop, fs,
        delay.get("method", "thiran"), max(int(delay.get("order", 3)), 3), valve_hz, change,
    )  # fmt: skip
    g_r = StateSpace.from_tf(coefficients.g_r.num, coefficients.g_r.den)
    g_y = StateSpace.from_tf(coefficients.g_y.num, coefficients.g_y.den)
    inner = p_x.then(g_y)
    if coefficients.g_f is not None:
        inner = inner.plus(p_f.then(StateSpace.from_tf(coefficients.g_f.num, coefficients.g_f.den)))
    command = g_r.then(inner.closed(+1.0).plus_one())  # x_cmd / f_des
    return command.then(p_x), command.then(p_f)


@dataclass(frozen=True, eq=False)
class LoopResponse:
    """The loop ``L = -H T`` broken at ``f_des``, evaluated as the product of its parts'
    responses (what :func:`loop_margins` reads; cheaper than the assembled loop's).

    Attributes
    ----------
    hybrid : StateSpace
        The step, ``x_st -> f_des``.
    model : IdentifiedModel
    coefficients : Coefficients
    """

    hybrid: StateSpace
    model: IdentifiedModel
    coefficients: Coefficients

    def frequency_response(self, f_hz: np.ndarray, sample_rate_hz: float) -> np.ndarray:
        """``L(exp(j 2 pi f / fs))``."""
        f_hz = np.atleast_1d(np.asarray(f_hz, dtype=float))
        return -self.hybrid.frequency_response(f_hz, sample_rate_hz) * x_st_response(
            self.model, self.coefficients, f_hz
        )


def x_st_response(
    model: IdentifiedModel, coefficients: Coefficients, f_hz: np.ndarray
) -> np.ndarray:
    """``x_st / f_des`` of the rig with its compensator, from the parts' responses:
    ``G_r P_x / (1 - G_y P_x - G_f P_f)``."""
    s = model.structure
    fs = coefficients.sample_rate_hz
    delay = coefficients.delay
    p_x, p_f = rig_plants(
        s.m_st, s.c_st, s.k_st, model.compliance.k_lc, model.inner_loop_dynamic or model.inner_loop,
        fs, delay.get("method", "thiran"), max(int(delay.get("order", 3)), 3),
    )  # fmt: skip
    g_r, g_y, g_f = coefficients.response(f_hz)
    hx, hf = p_x.frequency_response(f_hz, fs), p_f.frequency_response(f_hz, fs)
    return g_r * hx / (1.0 - g_y * hx - g_f * hf)


def step_system(step: HybridStep) -> StateSpace:
    """The real-time step as a discrete system ``x_st -> f_des``."""
    a, b, c, d = step.state_space()
    return StateSpace(a, b, c, d)


def _delay(seconds: float, fs: float) -> StateSpace:
    fd = fractional_delay(seconds * fs, "thiran", 3)
    return StateSpace.from_tf(fd.num, fd.den)


def loop_poles(x_st_path: StateSpace, hybrid: StateSpace, extra_delay_s: float = 0.0,
               fs: float = 1024.0) -> np.ndarray:  # fmt: skip
    """Poles of the coupled loop ``f_des = H x_st``, ``x_st = T f_des`` (with an extra
    delay between the step and the compensator)."""
    h = hybrid if extra_delay_s <= 0 else hybrid.then(_delay(extra_delay_s, fs))
    return h.then(x_st_path).closed(+1.0).poles()


def _radius(p: np.ndarray) -> float:
    return float(np.max(np.abs(p))) if p.size else 0.0


def _first_unstable(radius_at, lo: float, hi: float, grid: float) -> float | None:
    """Smallest ``d`` in ``[lo, hi]`` with ``radius_at(d) >= 1`` (grid, then bisection)."""
    if radius_at(lo) >= 1.0:
        return lo
    prev = lo
    d = lo + grid
    while d <= hi + 1e-12:
        if radius_at(d) >= 1.0:
            a, b = prev, d
            while b - a > DELAY_TOLERANCE_S:
                mid = 0.5 * (a + b)
                if radius_at(mid) >= 1.0:
                    b = mid
                else:
                    a = mid
            return 0.5 * (a + b)
        prev, d = d, d + grid
    return None


def damping_of_poles(poles: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Frequency (Hz) and damping ratio of discrete poles (upper half plane)."""
    p = poles[np.imag(poles) > 1e-12]
    s = np.log(p) * fs
    w = np.abs(s)
    return w / (2 * math.pi), -np.real(s) / np.where(w > 0, w, 1.0)


def loop_delay(force_path: StateSpace, modes_hz: np.ndarray, fs: float) -> float:
    """The delay of ``f / f_des`` at the modes: the phase-slope fit through the origin, s."""
    f = np.asarray(modes_hz, dtype=float)
    f = f[(f > 0) & (f < 0.45 * fs)]
    if f.size == 0:
        return 0.0
    h = force_path.frequency_response(f, fs)
    w = 2 * math.pi * f
    phase = np.angle(h)
    return float(-np.sum(w * phase) / np.sum(w * w))


def analyse(
    step: HybridStep,
    model: IdentifiedModel,
    coefficients: Coefficients,
    drift: DriftRanges | None = None,
) -> CoupledStability:
    """The coupled loop of ``step`` with the identified rig and its compensator.

    Parameters
    ----------
    step : HybridStep
    model : IdentifiedModel
        The identified rig (structure, ``k_lc``, inner loop).
    coefficients : Coefficients
    drift : DriftRanges, optional
        Resolved ranges (:func:`forcetune.compensator.drift.resolve_drift`); default
        none (nominal only).

    Returns
    -------
    CoupledStability
    """
    fs = coefficients.sample_rate_hz
    x_path, f_path = rig_loop(model, coefficients)
    hybrid = step_system(step)
    delay = coefficients.delay
    own_loop_stable = functools.partial(
        inner_loop_stays_stable, model.inner_loop_dynamic or model.inner_loop, fs,
        delay_method=delay.get("method", "thiran"), delay_order=max(int(delay.get("order", 3)), 3),
    )  # fmt: skip
    poles = loop_poles(x_path, hybrid, fs=fs)
    r = _radius(poles)
    s = model.structure
    whole = step.substructure.whole(s.m_st, s.c_st, s.k_st)
    modes, _ = whole.modes()
    zeta = whole.modal_damping()
    pf, pz = damping_of_poles(poles, fs)
    coupled = [float(pz[np.argmin(np.abs(pf - f))]) if pf.size else math.nan for f in modes]
    added = _first_unstable(lambda d: _radius(loop_poles(x_path, hybrid, d, fs)),
                            0.0, MAX_ADDED_DELAY_S, DELAY_GRID_S)  # fmt: skip
    comp = step.compensation

    def uncompensated(d: float) -> float:
        trial = step.with_compensation(Compensation(comp.method, comp.delay_s, d))
        return _radius(loop_poles(x_path, step_system(trial), fs=fs))

    left = _first_unstable(uncompensated, comp.added_delay_s, MAX_ADDED_DELAY_S, DELAY_GRID_S)
    if left is not None:
        left -= comp.added_delay_s
    margins = loop_margins(LoopResponse(hybrid, model, coefficients), fs)
    corners: list[Corner] = []
    within = within_factor = True
    if drift is not None and not drift.none:
        for factor in sorted({1.0, drift.stability_factor}):
            for il in (
                drift.inner_loop_corners(factor) if np.any(drift.inner_loop_scale) else [None]
            ):
                rig_stable = il is None or bool(
                    own_loop_stable(drift.valve_hz, np.reshape(np.asarray(il, float), (1, 3)))[0]
                )
                for stc in (
                    drift.structure_corners(factor) if np.any(drift.structure_scale) else [None]
                ):
                    xp, _ = rig_loop(model, coefficients, il, stc, drift.valve_hz)
                    rc = _radius(loop_poles(xp, hybrid, fs=fs))
                    change = dict(zip(("valve_bandwidth", "transport_delay_s", "loop_gain"),
                                      [0.0, 0.0, 0.0] if il is None else [float(v) for v in il],
                                      strict=True))  # fmt: skip
                    change.update(zip(("m_st", "k_st", "c_st"),
                                      [0.0, 0.0, 0.0] if stc is None else [float(v) for v in stc],
                                      strict=True))  # fmt: skip
                    corners.append(Corner(change, factor, rc, rc < 1.0, rig_stable))
                    if rc >= 1.0 and rig_stable:
                        within_factor = False
                        if factor == 1.0:
                            within = False
    t = -1.0 / (fs * math.log(r)) if 0 < r != 1.0 else math.inf
    return CoupledStability(
        stable=r < 1.0,
        max_pole_radius=r,
        growth_time_s=t,
        modes_hz=[float(v) for v in modes],
        structure_damping=[float(v) for v in zeta],
        coupled_damping=coupled,
        critical_added_delay_s=added,
        critical_uncompensated_s=left,
        loop_delay_s=loop_delay(f_path, modes, fs),
        corners=corners,
        drift=drift.to_dict() if drift is not None else {},
        stable_within_ranges=within,
        stable_within_factor=within_factor,
        **margins,
    )
