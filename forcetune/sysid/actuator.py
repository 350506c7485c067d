"""The actuator under position control: a physical model that predicts the inner loop on
another spring.

Physics (``physics.md`` section 2).  The rig's controller, its valve and the transport
delay turn the position error into valve flow; the flow moves the piston and compresses
the oil; the force in the added compliance loads the piston.  With the piston area ``A``
factored out, and ``s = j 2 pi f``::

    g(s) (x_ref - x_p) = D(s) x_p + E(s) f,
    g = K_v exp(-s T) V(s) C(s),          (controller, valve, transport delay; 1/s)
    D = s + (s + a_3) m_p s^2 / k_h,       (piston velocity and the oil column)
    E = (s + a_3) / k_h,                   (the oil's compliance and leakage under load)

``K_v = gamma2 K_v kp / A`` is the velocity-loop gain, ``V`` the valve's dynamics
(first- or second-order), ``C`` the controller's shape normalised to its proportional
gain (1 for P; ``1 + w_i/s + (s/w_d) / (1 + s/w_f)`` for PID with a filtered
derivative, either term optional), ``k_h = 2 kappa A / L`` the oil column's stiffness, ``a_3 = 2 kappa
gamma_1 / (A L)`` the leakage rate and ``m_p`` the moving mass.  The reference the
controller sees is the logged command through ``K_c exp(-s T_c)`` (the hold of the outer
rate's command, a calibration scale): outside the loop.  So ``x_p = H_c x_cmd - H_l f``
with the command and load paths

    H_c = K_c exp(-s T_c) g / (g + D),     H_l = E / (g + D),

and the structure on its spring makes ``f = Z_L x_p`` with ``Z_L = k_lc M / (M + k_lc)``
and ``M = m_st s^2 + c_st s + k_st``.  The inner loop on a spring ``k_lc`` is therefore

    IL(s; k_lc) = H_c / (1 + H_l Z_L) = K_c exp(-s T_c) g / (g + D + E Z_L):

its zeros are the structure on its spring, and how deep its load pair is tells the oil's
compliance ``1/k_h``.  From one spring ``H_c`` and ``H_l`` cannot be separated without a
model; this low-parameter physical form separates them, and predicts the loop with
another spring ``k_lc'`` on the same structure (:meth:`ActuatorModel.inner_loop`), or
carries the measured FRF there (:meth:`ActuatorModel.predict_frf`: the measurement times
``(1 + H_l Z_L(k_lc)) / (1 + H_l Z_L(k_lc'))``, which keeps what the model does not hold).

Fit (:func:`fit_actuator`): weighted nonlinear least squares to the measured inner-loop
FRF and its standard deviation (:func:`~forcetune.sysid.frf_fit.fit_frf`), with the
structure and ``k_lc`` identified from their own FRFs; positive parameters are fitted as
logarithms.  The form (valve order, integral and derivative action) is chosen by description
length from :data:`FORMS`; each is started from the open loop computed from the
measured FRF and from a few oil stiffnesses.  The parameters are effective ones: a
continuous model of a sampled controller (its hold and sampling delay land in ``T`` and
``T_c``; ``K_v`` and the valve trade against the delay) is not the rig file, but the
loop it predicts is the rig's (``benchmarks/spring_prediction.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune import ranges
from forcetune.errors import InputError
from forcetune.fileio import json_array, json_number
from forcetune.sysid.frf_fit import FrfFit, fit_frf, frf_noise_std, usable_lines
from forcetune.sysid.model import FRF, FitQuality, StructureModel, reading
from forcetune.sysid.order import description_length, worth_fitting

#: The parameters every form has (physical units), in fit order.
BASE_PARAMETERS = (
    "command_gain",  # K_c, m/m
    "command_delay_s",  # T_c, s
    "velocity_gain_per_s",  # K_v, 1/s
    "loop_delay_s",  # T, s
    "valve_hz",  # f_v = w_v / 2 pi, Hz
    "oil_stiffness_n_per_m",  # k_h, N/m
    "leakage_per_s",  # a_3, 1/s
    "moving_mass_kg",  # m_p, kg
)

#: What each optional element adds.
ELEMENTS = {
    "valve2": ("valve_zeta",),
    "integral": ("integral_hz",),
    "derivative": ("derivative_hz", "derivative_filter_hz"),
}

#: Forms tried, simplest first: first- or second-order valve; P, PI, PD or PID (the
#: derivative filtered).
FORMS: tuple[tuple[str, ...], ...] = (
    (),
    ("valve2",),
    ("integral",),
    ("derivative",),
    ("valve2", "integral"),
    ("integral", "derivative"),
)

#: Parameters fitted as they are (may be zero or negative); the others as logarithms.
LINEAR = ("command_delay_s", "loop_delay_s", "leakage_per_s")

#: Oil stiffnesses started from, as multiples of k_lc.
OIL_STARTS = (10.0, 100.0, 1000.0)
#: Evaluations of the fit of a form from its best start, and of each of several starts.
MAX_EVALUATIONS = 200
START_EVALUATIONS = 40

LAW = (
    "x_p/x_cmd = K_c exp(-s T_c) g / (g + s + (s + a_3)(m_p s^2 + Z_L)/k_h),"
    " g = K_v exp(-s T) V(s) C(s), Z_L = k_lc M/(M + k_lc), M = m_st s^2 + c_st s + k_st"
)


def ranges_of(name: str) -> ranges.PhysicalRange:
    """The physical range a parameter of the model must lie in (:mod:`forcetune.ranges`)."""
    if name.endswith("_hz"):
        return ranges.FREQUENCY
    if name.endswith("_per_s"):
        return ranges.RATE
    if name.endswith("_s"):
        return ranges.DELAY
    return {
        "command_gain": ranges.GAIN,
        "oil_stiffness_n_per_m": ranges.STIFFNESS,
        "moving_mass_kg": ranges.MASS,
        "valve_zeta": ranges.DAMPING_RATIO,
    }[name]


def parameter_names(form: tuple[str, ...]) -> tuple[str, ...]:
    """The parameters of a form, in fit order."""
    return BASE_PARAMETERS + tuple(p for e in form for p in ELEMENTS[e])


def load_impedance(structure: StructureModel, k_lc: float, s: np.ndarray) -> np.ndarray:
    """``Z_L = f / x_p = k_lc M / (M + k_lc)``, the structure on its spring seen from the
    piston, N/m (``M = m_st s^2 + c_st s + k_st``)."""
    m = structure.m_st * s**2 + structure.c_st * s + structure.k_st
    return k_lc * m / (m + k_lc)


@dataclass(frozen=True, eq=False)
class _Terms:
    """``g``, ``D``, ``E`` and the pieces their derivatives need, at ``s``."""

    s: np.ndarray
    p: dict[str, float]
    valve: np.ndarray  # V
    shape: np.ndarray  # C
    g: np.ndarray
    oil: np.ndarray  # (s + a_3) / k_h = E

    @classmethod
    def at(cls, p: dict[str, float], form: tuple[str, ...], s: np.ndarray) -> _Terms:
        w_v = 2 * np.pi * p["valve_hz"]
        if "valve2" in form:
            valve = 1 / (1 + 2 * p["valve_zeta"] * s / w_v + (s / w_v) ** 2)
        else:
            valve = 1 / (1 + s / w_v)
        shape = np.ones_like(s)
        if "integral" in form:
            shape = shape + 2 * np.pi * p["integral_hz"] / s
        if "derivative" in form:
            w_d, w_f = 2 * np.pi * p["derivative_hz"], 2 * np.pi * p["derivative_filter_hz"]
            shape = shape + (s / w_d) / (1 + s / w_f)
        g = p["velocity_gain_per_s"] * np.exp(-s * p["loop_delay_s"]) * valve * shape
        oil = (s + p["leakage_per_s"]) / p["oil_stiffness_n_per_m"]
        return cls(s, p, valve, shape, g, oil)

    def denominator(self, z: np.ndarray | float) -> np.ndarray:
        """``g + D + E Z`` (1/s)."""
        return self.g + self.s + self.oil * (self.p["moving_mass_kg"] * self.s**2 + z)


class _LoopModel:
    """``IL(s)`` on a given load ``Z_L`` as a :class:`~forcetune.sysid.relation.
    FrequencyModel` of the fit vector (logarithms of the positive parameters)."""

    def __init__(self, form: tuple[str, ...], z: np.ndarray):
        self.form = tuple(form)
        self.names = parameter_names(self.form)
        self.z = z
        self.log = np.array([n not in LINEAR for n in self.names])

    def physical(self, x: np.ndarray) -> dict[str, float]:
        v = np.where(self.log, np.exp(np.where(self.log, x, 0.0)), x)
        return dict(zip(self.names, v.tolist(), strict=True))

    def vector(self, p: dict[str, float]) -> np.ndarray:
        v = np.array([p[n] for n in self.names], dtype=float)
        return np.where(self.log, np.log(np.where(self.log, v, 1.0)), v)

    def response(self, x: np.ndarray, s: np.ndarray) -> np.ndarray:
        p = self.physical(x)
        t = _Terms.at(p, self.form, s)
        return p["command_gain"] * np.exp(-s * p["command_delay_s"]) * t.g / t.denominator(self.z)

    def jacobian(self, x: np.ndarray, s: np.ndarray) -> np.ndarray:
        """``d IL / d x`` (rows in :attr:`names` order), from the derivatives of ``log IL =
        log K_c - s T_c + log g - log(g + D + E Z)``."""
        p = self.physical(x)
        t = _Terms.at(p, self.form, s)
        q = t.denominator(self.z)
        il = p["command_gain"] * np.exp(-s * p["command_delay_s"]) * t.g / q
        through_g = 1 - t.g / q  # d log IL per d log g
        w_v = 2 * np.pi * p["valve_hz"]
        load = (p["moving_mass_kg"] * s**2 + self.z) / p["oil_stiffness_n_per_m"]
        rows = {
            "command_gain": np.ones_like(s),
            "command_delay_s": -s,
            "velocity_gain_per_s": through_g,
            "loop_delay_s": -s * through_g,
            "oil_stiffness_n_per_m": t.oil * (p["moving_mass_kg"] * s**2 + self.z) / q,
            "leakage_per_s": -load / q,
            "moving_mass_kg": -t.oil * p["moving_mass_kg"] * s**2 / q,
        }
        if "valve2" in self.form:
            zeta = p["valve_zeta"]
            # d log V / d log w_v = -(dq/dlog w) V with q = 1/V
            rows["valve_hz"] = (2 * zeta * s / w_v + 2 * (s / w_v) ** 2) * t.valve * through_g
            rows["valve_zeta"] = -2 * zeta * s / w_v * t.valve * through_g
        else:
            rows["valve_hz"] = (s / w_v) / (1 + s / w_v) * through_g
        if "integral" in self.form:
            w_i = 2 * np.pi * p["integral_hz"]
            rows["integral_hz"] = (w_i / s) / t.shape * through_g
        if "derivative" in self.form:
            w_d, w_f = 2 * np.pi * p["derivative_hz"], 2 * np.pi * p["derivative_filter_hz"]
            term = (s / w_d) / (1 + s / w_f)
            rows["derivative_hz"] = -term / t.shape * through_g
            rows["derivative_filter_hz"] = term * (s / w_f) / (1 + s / w_f) / t.shape * through_g
        return np.vstack([il * rows[n] for n in self.names])

    def bounds(self, f_hi: float) -> tuple[np.ndarray, np.ndarray]:
        """Fit bounds: each parameter's physical range (:func:`ranges_of`), frequencies
        also within ``[1e-3, 1e3]`` times the band's top ``f_hi`` (a valve or filter beyond
        that is not seen by the data), the valve's damping within [0.05, 20]; logarithms
        for the positive parameters."""
        lower = np.empty(len(self.names))
        upper = np.empty(len(self.names))
        for i, n in enumerate(self.names):
            rng = ranges_of(n)
            lo, hi = rng.lo, rng.hi
            if n.endswith("_hz"):
                lo, hi = max(lo, 1e-3 * f_hi), min(hi, 1e3 * f_hi)
            elif n == "valve_zeta":
                lo, hi = 0.05, 20.0
            if self.log[i]:  # a positive parameter: a range from 0 starts at 1e-12 of its top
                lower[i], upper[i] = math.log(max(lo, 1e-12 * hi)), math.log(hi)
            else:
                lower[i], upper[i] = lo, hi
        return lower, upper


@dataclass(frozen=True, eq=False)
class ActuatorModel:
    """The actuator under position control, identified on one spring (module docstring).

    Attributes
    ----------
    form : tuple of str
        Optional elements of :data:`ELEMENTS` (``valve2``, ``integral``, ``derivative``).
    params, params_std : dict of str to float
        :func:`parameter_names` of the form, physical units (the names say which).
    covariance : ndarray, shape (n, n)
        Of the parameters in :func:`parameter_names` order (scaled by ``max(1, chi2)``).
    k_lc : float
        The spring it was identified on, N/m.
    band_hz : (float, float)
    quality : FitQuality
        Against the measured inner-loop FRF.
    """

    form: tuple[str, ...]
    params: dict[str, float]
    params_std: dict[str, float]
    covariance: np.ndarray
    k_lc: float
    band_hz: tuple[float, float]
    quality: FitQuality | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def names(self) -> tuple[str, ...]:
        return parameter_names(self.form)

    def _terms(self, f_hz: np.ndarray) -> _Terms:
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        return _Terms.at(self.params, self.form, s)

    def command_path(self, f_hz: np.ndarray) -> np.ndarray:
        """``H_c = x_p / x_cmd`` with no force on the piston (m/m)."""
        t = self._terms(f_hz)
        p = self.params
        return p["command_gain"] * np.exp(-t.s * p["command_delay_s"]) * t.g / t.denominator(0.0)

    def load_path(self, f_hz: np.ndarray) -> np.ndarray:
        """``H_l = -x_p / f`` at a fixed command: the loop's compliance to the load (m/N)."""
        t = self._terms(f_hz)
        return t.oil / t.denominator(0.0)

    def unloaded_inner_loop(self, f_hz: np.ndarray) -> np.ndarray:
        """The inner loop with nothing on the piston (``k_lc = 0``): :meth:`command_path`."""
        return self.command_path(f_hz)

    def inner_loop(self, f_hz: np.ndarray, structure: StructureModel, k_lc: float) -> np.ndarray:
        """``x_p / x_cmd`` (m/m) with ``structure`` on a spring ``k_lc`` (N/m), at ``f_hz``
        (Hz, not rad/s)."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        model = _LoopModel(self.form, load_impedance(structure, k_lc, s))
        return model.response(model.vector(self.params), s)

    def inner_loop_std(
        self, f_hz: np.ndarray, structure: StructureModel, k_lc: float
    ) -> np.ndarray:
        """Standard deviation of :meth:`inner_loop`, same unit.

        First order in the actuator's parameters (their covariance) and in the
        structure's ``m_st, c_st, k_st`` (its covariance, taken as independent of the
        actuator's): near the coupled resonance of the new spring, the structure's damping
        is often what the prediction is least sure of.
        """
        f_hz = np.asarray(f_hz, dtype=float)
        s = 2j * np.pi * f_hz
        model = _LoopModel(self.form, load_impedance(structure, k_lc, s))
        x = model.vector(self.params)
        scale = np.array([self.params[n] if lg else 1.0 for n, lg in
                          zip(model.names, model.log, strict=True)])  # fmt: skip
        jac = model.jacobian(x, s) / scale[:, None]  # per physical parameter
        var = _variance(jac, np.asarray(self.covariance, dtype=float))
        st_cov = np.asarray(structure.covariance, dtype=float)
        if st_cov.shape == (3, 3) and np.all(np.isfinite(st_cov)):
            base = np.array([structure.m_st, structure.c_st, structure.k_st])
            rows = []
            for i in range(3):
                step = 1e-6 * abs(base[i])
                hi, lo = base.copy(), base.copy()
                hi[i] += step
                lo[i] -= step
                rows.append(
                    (self._on(hi, structure, k_lc, f_hz) - self._on(lo, structure, k_lc, f_hz))
                    / (2 * step)
                )
            var = var + _variance(np.vstack(rows), st_cov)
        return np.sqrt(var)

    def _on(self, mck: np.ndarray, structure: StructureModel, k_lc: float, f_hz) -> np.ndarray:
        """:meth:`inner_loop` with the structure's ``m, c, k`` replaced."""
        varied = StructureModel(*mck, structure.covariance, structure.band_hz)
        return self.inner_loop(f_hz, varied, k_lc)

    def respring_factor(
        self, f_hz: np.ndarray, structure: StructureModel, k_lc: float
    ) -> np.ndarray:
        """``IL(k_lc) / IL(self.k_lc) = (1 + H_l Z_L(self.k_lc)) / (1 + H_l Z_L(k_lc))``."""
        return self.load_change(f_hz, structure, self.k_lc, structure, k_lc)

    def load_change(
        self,
        f_hz: np.ndarray,
        structure: StructureModel,
        k_lc: float,
        other: StructureModel,
        other_k_lc: float,
    ) -> np.ndarray:
        """``IL`` with ``other`` on ``other_k_lc`` over ``IL`` with ``structure`` on ``k_lc``:
        ``(1 + H_l Z_L) / (1 + H_l Z_L')``, the load pair moved with the load (a structure
        drifting behind the spring, or another spring)."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        h_l = self.load_path(f_hz)
        here = load_impedance(structure, k_lc, s)
        there = load_impedance(other, other_k_lc, s)
        return (1 + h_l * here) / (1 + h_l * there)

    def predict_frf(self, frf: FRF, structure: StructureModel, k_lc: float) -> FRF:
        """The measured inner-loop FRF (on :attr:`k_lc`) carried to the spring ``k_lc``.

        The measurement times :meth:`respring_factor`: what the model does not hold of
        the loop (the part common to both springs) stays as measured; the standard
        deviation is the measurement's, scaled the same way.
        """
        factor = self.respring_factor(frf.f_hz, structure, k_lc)
        return FRF(frf.f_hz, frf.h * factor, frf.std * np.abs(factor), frf.input, frf.output,
                   frf.unit, frf.coherence, frf.periods)  # fmt: skip

    def validate(self, source: str = "actuator") -> None:
        """Check the parameters are finite and physical.

        Raises
        ------
        InputError
            Naming ``source``, the parameter and its value.
        """
        unknown = [e for e in self.form if e not in ELEMENTS]
        if unknown:
            raise InputError(f"{source}.form: unknown element {unknown[0]!r}")
        for n in self.names:
            v = self.params.get(n)
            if v is None:
                raise InputError(f"{source}.params: missing {n!r}")
            if not (math.isfinite(v) and (v >= 0 if n in LINEAR else v > 0)):
                raise InputError(f"{source}.params.{n} = {v!r} is not a physical value")
            ranges_of(n).check(v, f"{source}.params.{n}")
        ranges.STIFFNESS.check(self.k_lc, f"{source}.k_lc")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the model file's ``actuator``)."""
        d = {
            "law": LAW,
            "form": list(self.form),
            "params": dict(self.params),
            "params_std": dict(self.params_std),
            "covariance": np.asarray(self.covariance, dtype=float).tolist(),
            "covariance_order": list(self.names),
            "k_lc": self.k_lc,
            "band_hz": list(self.band_hz),
            "notes": list(self.notes),
        }
        if self.quality is not None:
            d.update(self.quality.to_dict())
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "actuator") -> ActuatorModel:
        """Inverse of :meth:`to_dict`.

        Raises
        ------
        InputError
            A missing key or a value that is not a number.
        """
        form = tuple(str(e) for e in d.get("form") or ())
        unknown = [e for e in form if e not in ELEMENTS]
        if unknown:
            raise InputError(
                f"{source}.form: unknown element {unknown[0]!r} (known: {', '.join(ELEMENTS)})"
            )
        with reading(source):
            params = {k: json_number(d["params"], k) for k in d["params"]}
            std = {k: json_number(d["params_std"], k) for k in d.get("params_std") or {}}
            n = len(parameter_names(form))
            model = cls(
                form=form,
                params=params,
                params_std=std,
                covariance=json_array(d, "covariance").reshape(n, n),
                k_lc=json_number(d, "k_lc"),
                band_hz=tuple(json_array(d, "band_hz").tolist()),
                quality=FitQuality.from_dict(d),
                notes=[str(v) for v in d.get("notes") or []],
            )
        model.validate(source)
        return model


