"""Test data for drives: an identified model of a simulated rig, and short force histories.

:func:`rig_model` is what identification finds on a quiet test of the simulated rig: the
rig's true structure and ``k_lc``, and the simulator's own inner-loop FRF at the lines of
an 8 s multisine (0.5-20 Hz) with a standard deviation of 1e-4 per line, fitted by a pure
delay (the drive refits it with its load zeros, as ``tune`` does).  Built from the
simulator's exact linear response (0.1 s), not from a simulated identification test.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from forcetune.history import ForceHistory
from forcetune.rig import load_rig
from forcetune.simulator.response import inner_loop_frf
from forcetune.sysid.model import (
    FRF,
    ComplianceModel,
    IdentifiedModel,
    InnerLoopModel,
    StructureModel,
)

LINES_HZ = np.arange(4, 161) / 8.0
FS = 1024.0


@functools.cache
def rig_model(name: str = "paper-case1", **scale: float) -> IdentifiedModel:
    """The model of a bundled rig (``scale``: factors on ``m_st``, ``c_st``, ``k_st``, ``k_lc``)."""
    rig = load_rig(name)
    f = LINES_HZ
    h = inner_loop_frf(rig, f)
    phase = np.unwrap(np.angle(h))
    tau = float(-np.polyfit(2 * np.pi * f, phase, 1)[0])
    st = rig.structure
    m, c, k = (st.m_st * scale.get("m_st", 1.0), st.c_st * scale.get("c_st", 1.0),
               st.k_st * scale.get("k_st", 1.0))  # fmt: skip
    k_lc = rig.compliance.k_lc * scale.get("k_lc", 1.0)
    band = (float(f[0]), float(f[-1]))
    cov = np.diag([1e-12, (1e-3 * m) ** 2, (1e-2 * c) ** 2, (1e-3 * k) ** 2, (1e-3 * k_lc) ** 2])
    ones = np.ones(f.size)
    return IdentifiedModel(
        inner_loop=InnerLoopModel("delay", tau, 1e-6, 1.0, 0.0, band, float("nan")),
        structure=StructureModel(m, c, k, cov[1:4, 1:4], band),
        compliance=ComplianceModel(k_lc, 1e-3 * k_lc, band),
        covariance=cov,
        frf={"inner_loop": FRF(f, h, 1e-4 * np.abs(h), "x_cmd", "x_p", "m/m", ones, 4)},
        provenance={"rig": name, "sample_rate_hz": FS},
    )


def band_limited_force(
    seconds: float = 10.0,
    rms: float = 50.0,
    seed: int = 1,
    f_hi: float = 12.0,
    taper_s: float = 1.0,
) -> ForceHistory:
    """Gaussian noise band-limited to 0.3-``f_hi`` Hz with raised-cosine ends, at 1024 Hz."""
    n = round(seconds * FS)
    rng = np.random.default_rng(seed)
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / FS)
    spec[(f < 0.3) | (f > f_hi)] = 0
    x = np.fft.irfft(spec, n)
    k = round(taper_s * FS)
    w = np.ones(n)
    w[:k] = 0.5 * (1 - np.cos(math.pi * np.arange(k) / k))
    w[-k:] = w[:k][::-1]
    x = x * w
    x *= rms / np.sqrt(np.mean(x**2))
    return ForceHistory(x, FS, {"file": f"band-limited noise seed {seed}"})
