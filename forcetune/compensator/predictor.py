"""The outer-loop compensator: a Smith predictor for the inner loop, as two discrete filters.

The law is ``x_cmd = G_r f_des + G_y x_st`` (``contracts.md``), with ``x_st`` the *measured*
structure displacement.  Models (hats dropped): ``S = 1/(m_st s^2 + c_st s + k_st)``,
``P = k_lc S / (1 + k_lc S)`` (piston to structure), ``IL`` the inner-loop model used inside
the compensator (``K exp(-s tau)``, optionally times ``num(s)/den(s)``).

Two forms, with the same nominal closed loop ``f / f_des = IL`` when the models are exact:

``smith``
    The paper's Smith predictor (Sivaselvan et al. 2008, Fig. 12; ``physics.md`` section 4),
    ``x_cmd = f_des/k_lc + P x_cmd + (x_st - P IL x_cmd)``, solved for ``x_cmd``:
    ``G_y = 1/D``, ``G_r = 1/(k_lc D)``, ``D = 1 - P (1 - IL)``.
    The zeros of ``D`` (roots of ``m s^2 + c s + k_st + k_lc IL(s)``) are poles of *both*
    filters.  The delay inside ``IL`` acts on the ``k_lc`` part of the stiffness like a
    negative damping ``-k_lc tau``; when ``c_st < k_lc tau`` (the paper rig's case 1:
    29 N s/m against 110 N s/m) ``G_r`` and ``G_y`` are unstable.  The closed loop is still
    stable in exact arithmetic (the mode cancels between the two filters), but ``G_r``
    runs open loop on ``f_des``: its output grows without bound (time constant 1.9 s on
    the paper rig) and the cancellation is lost to rounding within a minute in double
    precision, seconds in single.  Such a design is refused by the pole check.

``predictive`` (default)
    ``G_y = Q``, a causal predictor of ``x_st`` one inner-loop delay ahead,
    ``Q(s) ~ 1/IL(s)``: the Taylor expansion of ``B(s)/IL(s)`` at ``s = 0`` to order ``N``
    over ``B(s) = (1 + s tau_f)^N`` (roll-off at ``f_c = 1/(2 pi tau_f)``); and
    ``G_r = 1/k_lc + S (1 - Q IL)``: the structure model only supplies what the predictor
    misses, ``1 - Q IL = O(s^(N+1))``.  With exact models ``f / f_des = IL`` exactly as for
    the Smith predictor (this is the same internal-model structure with a stable filter
    ``Q`` in place of ``1/D``; ``Q = 1/D`` gives the Smith predictor back).  Both filters
    are stable for any structure (their poles are those of ``S``, ``Q`` and the delay
    element), and the force is far less sensitive to errors of the structure model: on the
    paper rig, case 1, a 3 % error of ``m_st`` moves ``|f/f_des|`` by under 1 % instead of
    -22 %/+20 %.  The price is a gain ``|Q|`` of a few above the roll-off on the noise of
    the ``x_st`` sensor.

``predictive`` with an equaliser (``rolloff`` given)
    ``G_r -> E G_r`` with ``E = R D / (K N_eq)`` (:mod:`forcetune.compensator.equaliser`):
    ``f / f_des = exp(-s tau) R`` with exact models instead of ``IL``.  Written out,

        G_r = w_R^r [B X D - k_lc K exp(-s tau) T N_o] / (k_lc K den_R N_o,eq M B)

    with ``Q = T / B``, ``M = m s^2 + c s + k_st``, ``N = N_load N_o`` the internal model's
    zeros and ``X = (M + k_lc) / N_load`` (a constant when the load zeros are the structure
    on its spring): ``D``'s poles and the load zeros cancel analytically, so ``G_r`` holds
    only the structure's poles, ``Q``'s, ``R``'s, those of ``N_o,eq`` and the delay
    element's (order ``2 + N + r + deg N_o + 3`` for Thiran 3).  The alternative, ``E``
    multiplied onto the unequalised ``G_r``, puts the structure's and the load pair's
    lightly damped poles side by side in one polynomial, which double precision cannot
    hold (see the equaliser module).

Discretisation: the rational parts (``S``, ``P``, ``Q``, ``num/den``) with the bilinear
transform at the compensator's rate (prewarping optional), the delay as ``z^-n`` times a
fractional-delay element (:mod:`forcetune.compensator.fractional_delay`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.compensator.coefficients import Coefficients, DiscreteTF
from forcetune.compensator.equaliser import Equaliser, Rolloff, design_equaliser
from forcetune.compensator.fractional_delay import FractionalDelay, fractional_delay
from forcetune.compensator.zpoly import (
    bilinear,
    bilinear_polynomial,
    cancel_common_roots,
    evaluate,
    padd,
    pmul,
    trim,
    warped_frequency,
)
from forcetune.errors import InputError
from forcetune.sysid.model import InnerLoopModel, StructureModel

FORMS = ("predictive", "smith")


def _series(p_desc: np.ndarray, n: int) -> np.ndarray:
    """Ascending power-series coefficients (length ``n + 1``) of a numpy-layout polynomial."""
    a = np.asarray(p_desc, dtype=float)[::-1]
    out = np.zeros(n + 1)
    out[: min(a.size, n + 1)] = a[: n + 1]
    return out


def _series_div(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Power series ``a / b`` (ascending, same length), ``b[0] != 0``."""
    c = np.zeros_like(a)
    for k in range(a.size):
        c[k] = (a[k] - np.dot(b[1 : k + 1], c[k - 1 :: -1][:k])) / b[0]
    return c


