"""Synthetic test data: the paper rig's linear physics, evaluated exactly in the frequency domain.

The reference rig of ``physics.md`` section 3 (6-state plant of section 2, P gain 1500 V/m on
``x_cmd - x_p`` with a 1 ms transport delay) gives the "true" frequency responses:

* ``inner_loop(f)``: ``x_p / x_cmd``, the closed position loop;
* ``structure(f)``: ``x_st / f = 1 / (m_st s^2 + c_st s + k_st)``;
* ``transmission(f)``: ``x_st / x_p = k_LC S / (1 + k_LC S)``.

:func:`synthetic_log` plays a :class:`~forcetune.excitation.Multisine` through them.  The
responses are computed by one zero-padded FFT of the whole record (system at rest before the
excitation), so they contain the exact start-up transient of the band-limited signal, not only
the periodic steady state; white sensor noise and ADC quantisation are added as the rig file's
defaults say (1 um on x_p and x_st, 1 N on f, 16 bits over +-50 mm and +-10 kN).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft

from forcetune.excitation import Multisine, design_multisine
from forcetune.logs import EXCITATION_ATTACHMENT, Log, Signal


@dataclass(frozen=True)
class PaperRig:
    """Linear paper rig (SI units; physics.md section 3)."""

    a_p: float = 4.66e-4
    half_stroke: float = 0.05
    m_p: float = 2.0
    kappa: float = 1.0e9
    gamma1: float = 5e-12
    gamma2: float = 5.5e-4
    k_v: float = 0.1
    tau_v: float = 1 / (2 * np.pi * 80.0)
    k_prop: float = 1500.0
    transport_delay_s: float = 1e-3
    m_st: float = 77.1
    k_st: float = 27320.0
    zeta_st: float = 0.01
    k_lc: float = 19440.0
    noise_x: float = 1e-6
    noise_f: float = 1.0
    adc_bits: int = 16
    range_x: float = 0.05
    range_f: float = 1e4

    @property
    def c_st(self) -> float:
        return 2 * self.zeta_st * np.sqrt(self.k_st * self.m_st)

    def truth(self) -> dict[str, float]:
        return {"m_st": self.m_st, "c_st": self.c_st, "k_st": self.k_st, "k_lc": self.k_lc}

    def plant(self, f_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``x_p / u`` and ``x_st / u`` of the open-loop plant (m/V)."""
        s = 2j * np.pi * np.atleast_1d(np.asarray(f_hz, dtype=float))
        b = 2 * self.kappa / (self.a_p * self.half_stroke)
        # Structure load seen by the piston: k_LC (x_p - x_st) = z(s) x_p.
        st = 1.0 / (self.m_st * s**2 + self.c_st * s + self.k_st + self.k_lc)
        trans = self.k_lc * st  # x_st / x_p
        z = self.k_lc * (1 - trans)
        valve = self.k_v / (1 + s * self.tau_v)  # x_v / u
        # m_p s^2 x_p = A_p P - z x_p ;  s P = b (gamma2 x_v - A_p s x_p - gamma1 P)
        # => P = b (gamma2 x_v - A_p s x_p) / (s + b gamma1)
        q = b / (s + b * self.gamma1)
        xp_per_xv = self.a_p * q * self.gamma2 / (self.m_p * s**2 + z + self.a_p**2 * q * s)
        xp_u = xp_per_xv * valve
        return xp_u, xp_u * trans

    def inner_loop(self, f_hz: np.ndarray) -> np.ndarray:
        """``x_p / x_cmd`` of the P-controlled loop with its transport delay (m/m)."""
        f_hz = np.atleast_1d(np.asarray(f_hz, dtype=float))
        s = 2j * np.pi * f_hz
        xp_u, _ = self.plant(f_hz)
        loop = self.k_prop * np.exp(-s * self.transport_delay_s) * xp_u
        with np.errstate(invalid="ignore", divide="ignore"):
            il = loop / (1 + loop)
        return np.where(f_hz == 0, 1.0 + 0j, il)

    def structure(self, f_hz: np.ndarray) -> np.ndarray:
        """``x_st / f`` (m/N)."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        return 1.0 / (self.m_st * s**2 + self.c_st * s + self.k_st)

    def transmission(self, f_hz: np.ndarray) -> np.ndarray:
        """``x_st / x_p`` (m/m)."""
        ks = self.k_lc * self.structure(f_hz)
        return ks / (1 + ks)


CASE1 = PaperRig(zeta_st=0.01)
CASE2 = PaperRig(zeta_st=0.17)


def excitation(
    period_s: float = 8.0,
    periods: int = 4,
    transient_periods: int = 1,
    band: tuple[float, float] = (0.5, 20.0),
    grid: str = "full",
    peak: float = 2e-3,
    kind: str = "position",
    fs: float = 1024.0,
    seed: int = 0,
) -> Multisine:
    """A quick multisine (Schroeder phases, no crest-factor search: tests stay fast)."""
    return design_multisine(
        sample_rate_hz=fs,
        period_s=period_s,
        band_hz=band,
        grid=grid,
        peak=peak,
        kind=kind,
        periods=periods,
        transient_periods=transient_periods,
        seed=seed,
        phase_method="schroeder",
    )


def _filter(x: np.ndarray, fs: float, response) -> np.ndarray:
    """Linear, causal filtering of a record that starts and ends at rest (zero-padded FFT)."""
    n = next_fast_len(x.size, real=True)
    f = np.arange(n // 2 + 1) * fs / n
    h = response(f)
    if n % 2 == 0:
        h[-1] = h[-1].real
    return irfft(rfft(x, n) * h, n)[: x.size]


def _quantise(x: np.ndarray, full_scale: float, bits: int) -> np.ndarray:
    step = 2 * full_scale / 2**bits
    return np.clip(np.round(x / step) * step, -full_scale, full_scale - step)


def responses(
    rig: PaperRig,
    ms: Multisine,
    pre_s: float = 1.0,
    tail_s: float = 120.0,
    inner_loop=None,
) -> dict[str, np.ndarray]:
    """Noise-free signals of a position-mode run: ``x_cmd, x_p, x_st, f``.

    The record is ``pre_s`` of rest, the excitation file, then ``tail_s`` of rest; the
    tail lets the slowest transient die out before the FFT wraps around (case 1 decays
    with 5.3 s, so 120 s leaves 1e-10 of it).  The returned arrays stop 1 s after the
    excitation.
    """
    fs = ms.sample_rate_hz
    pre, tail = round(pre_s * fs), round(tail_s * fs)
    x_cmd = np.concatenate([np.zeros(pre), ms.signal(), np.zeros(tail)])
    il = inner_loop or rig.inner_loop
    x_p = _filter(x_cmd, fs, il)
    x_st = _filter(x_cmd, fs, lambda f: il(f) * rig.transmission(f))
    keep = pre + ms.n_samples + round(fs)
    out = {"x_cmd": x_cmd, "x_p": x_p, "x_st": x_st, "f": rig.k_lc * (x_p - x_st)}
    return {k: v[:keep] for k, v in out.items()}


def synthetic_log(
    rig: PaperRig,
    ms: Multisine,
    seed: int | None = 0,
    *,
    noise: bool = True,
    quantise: bool = True,
    pre_s: float = 1.0,
    clean: dict[str, np.ndarray] | None = None,
    attach: bool = True,
    name: str = "synthetic.mcap",
) -> Log:
    """A position-mode :class:`Log` of ``ms`` played on ``rig``.

    Parameters
    ----------
    clean : dict, optional
        Noise-free signals from :func:`responses` (computed once and reused across
        noise seeds in Monte Carlo tests).
    """
    fs = ms.sample_rate_hz
    sig = dict(clean) if clean is not None else responses(rig, ms, pre_s)
    rng = np.random.default_rng(seed)
    out = {"x_cmd": sig["x_cmd"]}
    for name_, sd, fsc in (
        ("x_p", rig.noise_x, rig.range_x),
        ("x_st", rig.noise_x, rig.range_x),
        ("f", rig.noise_f, rig.range_f),
    ):
        v = sig[name_]
        if noise:
            v = v + sd * rng.standard_normal(v.size)
        if quantise:
            v = _quantise(v, fsc, rig.adc_bits)
        out[name_] = v
    units = {"x_cmd": "m", "x_p": "m", "x_st": "m", "f": "N"}
    signals = {k: Signal(k, v, fs, 0, units[k]) for k, v in out.items()}
    return Log(
        signals,
        metadata={"mode": "position", "rig": "paper-synthetic", "excitation_id": ms.id},
        attachments={EXCITATION_ATTACHMENT: ms.to_json().encode()} if attach else {},
        source=name,
        sha256="0" * 64,
    )


def force_mode_log(rig: PaperRig, ms: Multisine, seed: int = 0, pre_s: float = 1.0) -> Log:
    """A force-mode run with ``C2 = 1``: ``x_cmd = f_des / k_LC + x_st`` (measured x_st).

    The outer loop feeds the *measured* structure displacement back, so its sensor noise
    enters the command and the whole loop: ``x_cmd = (f_des / k_LC + n_st) / (1 - T IL)``
    with ``T = x_st / x_p``.  Every channel is then noisy and correlated with the others,
    the errors-in-variables case.  No quantisation.
    """
    fs = ms.sample_rate_hz
    pre, tail = round(pre_s * fs), round(120.0 * fs)
    f_des = np.concatenate([np.zeros(pre), ms.signal(), np.zeros(tail)])
    rng = np.random.default_rng(seed)
    n_st = rig.noise_x * rng.standard_normal(f_des.size)
    n_p = rig.noise_x * rng.standard_normal(f_des.size)
    n_f = rig.noise_f * rng.standard_normal(f_des.size)
    loop = lambda f: 1 / (1 - rig.transmission(f) * rig.inner_loop(f))  # noqa: E731
    x_cmd = _filter(f_des / rig.k_lc + n_st, fs, loop)
    x_p = _filter(x_cmd, fs, rig.inner_loop)
    x_st = _filter(x_cmd, fs, lambda f: rig.inner_loop(f) * rig.transmission(f))
    keep = pre + ms.n_samples + round(fs)
    out = {
        "f_des": f_des,
        "x_cmd": x_cmd,
        "x_p": x_p + n_p,
        "x_st": x_st + n_st,
        "f": rig.k_lc * (x_p - x_st) + n_f,
    }
    units = {"f_des": "N", "x_cmd": "m", "x_p": "m", "x_st": "m", "f": "N"}
    signals = {k: Signal(k, v[:keep], fs, 0, units[k]) for k, v in out.items()}
    return Log(
        signals,
        metadata={"mode": "force", "rig": "paper-synthetic", "excitation_id": ms.id},
        attachments={EXCITATION_ATTACHMENT: ms.to_json().encode()},
        source="force.mcap",
        sha256="1" * 64,
    )


def with_signal(log: Log, name: str, values: np.ndarray) -> Log:
    """A copy of ``log`` with one signal's values replaced."""
    sigs = dict(log.signals)
    sigs[name] = replace(sigs[name], values=np.asarray(values, dtype=float))
    return Log(sigs, dict(log.metadata), dict(log.attachments), list(log.events), [], log.source)
