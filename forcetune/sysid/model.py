"""The identified model: what identification produces and tuning consumes.

File format ``forcetune.model/1`` (JSON), per ``contracts.md``: the inner loop's delays by
their one name (``delays``: :mod:`forcetune.sysid.delay_names`; derived, so older files
without it read the same), the inner loop (a pure
delay with gain, and optionally a delay with low-order dynamics), the structure
(``m_st``, ``c_st``, ``k_st`` with ``f_n``, ``zeta`` and a covariance), the added
compliance ``k_lc``, the joint covariance of the parameters, the measured FRFs they were
fitted to, quality figures and warnings, and provenance.

Model forms (``s = j 2 pi f``):

* inner loop, kind ``delay``: ``IL(s) = K exp(-s tau)``;
* inner loop, kind ``delay-rational``: ``IL(s) = K exp(-s tau) num(s) / den(s)`` with
  ``num``, ``den`` polynomial coefficients in ``s`` (highest power first) normalised to
  ``num(0) = den(0) = 1``;
* structure: ``x_st / f = S(s) = 1 / (m_st s^2 + c_st s + k_st)`` (m/N);
* compliance: ``f / (x_p - x_st) = k_lc`` (N/m).

Each inner-loop model records how well it explains the measured FRF
(:class:`FitQuality`: ``chi2`` against the measurement's noise, the line where it misfits
most and by how much, and ``fits_data``), and the file may hold the physical model of the
actuator under position control (``actuator``, :mod:`forcetune.sysid.actuator`), which
predicts the inner loop on another spring.  Both were added to version 1: files without
them still load (their fit quality is then unknown, ``fits_data`` is null).
"""

from __future__ import annotations

import json
import math
import os
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from forcetune import ranges
from forcetune.errors import InputError
from forcetune.fileio import json_array, json_count, json_number, jsonable, read_json, write_text
from forcetune.sysid import delay_names as dn

if TYPE_CHECKING:
    import control
    import scipy.signal

    from forcetune.compensator.coefficients import DiscreteTF
    from forcetune.sysid.actuator import ActuatorModel

FORMAT = "forcetune.model/1"
INNER_LOOP_KINDS = ("delay", "delay-rational")
#: Order of the parameters in :attr:`IdentifiedModel.covariance`.
COVARIANCE_PARAMETERS = ("tau_s", "m_st", "c_st", "k_st", "k_lc")
#: Normalised cost (``chi2``) up to which a model is said to explain its FRF to within
#: the measurement's noise (``fits_data``); above it identify warns.
CHI2_LIMIT = 2.0


@contextmanager
def reading(source: str):
    """Turn what reading a decoded file can raise into one-line input errors: a missing
    key (``KeyError``) or a value of the wrong type or shape (``TypeError``,
    ``ValueError``), naming ``source``."""
    try:
        yield
    except InputError:
        raise  # already one line naming its place
    except KeyError as exc:
        raise InputError(f"{source}: missing key {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{source}: invalid value ({exc})") from None