def _variance(jac: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """``E|d h|^2`` at each line for ``d h = jac^T d theta`` (jac shape (n, L), complex)."""
    re = np.einsum("il,ij,jl->l", jac.real, cov, jac.real)
    im = np.einsum("il,ij,jl->l", jac.imag, cov, jac.imag)
    return np.maximum(re + im, 0.0)


# -- the fit ------------------------------------------------------------------------------
def _open_loop_start(frf: FRF) -> dict[str, float]:
    """Parameters of a P loop with a first-order valve from the measured FRF, ignoring the
    load: ``L = IL / (K_c - IL) ~ K_v exp(-s T) V / s``."""
    f, h = frf.f_hz, frf.h
    order = np.argsort(f)
    f, h = f[order], h[order]
    k_c = float(np.abs(np.mean(h[: min(3, h.size)])))
    w = 2 * np.pi * f
    with np.errstate(divide="ignore", invalid="ignore"):
        loop = h / (k_c - h)
    low = slice(0, max(3, f.size // 10))
    k_v = float(np.median(np.abs(loop[low]) * w[low]))
    # Phase of L s / K_v: -w (T + 1 / w_v) at low frequency.
    ph = np.unwrap(np.angle(loop * 1j * w))
    ph = ph - 2 * np.pi * np.round(ph[0] / (2 * np.pi))
    use = np.abs(loop) > 0.2
    use = use if use.sum() >= 3 else np.ones_like(use)
    t_total = float(-np.sum(w[use] * ph[use]) / np.sum(w[use] ** 2))
    f_hi = float(f.max())
    if not (math.isfinite(t_total) and t_total > 0):
        t_total = 1 / (2 * np.pi * 4 * f_hi)
    if not (math.isfinite(k_v) and k_v > 0):
        k_v = 2 * np.pi * f_hi
    return {
        "command_gain": k_c if math.isfinite(k_c) and k_c > 0 else 1.0,
        "command_delay_s": 0.0,
        "velocity_gain_per_s": k_v,
        "loop_delay_s": 0.5 * t_total,
        "valve_hz": 1 / (2 * np.pi * 0.5 * t_total),
    }


def _extend(p: dict[str, float], form: tuple[str, ...], f_hi: float) -> dict[str, float]:
    """``p`` with starting values for the elements of ``form`` it lacks."""
    out = dict(p)
    if "valve2" in form and "valve_zeta" not in out:
        # 1 / (1 + 2 zeta s / w + s^2 / w^2) with zeta 2 and w = 4 w_1: the first-order
        # valve 1 / (1 + s / w_1) to within (s / 4 w_1)^2.
        out["valve_hz"], out["valve_zeta"] = 4.0 * p["valve_hz"], 2.0
    if "integral" in form:
        out.setdefault("integral_hz", 0.05 * f_hi)
    if "derivative" in form:
        out.setdefault("derivative_hz", 4.0 * f_hi)
        out.setdefault("derivative_filter_hz", 40.0 * f_hi)
    return out


def _starts(form: tuple[str, ...], fitted: dict[tuple[str, ...], dict[str, float]],
            open_loop: dict[str, float], k_lc: float, f_hi: float,
            misfit: bool) -> list[dict[str, float]]:  # fmt: skip
    """Starting parameters of a form: the fitted form it extends by one element, else the
    open loop (:func:`_oil_starts`).  Where the best form so far does not fit the data
    (``misfit``), a derivative also starts from the open loop, at two strengths: a base
    fitted without it has bent its valve and delay to stand in for it."""
    base = form[:-1]
    starts = [_extend(fitted[base], form, f_hi)] if base in fitted else []
    if base not in fitted or ("derivative" in form and misfit):
        loops = _oil_starts(open_loop, k_lc, f_hi)
        starts += [_extend(s0, form, f_hi) for s0 in loops]
        if "derivative" in form:
            starts += [
                _extend({**s0, "derivative_hz": f_hi, "derivative_filter_hz": 10 * f_hi}, form, f_hi)
                for s0 in loops
            ]
    return starts


def _oil_starts(open_loop: dict[str, float], k_lc: float, f_hi: float) -> list[dict[str, float]]:
    """The open-loop start with the oil stiffnesses of :data:`OIL_STARTS` (oil column at
    ten times the band's top, little leakage)."""
    out = []
    for ratio in OIL_STARTS:
        k_h = ratio * k_lc
        out.append({
            **open_loop,
            "oil_stiffness_n_per_m": k_h,
            "leakage_per_s": 1e-3 * open_loop["velocity_gain_per_s"],
            "moving_mass_kg": k_h / (2 * np.pi * 10 * f_hi) ** 2,
        })  # fmt: skip
    return out


def _worth_trying(n_par: int, best: tuple[float, _LoopModel, FrfFit] | None, n_lines: int) -> bool:
    """Whether a form of ``n_par`` parameters could beat ``best``'s description length
    (:func:`~forcetune.sysid.order.worth_fitting`; noise floor ``L - n / 2``)."""
    if best is None:
        return True
    fit = best[2]
    dn = n_par - fit.theta.size
    return worth_fitting(fit.cost, n_lines - 0.5 * n_par, dn, n_lines)


def fit_actuator(
    frf: FRF,
    structure: StructureModel,
    k_lc: float,
    forms: tuple[tuple[str, ...], ...] = FORMS,
) -> ActuatorModel | None:
    """Identify the actuator under position control from the measured (loaded) inner loop.

    Parameters
    ----------
    frf : FRF
        Measured ``x_p / x_cmd`` with standard deviations, on the spring ``k_lc``.
    structure : StructureModel
        The identified structure.
    k_lc : float
        The identified added compliance, N/m.
    forms : tuple of tuple of str
        Forms to consider (:data:`FORMS`).

    Returns
    -------
    ActuatorModel or None
        The form with the smallest description length (:mod:`forcetune.sysid.order`);
        None if the FRF has too few lines or no fit converges.
    """
    frf = usable_lines(frf)
    n_lines = frf.f_hz.size
    if n_lines < 10:
        return None
    s = 2j * np.pi * frf.f_hz
    z = load_impedance(structure, k_lc, s)
    sigma = frf_noise_std(frf)
    f_hi = float(frf.f_hz.max())
    open_loop = _open_loop_start(frf)
    best: tuple[float, _LoopModel, FrfFit] | None = None
    fitted: dict[tuple[str, ...], dict[str, float]] = {}
    for form in forms:
        model = _LoopModel(form, z)
        n_par = len(model.names)
        if 2 * n_lines <= n_par + 2 or not _worth_trying(n_par, best, n_lines):
            continue
        chosen: FrfFit | None = None
        misfit = best is not None and not best[2].quality.fits_data
        starts = _starts(form, fitted, open_loop, k_lc, f_hi, misfit)
        for start in starts:
            budget = MAX_EVALUATIONS if len(starts) == 1 else START_EVALUATIONS
            fit = fit_frf(frf, model, model.vector(start), model.bounds(f_hi), sigma=sigma,
                          max_nfev=budget)  # fmt: skip
            if fit is not None and (chosen is None or fit.cost < chosen.cost):
                chosen = fit
        if chosen is not None and len(starts) > 1:
            chosen = fit_frf(frf, model, chosen.theta, model.bounds(f_hi), sigma=sigma,
                             max_nfev=MAX_EVALUATIONS) or chosen  # fmt: skip
        if chosen is None:
            continue
        fitted[form] = model.physical(chosen.theta)
        criterion = description_length(chosen.cost, n_par, n_lines)
        if best is None or criterion < best[0]:
            best = (criterion, model, chosen)
    if best is None:
        return None
    _, model, fit = best
    return _actuator_model(model, fit, k_lc, frf)


def _actuator_model(model: _LoopModel, fit: FrfFit, k_lc: float, frf: FRF) -> ActuatorModel:
    """The :class:`ActuatorModel` of a fit: covariance carried to physical parameters."""
    p = model.physical(fit.theta)
    scale = np.array([p[n] if lg else 1.0 for n, lg in zip(model.names, model.log, strict=True)])
    cov = fit.covariance * np.outer(scale, scale)
    std = dict(zip(model.names, np.sqrt(np.maximum(np.diag(cov), 0.0)).tolist(), strict=True))
    notes = [
        f"{n} is not determined by the data (std {std[n]:.3g} against {p[n]:.3g})"
        for n in model.names
        if std[n] > abs(p[n])
    ]
    return ActuatorModel(
        form=model.form,
        params=p,
        params_std=std,
        covariance=cov,
        k_lc=float(k_lc),
        band_hz=(float(frf.f_hz.min()), float(frf.f_hz.max())),
        quality=fit.quality,
        notes=notes,
    )
