"""The inner-loop equaliser: force that follows ``f_des`` as a pure delay on any inner loop.

With exact models the predictive compensator delivers ``f / f_des = IL``
(:mod:`forcetune.compensator.predictor`): the inner loop's delay leaves the feedback path,
but its magnitude and non-delay phase stay in the force.  On a rig whose inner loop is a
pure delay that is the goal; on one that peaks (a fast valve with a high loop gain), droops
(a slow valve, a soft loop) or carries a resonant load it misses a +-2 % spec by far.

The equaliser ``E`` acts on ``f_des`` ahead of the compensator, ``G_r -> E G_r``.  With the
internal inner-loop model ``IL^ = K exp(-s tau) N(s) / D(s)`` (``N(0) = D(0) = 1``) it is

    E(s) = R(s) D(s) / (K N_eq(s)),     so that     f / f_des = exp(-s tau) R(s) A(s)

on the nominal rig, with

``R``
    a Butterworth low-pass of order ``r`` (at least the relative degree of ``N / D``) and
    corner ``f_R`` above the band: it makes ``E`` proper and rolls the command off above the
    band.  In the band it is close to a delay of ``r / (w_R sqrt(2 - ...))`` (its
    low-frequency group delay), which is absorbed into the designed delay; what is left
    (its magnitude droop and phase curvature) is part of the predicted error the tuner
    scores.
``N_eq``
    ``N`` with every zero in the right half-plane mirrored to the left (a zero there
    cannot be inverted by a stable filter): ``A = N / N_eq`` is an all-pass, whose phase is
    a delay at low frequency and is absorbed into the designed delay too.  Zeros with a
    damping ratio below :data:`MIN_ZERO_DAMPING` are given that damping, so that ``E`` has
    no poles on the imaginary axis.
``N_load``
    The zeros a resonant load puts into the inner loop are the poles of the structure on
    its spring, ``m s^2 + c s + k_st + k_lc = 0``: the load force on the actuator
    vanishes there.  A zero pair of ``N`` that matches them (within
    :data:`LOAD_ZERO_TOLERANCE`) is replaced by them exactly, which lets the design cancel
    them against the same factor of ``1/k_lc + S`` analytically instead of leaving two
    pairs of lightly damped poles, a few tenths of a hertz apart, in ``G_r``: a direct-form
    filter holding both cannot be represented in double precision (8 % error at the
    resonance for a 14th-order ``G_r`` on a 4.5 Hz structure, measured in exact arithmetic
    on the rounded coefficients), one holding neither to 1e-8.

The equaliser sits outside the feedback loop (``f_des`` is not fed back), so it changes
neither stability nor margins; what it costs is command gain (the peak of
``|G_r k_lc|``, against 1 for ``C2 = 1``), a longer designed delay (``R``'s group
delay) and exposure to inner-loop changes no model shows (the force follows ``IL``'s
relative changes one to one).  :mod:`forcetune.compensator.tuning` chooses ``f_R``, the
attainable band and reports these costs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.errors import InputError
from forcetune.sysid.model import InnerLoopModel, StructureModel

#: Relative distance (in the s-plane, to the root's modulus) within which a zero pair of
#: the inner-loop model is taken to be the structure-on-spring pole pair.
LOAD_ZERO_TOLERANCE = 0.02
#: Smallest damping ratio of an inverted zero (lightly damped zeros become poles of E).
MIN_ZERO_DAMPING = 0.005


@dataclass(frozen=True)
class Rolloff:
    """The low-pass ``R`` that makes the equaliser proper above the band.

    Attributes
    ----------
    order : int
        Butterworth order ``r`` (raised to the relative degree of the inverted dynamics
        where that is higher).
    corner_hz : float
        Corner ``f_R``, Hz.
    """

    order: int
    corner_hz: float

    def __post_init__(self) -> None:
        if int(self.order) != self.order or self.order < 0:
            raise InputError(f"roll-off order must be a non-negative integer, got {self.order!r}")
        if not (math.isfinite(self.corner_hz) and self.corner_hz > 0):
            raise InputError(f"roll-off corner must be positive, got {self.corner_hz!r} Hz")

    def polynomials(self) -> tuple[float, np.ndarray]:
        """``R(s) = w_R^r / den(s)``: the constant numerator and the denominator in ``s``."""
        r = int(self.order)
        if r == 0:
            return 1.0, np.array([1.0])
        w = 2 * math.pi * self.corner_hz
        k = np.arange(1, r + 1)
        poles = w * np.exp(1j * np.pi * (2 * k + r - 1) / (2 * r))
        return w**r, np.real(np.poly(poles))

    def response(self, f_hz: np.ndarray) -> np.ndarray:
        """``R(j 2 pi f)``."""
        c, den = self.polynomials()
        return c / np.polyval(den, 2j * np.pi * np.asarray(f_hz, dtype=float))

    def group_delay_s(self) -> float:
        """Low-frequency group delay of ``R``, s (``den'(0) / den(0)``)."""
        _, den = self.polynomials()
        return float(den[-2] / den[-1]) if den.size > 1 else 0.0


@dataclass(frozen=True, eq=False)
class InternalZeros:
    """The zeros ``N`` of the internal inner-loop model, split as the equaliser needs them.

    ``N = N_load N_other`` (normalised to 1 at ``s = 0``); the equaliser inverts
    ``N_eq = N_load N_other_eq``.

    Attributes
    ----------
    load : bool
        ``N_load`` is the structure-on-spring polynomial ``(m s^2 + c s + k_st + k_lc) /
        (k_st + k_lc)`` (else 1).
    other : ndarray
        ``N_other`` in ``s``, highest power first.
    other_eq : ndarray
        ``N_other`` with right-half-plane zeros mirrored and lightly damped ones damped.
    mirrored : int
        Zeros mirrored from the right half-plane.
    damped : int
        Zeros given :data:`MIN_ZERO_DAMPING`.
    """

    load: bool
    other: np.ndarray
    other_eq: np.ndarray
    mirrored: int = 0
    damped: int = 0


def structure_on_spring(structure: StructureModel, k_lc: float) -> np.ndarray:
    """``N_P(s) = m_st s^2 + c_st s + k_st + k_lc`` (highest power first), N/m."""
    return np.array([structure.m_st, structure.c_st, structure.k_st + k_lc])


def _poly_from_roots(roots: list[complex]) -> np.ndarray:
    """Real polynomial with these roots, normalised to 1 at ``s = 0`` (roots non-zero)."""
    if not roots:
        return np.array([1.0])
    p = np.real(np.poly(roots))
    return p / p[-1]


def split_zeros(
    num: np.ndarray, structure: StructureModel | None = None, k_lc: float | None = None
) -> InternalZeros:
    """Split the zeros of an inner-loop model's ``num(s)`` for the equaliser.

    Parameters
    ----------
    num : array_like
        ``N(s)``, highest power first, ``N(0) != 0``.
    structure, k_lc : optional
        The structure model and added-compliance stiffness: a complex zero pair within
        :data:`LOAD_ZERO_TOLERANCE` of the roots of ``m s^2 + c s + k_st + k_lc`` becomes
        ``N_load``.

    Returns
    -------
    InternalZeros
    """
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
    if num.size == 0 or num[-1] == 0:
        raise InputError("the inner-loop model's numerator vanishes at s = 0")
    zeros = list(np.roots(num)) if num.size > 1 else []
    load = False
    if structure is not None and k_lc is not None and len(zeros) >= 2:
        target = np.roots(structure_on_spring(structure, k_lc))
        if np.iscomplexobj(target) and np.all(np.abs(target.imag) > 0):
            p = target[np.argmax(target.imag)]
            dist = [abs(z - p) / abs(p) for z in zeros]
            i = int(np.argmin(dist))
            if dist[i] <= LOAD_ZERO_TOLERANCE:
                zi = zeros.pop(i)
                j = int(np.argmin([abs(z - np.conj(zi)) for z in zeros]))
                zeros.pop(j)
                load = True
    other = _poly_from_roots(zeros)
    eq_roots = []
    mirrored = damped = 0
    for z in zeros:
        if z.real > 0:
            z = complex(-z.real, z.imag)
            mirrored += 1
        mod = abs(z)
        if mod > 0 and -z.real / mod < MIN_ZERO_DAMPING:
            zeta = MIN_ZERO_DAMPING
            z = complex(-zeta * mod, math.copysign(mod * math.sqrt(1 - zeta**2), z.imag or 1.0))
            damped += 1
        eq_roots.append(z)
    return InternalZeros(load, other, _poly_from_roots(eq_roots), mirrored, damped)


@dataclass(frozen=True, eq=False)
class Equaliser:
    """``E(s) = R(s) D(s) / (K N_eq(s))`` for an internal inner-loop model.

    Attributes
    ----------
    inner_loop : InnerLoopModel
        The internal model ``K exp(-s tau) N / D`` it inverts (``N`` with its load zeros
        replaced, see :class:`InternalZeros`).
    zeros : InternalZeros
    rolloff : Rolloff
        ``R`` as used (its order raised to the relative degree where needed).
    k_lc : float
        Added compliance, N/m.
    structure_on_spring : ndarray
        ``m s^2 + c s + k_st + k_lc`` of the structure model, N/m.
    notes : list of str
    """

    inner_loop: InnerLoopModel
    zeros: InternalZeros
    rolloff: Rolloff
    k_lc: float
    structure_on_spring: np.ndarray
    notes: list[str] = field(default_factory=list)

    @property
    def numerator_s(self) -> np.ndarray:
        """``w_R^r D(s)``, highest power first."""
        c, _ = self.rolloff.polynomials()
        return c * np.asarray(self.inner_loop.den, dtype=float)

    @property
    def denominator_s(self) -> np.ndarray:
        """``K den_R(s) N_load(s) N_other_eq(s)``, highest power first."""
        _, den_r = self.rolloff.polynomials()
        n_load = self.load_polynomial()
        return self.inner_loop.gain * np.polymul(np.polymul(den_r, n_load), self.zeros.other_eq)

    def load_polynomial(self) -> np.ndarray:
        """``N_load(s)`` normalised to 1 at ``s = 0`` (``[1.0]`` without a load factor)."""
        if not self.zeros.load:
            return np.array([1.0])
        n_p = self.structure_on_spring
        return n_p / n_p[-1]

    def response(self, f_hz: np.ndarray) -> np.ndarray:
        """``E(j 2 pi f)`` (m/m: it scales the force demand)."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        return np.polyval(self.numerator_s, s) / np.polyval(self.denominator_s, s)

    def allpass_delay_s(self) -> float:
        """Low-frequency delay of the all-pass ``N / N_eq`` left by mirrored zeros, s."""
        other, eq = self.zeros.other, self.zeros.other_eq
        return float(eq[-2] - other[-2]) if other.size > 1 else 0.0

    def added_delay_s(self) -> float:
        """Delay the equaliser adds to the inner loop's at low frequency, s."""
        return self.rolloff.group_delay_s() + self.allpass_delay_s()

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "rolloff_order": self.rolloff.order,
            "rolloff_hz": self.rolloff.corner_hz,
            "rolloff_delay_s": self.rolloff.group_delay_s(),
            "inverted_poles": int(np.asarray(self.inner_loop.den).size - 1),
            "inverted_zeros": int(self.zeros.other.size - 1) + (2 if self.zeros.load else 0),
            "load_zeros_from_structure": self.zeros.load,
            "mirrored_zeros": self.zeros.mirrored,
            "damped_zeros": self.zeros.damped,
            "allpass_delay_s": self.allpass_delay_s(),
            "order": int(self.denominator_s.size - 1),
        }


