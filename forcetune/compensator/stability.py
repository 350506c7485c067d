"""Stability of a compensator in closed loop with a rig model, and its margins.

The compensator ``x_cmd = G_r f_des + G_y x_st`` closes a loop through the plant
``x_st / x_cmd = P(z) IL(z)`` (structure on its spring times the inner loop, both
discretised at the compensator's rate).  It is *positive* feedback; in the usual
negative-feedback convention the loop transfer function is ``L = -G_y P IL`` and the
closed loop ``x_cmd / (G_r f_des) = 1 / (1 + L)``.

Because the contract realises ``G_r`` and ``G_y`` as two separate filters, ``G_r`` runs
open loop on ``f_des``: its own poles must be stable too, whatever the loop does.  A design
is stable when (1) all poles of ``G_r`` and ``G_y`` and (2) all poles of the closed loop
are strictly inside the unit circle.  The loop is assembled in state space from
first- and second-order sections (:class:`StateSpace`, :func:`rig_plant`) and its poles
are eigenvalues, not roots of a characteristic polynomial: with the structure's and the
load pair's lightly damped poles side by side near ``z = 1`` the polynomial's roots move
by more than their own distance to the unit circle under double-precision rounding.

Margins are read off ``L``'s state-space frequency response (:func:`loop_margins`).  Note that with the measured ``x_st`` fed back the closed loop has the structure's
own lightly damped poles (that is the physics of force control on a resonant structure),
so the stability margin (least distance of ``L`` to -1, ``1/max|1/(1+L)|``) is small on a
lightly damped structure even for a good design; it is reported, not judged.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from forcetune.compensator.coefficients import Coefficients, DiscreteTF
from forcetune.compensator.zpoly import bilinear
from forcetune.sysid.model import IdentifiedModel, InnerLoopModel


@dataclass(frozen=True)
class LoopStability:
    """Stability of a compensator with a plant model.

    Attributes
    ----------
    stable : bool
        Filters and closed loop stable.
    filters_stable : bool
        All poles of ``G_r`` and ``G_y`` inside the unit circle.
    closed_loop_stable : bool
        All closed-loop poles inside the unit circle.
    filter_max_pole_radius, closed_loop_max_pole_radius : float
        Largest ``|z|`` of the poles.
    slowest_time_constant_s : float
        ``-1 / (fs ln r)`` of the closed-loop or filter pole nearest the unit circle, s
        (negative: growth time of an unstable mode).
    gain_margin : float
        Factor on the loop gain that puts the Nyquist plot through -1: of all phase
        crossovers the one nearest to 1 in dB (below 1, a gain *reduction* destabilises;
        ``inf``: no phase crossover).
    gain_margin_hz : float
    phase_margin_deg : float
        Smallest phase rotation of the loop, either sign, at a gain crossover that puts it
        through -1, degrees (python-control reports it signed; with positive feedback
        through a resonant structure the sign only says from which side).
    phase_margin_hz : float
    stability_margin : float
        Least distance of ``L`` to -1.
    stability_margin_hz : float
    """

    stable: bool
    filters_stable: bool
    closed_loop_stable: bool
    filter_max_pole_radius: float
    closed_loop_max_pole_radius: float
    slowest_time_constant_s: float
    gain_margin: float
    gain_margin_hz: float
    phase_margin_deg: float
    phase_margin_hz: float
    stability_margin: float
    stability_margin_hz: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return asdict(self)

    def margins_text(self) -> str:
        """The margins in words: ``gain margin 1.73 at 15.96 Hz, phase margin 30.8 deg at
        4.1 Hz, least distance to -1 0.308 at 5.2 Hz``; a margin the loop has no crossover
        for is said so (no phase crossover: no gain makes it reach -1)."""
        gm = (
            f"gain margin {self.gain_margin:.3g} at {self.gain_margin_hz:.4g} Hz"
            if math.isfinite(self.gain_margin) and math.isfinite(self.gain_margin_hz)
            else "no gain margin to state (the loop's phase never crosses -180 deg)"
        )
        pm = (
            f"phase margin {self.phase_margin_deg:.3g} deg at {self.phase_margin_hz:.4g} Hz"
            if math.isfinite(self.phase_margin_deg) and math.isfinite(self.phase_margin_hz)
            else "no phase margin to state (|L| never reaches 1: no phase change alone puts"
            " the loop through -1)"
        )
        return (
            f"{gm}, {pm}, least distance to -1 {self.stability_margin:.3g} at"
            f" {self.stability_margin_hz:.4g} Hz"
        )

    def reason(self) -> str:
        """Why the design is unstable (empty when stable)."""
        parts = []
        if not self.filters_stable:
            parts.append(
                f"G_r/G_y have a pole at |z| = {self.filter_max_pole_radius:.6f} outside the"
                " unit circle (the filters diverge on their own"
                + (
                    f", growth time {-self.slowest_time_constant_s:.3g} s)"
                    if self.slowest_time_constant_s < 0
                    else ")"
                )
            )
        if not self.closed_loop_stable:
            parts.append(
                f"the closed loop with the identified model has a pole at"
                f" |z| = {self.closed_loop_max_pole_radius:.6f}"
            )
        return "; ".join(parts)


@dataclass(frozen=True, eq=False)
class StateSpace:
    """A discrete SISO system ``x[k+1] = a x[k] + b u[k]``, ``y[k] = c x[k] + d u[k]``.

    Built by connecting low-order sections (:func:`rig_plant`): the poles of a loop that
    holds several lightly damped pairs near ``z = 1`` are the eigenvalues of its ``a``,
    well determined, where the roots of its characteristic polynomial in direct form are
    not (a pole of the paper rig's closed loop moved by 1e-5 in ``|z|`` from one to the
    other).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: float

    @classmethod
    def from_tf(cls, num: np.ndarray, den: np.ndarray) -> StateSpace:
        """From coefficients in powers of ``z^-1`` (a proper, low-order section)."""
        from scipy.signal import BadCoefficients, tf2ss

        num = np.atleast_1d(np.asarray(num, dtype=float))
        den = np.atleast_1d(np.asarray(den, dtype=float))
        n = max(num.size, den.size)
        with warnings.catch_warnings():  # leading zeros of a delay are exact, not "bad"
            warnings.simplefilter("ignore", BadCoefficients)
            a, b, c, d = tf2ss(np.pad(num, (0, n - num.size)), np.pad(den, (0, n - den.size)))
        return cls(
            np.atleast_2d(a), b.reshape(-1), c.reshape(-1), float(np.atleast_1d(d).ravel()[0])
        )

    @property
    def n(self) -> int:
        """Number of states."""
        return int(self.a.shape[0]) if self.a.size else 0

    def then(self, other: StateSpace) -> StateSpace:
        """``other`` after ``self`` (series connection)."""
        n1, n2 = self.n, other.n
        a = np.zeros((n1 + n2, n1 + n2))
        a[:n1, :n1] = self.a
        a[n1:, :n1] = np.outer(other.b, self.c)
        a[n1:, n1:] = other.a
        b = np.concatenate([self.b, other.b * self.d])
        c = np.concatenate([other.d * self.c, other.c])
        return StateSpace(a, b, c, other.d * self.d)

    def plus(self, other: StateSpace) -> StateSpace:
        """``self + other`` (parallel connection on one input)."""
        n1, n2 = self.n, other.n
        a = np.zeros((n1 + n2, n1 + n2))
        a[:n1, :n1] = self.a
        a[n1:, n1:] = other.a
        return StateSpace(
            a,
            np.concatenate([self.b, other.b]),
            np.concatenate([self.c, other.c]),
            self.d + other.d,
        )

    def scaled(self, k: float) -> StateSpace:
        """``k`` times the output."""
        return StateSpace(self.a, self.b, k * self.c, k * self.d)

    def plus_one(self) -> StateSpace:
        """``1 + H`` (a direct path added)."""
        return StateSpace(self.a, self.b, self.c, self.d + 1.0)

    def closed(self, sign: float) -> StateSpace:
        """The loop ``u = r + sign y`` closed around it: ``H / (1 - sign H)``."""
        e = 1.0 / (1.0 - sign * self.d)
        a = self.a + sign * e * np.outer(self.b, self.c)
        return StateSpace(a, self.b * e, self.c * e, self.d * e)

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``a``."""
        return np.linalg.eigvals(self.a) if self.n else np.array([], dtype=complex)

    def frequency_response(self, f_hz: np.ndarray, sample_rate_hz: float) -> np.ndarray:
        """``H(exp(j 2 pi f / fs))`` at ``f_hz`` (Hz)."""
        f_hz = np.atleast_1d(np.asarray(f_hz, dtype=float))
        eye = np.eye(self.n)
        out = np.empty(f_hz.shape, dtype=complex)
        for i, f in enumerate(f_hz):
            z = np.exp(2j * np.pi * f / sample_rate_hz)
            out[i] = (
                self.c @ np.linalg.solve(z * eye - self.a, self.b) + self.d if self.n else self.d
            )
        return out


def _chain(parts: list[StateSpace]) -> StateSpace:
    out = parts[0]
    for p in parts[1:]:
        out = out.then(p)
    return out


def rational_sections(
    num_s: np.ndarray, den_s: np.ndarray, sample_rate_hz: float
) -> list[StateSpace]:
    """The bilinear image of ``num(s)/den(s)`` as first- and second-order sections.

    The roots are found in ``s`` (well separated there), mapped to ``z`` and grouped by
    ``scipy.signal.zpk2sos``.
    """
    from scipy.signal import bilinear_zpk, zpk2sos

    num_s = np.trim_zeros(np.atleast_1d(np.asarray(num_s, dtype=float)), "f")
    den_s = np.trim_zeros(np.atleast_1d(np.asarray(den_s, dtype=float)), "f")
    z, p = np.roots(num_s), np.roots(den_s)
    k = num_s[0] / den_s[0]
    zd, pd, kd = bilinear_zpk(z, p, k, sample_rate_hz)
    if pd.size == 0:
        return [StateSpace.from_tf(np.array([kd]), np.array([1.0]))]
    sos = zpk2sos(zd, pd, kd)
    return [StateSpace.from_tf(row[:3], row[3:]) for row in sos]


def rig_plant(
    m_st: float,
    c_st: float,
    k_st: float,
    k_lc: float,
    inner_loop: InnerLoopModel,
    sample_rate_hz: float,
    delay_method: str = "thiran",
    delay_order: int = 3,
    valve_hz: float | None = None,
    change: np.ndarray | None = None,
) -> StateSpace:
    """``x_st / x_cmd = P(z) IL(z)`` of a rig model, from well-conditioned sections.

    ``P = k_lc / (m s^2 + c s + k_st + k_lc)`` and ``IL = K exp(-s tau) num/den`` are
    mapped with the bilinear transform (the delay by a delay element).  With ``change``
    ``(dv, dtau, g)`` the inner loop is the rig changed inside its loop
    (:mod:`forcetune.compensator.drift`): ``IL' = L' / (1 + L')`` with
    ``L' = (1 + g) V F_{tau + dtau} R / (1 - F_tau R)`` and ``V`` the valve change at
    ``valve_hz``.
    """
    return rig_plants(
        m_st, c_st, k_st, k_lc, inner_loop, sample_rate_hz, delay_method, delay_order,
        valve_hz, change,
    )[0]  # fmt: skip


def rig_plants(
    m_st: float,
    c_st: float,
    k_st: float,
    k_lc: float,
    inner_loop: InnerLoopModel,
    sample_rate_hz: float,
    delay_method: str = "thiran",
    delay_order: int = 3,
    valve_hz: float | None = None,
    change: np.ndarray | None = None,
) -> tuple[StateSpace, StateSpace]:
    """``x_st / x_cmd`` and ``f / x_cmd`` of a rig model (see :func:`rig_plant`).

    ``f / x_p = k_lc (m s^2 + c s + k_st) / (m s^2 + c s + k_st + k_lc)``: the load cell
    behind the same inner loop, for a compensator that feeds back the measured force.
    """
    fs = float(sample_rate_hz)
    p_num, p_den = bilinear([k_lc], [m_st, c_st, k_st + k_lc], fs)
    f_num, f_den = bilinear([k_lc * m_st, k_lc * c_st, k_lc * k_st], [m_st, c_st, k_st + k_lc], fs)
    il = drifted_inner_loop(inner_loop, fs, delay_method, delay_order, valve_hz, change)
    return il.then(StateSpace.from_tf(p_num, p_den)), il.then(StateSpace.from_tf(f_num, f_den))


def drifted_inner_loop(
    inner_loop: InnerLoopModel,
    sample_rate_hz: float,
    delay_method: str = "thiran",
    delay_order: int = 3,
    valve_hz: float | None = None,
    change: np.ndarray | None = None,
) -> StateSpace:
    """``x_p / x_cmd`` of an inner-loop model, changed inside its loop by ``change``.

    ``IL = K exp(-s tau) num/den`` from well-conditioned sections (the delay by a delay
    element); with ``change`` ``(dv, dtau, g)`` the rig changed inside its loop
    (:mod:`forcetune.compensator.drift`): ``IL' = L' / (1 + L')`` with
    ``L' = (1 + g) V F_{tau + dtau} R / (1 - F_tau R)`` and ``V`` the valve change at
    ``valve_hz``.
    """
    from forcetune.compensator.fractional_delay import fractional_delay

    fs = float(sample_rate_hz)
    if inner_loop.kind == "delay-rational":
        rational = rational_sections(np.asarray(inner_loop.num), np.asarray(inner_loop.den), fs)
    else:
        rational = [StateSpace.from_tf(np.array([1.0]), np.array([1.0]))]
    r = _chain(rational).scaled(inner_loop.gain)
    f1 = fractional_delay(inner_loop.tau_s * fs, delay_method, delay_order)
    il = StateSpace.from_tf(f1.num, f1.den).then(r)
    if change is not None and np.any(np.asarray(change) != 0):
        dv, dtau, g = (float(v) for v in change)
        f2 = fractional_delay(max(inner_loop.tau_s + dtau, 0.0) * fs, delay_method, delay_order)
        w_v = 2 * math.pi * float(valve_hz if valve_hz else 1.0)
        vn, vd = bilinear([1 / w_v, 1.0], [1 / ((1 + dv) * w_v), 1.0], fs)
        sensitivity = il.closed(+1.0).plus_one()  # 1 / (1 - F_tau R) = 1 + L
        forward = StateSpace.from_tf(f2.num, f2.den).then(r).then(StateSpace.from_tf(vn, vd))
        il = sensitivity.then(forward.scaled(1.0 + g)).closed(-1.0)
    return il


def inner_loop_stays_stable(
    inner_loop: InnerLoopModel,
    sample_rate_hz: float,
    valve_hz: float | None,
    changes: np.ndarray,
    delay_method: str = "thiran",
    delay_order: int = 3,
) -> np.ndarray:
    """Whether the rig's own position loop is stable after each drift (no outer loop).

    A drift of the valve, the transport delay or the loop gain can make the inner loop
    itself unstable where it is lightly damped (an oil-column resonance close to its
    crossover); there no outer-loop compensator is at fault, and the drifted rig is not
    one a design can be asked to run.

    Parameters
    ----------
    inner_loop : InnerLoopModel
    sample_rate_hz : float
    valve_hz : float or None
    changes : ndarray, shape (D, 3)
        ``(dv, dtau, g)`` per drift.

    Returns
    -------
    ndarray of bool, shape (D,)
    """
    out = []
    for change in np.atleast_2d(changes):
        p = drifted_inner_loop(
            inner_loop, sample_rate_hz, delay_method, delay_order, valve_hz, change
        ).poles()
        out.append(bool(p.size == 0 or np.max(np.abs(p)) < 1.0))
    return np.array(out, dtype=bool)


def feedback_path(
    g_y: DiscreteTF,
    plant: StateSpace,
    g_f: DiscreteTF | None = None,
    force_plant: StateSpace | None = None,
) -> StateSpace:
    """``x_cmd -> G_y x_st + G_f f`` through the rig (the loop's positive-feedback path).

    With force feedback the two paths are in parallel, each with its own copy of the
    rig's states: the copies' difference is an uncontrollable, unobservable mode with the
    rig's own (stable) poles, so the closed loop's stability is that of the true loop.
    """
    path = plant.then(StateSpace.from_tf(g_y.num, g_y.den))
    if g_f is not None:
        if force_plant is None:
            raise ValueError("force feedback needs the rig's force output")
        path = path.plus(force_plant.then(StateSpace.from_tf(g_f.num, g_f.den)))
    return path


def closed_loop_poles(
    g_y: DiscreteTF,
    plant: StateSpace,
    g_f: DiscreteTF | None = None,
    force_plant: StateSpace | None = None,
) -> np.ndarray:
    """Poles of the loop ``x_cmd = G_y x_st (+ G_f f)`` through the rig (positive feedback)."""
    return feedback_path(g_y, plant, g_f, force_plant).closed(+1.0).poles()


def loop_is_stable(
    g_r: DiscreteTF,
    g_y: DiscreteTF,
    plant: StateSpace,
    g_f: DiscreteTF | None = None,
    force_plant: StateSpace | None = None,
) -> bool:
    """Filters and closed loop stable (the verdict of :func:`loop_stability`, without margins)."""
    filters = g_r.is_stable() and g_y.is_stable() and (g_f is None or g_f.is_stable())
    return filters and _radius(closed_loop_poles(g_y, plant, g_f, force_plant)) < 1.0


def _radius(p: np.ndarray) -> float:
    return float(np.max(np.abs(p))) if p.size else 0.0


def _time_constant(r: float, fs: float) -> float:
    if r <= 0:
        return 0.0
    if r == 1.0:
        return math.inf
    return -1.0 / (fs * math.log(r))


def loop_stability(
    g_r: DiscreteTF,
    g_y: DiscreteTF,
    plant: StateSpace,
    sample_rate_hz: float,
    g_f: DiscreteTF | None = None,
    force_plant: StateSpace | None = None,
) -> LoopStability:
    """Check a compensator against a discrete plant ``x_st / x_cmd`` (and ``f / x_cmd``).

    Parameters
    ----------
    g_r, g_y : DiscreteTF
        The compensator.
    plant : StateSpace
        ``x_st / x_cmd`` (e.g. from :func:`rig_plant`).
    sample_rate_hz : float
    g_f : DiscreteTF, optional
        Force feedback of the compensator.
    force_plant : StateSpace, optional
        ``f / x_cmd`` of the same rig (:func:`rig_plants`), with ``g_f``.
    """
    fs = float(sample_rate_hz)
    filters = [g_r, g_y] + ([] if g_f is None else [g_f])
    filt = np.concatenate([g.poles() for g in filters])
    path = feedback_path(g_y, plant, g_f, force_plant)
    cl = path.closed(+1.0).poles()
    r_f, r_cl = _radius(filt), _radius(cl)
    worst = max(r_f, r_cl)
    m = loop_margins(path.scaled(-1.0), fs)
    return LoopStability(
        stable=bool(r_f < 1.0 and r_cl < 1.0),
        filters_stable=bool(r_f < 1.0),
        closed_loop_stable=bool(r_cl < 1.0),
        filter_max_pole_radius=r_f,
        closed_loop_max_pole_radius=r_cl,
        slowest_time_constant_s=_time_constant(worst, fs),
        **m,
    )


#: Points per decade of the margins' frequency grid (before refinement).
MARGIN_POINTS_PER_DECADE = 400


def loop_margins(loop: StateSpace, sample_rate_hz: float) -> dict[str, float]:
    """Gain, phase and stability margins of a discrete loop ``L``, from its response.

    python-control's ``stability_margins`` works on the loop's transfer function, which
    for a loop of 40-80 states (a structure, a load pair, a delay line and the filters)
    cannot be held in double precision: on a force-feedback design it returned a gain
    margin of 1.005 where the loop's own response never comes within 0.4 of -1.  Here the
    state-space response is evaluated on a logarithmic grid from 1 mHz to Nyquist
    (:data:`MARGIN_POINTS_PER_DECADE`), and every crossing and the least distance to -1
    refined by bisection and a bounded search on the exact response.

    Returns
    -------
    dict
        ``gain_margin`` (the factor on the loop, at the phase crossover nearest to 1 in
        dB; ``inf`` without one) and ``gain_margin_hz``; ``phase_margin_deg`` (smallest
        absolute, at a gain crossover) and ``phase_margin_hz``; ``stability_margin``
        (least ``|1 + L|``) and ``stability_margin_hz``.
    """
    from scipy.optimize import brentq, minimize_scalar

    fs = float(sample_rate_hz)
    top = 0.4999 * fs
    n = int(MARGIN_POINTS_PER_DECADE * math.log10(top / 1e-3))
    f = np.geomspace(1e-3, top, n)
    h = loop.frequency_response(f, fs)

    def at(x: float) -> complex:
        return complex(loop.frequency_response(np.array([x]), fs)[0])

    def bracket(g) -> list[tuple[float, float]]:
        v = g(h)
        i = np.flatnonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)
        return [(float(f[j]), float(f[j + 1])) for j in i]

    gms, pms = [], []
    for a, b in bracket(lambda v: v.imag):
        x = brentq(lambda t: at(t).imag, a, b, xtol=1e-10 * b)
        val = at(x)
        if val.real < 0:
            gms.append((1.0 / abs(val), x))
    for a, b in bracket(lambda v: np.abs(v) - 1.0):
        x = brentq(lambda t: abs(at(t)) - 1.0, a, b, xtol=1e-10 * b)
        pm = 180.0 - abs(math.degrees(np.angle(at(x))))
        pms.append((pm, x))
    d = np.abs(1.0 + h)
    j = int(np.argmin(d))
    lo, hi = f[max(j - 1, 0)], f[min(j + 1, f.size - 1)]
    res = minimize_scalar(lambda t: abs(1.0 + at(t)), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-9 * hi})  # fmt: skip
    sm, sm_hz = (float(res.fun), float(res.x)) if res.fun < d[j] else (float(d[j]), float(f[j]))
    gm = min(gms, key=lambda g: abs(math.log(g[0]))) if gms else (math.inf, math.nan)
    pm = min(pms, key=lambda p: abs(p[0])) if pms else (math.inf, math.nan)
    return {
        "gain_margin": float(gm[0]),
        "gain_margin_hz": float(gm[1]),
        "phase_margin_deg": float(abs(pm[0])),
        "phase_margin_hz": float(pm[1]),
        "stability_margin": sm,
        "stability_margin_hz": sm_hz,
    }


def instability(coefficients: Coefficients, model: IdentifiedModel | None = None) -> list[str]:
    """What is unstable about a coefficient file, one sentence each (empty: nothing).

    Each filter's poles, and, with a model, the closed loop the compensator makes with
    the model's plant (:func:`rig_plant` of its structure, ``k_lc`` and inner loop, the
    delay-rational one where fitted), so a file that is stable alone but not on the rig
    it is meant for is named too.

    Parameters
    ----------
    coefficients : Coefficients
    model : IdentifiedModel, optional

    Returns
    -------
    list of str
    """
    out = []
    for name, tf in (("G_r", coefficients.g_r), ("G_y", coefficients.g_y)):
        if not tf.is_stable():
            r = _radius(tf.poles())
            out.append(
                f"{name} is unstable: a pole at |z| = {r:.4g} (on or outside the unit circle)"
            )
    if model is None or out:
        return out
    s = model.structure
    plant = rig_plant(
        s.m_st, s.c_st, s.k_st, model.compliance.k_lc,
        model.inner_loop_dynamic or model.inner_loop, coefficients.sample_rate_hz,
    )  # fmt: skip
    r = _radius(closed_loop_poles(coefficients.g_y, plant))
    if not r < 1.0:
        t = _time_constant(r, coefficients.sample_rate_hz)
        grows = f", a mode growing e-fold in {-t:.3g} s" if math.isfinite(t) and t < 0 else ""
        out.append(
            f"the closed loop with the model is unstable: a pole at |z| = {r:.6g}{grows}"
            " (do not run these coefficients on the rig)"
        )
    return out
