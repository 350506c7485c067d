"""The compensator coefficient file (``forcetune.coefficients/1``) and its runtime filter.

The file is fixed by ``contracts.md`` because other programs read it::

    {
      "format": "forcetune.coefficients/1",
      "sample_rate_hz": 1024.0,
      "law": "x_cmd[k] = G_r(z) f_des[k] + G_y(z) x_st[k]",
      "G_r": {"num": [...], "den": [1.0, ...], "unit": "m/N"},
      "G_y": {"num": [...], "den": [1.0, ...], "unit": "m/m"},
      "model": { ... the identified model it was designed from ... },
      "delay": {"method": "thiran|lagrange|pade", "order": 3}
    }

``num`` and ``den`` are coefficients in powers of ``z^-1`` with ``den[0] == 1``, ready for
``scipy.signal.lfilter(num, den, x)`` at ``sample_rate_hz``.  ``C2 = 1`` (no compensation)
is ``G_r = 1/k_lc``, ``G_y = 1``; it has no fractional-delay element, written as a
zeroth-order Thiran filter (which is the identity).

A compensator that also feeds back the measured force is version 2
(``forcetune.coefficients/2``, ``contracts.md``): the law gains ``+ G_f(z) f[k]`` and the
file a ``"G_f"`` entry (m/N), so that a controller reading version 1 never runs it without
its third path.  A design without force feedback stays version 1.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from forcetune import ranges
from forcetune.errors import InputError
from forcetune.fileio import (
    json_array,
    json_count,
    json_number,
    jsonable,
    read_json,
    write_text,
)

if TYPE_CHECKING:
    import control
    import scipy.signal

FORMAT = "forcetune.coefficients/1"
LAW = "x_cmd[k] = G_r(z) f_des[k] + G_y(z) x_st[k]"
#: Version 2: the same with the measured force fed back through ``G_f``.
FORMAT_FORCE_FEEDBACK = "forcetune.coefficients/2"
LAW_FORCE_FEEDBACK = "x_cmd[k] = G_r(z) f_des[k] + G_y(z) x_st[k] + G_f(z) f[k]"
FORMATS = (FORMAT, FORMAT_FORCE_FEEDBACK)
DELAY_METHODS = ("thiran", "lagrange", "pade")


#: Largest internal-model delay a design uses, s (the delay line grows with it).
MAX_INTERNAL_DELAY_S = 0.25

#: Highest order of ``G_r`` and ``G_y`` apart from the internal-model delay line: the
#: structure and compliance model (2-4), the inner-loop model and its predictor (up to
#: 8), the equaliser (up to 8) and the fractional delay (:data:`MAX_DELAY_ORDER`) stay
#: far below it (the designs of the test suite reach 9).
MAX_MODEL_ORDER = 64

#: Highest order of the fractional-delay filter a coefficient file may name (designs
#: use 3; a Thiran or Lagrange filter of higher order gains nothing at these delays).
MAX_DELAY_ORDER = 16


def _rate(sample_rate_hz: float) -> float:
    return ranges.SAMPLE_RATE.check(sample_rate_hz, "sample_rate_hz")


def max_order(sample_rate_hz: float) -> int:
    """Highest filter order a coefficient file at ``sample_rate_hz`` may have.

    :data:`MAX_MODEL_ORDER` plus the internal-model delay line of at most
    :data:`MAX_INTERNAL_DELAY_S` (256 + 64 = 320 at 1024 Hz).  A file beyond it is not a
    design of forcetune's, and running it would cost a polynomial root finding of that
    order and as many multiply-adds per sample of every simulated run.
    """
    return MAX_MODEL_ORDER + math.ceil(MAX_INTERNAL_DELAY_S * sample_rate_hz)


@dataclass(frozen=True, eq=False)
class DiscreteTF:
    """A discrete transfer function in powers of ``z^-1``.

    Attributes
    ----------
    num : ndarray, shape (nb,)
    den : ndarray, shape (na,)
        ``den[0] == 1``.
    unit : str
        Unit of output over input (``m/N`` or ``m/m``).
    dt : float, optional
        Sample period, s, as python-control's ``dt`` (``1 / sample_rate_hz``).  The
        filters of a :class:`Coefficients` carry theirs; ``None``: not bound to a rate
        (the rate is then given to :meth:`frequency_response` and :meth:`to_control`).

    Notes
    -----
    Evaluated from its coefficients, a filter with poles close to ``z = 1`` (the robust
    and predictive designs' ``G_r`` on the peaking-loop rig have them at ``|z| = 0.99945``)
    loses digits to cancellation near DC: the polynomials' values there are far smaller
    than their terms.  Every double-precision evaluation of the same coefficients then
    rounds, the more the higher the order: against the exact value of the coefficients
    (rational arithmetic, ``benchmarks/filter_conditioning.py``), the predictive form's
    order-12 ``G_r`` is 6e-9 to 3.5e-8 off by :meth:`frequency_response` (Horner in
    ``z^-1``) and by python-control's Horner in ``z``, which agree to 2.4e-8-4.1e-8; the
    robust design's order-4 ``G_r`` to 6e-12.  This is the evaluation's rounding, not a
    difference between the filters (both are the file's coefficients).
    """

    num: np.ndarray
    den: np.ndarray
    unit: str
    dt: float | None = None

    def __post_init__(self) -> None:
        num = np.atleast_1d(np.asarray(self.num, dtype=float))
        den = np.atleast_1d(np.asarray(self.den, dtype=float))
        if num.ndim != 1 or den.ndim != 1 or num.size == 0 or den.size == 0:
            raise InputError("num and den must be non-empty lists of numbers")
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise InputError("num and den must be finite")
        if abs(den[0] - 1.0) > 1e-12:
            raise InputError(f"den[0] must be 1, got {den[0]!r}")
        if self.dt is not None:
            if isinstance(self.dt, bool) or not (
                isinstance(self.dt, int | float) and math.isfinite(self.dt) and self.dt > 0
            ):
                raise InputError(f"dt must be a positive sample period in s, got {self.dt!r}")
            object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)

    @property
    def sample_rate_hz(self) -> float | None:
        """``1 / dt``, Hz (None: not bound to a rate)."""
        return None if self.dt is None else 1.0 / self.dt

    def at_rate(self, sample_rate_hz: float) -> DiscreteTF:
        """The same coefficients bound to ``sample_rate_hz`` (Hz)."""
        return replace(self, dt=1.0 / _rate(sample_rate_hz))

    def _rate(self, sample_rate_hz: float | None) -> float:
        if sample_rate_hz is not None:
            return _rate(sample_rate_hz)
        if self.dt is None:
            raise InputError(
                "sample_rate_hz is needed: this filter is not bound to a rate (dt is None)"
            )
        return 1.0 / self.dt

    def frequency_response(
        self, f_hz: np.ndarray | float, sample_rate_hz: float | None = None
    ) -> np.ndarray:
        """Complex response ``H(exp(j 2 pi f / fs))`` at ``f_hz``, in the filter's unit.

        Parameters
        ----------
        f_hz : array_like
            Frequencies, Hz (not rad/s: :meth:`to_control` for python-control's rad/s).
        sample_rate_hz : float, optional
            The rate the filter runs at, Hz; default ``1 / dt``.
        """
        fs = self._rate(sample_rate_hz)
        zi = np.exp(-2j * np.pi * np.asarray(f_hz, dtype=float) / fs)
        return np.polyval(self.num[::-1], zi) / np.polyval(self.den[::-1], zi)

    def to_control(self, sample_rate_hz: float | None = None) -> control.TransferFunction:
        """The filter as a python-control discrete transfer function (``dt = 1 / fs``).

        ``num`` and ``den`` are padded with trailing zeros to one length, so the powers of
        ``z`` python-control reads are the powers of ``z^-1`` of the file, shifted alike.
        python-control evaluates responses at ``omega`` in rad/s.  :meth:`from_control`
        is its inverse.
        """
        import control  # deferred: python-control takes a second to import

        num, den = self._padded()
        return control.tf(num, den, 1.0 / self._rate(sample_rate_hz))

    def to_scipy(self, sample_rate_hz: float | None = None) -> scipy.signal.TransferFunction:
        """The filter as a ``scipy.signal`` discrete transfer function (``dt = 1 / fs``;
        ``scipy.signal.dfreqresp`` takes rad/sample).  :meth:`from_scipy` is its inverse."""
        import scipy.signal

        num, den = self._padded()
        return scipy.signal.TransferFunction(num, den, dt=1.0 / self._rate(sample_rate_hz))

    def _padded(self) -> tuple[np.ndarray, np.ndarray]:
        n = max(self.num.size, self.den.size)
        return np.pad(self.num, (0, n - self.num.size)), np.pad(self.den, (0, n - self.den.size))

    @classmethod
    def from_control(cls, tf: control.TransferFunction, unit: str) -> DiscreteTF:
        """A single-input single-output discrete python-control transfer function (its
        ``dt`` kept), e.g. one :meth:`to_control` made; ``unit`` of output over input."""
        dt = getattr(tf, "dt", None)
        if not (getattr(tf, "ninputs", 0) == 1 and getattr(tf, "noutputs", 0) == 1):
            raise InputError(f"tf must be a SISO control.TransferFunction, got {tf!r}")
        if dt is None or dt is True or dt == 0:
            raise InputError(f"tf must be discrete with a sample period dt in s, got dt={dt!r}")
        num, den = (np.asarray(c[0][0], dtype=float) for c in (tf.num, tf.den))
        return cls._from_powers_of_z(num, den, unit, float(dt))

    @classmethod
    def from_scipy(cls, system: scipy.signal.TransferFunction, unit: str) -> DiscreteTF:
        """A discrete ``scipy.signal.TransferFunction`` (its ``dt`` kept)."""
        dt = getattr(system, "dt", None)
        if dt is None:
            raise InputError(f"system must be a discrete scipy.signal system, got {system!r}")
        num, den = np.asarray(system.num, dtype=float), np.asarray(system.den, dtype=float)
        return cls._from_powers_of_z(num, den, unit, float(dt))

    @classmethod
    def _from_powers_of_z(cls, num: np.ndarray, den: np.ndarray, unit: str, dt: float) -> DiscreteTF:
        # Descending powers of z over descending powers of z: pad the shorter on the left
        # to one degree, then the same list is ascending powers of z^-1.
        n = max(num.size, den.size)
        num, den = np.pad(num, (n - num.size, 0)), np.pad(den, (n - den.size, 0))
        if den[0] == 0:
            raise InputError("the system is not causal (den's leading coefficient is 0)")
        num, den = num / den[0], den / den[0]
        return cls(np.trim_zeros(num, "b") if np.any(num) else num[:1], np.trim_zeros(den, "b"),
                   unit, dt)  # fmt: skip

    def poles(self) -> np.ndarray:
        """Poles in the z-plane."""
        return np.roots(self.den) if self.den.size > 1 else np.array([], dtype=complex)

    def is_stable(self) -> bool:
        """All poles strictly inside the unit circle."""
        p = self.poles()
        return bool(np.all(np.abs(p) < 1.0))

    def to_dict(self) -> dict[str, Any]:
        return {"num": self.num.tolist(), "den": self.den.tolist(), "unit": self.unit}


@dataclass(frozen=True, eq=False)
class Coefficients:
    """A discrete outer-loop compensator ``x_cmd = G_r f_des + G_y x_st (+ G_f f)``.

    Attributes
    ----------
    sample_rate_hz : float
        Rate the filters run at, Hz (the outer-loop rate).
    g_r : DiscreteTF
        From desired force to position command, m/N.
    g_y : DiscreteTF
        From measured structure displacement to position command, m/m.
    model : dict
        The identified model it was designed from (``forcetune.model/1`` content, or the
        part of it that matters).
    delay : dict
        ``{"method": "thiran" | "lagrange" | "pade", "order": int}``.
    g_f : DiscreteTF, optional
        From the measured force (load cell) to position command, m/N: force feedback
        (the file is then version 2).
    """

    sample_rate_hz: float
    g_r: DiscreteTF
    g_y: DiscreteTF
    model: dict[str, Any] = field(default_factory=dict)
    delay: dict[str, Any] = field(default_factory=lambda: {"method": "thiran", "order": 0})
    g_f: DiscreteTF | None = None

    def __post_init__(self) -> None:
        # The filters carry the rate they run at (python-control's ``dt``).
        dt = 1.0 / _rate(self.sample_rate_hz)
        for name in ("g_r", "g_y", "g_f"):
            tf = getattr(self, name)
            if tf is not None and tf.dt != dt:
                object.__setattr__(self, name, replace(tf, dt=dt))

    @property
    def format(self) -> str:
        """``forcetune.coefficients/1``, or ``/2`` with force feedback."""
        return FORMAT if self.g_f is None else FORMAT_FORCE_FEEDBACK

    @property
    def law(self) -> str:
        """The control law the filters implement."""
        return LAW if self.g_f is None else LAW_FORCE_FEEDBACK

    def filters(self) -> dict[str, DiscreteTF]:
        """``G_r``, ``G_y`` (and ``G_f``) by name."""
        out = {"G_r": self.g_r, "G_y": self.g_y}
        if self.g_f is not None:
            out["G_f"] = self.g_f
        return out

    def response(self, f_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``G_r`` (m/N), ``G_y`` (m/m) and ``G_f`` (m/N, zero without it) at ``f_hz`` (Hz)."""
        fs = self.sample_rate_hz
        g_f = (
            np.zeros(np.shape(f_hz), dtype=complex)
            if self.g_f is None
            else self.g_f.frequency_response(f_hz, fs)
        )
        return self.g_r.frequency_response(f_hz, fs), self.g_y.frequency_response(f_hz, fs), g_f

    def is_stable(self) -> bool:
        """Every filter has its poles strictly inside the unit circle."""
        return all(tf.is_stable() for tf in self.filters().values())

    def to_dict(self) -> dict[str, Any]:
        """Exactly the contract's keys (version 2 adds ``G_f``)."""
        d = {
            "format": self.format,
            "sample_rate_hz": self.sample_rate_hz,
            "law": self.law,
            "G_r": self.g_r.to_dict(),
            "G_y": self.g_y.to_dict(),
        }
        if self.g_f is not None:
            d["G_f"] = self.g_f.to_dict()
        d.update(model=self.model, delay=self.delay)
        return d

    def to_json(self) -> str:
        """The coefficient file as indented JSON (a non-finite number in the model record,
        such as the residual of a model built in code, is written as null: JSON has no NaN)."""
        return json.dumps(jsonable(self.to_dict()), indent=2, allow_nan=False) + "\n"

    def save(self, path: str | os.PathLike, force: bool = False) -> Path:
        """Write the file atomically (refusing to replace it unless ``force``)."""
        return write_text(path, self.to_json(), force=force)

    def filter(self) -> CompensatorFilter:
        """A fresh (zero-state) runtime filter of this compensator."""
        return CompensatorFilter(self)

    def to_control(self) -> tuple[control.TransferFunction, ...]:
        """``(G_r, G_y)`` (and ``G_f`` with force feedback) as python-control discrete
        transfer functions, ``dt = 1 / sample_rate_hz`` (responses at ``omega`` in rad/s)."""
        return tuple(tf.to_control() for tf in self.filters().values())

    def to_scipy(self) -> tuple[scipy.signal.TransferFunction, ...]:
        """``(G_r, G_y)`` (and ``G_f``) as ``scipy.signal`` discrete transfer functions."""
        return tuple(tf.to_scipy() for tf in self.filters().values())

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "coefficients") -> Coefficients:
        """Read and validate the contract's JSON content.

        Raises
        ------
        InputError
            Wrong format, missing key, bad units, non-finite coefficients or ``den[0] != 1``.
        """
        if not isinstance(d, dict) or d.get("format") not in FORMATS:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise InputError(
                f"{source}: not a {FORMAT} (or {FORMAT_FORCE_FEEDBACK}) file (format is {got!r})"
            )
        keys = [("G_r", "m/N"), ("G_y", "m/m")]
        if d["format"] == FORMAT_FORCE_FEEDBACK:
            keys.append(("G_f", "m/N"))
        elif "G_f" in d:
            raise InputError(
                f"{source}: a G_f (force feedback) entry in a {FORMAT} file: force feedback is"
                f" {FORMAT_FORCE_FEEDBACK}"
            )
        try:
            fs = ranges.SAMPLE_RATE.check(json_number(d, "sample_rate_hz"), "sample_rate_hz")
            tfs = {}
            for key, unit in keys:
                _check_order(d[key], key, fs)
                try:
                    tf = DiscreteTF(
                        json_array(d[key], "num"),
                        json_array(d[key], "den"),
                        d[key].get("unit", unit),
                    )
                except InputError as exc:
                    raise InputError(f"{key}: {exc}") from None
                if tf.unit != unit:
                    raise InputError(f"{key}: unit must be {unit}, got {tf.unit!r}")
                tfs[key] = tf
            delay = dict(d["delay"])
            if delay.get("method") not in DELAY_METHODS:
                raise InputError(f"delay.method must be one of {', '.join(DELAY_METHODS)}")
            if "order" not in delay or json_count(delay, "order") < 0:
                raise InputError("delay.order must be a non-negative integer")
            for key in ("designed_delay_s", "internal_delay_s"):
                if delay.get(key) is not None:
                    ranges.DELAY.check(json_number(delay, key), f"delay.{key}")
            if json_count(delay, "order") > MAX_DELAY_ORDER:
                raise InputError(
                    f"delay.order = {delay['order']} is above {MAX_DELAY_ORDER}, the highest"
                    " fractional-delay order forcetune runs (its designs use 3)"
                )
        except KeyError as exc:
            raise InputError(f"{source}: missing key {exc.args[0]!r}") from None
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise InputError(f"{source}: invalid value ({exc})") from None
        return cls(fs, tfs["G_r"], tfs["G_y"], d.get("model") or {}, delay, tfs.get("G_f"))


def _check_order(tf: Any, key: str, sample_rate_hz: float) -> None:
    """Refuse a ``num`` or ``den`` longer than :func:`max_order` allows, before use."""
    limit = max_order(sample_rate_hz)
    for part in ("num", "den"):
        v = tf.get(part) if isinstance(tf, dict) else None
        if isinstance(v, list) and len(v) - 1 > limit:
            raise InputError(
                f"{key}.{part} has order {len(v) - 1}; a coefficient file at"
                f" {sample_rate_hz:g} Hz has at most order {limit} (a model of order"
                f" {MAX_MODEL_ORDER} and an internal delay line of {MAX_INTERNAL_DELAY_S:g} s)"
            )


def c2_one(k_lc: float, sample_rate_hz: float, model: dict[str, Any] | None = None) -> Coefficients:
    """The uncompensated law ``x_cmd = f_des / k_lc + x_st`` (``C2 = 1``).

    Parameters
    ----------
    k_lc : float
        Stiffness of the added compliance, N/m.
    sample_rate_hz : float
        Outer-loop rate, Hz.
    model : dict, optional
        Model to record in the file.
    """
    if not (math.isfinite(k_lc) and k_lc > 0):
        raise InputError(f"k_lc must be positive, got {k_lc!r}")
    return Coefficients(
        sample_rate_hz=float(sample_rate_hz),
        g_r=DiscreteTF([1.0 / k_lc], [1.0], "m/N"),
        g_y=DiscreteTF([1.0], [1.0], "m/m"),
        model=model or {"compliance": {"k_lc": k_lc}},
        delay={"method": "thiran", "order": 0},
    )


def load_coefficients(path: str | os.PathLike) -> Coefficients:
    """Read a ``forcetune.coefficients/1`` (or ``/2``, with force feedback) file.

    Raises
    ------
    InputError
        If the file is missing, not JSON, or not a valid coefficient file.
    """
    return Coefficients.from_dict(read_json(path, "coefficient file"), source=str(path))


class _DF2T:
    """Direct form II transposed filter stepped one sample at a time (plain floats)."""

    __slots__ = ("a", "b", "n", "z")

    def __init__(self, tf: DiscreteTF):
        n = max(tf.num.size, tf.den.size)
        self.b = [float(v) for v in np.pad(tf.num, (0, n - tf.num.size))]
        self.a = [float(v) for v in np.pad(tf.den, (0, n - tf.den.size))]
        self.n = n
        self.z = [0.0] * (n - 1)

    def step(self, x: float) -> float:
        b, a, z = self.b, self.a, self.z
        if self.n == 1:
            return b[0] * x
        y = b[0] * x + z[0]
        last = self.n - 2
        for i in range(last):
            z[i] = b[i + 1] * x - a[i + 1] * y + z[i + 1]
        z[last] = b[last + 1] * x - a[last + 1] * y
        return y


class CompensatorFilter:
    """Runs ``x_cmd[k] = G_r(z) f_des[k] + G_y(z) x_st[k] (+ G_f(z) f[k])`` one sample at a time.

    Parameters
    ----------
    coefficients : Coefficients
    """

    def __init__(self, coefficients: Coefficients):
        self.coefficients = coefficients
        self._r = _DF2T(coefficients.g_r)
        self._y = _DF2T(coefficients.g_y)
        self._f = None if coefficients.g_f is None else _DF2T(coefficients.g_f)

    @property
    def force_feedback(self) -> bool:
        """The compensator needs the measured force each sample."""
        return self._f is not None

    def step(self, f_des: float, x_st: float, f: float = 0.0) -> float:
        """Advance one sample: desired force (N), measured x_st (m) and, with force
        feedback, the measured force (N) in; x_cmd (m) out."""
        x = self._r.step(f_des) + self._y.step(x_st)
        return x if self._f is None else x + self._f.step(f)