def relative_degree(inner_loop: InnerLoopModel) -> int:
    """``deg D - deg N`` of the model's rational factor (0 for a pure delay)."""
    if inner_loop.kind != "delay-rational":
        return 0
    return int(np.asarray(inner_loop.den).size - np.asarray(inner_loop.num).size)


def design_equaliser(
    inner_loop: InnerLoopModel,
    rolloff: Rolloff,
    structure: StructureModel | None = None,
    k_lc: float | None = None,
) -> Equaliser:
    """The equaliser of an internal inner-loop model (see the module docstring).

    Parameters
    ----------
    inner_loop : InnerLoopModel
        ``K exp(-s tau)`` or ``K exp(-s tau) num/den``.
    rolloff : Rolloff
        ``R``; its order is raised to the relative degree of ``num/den`` if lower.
    structure, k_lc : optional
        Structure model and added compliance (for the load zeros, and recorded).

    Returns
    -------
    Equaliser
        Its :attr:`Equaliser.inner_loop` has the load zeros replaced (what the compensator
        must use inside so that they cancel).
    """
    rel = relative_degree(inner_loop)
    notes = []
    if rolloff.order < rel:
        notes.append(
            f"roll-off order raised from {rolloff.order} to {rel}, the relative degree of the"
            " inner-loop dynamics it inverts"
        )
        rolloff = Rolloff(rel, rolloff.corner_hz)
    num = np.asarray(inner_loop.num if inner_loop.kind == "delay-rational" else (1.0,), float)
    zeros = split_zeros(num, structure, k_lc)
    n_p = (
        structure_on_spring(structure, k_lc)
        if structure is not None and k_lc is not None
        else np.array([1.0])
    )
    internal = inner_loop
    if zeros.load:
        new_num = np.polymul(n_p / n_p[-1], zeros.other)
        internal = dataclasses.replace(inner_loop, num=tuple(float(v) for v in new_num))
    if zeros.mirrored:
        notes.append(
            f"{zeros.mirrored} right-half-plane zero(s) of the inner loop mirrored: their"
            " all-pass phase is part of the designed delay"
        )
    if zeros.damped:
        notes.append(
            f"{zeros.damped} lightly damped zero(s) of the inner loop inverted with damping"
            f" {MIN_ZERO_DAMPING:g}"
        )
    return Equaliser(internal, zeros, rolloff, float(k_lc or math.nan), n_p, notes)