def predictor_filter(
    inner_loop: InnerLoopModel, order: int, corner_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """The continuous predictor ``Q(s) = T(s) / (1 + s tau_f)^N``, ``Q ~ 1/IL`` near DC.

    ``T`` is the Taylor expansion at ``s = 0`` of ``(1 + s tau_f)^N / IL(s)`` to order
    ``N``, so ``1 - Q IL = O(s^(N+1))``.

    Parameters
    ----------
    inner_loop : InnerLoopModel
        ``IL(s) = K exp(-s tau) num(s)/den(s)``.
    order : int
        ``N`` (1 predicts with velocity, 2 adds acceleration, ...); 0 gives ``Q = 1/K``.
    corner_hz : float
        Roll-off frequency ``1 / (2 pi tau_f)``, Hz.

    Returns
    -------
    num, den : ndarray
        Polynomials in ``s`` (highest power first).
    """
    n = int(order)
    if n < 0:
        raise InputError(f"predictor order must be non-negative, got {order!r}")
    if not (math.isfinite(corner_hz) and corner_hz > 0):
        raise InputError(f"predictor corner frequency must be positive, got {corner_hz!r} Hz")
    tau_f = 1.0 / (2 * math.pi * corner_hz)
    # B(s) = (1 + s tau_f)^N, ascending.
    b = np.array([math.comb(n, i) * tau_f**i for i in range(n + 1)])
    # 1/IL = exp(s tau) den(s) / (K num(s)).
    exp_series = np.array([inner_loop.tau_s**i / math.factorial(i) for i in range(n + 1)])
    if inner_loop.kind == "delay-rational":
        rational = _series_div(_series(inner_loop.den, n), _series(inner_loop.num, n))
    else:
        rational = np.eye(1, n + 1)[0]
    inv = np.convolve(exp_series, rational)[: n + 1] / inner_loop.gain
    t = np.convolve(inv, b)[: n + 1]
    return t[::-1].copy(), b[::-1].copy()


def discretise_inner_loop(
    inner_loop: InnerLoopModel,
    sample_rate_hz: float,
    delay_method: str = "thiran",
    delay_order: int = 3,
    prewarp_hz: float | None = None,
) -> tuple[np.ndarray, np.ndarray, FractionalDelay]:
    """``IL(z) = K z^-n F(z) R(z)``: delay element times the bilinear image of ``num/den``.

    Returns
    -------
    num, den : ndarray
        In ascending powers of ``z^-1``.
    delay : FractionalDelay
        The delay element used.
    """
    fd = fractional_delay(inner_loop.tau_s * sample_rate_hz, delay_method, delay_order)
    num, den = inner_loop.gain * fd.num, fd.den
    if inner_loop.kind == "delay-rational":
        rn, rd = bilinear(inner_loop.num, inner_loop.den, sample_rate_hz, prewarp_hz)
        num, den = pmul(num, rn), pmul(den, rd)
    return num, den, fd


def _normalise(num: np.ndarray, den: np.ndarray, unit: str) -> tuple[DiscreteTF, int]:
    num, den = trim(num), trim(den)
    num, den = num / den[0], den / den[0]
    num, den, cancelled = cancel_common_roots(num, den)
    return DiscreteTF(trim(num), trim(den), unit), cancelled


@dataclass(frozen=True, eq=False)
class CompensatorDesign:
    """A discrete outer-loop compensator and the models it was built from.

    Attributes
    ----------
    form : {"predictive", "smith"}
    sample_rate_hz : float
        Compensator rate, Hz.
    structure : StructureModel
        Structure model ``m_st, c_st, k_st`` used inside.
    k_lc : float
        Added-compliance stiffness used inside, N/m.
    inner_loop : InnerLoopModel
        Inner-loop model used inside (its ``tau_s`` is the internal delay).
    delay : FractionalDelay
        Realisation of the internal delay.
    g_r, g_y : DiscreteTF
        ``x_cmd = G_r f_des + G_y x_st``.
    prewarp_hz : float or None
    predictor_order : int
        ``N`` of ``Q`` (``predictive`` form).
    predictor_corner_hz : float
        Roll-off of ``Q``, Hz (``predictive`` form).
    cancelled : int
        Pole-zero pairs cancelled while normalising the filters.
    parts : dict
        The discrete building blocks (``S``, ``P``, ``IL``, ``Q`` and ``E``) as
        ``(num, den)``.
    equaliser : Equaliser or None
        The inner-loop equaliser in the ``f_des`` path (``predictive`` form only).
    """

    form: str
    sample_rate_hz: float
    structure: StructureModel
    k_lc: float
    inner_loop: InnerLoopModel
    delay: FractionalDelay
    g_r: DiscreteTF
    g_y: DiscreteTF
    prewarp_hz: float | None = None
    predictor_order: int = 0
    predictor_corner_hz: float = float("nan")
    cancelled: int = 0
    parts: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    equaliser: Equaliser | None = None

    @property
    def internal_delay_s(self) -> float:
        """Delay of the inner-loop model inside the compensator, s."""
        return self.inner_loop.tau_s

    def response(self, f_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``G_r`` (m/N) and ``G_y`` (m/m) of the discrete filters at ``f_hz`` (Hz)."""
        fs = self.sample_rate_hz
        return self.g_r.frequency_response(f_hz, fs), self.g_y.frequency_response(f_hz, fs)

    def continuous_response(
        self, f_hz: np.ndarray, warp: bool = True, delay_response: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``G_r`` and ``G_y`` from the continuous formulas of the module docstring.

        Parameters
        ----------
        f_hz : ndarray
            Frequencies, Hz.
        warp : bool
            Evaluate the rational parts at the bilinear transform's warped frequency (so
            that only the delay element differs from the discrete filters).
        delay_response : ndarray, optional
            Use this for ``exp(-j w tau)`` (e.g. the delay element's own response);
            default the ideal delay.
        """
        f_hz = np.asarray(f_hz, dtype=float)
        fw = warped_frequency(f_hz, self.sample_rate_hz, self.prewarp_hz) if warp else f_hz
        s = 2j * np.pi * fw
        il = self.inner_loop
        delay = np.exp(-2j * np.pi * f_hz * il.tau_s) if delay_response is None else delay_response
        il_h = il.gain * delay
        if il.kind == "delay-rational":
            il_h = il_h * np.polyval(il.num, s) / np.polyval(il.den, s)
        st = self.structure
        sc = 1.0 / (st.m_st * s**2 + st.c_st * s + st.k_st)
        k = self.k_lc
        if self.form == "smith":
            p = k * sc / (1 + k * sc)
            g_y = 1.0 / (1.0 - p * (1.0 - il_h))
            return g_y / k, g_y
        qn, qd = predictor_filter(il, self.predictor_order, self.predictor_corner_hz)
        q = np.polyval(qn, s) / np.polyval(qd, s)
        g_r = 1.0 / k + sc * (1.0 - q * il_h)
        if self.equaliser is not None:
            eq = self.equaliser
            g_r = g_r * np.polyval(eq.numerator_s, s) / np.polyval(eq.denominator_s, s)
        return g_r, q

    def poles(self) -> dict[str, np.ndarray]:
        """Poles of ``G_r`` and ``G_y`` in the z-plane."""
        return {"G_r": self.g_r.poles(), "G_y": self.g_y.poles()}

    def max_pole_radius(self) -> float:
        """Largest ``|z|`` of any pole of ``G_r`` or ``G_y`` (stable filters: below 1)."""
        radii = [np.max(np.abs(p)) for p in self.poles().values() if p.size]
        return float(max(radii)) if radii else 0.0

    def is_stable(self) -> bool:
        """Both filters have all their poles strictly inside the unit circle."""
        return self.g_r.is_stable() and self.g_y.is_stable()

    def conditioning(self, f_hz: np.ndarray) -> dict[str, float]:
        """How well the direct-form coefficients reproduce the designed filters over ``f_hz``.

        Returns
        -------
        dict
            ``double``: largest relative difference between the direct-form response and
            the response assembled from the building blocks; ``single``: the same with the
            coefficients rounded to float32 (what a single-precision controller would run).
        """
        ref_r, ref_y = self._assembled_response(f_hz)
        out = {}
        for name, dtype in (("double", np.float64), ("single", np.float32)):
            errs = []
            for tf, ref in ((self.g_r, ref_r), (self.g_y, ref_y)):
                num = np.asarray(tf.num, dtype=dtype).astype(float)
                den = np.asarray(tf.den, dtype=dtype).astype(float)
                h = evaluate(num, f_hz, self.sample_rate_hz) / evaluate(
                    den, f_hz, self.sample_rate_hz
                )
                errs.append(float(np.max(np.abs(h / ref - 1.0))))
            out[name] = max(errs)
        return out

    def _assembled_response(self, f_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        fs = self.sample_rate_hz

        def ev(key: str) -> np.ndarray:
            n, d = self.parts[key]
            return evaluate(n, f_hz, fs) / evaluate(d, f_hz, fs)

        il, k = ev("IL"), self.k_lc
        if self.form == "smith":
            g_y = 1.0 / (1.0 - ev("P") * (1.0 - il))
            return g_y / k, g_y
        q = ev("Q")
        g_r = 1.0 / k + ev("S") * (1.0 - q * il)
        return (g_r * ev("E") if "E" in self.parts else g_r), q

    def coefficients(
        self, model: dict[str, Any] | None = None, extra_delay: dict[str, Any] | None = None
    ) -> Coefficients:
        """The contract's coefficient file for this design.

        Parameters
        ----------
        model : dict, optional
            What to record under ``model`` (the identified model it was designed from).
        extra_delay : dict, optional
            Extra entries of the ``delay`` section (after ``method`` and ``order``).
        """
        delay = self.delay.to_dict()
        delay["internal_delay_s"] = self.internal_delay_s
        delay.update(extra_delay or {})
        return Coefficients(
            sample_rate_hz=float(self.sample_rate_hz),
            g_r=self.g_r,
            g_y=self.g_y,
            model=model if model is not None else {},
            delay=delay,
        )

    def describe(self) -> dict[str, Any]:
        """Design parameters, JSON-ready."""
        d: dict[str, Any] = {
            "form": self.form,
            "sample_rate_hz": self.sample_rate_hz,
            "internal_delay_s": self.internal_delay_s,
            "inner_loop_kind": self.inner_loop.kind,
            "inner_loop_gain": self.inner_loop.gain,
            "prewarp_hz": self.prewarp_hz,
            "structure": {
                "m_st": self.structure.m_st,
                "c_st": self.structure.c_st,
                "k_st": self.structure.k_st,
            },
            "k_lc": self.k_lc,
            "G_r_order": [int(self.g_r.num.size - 1), int(self.g_r.den.size - 1)],
            "G_y_order": [int(self.g_y.num.size - 1), int(self.g_y.den.size - 1)],
            "max_pole_radius": self.max_pole_radius(),
            "cancelled_pole_zero_pairs": self.cancelled,
        }
        if self.form == "predictive":
            d["predictor_order"] = self.predictor_order
            d["predictor_corner_hz"] = self.predictor_corner_hz
        d["equaliser"] = None if self.equaliser is None else self.equaliser.describe()
        return d


def design_compensator(
    structure: StructureModel,
    k_lc: float,
    inner_loop: InnerLoopModel,
    sample_rate_hz: float = 1024.0,
    *,
    form: str = "predictive",
    delay_method: str = "thiran",
    delay_order: int = 3,
    prewarp_hz: float | None = None,
    predictor_order: int = 3,
    predictor_corner_hz: float = 40.0,
    rolloff: Rolloff | None = None,
) -> CompensatorDesign:
    """Build the discrete ``G_r``, ``G_y`` of a compensator (see the module docstring).

    Parameters
    ----------
    structure : StructureModel
        ``m_st`` (kg), ``c_st`` (N s/m), ``k_st`` (N/m) of the structure model.
    k_lc : float
        Added-compliance stiffness, N/m.
    inner_loop : InnerLoopModel
        Inner-loop model used inside the compensator (kind ``delay`` or
        ``delay-rational``); its ``tau_s`` is the internal delay.
    sample_rate_hz : float
        Compensator (outer-loop) rate, Hz.
    form : {"predictive", "smith"}
    delay_method : {"thiran", "lagrange", "pade"}
    delay_order : int
        Order of the fractional-delay element.
    prewarp_hz : float, optional
        Prewarping frequency of the bilinear transform, Hz.
    predictor_order : int
        ``N`` of the predictor ``Q`` (``predictive`` only).
    predictor_corner_hz : float
        Roll-off frequency of ``Q``, Hz (``predictive`` only).
    rolloff : Rolloff, optional
        Equalise the inner loop (``predictive`` only): the roll-off ``R`` of the equaliser
        (:mod:`forcetune.compensator.equaliser`).  Its zeros that are the structure on its
        spring are then taken from the structure model, in ``Q`` as well.

    Returns
    -------
    CompensatorDesign
        The filters are *not* checked here: see :meth:`CompensatorDesign.is_stable`.
    """
    if form not in FORMS:
        raise InputError(f"unknown compensator form {form!r}; choose {', '.join(FORMS)}")
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise InputError(f"sample rate must be positive, got {sample_rate_hz!r}")
    if not (math.isfinite(k_lc) and k_lc > 0):
        raise InputError(f"k_lc must be positive, got {k_lc!r}")
    if rolloff is not None and form != "predictive":
        raise InputError("the inner-loop equaliser needs the predictive form")
    fs = float(sample_rate_hz)
    m, c, kst = structure.m_st, structure.c_st, structure.k_st
    eq = None
    if rolloff is not None:
        eq = design_equaliser(inner_loop, rolloff, structure, k_lc)
        inner_loop = eq.inner_loop
    s_num, s_den = bilinear([1.0], [m, c, kst], fs, prewarp_hz)
    p_num, p_den = bilinear([k_lc], [m, c, kst + k_lc], fs, prewarp_hz)
    l_num, l_den, fd = discretise_inner_loop(inner_loop, fs, delay_method, delay_order, prewarp_hz)
    parts: dict[str, tuple[np.ndarray, np.ndarray]] = {
        "S": (s_num, s_den),
        "P": (p_num, p_den),
        "IL": (l_num, l_den),
    }
    if form == "smith":
        # D = 1 - P (1 - IL) = (A Ld - B Ld + B Ln) / (A Ld)
        num_y = pmul(p_den, l_den)
        den_y = padd(num_y, -pmul(p_num, l_den), pmul(p_num, l_num))
        g_y, c1 = _normalise(num_y, den_y, "m/m")
        g_r, c2 = _normalise(num_y / k_lc, den_y, "m/N")
        q_order, corner = 0, float("nan")
    else:
        q_order, corner = int(predictor_order), float(predictor_corner_hz)
        if corner >= fs / 2:
            raise InputError(
                f"predictor corner {corner:g} Hz must be below Nyquist ({fs / 2:g} Hz)"
            )
        qs_num, qs_den = predictor_filter(inner_loop, q_order, corner)
        q_num, q_den = bilinear(qs_num, qs_den, fs, prewarp_hz)
        parts["Q"] = (q_num, q_den)
        if eq is None:
            # G_r = 1/k + S (1 - Q IL) = (Sd Qd Ld + k Sn (Qd Ld - Qn Ln)) / (k Sd Qd Ld)
            qd_ld = pmul(q_den, l_den)
            w_num = padd(qd_ld, -pmul(q_num, l_num))
            num_r = padd(pmul(s_den, qd_ld), k_lc * pmul(s_num, w_num))
            den_r = k_lc * pmul(s_den, qd_ld)
        else:
            num_r, den_r = _equalised_g_r(eq, qs_num, qs_den, [m, c, kst], fd, fs, prewarp_hz)
            parts["E"] = bilinear(eq.numerator_s, eq.denominator_s, fs, prewarp_hz)
        g_r, c1 = _normalise(num_r, den_r, "m/N")
        g_y, c2 = _normalise(q_num, q_den, "m/m")
    return CompensatorDesign(
        form=form,
        sample_rate_hz=fs,
        structure=structure,
        k_lc=float(k_lc),
        inner_loop=inner_loop,
        delay=fd,
        g_r=g_r,
        g_y=g_y,
        prewarp_hz=prewarp_hz,
        predictor_order=q_order,
        predictor_corner_hz=corner,
        cancelled=c1 + c2,
        parts=parts,
        equaliser=eq,
    )


def _equalised_g_r(
    eq: Equaliser,
    t_s: np.ndarray,
    b_s: np.ndarray,
    m_s: list[float],
    fd: FractionalDelay,
    fs: float,
    prewarp_hz: float | None,
) -> tuple[np.ndarray, np.ndarray]:
    """``E G_r`` of the predictive form over its cancelled common denominator.

    ``G_r = w^r [B X D - k K exp(-s tau) T N_o] / (k K den_R N_o,eq M B)`` (module
    docstring): each polynomial in ``s`` is mapped by the bilinear transform over the
    denominator's degree, and the delay element multiplies the second term.
    """
    il, k = eq.inner_loop, eq.k_lc
    w_r, den_r = eq.rolloff.polynomials()
    n_p = eq.structure_on_spring
    x = n_p[-1:] if eq.zeros.load else n_p
    d = np.asarray(il.den if il.kind == "delay-rational" else (1.0,), dtype=float)
    a = w_r * np.polymul(np.polymul(b_s, x), d)
    c = w_r * k * il.gain * np.polymul(t_s, eq.zeros.other)
    den = k * il.gain * np.polymul(np.polymul(np.polymul(den_r, eq.zeros.other_eq), m_s), b_s)
    n = den.size - 1
    a_z, c_z, den_z = (bilinear_polynomial(p, n, fs, prewarp_hz) for p in (a, c, den))
    return padd(pmul(a_z, fd.den), -pmul(c_z, fd.num)), pmul(den_z, fd.den)


def with_delay(inner_loop: InnerLoopModel, tau_s: float) -> InnerLoopModel:
    """The same inner-loop model with another delay (the internal-delay search varies it)."""
    return dataclasses.replace(inner_loop, tau_s=float(tau_s))


def with_gain(inner_loop: InnerLoopModel, gain: float) -> InnerLoopModel:
    """The same inner-loop model with another gain (the internal-model search varies it)."""
    return dataclasses.replace(inner_loop, gain=float(gain))
