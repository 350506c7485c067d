"""Synthetic ground motion: Kanai-Tajimi filtered noise in a time envelope.

The ground acceleration is a stationary Gaussian process with the Kanai-Tajimi spectrum
(white noise through the soil layer, a damped oscillator of frequency ``f_g`` and damping
``zeta_g``), made to have finite ground displacement by the Clough-Penzien high-pass
(a second oscillator at ``f_f``, ``zeta_f``) and band-limited by a Butterworth low-pass
at ``f_max`` as processed records are; with ``r = w / w_g``, ``q = w / w_f``::

    S(w) ~ (1 + 4 zeta_g^2 r^2) / ((1 - r^2)^2 + 4 zeta_g^2 r^2)
           * q^4 / ((1 - q^2)^2 + 4 zeta_f^2 q^2)
           / (1 + (f / f_max)^(2 order))

One realisation is drawn by the spectral method (independent complex Gaussian amplitude
per DFT line, seeded), multiplied by a Jennings-type envelope (rising as ``(t / t_1)^2``
to ``t_1``, one to ``t_2``, then ``exp(-c (t - t_2))``), and scaled to the peak ground
acceleration.  The same parameters and seed give the same record (numpy's PCG64 generator
is stable across versions; the FFT may differ in the last bits, far below the 8 digits
an ``.AT2`` file holds).

:data:`BUNDLED` is the record shipped in ``data/kanai-tajimi.AT2`` (written by
:func:`bundled_record_text`; the tests check the file against it).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from forcetune.errors import InputError
from forcetune.history.peer import format_at2
from forcetune.history.units import STANDARD_GRAVITY

#: Name of the bundled record (accepted wherever a history file is).
BUNDLED_NAME = "kanai-tajimi"


@dataclass(frozen=True)
class KanaiTajimi:
    """Parameters of a synthetic record (see the module docstring).

    Attributes
    ----------
    f_g_hz, zeta_g : float
        Ground (soil layer) frequency, Hz, and damping ratio.
    f_f_hz, zeta_f : float
        Clough-Penzien high-pass frequency, Hz, and damping ratio.
    f_max_hz : float
        Corner of the Butterworth low-pass, Hz.
    lowpass_order : int
    duration_s : float
    dt_s : float
        Sample interval, s.
    rise_s, strong_end_s : float
        ``t_1`` and ``t_2`` of the envelope, s.
    decay_per_s : float
        ``c`` of the envelope's decay, 1/s.
    pga_g : float
        Peak ground acceleration, g.
    seed : int
    """

    f_g_hz: float = 5.0
    zeta_g: float = 0.6
    f_f_hz: float = 0.5
    zeta_f: float = 0.6
    f_max_hz: float = 15.0
    lowpass_order: int = 8
    duration_s: float = 60.0
    dt_s: float = 0.005
    rise_s: float = 2.0
    strong_end_s: float = 50.0
    decay_per_s: float = 0.5
    pga_g: float = 0.35
    seed: int = 7

    def __post_init__(self) -> None:
        for name in ("f_g_hz", "zeta_g", "f_f_hz", "zeta_f", "f_max_hz", "duration_s",
                     "dt_s", "rise_s", "decay_per_s", "pga_g"):  # fmt: skip
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"Kanai-Tajimi {name} must be positive, got {v!r}")
        if not self.rise_s <= self.strong_end_s <= self.duration_s:
            raise InputError("Kanai-Tajimi envelope needs rise_s <= strong_end_s <= duration_s")
        if self.f_max_hz >= 0.5 / self.dt_s:
            raise InputError(
                f"f_max {self.f_max_hz:g} Hz is not below Nyquist ({0.5 / self.dt_s:g} Hz)"
            )

    @property
    def samples(self) -> int:
        """Number of samples."""
        return round(self.duration_s / self.dt_s)

    def spectrum(self, f_hz: np.ndarray) -> np.ndarray:
        """The (unnormalised) power spectral density shape ``S`` at ``f_hz``."""
        f = np.asarray(f_hz, dtype=float)
        r2 = (f / self.f_g_hz) ** 2
        q2 = (f / self.f_f_hz) ** 2
        kt = (1 + 4 * self.zeta_g**2 * r2) / ((1 - r2) ** 2 + 4 * self.zeta_g**2 * r2)
        cp = q2**2 / ((1 - q2) ** 2 + 4 * self.zeta_f**2 * q2)
        lp = 1.0 / (1.0 + (f / self.f_max_hz) ** (2 * self.lowpass_order))
        return kt * cp * lp

    def envelope(self, t_s: np.ndarray) -> np.ndarray:
        """The time envelope at ``t_s`` (0 ... 1)."""
        t = np.asarray(t_s, dtype=float)
        rise = np.clip(t / self.rise_s, 0.0, 1.0) ** 2
        decay = np.exp(-self.decay_per_s * np.clip(t - self.strong_end_s, 0.0, None))
        return rise * decay

    def generate(self) -> np.ndarray:
        """The ground acceleration, g, shape (samples,)."""
        n = self.samples
        f = np.fft.rfftfreq(n, self.dt_s)
        rng = np.random.default_rng(self.seed)
        z = rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)
        a = np.fft.irfft(z * np.sqrt(self.spectrum(f)), n)
        a *= self.envelope(np.arange(n) * self.dt_s)
        return a * (self.pga_g / np.max(np.abs(a)))

    def describe(self) -> str:
        """One line: what generated the record (the ``.AT2`` event line)."""
        return (
            f"SYNTHETIC Kanai-Tajimi record (forcetune.history.kanai_tajimi), seed {self.seed}:"
            f" f_g {self.f_g_hz:g} Hz zeta_g {self.zeta_g:g}, Clough-Penzien {self.f_f_hz:g} Hz"
            f" zeta_f {self.zeta_f:g}, low-pass {self.f_max_hz:g} Hz order {self.lowpass_order},"
            f" envelope {self.rise_s:g}/{self.strong_end_s:g} s decay {self.decay_per_s:g}/s,"
            f" PGA {self.pga_g:g} g"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready parameters."""
        return {"model": "kanai-tajimi", **asdict(self),
                "standard_gravity_m_s2": STANDARD_GRAVITY}  # fmt: skip


#: The bundled record's parameters: a firm site (``f_g`` 5 Hz, ``zeta_g`` 0.6) with a long
#: strong phase, PGA 0.35 g.  The seed is the one of 0-19 whose zero-delay drive on
#: paper-case1 allows the largest RMS force within 80 % of every rig limit (seed 7: 62 N
#: at 0.39 g; at 0.35 g it uses 72 % of the velocity limit): the larger the force, the
#: smaller the load cell's noise (1 N RMS) is against it.
BUNDLED = KanaiTajimi()


def bundled_record_text() -> str:
    """``.AT2`` text of the bundled record (the content of ``data/kanai-tajimi.AT2``)."""
    return format_at2(BUNDLED.generate(), BUNDLED.dt_s, BUNDLED.describe())