def _finite(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


#: The largest standard deviation an identified parameter may carry, relative to its
#: value: ten times the value (1000 %) is not an identification but a guess.
MAX_RELATIVE_STD = 10.0
#: How far a measured FRF's magnitudes (and their standard deviations) may stand above
#: the FRF's median magnitude: a resonance with zeta 0.001 above a band of lines mostly
#: above it stands 2e5 times it.
MAX_FRF_SPREAD = 1e8


def _spread(value: float, where: str, of: float | None = None) -> None:
    """A standard deviation: a finite number, not negative, and (``of``: the value it is
    the standard deviation of) at most :data:`MAX_RELATIVE_STD` times that value."""
    if not (math.isfinite(value) and value >= 0):
        raise InputError(f"{where} = {value!r}: must be a finite standard deviation (0 or more)")
    if of is not None and value > MAX_RELATIVE_STD * abs(of):
        raise InputError(
            f"{where} = {value:g} is {value / abs(of):.3g} times the value it belongs to"
            f" ({of:g}): an identified parameter's standard deviation is at most"
            f" {MAX_RELATIVE_STD:g} times it; identify the model again"
        )


def _figure(value: float, where: str) -> None:
    """A fit figure that may be absent (null, read as NaN), else finite and not negative."""
    if not math.isnan(value) and not (math.isfinite(value) and value >= 0):
        raise InputError(f"{where} = {value!r}: must be a finite number, 0 or more (or null)")


def _band(band: tuple[float, ...], where: str) -> None:
    """A band ``(f_lo, f_hi)``: two frequencies in :data:`forcetune.ranges.FREQUENCY`,
    increasing."""
    if len(band) != 2:
        raise InputError(f"{where} = {list(band)!r}: must be [f_lo, f_hi] in Hz")
    for f in band:
        ranges.FREQUENCY.check(f, where)
    if not band[0] < band[1]:
        raise InputError(f"{where} = {list(band)!r}: f_lo must be below f_hi")


@dataclass(frozen=True, eq=False)
class FRF:
    """A frequency response measured at the excited lines.

    Attributes
    ----------
    f_hz : ndarray, shape (L,)
        Line frequencies, Hz.
    h : ndarray of complex, shape (L,)
        Estimate of ``output / input`` at each line.
    std : ndarray, shape (L,)
        Standard deviation of ``h`` (``sqrt(E|h_hat - h|^2)``), same unit as ``h``.
    coherence : ndarray, shape (L,), optional
        Coherence at each line (0 ... 1).
    input, output : str
        Canonical names, e.g. ``x_cmd`` and ``x_p``; ``output`` may be an expression such
        as ``x_p-x_st``.
    unit : str
        Unit of ``h`` (e.g. ``m/m``, ``m/N``, ``N/m``).
    periods : int
        Periods averaged.
    """

    f_hz: np.ndarray
    h: np.ndarray
    std: np.ndarray
    input: str
    output: str
    unit: str
    coherence: np.ndarray | None = None
    periods: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "f_hz", np.asarray(self.f_hz, dtype=float))
        object.__setattr__(self, "h", np.asarray(self.h, dtype=complex))
        object.__setattr__(self, "std", np.asarray(self.std, dtype=float))
        if self.coherence is not None:
            object.__setattr__(self, "coherence", np.asarray(self.coherence, dtype=float))
        if not (self.f_hz.shape == self.h.shape == self.std.shape):
            raise ValueError("FRF: f_hz, h and std must have the same shape")

    def validate(self, source: str = "frf") -> None:
        """Check that the lines are increasing frequencies in the physical range, the
        estimates and their standard deviations finite, and the coherence within 0-1
        (where given).

        Raises
        ------
        InputError
            Naming ``source``, the entry and the first bad value.
        """
        checks = (
            ("f_hz", self.f_hz, lambda v: np.array([ranges.FREQUENCY.contains(x) for x in v], bool),
             f"a {ranges.FREQUENCY.describe()}"),
            ("re", self.h.real, np.isfinite, "finite"),
            ("im", self.h.imag, np.isfinite, "finite"),
            ("std", self.std, lambda v: np.isfinite(v) & (v >= 0), "finite, 0 or more"),
        )  # fmt: skip
        for key, values, ok, what in checks:
            bad = np.flatnonzero(~ok(values))
            if bad.size:
                i = int(bad[0])
                shown = "null" if np.isnan(values[i]) else f"{values[i]:g}"
                raise InputError(f"{source}.{key}[{i}] = {shown}: must be {what}")
        if np.any(np.diff(self.f_hz) <= 0):
            raise InputError(f"{source}.f_hz: the lines must be increasing")
        mag = np.abs(self.h)
        typical = float(np.median(mag)) if mag.size else 0.0
        for key, values in (("re", self.h.real), ("im", self.h.imag), ("std", self.std)):
            far = np.flatnonzero(np.abs(values) > MAX_FRF_SPREAD * typical)
            if typical > 0 and far.size:
                i = int(far[0])
                raise InputError(
                    f"{source}.{key}[{i}] = {values[i]:g} is {abs(values[i]) / typical:.3g}"
                    f" times the FRF's median magnitude ({typical:.3g}): not a measured"
                    f" response (a lightly damped resonance stands up to 1e5 times above it; at most"
                    f" {MAX_FRF_SPREAD:g}); identify the model again"
                )
        if self.coherence is not None:
            c = self.coherence
            bad = np.flatnonzero(~np.isnan(c) & ~((c >= 0) & (c <= 1)))
            if bad.size:
                i = int(bad[0])
                raise InputError(f"{source}.coherence[{i}] = {c[i]!r}: must be within 0-1")

    def band(self, f_lo: float, f_hi: float) -> FRF:
        """The lines within ``[f_lo, f_hi]`` Hz."""
        keep = (self.f_hz >= f_lo) & (self.f_hz <= f_hi)
        return FRF(
            self.f_hz[keep],
            self.h[keep],
            self.std[keep],
            self.input,
            self.output,
            self.unit,
            None if self.coherence is None else self.coherence[keep],
            self.periods,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (real and imaginary parts as separate lists)."""
        return {
            "input": self.input,
            "output": self.output,
            "unit": self.unit,
            "periods": self.periods,
            "f_hz": self.f_hz.tolist(),
            "re": self.h.real.tolist(),
            "im": self.h.imag.tolist(),
            "std": self.std.tolist(),
            "coherence": None if self.coherence is None else self.coherence.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FRF:
        """Inverse of :meth:`to_dict`."""
        return cls(
            f_hz=json_array(d, "f_hz"),
            h=json_array(d, "re") + 1j * json_array(d, "im"),
            std=json_array(d, "std"),
            input=d["input"],
            output=d["output"],
            unit=d["unit"],
            coherence=None if d.get("coherence") is None else json_array(d, "coherence"),
            periods=json_count(d, "periods") if "periods" in d else 0,
        )


@dataclass(frozen=True)
class FitQuality:
    """How well a model explains a measured FRF, against the measurement's own noise.

    Attributes
    ----------
    chi2 : float
        Normalised cost: the weighted residual power over what the noise alone explains
        (about 1 when the model fits to within the noise).
    f_hz : float
        The line with the largest residual in standard deviations of the measurement, Hz.
    error : float
        ``|H_measured / H_model - 1|`` at that line (fraction).
    sigma : float
        ``|H_measured - H_model|`` at that line over the measurement's standard deviation.
    chi2_limit : float
        ``fits_data`` is ``chi2 <= chi2_limit``.
    """

    chi2: float
    f_hz: float
    error: float
    sigma: float
    chi2_limit: float = CHI2_LIMIT

    @property
    def fits_data(self) -> bool:
        """The model explains the measured FRF to within its noise."""
        return bool(math.isfinite(self.chi2) and self.chi2 <= self.chi2_limit)

    @classmethod
    def from_residuals(
        cls,
        f_hz: np.ndarray,
        relative_error: np.ndarray,
        normalised: np.ndarray,
        chi2: float,
        chi2_limit: float = CHI2_LIMIT,
    ) -> FitQuality:
        """From the per-line residuals of a fit.

        Parameters
        ----------
        f_hz : ndarray, shape (L,)
        relative_error : ndarray of complex, shape (L,)
            ``H_measured / H_model - 1``.
        normalised : ndarray, shape (L,)
            ``|H_measured - H_model| / std`` (or the residual over its noise).
        chi2 : float
        """
        normalised = np.abs(np.asarray(normalised, dtype=float))
        i = int(np.nanargmax(normalised))
        return cls(
            float(chi2),
            float(f_hz[i]),
            float(abs(relative_error[i])),
            float(normalised[i]),
            float(chi2_limit),
        )

    def describe(self) -> str:
        """``misses the measured FRF by 1.45 % at 4.625 Hz (155x its standard deviation)``."""
        return (
            f"misses the measured FRF by {100 * self.error:.3g} % at {self.f_hz:g} Hz"
            f" ({self.sigma:.3g}x its standard deviation there; chi2 = {self.chi2:.3g})"
        )

    def to_dict(self) -> dict[str, Any]:
        """The keys a model file holds (``chi2``, ``chi2_limit``, ``fits_data``, ``misfit``)."""
        return {
            "chi2": _finite(self.chi2),
            "chi2_limit": self.chi2_limit,
            "fits_data": self.fits_data,
            "misfit": {"f_hz": self.f_hz, "error": self.error, "sigma": _finite(self.sigma)},
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FitQuality | None:
        """Inverse of :meth:`to_dict`; None for a file without the keys (written before
        fit quality was recorded)."""
        if d.get("chi2") is None or not isinstance(d.get("misfit"), dict):
            return None
        m = d["misfit"]
        nan = float("nan")
        return cls(
            json_number(d, "chi2"),
            json_number(m, "f_hz", nan),
            json_number(m, "error", nan),
            json_number(m, "sigma", nan),
            json_number(d, "chi2_limit", CHI2_LIMIT),
        )


@dataclass(frozen=True)
class InnerLoopModel:
    """Model of the inner loop ``x_p / x_cmd`` (see the module docstring for the forms).

    Attributes
    ----------
    kind : {"delay", "delay-rational"}
    tau_s, tau_std_s : float
        Delay and its standard deviation, s.
    gain, gain_std : float
        Gain ``K`` and its standard deviation (m/m).
    band_hz : (float, float)
        Band the model was fitted on, Hz.
    residual : float
        RMS over the band of ``|H_measured / H_model - 1|`` (relative complex residual).
    num, den : tuple of float
        Rational factor in ``s`` for ``delay-rational`` (``(1.0,)`` for ``delay``).
    params, params_std : dict of str to float
        Named parameters of the extra dynamics and their standard deviations, for people
        (e.g. ``{"f_c_hz": ..., "zeta": ...}``).
    max_magnitude_error : float
        Largest ``| |H_meas| / |H_model| - 1 |`` over the band (fraction).
    max_phase_error_deg : float
        Largest ``|angle(H_meas / H_model)|`` over the band, degrees.
    factors : tuple of str
        The factors of ``num/den`` in order (e.g. ``("lag", "pair", "pair")``; see
        :mod:`forcetune.sysid.inner_loop`); empty for ``delay`` and for files written
        before they were recorded.
    quality : FitQuality, optional
        How well the model explains the measured FRF (None: not recorded).
    """

    kind: str
    tau_s: float
    tau_std_s: float
    gain: float
    gain_std: float
    band_hz: tuple[float, float]
    residual: float
    num: tuple[float, ...] = (1.0,)
    den: tuple[float, ...] = (1.0,)
    params: dict[str, float] = field(default_factory=dict)
    params_std: dict[str, float] = field(default_factory=dict)
    max_magnitude_error: float = float("nan")
    max_phase_error_deg: float = float("nan")
    factors: tuple[str, ...] = ()
    quality: FitQuality | None = None

    @property
    def fits_data(self) -> bool | None:
        """The model explains the measured FRF to within its noise (None: not recorded)."""
        return None if self.quality is None else self.quality.fits_data

    def validate(self, source: str = "inner_loop") -> None:
        """Check that the model is finite, physical and (for ``delay-rational``) a proper,
        stable rational factor.

        Raises
        ------
        InputError
            Naming ``source``, the bad entry and its value.
        """
        if self.kind not in INNER_LOOP_KINDS:
            raise InputError(f"{source}: unknown inner-loop kind {self.kind!r}")
        ranges.DELAY.check(self.tau_s, f"{source}.tau_s")
        ranges.GAIN.check(self.gain, f"{source}.gain")
        # the delay's own scale: at least 1 ms, so that a delay near 0 may be uncertain
        _spread(self.tau_std_s, f"{source}.tau_std_s", max(abs(self.tau_s), 1e-3))
        _spread(self.gain_std, f"{source}.gain_std", self.gain)
        _band(self.band_hz, f"{source}.band_hz")
        for key in ("residual", "max_magnitude_error", "max_phase_error_deg"):
            _figure(getattr(self, key), f"{source}.{key}")
        if self.kind != "delay-rational":
            return
        num, den = np.array(self.num, dtype=float), np.array(self.den, dtype=float)
        for key, c in (("num", num), ("den", den)):
            if not (c.size and np.all(np.isfinite(c)) and c[0] != 0):
                raise InputError(
                    f"{source}.{key} = {list(getattr(self, key))!r} is not a polynomial in s (finite"
                    " coefficients, highest power first, leading one non-zero)"
                )
        if num.size > den.size:
            raise InputError(f"{source}: num has a higher order than den (not proper)")
        if den.size > 1 and np.any(np.roots(den).real >= 0):
            raise InputError(f"{source}.den has roots in the right half-plane (unstable)")

    def response(self, f_hz: np.ndarray | float) -> np.ndarray:
        """Complex response ``x_p / x_cmd`` (m/m) at ``f_hz`` (Hz, not rad/s), continuous."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        h = self.gain * np.exp(-s * self.tau_s)
        if self.kind == "delay-rational":
            h = h * np.polyval(self.num, s) / np.polyval(self.den, s)
        return h

    def discrete(
        self, sample_rate_hz: float, delay_method: str = "thiran", delay_order: int = 3
    ) -> DiscreteTF:
        """The discrete model the compensator and its stability check use, at a rate.

        The rational factor by the bilinear transform, the delay by ``z^-n`` times a
        fractional-delay element.  Its :meth:`~DiscreteTF.frequency_response` takes Hz;
        it carries ``dt = 1 / sample_rate_hz``.

        Parameters
        ----------
        sample_rate_hz : float
            Rate, Hz.
        delay_method : {"thiran", "lagrange", "pade"}
        delay_order : int
            The fractional-delay element.

        Returns
        -------
        DiscreteTF
            In m/m.
        """
        from forcetune.compensator.coefficients import DiscreteTF
        from forcetune.compensator.predictor import discretise_inner_loop

        fs = ranges.SAMPLE_RATE.check(sample_rate_hz, "sample_rate_hz")
        zn, zd, _ = discretise_inner_loop(self, fs, delay_method, delay_order)
        return DiscreteTF(zn / zd[0], zd / zd[0], "m/m", dt=1.0 / fs)

    def to_control(
        self,
        sample_rate_hz: float | None = None,
        delay_method: str = "thiran",
        delay_order: int = 3,
        pade_order: int = 6,
    ) -> control.TransferFunction:
        """The model as a python-control transfer function (responses at ``omega``, rad/s).

        Parameters
        ----------
        sample_rate_hz : float, optional
            Discrete at this rate (``dt = 1 / sample_rate_hz``): :meth:`discrete`, the
            same discrete model forcetune's compensator and stability check use.
            Default: continuous, the delay as a Pade approximant.
        delay_method, delay_order : str, int
            The fractional-delay element (discrete).
        pade_order : int
            Order of the Pade approximant of ``exp(-s tau)`` (continuous; its phase error
            at ``2 pi f tau = 2`` rad, 60 degrees of delay, is below 1e-7 at order 6).

        Returns
        -------
        control.TransferFunction
        """
        import control  # deferred: python-control takes a second to import

        if sample_rate_hz is not None:
            return self.discrete(sample_rate_hz, delay_method, delay_order).to_control()
        num, den = self._rational()
        rational = control.tf(self.gain * num, den)
        if self.tau_s == 0:
            return rational
        pn, pd = control.pade(self.tau_s, int(pade_order))
        return rational * control.tf(pn, pd)

    def to_scipy(
        self,
        sample_rate_hz: float | None = None,
        delay_method: str = "thiran",
        delay_order: int = 3,
        pade_order: int = 6,
    ) -> scipy.signal.TransferFunction:
        """The model as a ``scipy.signal.TransferFunction``: the same system as
        :meth:`to_control` (continuous with a Pade delay, or discrete with ``dt``)."""
        import scipy.signal

        if sample_rate_hz is not None:
            return self.discrete(sample_rate_hz, delay_method, delay_order).to_scipy()
        tf = self.to_control(pade_order=pade_order)
        return scipy.signal.TransferFunction(tf.num[0][0], tf.den[0][0])

    def _rational(self) -> tuple[np.ndarray, np.ndarray]:
        if self.kind != "delay-rational":
            return np.ones(1), np.ones(1)
        return np.asarray(self.num, dtype=float), np.asarray(self.den, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        d = {
            "kind": self.kind,
            "tau_s": self.tau_s,
            "tau_std_s": self.tau_std_s,
            "gain": self.gain,
            "gain_std": self.gain_std,
            "band_hz": list(self.band_hz),
            "residual": _finite(self.residual),
            "max_magnitude_error": _finite(self.max_magnitude_error),
            "max_phase_error_deg": _finite(self.max_phase_error_deg),
        }
        if self.kind == "delay-rational":
            d.update(num=list(self.num), den=list(self.den))
        d.update(params=dict(self.params), params_std=dict(self.params_std))
        if self.factors:
            d["factors"] = list(self.factors)
        if self.quality is not None:
            d.update(self.quality.to_dict())
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> InnerLoopModel:
        """Inverse of :meth:`to_dict`."""
        nan = float("nan")
        return cls(
            kind=d["kind"],
            tau_s=json_number(d, "tau_s"),
            tau_std_s=json_number(d, "tau_std_s"),
            gain=json_number(d, "gain", 1.0),
            gain_std=json_number(d, "gain_std", 0.0),
            band_hz=tuple(json_array(d, "band_hz").tolist()),
            residual=json_number(d, "residual", nan),
            num=tuple(json_array(d, "num").tolist()) if "num" in d else (1.0,),
            den=tuple(json_array(d, "den").tolist()) if "den" in d else (1.0,),
            params={k: json_number(d["params"], k) for k in d.get("params") or {}},
            params_std={k: json_number(d["params_std"], k) for k in d.get("params_std") or {}},
            max_magnitude_error=json_number(d, "max_magnitude_error", nan),
            max_phase_error_deg=json_number(d, "max_phase_error_deg", nan),
            factors=tuple(str(v) for v in d.get("factors") or ()),
            quality=FitQuality.from_dict(d),
        )


@dataclass(frozen=True, eq=False)
class StructureModel:
    """Single-degree-of-freedom structure ``x_st / f = 1 / (m s^2 + c s + k)``.

    Attributes
    ----------
    m_st : float
        Mass, kg.
    c_st : float
        Viscous damping, N s/m.
    k_st : float
        Stiffness, N/m.
    covariance : ndarray, shape (3, 3)
        Covariance of ``(m_st, c_st, k_st)``.
    band_hz : (float, float)
        Band fitted, Hz.
    residual : float
        RMS of the relative complex residual over the band.
    """

    m_st: float
    c_st: float
    k_st: float
    covariance: np.ndarray
    band_hz: tuple[float, float]
    residual: float = float("nan")

    def __post_init__(self) -> None:
        object.__setattr__(self, "covariance", np.asarray(self.covariance, dtype=float))

    @property
    def f_n_hz(self) -> float:
        """Undamped natural frequency ``sqrt(k/m) / 2 pi``, Hz."""
        return math.sqrt(self.k_st / self.m_st) / (2 * math.pi)

    @property
    def zeta(self) -> float:
        """Damping ratio ``c / (2 sqrt(k m))``."""
        return self.c_st / (2 * math.sqrt(self.k_st * self.m_st))

    def _std(self, grad: np.ndarray) -> float:
        return float(math.sqrt(max(grad @ self.covariance @ grad, 0.0)))

    @property
    def std(self) -> dict[str, float]:
        """Standard deviations of m_st, c_st, k_st, f_n_hz and zeta (delta method)."""
        m, c, k = self.m_st, self.c_st, self.k_st
        fn, z = self.f_n_hz, self.zeta
        return {
            "m_st": self._std(np.array([1.0, 0, 0])),
            "c_st": self._std(np.array([0, 1.0, 0])),
            "k_st": self._std(np.array([0, 0, 1.0])),
            "f_n_hz": self._std(np.array([-fn / (2 * m), 0.0, fn / (2 * k)])),
            "zeta": self._std(np.array([-z / (2 * m), z / c if c else 0.0, -z / (2 * k)])),
        }

    def coupled_resonance(self, k_lc: float) -> tuple[float, float]:
        """The structure on its spring with the piston held: ``m s^2 + c s + k_st + k_lc``.

        Returns
        -------
        (float, float)
            Undamped frequency ``sqrt((k_st + k_lc) / m_st) / 2 pi`` (Hz) and damping
            ratio ``c_st / (2 sqrt(m_st (k_st + k_lc)))``: where the structure puts its
            pole-zero pair into the inner loop.
        """
        k = self.k_st + k_lc
        return math.sqrt(k / self.m_st) / (2 * math.pi), self.c_st / (2 * math.sqrt(self.m_st * k))

    def compliance(self, f_hz: np.ndarray | float) -> np.ndarray:
        """``S(j 2 pi f) = x_st / f``, m/N, at ``f_hz`` (Hz, not rad/s): the structure's
        frequency response."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        return 1.0 / (self.m_st * s**2 + self.c_st * s + self.k_st)

    def to_control(self) -> control.TransferFunction:
        """``x_st / f = 1 / (m_st s^2 + c_st s + k_st)`` (m/N) as a python-control
        continuous transfer function (responses at ``omega``, rad/s)."""
        import control  # deferred: python-control takes a second to import

        return control.tf([1.0], [self.m_st, self.c_st, self.k_st])

    def to_scipy(self) -> scipy.signal.TransferFunction:
        """The same as a ``scipy.signal.TransferFunction``."""
        import scipy.signal

        return scipy.signal.TransferFunction([1.0], [self.m_st, self.c_st, self.k_st])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (with ``f_n_hz``, ``zeta`` and every ``*_std``)."""
        std = self.std
        return {
            "m_st": self.m_st,
            "c_st": self.c_st,
            "k_st": self.k_st,
            "f_n_hz": self.f_n_hz,
            "zeta": self.zeta,
            **{f"{k}_std": v for k, v in std.items()},
            "covariance": self.covariance.tolist(),
            "covariance_order": ["m_st", "c_st", "k_st"],
            "band_hz": list(self.band_hz),
            "residual": _finite(self.residual),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> StructureModel:
        """Inverse of :meth:`to_dict`."""
        return cls(
            m_st=json_number(d, "m_st"),
            c_st=json_number(d, "c_st"),
            k_st=json_number(d, "k_st"),
            covariance=json_array(d, "covariance").reshape(3, 3),
            band_hz=tuple(json_array(d, "band_hz").tolist()),
            residual=json_number(d, "residual", float("nan")),
        )


@dataclass(frozen=True)
class ComplianceModel:
    """The added compliance ``f / (x_p - x_st) = k_lc``.

    Attributes
    ----------
    k_lc, k_lc_std : float
        Stiffness and its standard deviation, N/m.
    band_hz : (float, float)
    residual : float
        RMS of the relative complex residual over the band.
    """

    k_lc: float
    k_lc_std: float
    band_hz: tuple[float, float]
    residual: float = float("nan")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "k_lc": self.k_lc,
            "k_lc_std": self.k_lc_std,
            "band_hz": list(self.band_hz),
            "residual": _finite(self.residual),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ComplianceModel:
        """Inverse of :meth:`to_dict`."""
        return cls(
            k_lc=json_number(d, "k_lc"),
            k_lc_std=json_number(d, "k_lc_std"),
            band_hz=tuple(json_array(d, "band_hz").tolist()),
            residual=json_number(d, "residual", float("nan")),
        )


@dataclass(eq=False)
class IdentifiedModel:
    """Everything identification found about a rig.

    Attributes
    ----------
    inner_loop : InnerLoopModel
        The pure delay with gain (kind ``delay``): the inner-loop delay ``tau_s``.
    structure : StructureModel
    compliance : ComplianceModel
    inner_loop_dynamic : InnerLoopModel, optional
        A delay with low-order dynamics (kind ``delay-rational``), where fitted.
    pure_delay_valid_to_hz : float, optional
        Highest frequency up to which the pure delay stays within 1 % and 1 degree of the
        measured inner-loop FRF.
    covariance : ndarray, shape (5, 5)
        Joint covariance of :data:`COVARIANCE_PARAMETERS` (``tau_s, m_st, c_st, k_st, k_lc``).
    frf : dict of str to FRF
        Measured FRFs: ``inner_loop`` (x_p/x_cmd), ``structure`` (x_st/f), ``compliance``
        (f/(x_p - x_st)).
    quality : dict
        Coherence, residuals, nonlinear distortion and ``warnings`` (list of str).
    provenance : dict
        ``logs`` (list of ``{"name", "sha256"}``), ``channels``, ``band_hz``, ``periods``,
        ``sample_rate_hz``, ``rig``, ``toolkit_version``, ``created``.
    actuator : ActuatorModel, optional
        The actuator under position control (:mod:`forcetune.sysid.actuator`): predicts
        the inner loop with another spring.
    """

    inner_loop: InnerLoopModel
    structure: StructureModel
    compliance: ComplianceModel
    inner_loop_dynamic: InnerLoopModel | None = None
    pure_delay_valid_to_hz: float | None = None
    covariance: np.ndarray = field(default_factory=lambda: np.full((5, 5), np.nan))
    frf: dict[str, FRF] = field(default_factory=dict)
    quality: dict[str, Any] = field(default_factory=lambda: {"warnings": []})
    provenance: dict[str, Any] = field(default_factory=dict)
    actuator: ActuatorModel | None = None

    @property
    def warnings(self) -> list[str]:
        """``quality["warnings"]``."""
        return self.quality.setdefault("warnings", [])

    def parameters(self) -> dict[str, float]:
        """Nominal values of :data:`COVARIANCE_PARAMETERS`."""
        return {
            "tau_s": self.inner_loop.tau_s,
            "m_st": self.structure.m_st,
            "c_st": self.structure.c_st,
            "k_st": self.structure.k_st,
            "k_lc": self.compliance.k_lc,
        }

    def delays(self) -> dict[str, dict[str, Any]]:
        """The inner loop's delays by their one name (:mod:`forcetune.sysid.delay_names`):
        the phase-slope fit delay and, with a delay-rational model, its transport delay
        and the low-frequency delay, and with an actuator model its loop and command-path
        delays; each ``{"name", "value_s", "std_s", "meaning"}``."""
        il, dyn = self.inner_loop, self.inner_loop_dynamic
        out = {dn.PHASE_SLOPE_FIT.key: dn.entry(dn.PHASE_SLOPE_FIT, il.tau_s, il.tau_std_s)}
        if dyn is not None:
            out[dn.TRANSPORT.key] = dn.entry(dn.TRANSPORT, dyn.tau_s, dyn.tau_std_s)
            lf = dyn.params.get("low_frequency_delay_s")
            if lf is not None and math.isfinite(lf):
                out[dn.LOW_FREQUENCY.key] = dn.entry(
                    dn.LOW_FREQUENCY, lf, dyn.params_std.get("low_frequency_delay_s")
                )
        act = self.actuator
        if act is not None:
            for delay, key in ((dn.ACTUATOR_LOOP, "loop_delay_s"),
                               (dn.COMMAND_PATH, "command_delay_s")):  # fmt: skip
                out[delay.key] = dn.entry(delay, act.params[key], act.params_std.get(key))
        return out

    def summary(self) -> dict[str, Any]:
        """The model without the FRF arrays (what ``identify --json`` prints)."""
        d = self.to_dict()
        d.pop("frf")
        return d

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form of the whole model file."""
        il = self.inner_loop.to_dict()
        il["dynamic"] = (
            None if self.inner_loop_dynamic is None else self.inner_loop_dynamic.to_dict()
        )
        il["pure_delay_valid_to_hz"] = self.pure_delay_valid_to_hz
        cov = np.asarray(self.covariance, dtype=float)
        return {
            "format": FORMAT,
            "delays": self.delays(),
            "inner_loop": il,
            "structure": self.structure.to_dict(),
            "compliance": self.compliance.to_dict(),
            "covariance": {
                "parameters": list(COVARIANCE_PARAMETERS),
                "matrix": [[_finite(v) for v in row] for row in cov.tolist()],
            },
            "actuator": None if self.actuator is None else self.actuator.to_dict(),
            "frf": {k: v.to_dict() for k, v in self.frf.items()},
            "quality": self.quality,
            "provenance": self.provenance,
        }

    def to_json(self) -> str:
        """The model file as indented JSON."""
        return json.dumps(jsonable(self.to_dict()), indent=2) + "\n"

    def save(self, path: str | os.PathLike, force: bool = False) -> Path:
        """Write the model file atomically (refusing to replace it unless ``force``)."""
        return write_text(path, self.to_json(), force=force)

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "model") -> IdentifiedModel:
        """Rebuild and validate a model from :meth:`to_dict` output.

        Raises
        ------
        InputError
            Wrong format, a missing key, or a non-physical value (non-positive mass,
            stiffness or k_lc, negative damping or delay, non-finite numbers).
        """
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise InputError(f"{source}: not a {FORMAT} file (format is {got!r})")
        from forcetune.sysid.actuator import ActuatorModel

        actuator = d.get("actuator")
        if actuator is not None and not isinstance(actuator, dict):
            raise InputError(f"{source}: actuator is not an object")
        with reading(source):
            il_d = d["inner_loop"]
            model = cls(
                inner_loop=InnerLoopModel.from_dict(il_d),
                inner_loop_dynamic=(
                    InnerLoopModel.from_dict(il_d["dynamic"]) if il_d.get("dynamic") else None
                ),
                pure_delay_valid_to_hz=il_d.get("pure_delay_valid_to_hz"),
                structure=StructureModel.from_dict(d["structure"]),
                compliance=ComplianceModel.from_dict(d["compliance"]),
                covariance=json_array(d["covariance"], "matrix").reshape(5, 5),
                frf={k: FRF.from_dict(v) for k, v in (d.get("frf") or {}).items()},
                quality=d.get("quality") or {"warnings": []},
                provenance=d.get("provenance") or {},
                actuator=(
                    None
                    if actuator is None
                    else ActuatorModel.from_dict(actuator, f"{source}: actuator")
                ),
            )
        model.validate(source)
        return model

    def validate(self, source: str = "model") -> None:
        """Check that every number is finite and in its physical range
        (:mod:`forcetune.ranges`: a mass from 1 g to 10,000 t, a stiffness from 1 N/m to
        1e11 N/m, ...) and that the measured FRFs are finite.

        Raises
        ------
        InputError
            Naming the first bad parameter, its value and its range.
        """
        for key, il in (
            ("inner_loop", self.inner_loop),
            ("inner_loop.dynamic", self.inner_loop_dynamic),
        ):
            if il is not None:
                il.validate(f"{source}: {key}")
        if self.actuator is not None:
            self.actuator.validate(f"{source}: actuator")
        fs = self.provenance.get("sample_rate_hz")
        if fs is not None:
            if isinstance(fs, bool) or not isinstance(fs, (int, float)):
                raise InputError(f"{source}: provenance.sample_rate_hz = {fs!r} is not a number")
            ranges.SAMPLE_RATE.check(fs, f"{source}: provenance.sample_rate_hz")
        st, cl = self.structure, self.compliance
        checks = (
            ("structure.m_st", st.m_st, ranges.MASS),
            ("structure.k_st", st.k_st, ranges.STIFFNESS),
            ("structure.c_st", st.c_st, ranges.DAMPING),
            ("compliance.k_lc", cl.k_lc, ranges.STIFFNESS),
        )
        for key, value, rng in checks:
            rng.check(value, f"{source}: {key}")
        # zero damping: an unbounded response at the resonance, which no test measures
        if st.c_st == 0:
            raise InputError(f"{source}: structure.c_st = {st.c_st!r}: must be positive")
        ranges.DAMPING_RATIO.check(st.zeta, f"{source}: structure.zeta (from m_st, c_st, k_st)")
        _spread(cl.k_lc_std, f"{source}: compliance.k_lc_std", cl.k_lc)
        for key, part in (("structure", st), ("compliance", cl)):
            _band(part.band_hz, f"{source}: {key}.band_hz")
            _figure(part.residual, f"{source}: {key}.residual")
        cov = np.asarray(st.covariance, dtype=float)
        if np.any(np.isinf(cov)):
            raise InputError(f"{source}: structure.covariance holds an infinite number")
        for key, frf in self.frf.items():
            frf.validate(f"{source}: frf.{key}")


#: The measured FRFs an identified model file holds (what ``identify`` writes).
FRF_KEYS = ("inner_loop", "structure", "compliance")


def _check_covariance(
    matrix: np.ndarray,
    names: tuple[str, ...],
    key: str,
    source: str,
    values: tuple[float, ...] | None = None,
) -> None:
    """Refuse a covariance with an entry that is not a finite number, a negative variance,
    an asymmetric pair or (with the parameters' ``values``) a standard deviation more than
    :data:`MAX_RELATIVE_STD` times its parameter (``key`` is where it sits in the file)."""
    cov = np.asarray(matrix, dtype=float)
    bad = np.argwhere(~np.isfinite(cov))
    if bad.size:
        i, j = (int(v) for v in bad[0])
        raise InputError(
            f"{source}: {key}[{i}][{j}] ({names[i]}, {names[j]}) is not a finite number: tune"
            " needs the identified parameter covariance (its uncertainty band and robust"
            " objective); identify the model again"
        )
    neg = np.flatnonzero(np.diag(cov) < 0)
    if neg.size:
        k = int(neg[0])
        raise InputError(
            f"{source}: {key}[{k}][{k}] = {cov[k, k]:g} is a negative variance of {names[k]};"
            " identify the model again"
        )
    if values is not None:
        for k, (name, value) in enumerate(zip(names, values, strict=True)):
            std = math.sqrt(cov[k, k])
            if std > MAX_RELATIVE_STD * abs(value):
                raise InputError(
                    f"{source}: {key}[{k}][{k}] = {cov[k, k]:g} is the variance of a standard"
                    f" deviation {std / abs(value):.3g} times {name} ({value:g}): at most"
                    f" {MAX_RELATIVE_STD:g} times it; identify the model again"
                )
    with np.errstate(over="ignore"):
        scale = np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    asym = np.argwhere(np.abs(cov - cov.T) > 1e-6 * scale + 1e-300)
    if asym.size:
        i, j = (int(v) for v in asym[0])
        raise InputError(
            f"{source}: {key}[{i}][{j}] differs from [{j}][{i}]; a covariance is symmetric"
            " (the file was edited)"
        )


def check_for_design(model: IdentifiedModel, source: str = "model") -> None:
    """Refuse a model file that lacks what a compensator design is based on.

    :func:`forcetune.compensator.design.design` works with less (a model built in code
    without a covariance gets no uncertainty band, without FRFs it designs against the
    fitted inner loop, with a warning each); a model *file* is what ``identify``
    wrote, which always holds both, so one without them has been damaged or edited and
    a design from it would silently lose its uncertainty band or its measured inner loop.

    Raises
    ------
    InputError
        Naming the first covariance entry that is not a finite number (or a negative
        variance, or an asymmetric pair), or the FRF that is missing or empty.
    """
    st = model.structure
    tau = max(abs(model.inner_loop.tau_s), 1e-3)  # the delay's own scale, as for tau_std_s
    _check_covariance(model.covariance, COVARIANCE_PARAMETERS, "covariance.matrix", source,
                      (tau, st.m_st, st.c_st, st.k_st, model.compliance.k_lc))  # fmt: skip
    _check_covariance(st.covariance, ("m_st", "c_st", "k_st"), "structure.covariance", source,
                      (st.m_st, st.c_st, st.k_st))  # fmt: skip
    actuator = getattr(model, "actuator", None)
    if actuator is not None:
        _check_covariance(actuator.covariance, tuple(actuator.names), "actuator.covariance",
                          source)  # fmt: skip
    for key in FRF_KEYS:
        frf = model.frf.get(key)
        if frf is None or frf.f_hz.size == 0:
            raise InputError(
                f"{source}: no measured {key} FRF (frf.{key}): tune designs against the"
                " measured FRFs identify writes into every model file; identify the model again"
            )


def load_model(path: str | os.PathLike) -> IdentifiedModel:
    """Read a ``forcetune.model/1`` file.

    Raises
    ------
    InputError
        If the file is missing, not JSON, or not a valid model.
    """
    return IdentifiedModel.from_dict(read_json(path, "model file"), source=str(path))
