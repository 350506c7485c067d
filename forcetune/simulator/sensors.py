"""Sensor noise and ADC quantisation.

Each measured channel is ``ADC(s(t_k) + w[k])``: the transducer signal after its
conditioning filter (see :mod:`forcetune.simulator.plant`), plus white noise of the
configured RMS, through a mid-tread ADC of ``adc_bits`` bits over ``+-adc_range``
(codes ``-2**(bits-1) ... 2**(bits-1) - 1``, step ``2 adc_range / 2**bits``; values beyond
the range clip to the end codes).

The displacement noise is drawn at the inner rate, because the inner controller samples
the LVDT four times per logged sample; the logged ``x_p`` carries the noise sample the
controller saw at the logging instant.  The other channels are drawn at the outer rate.
All noise comes from one ``numpy.random.default_rng(seed)`` stream in a fixed order, so
a seed gives the same numbers in linear and nonlinear mode, position and force runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from forcetune.rig import Rig, Sensor


@dataclass(frozen=True, eq=False)
class SensorNoise:
    """Noise samples of one run.

    Attributes
    ----------
    x_p : ndarray, shape (n, R)
        Displacement noise at the inner samples of each outer sample, m.
    x_st, f, dp : ndarray, shape (n,)
        Noise at the outer samples, m, N, Pa.
    """

    x_p: np.ndarray
    x_st: np.ndarray
    f: np.ndarray
    dp: np.ndarray

    def channel(self, name: str) -> np.ndarray:
        """Outer-rate noise of channel ``name``."""
        return self.x_p[:, 0] if name == "x_p" else getattr(self, name)


def sensor_noise(rig: Rig, n: int, seed: int | None, enabled: bool = True) -> SensorNoise:
    """Draw the sensor noise of an ``n``-sample run.

    Parameters
    ----------
    rig : Rig
    n : int
        Outer samples.
    seed : int or None
        Seed of the generator.
    enabled : bool
        ``False`` gives zeros.
    """
    ratio = rig.controller.ratio
    if not enabled:
        return SensorNoise(np.zeros((n, ratio)), np.zeros(n), np.zeros(n), np.zeros(n))
    rng = np.random.default_rng(seed)
    s = rig.sensors
    x_p = rng.standard_normal((n, ratio)) * s.x_p.noise_rms
    x_st = rng.standard_normal(n) * s.x_st.noise_rms
    f = rng.standard_normal(n) * s.f.noise_rms
    dp = rng.standard_normal(n) * (s.dp.noise_rms if s.dp is not None else 0.0)
    return SensorNoise(x_p, x_st, f, dp)


def adc(x: np.ndarray, sensor: Sensor) -> np.ndarray:
    """Quantise ``x`` (channel unit) as the sensor's ADC does."""
    q = sensor.quantum
    top = 2 ** (sensor.adc_bits - 1)
    code = np.clip(np.floor(np.asarray(x, dtype=float) / q + 0.5), -top, top - 1)
    return code * q


class ScalarAdc:
    """:func:`adc` for one sample at a time (for the outer-loop feedback), bit-identical."""

    __slots__ = ("hi", "lo", "q")

    def __init__(self, sensor: Sensor):
        self.q = sensor.quantum
        top = 2 ** (sensor.adc_bits - 1)
        self.lo, self.hi = float(-top), float(top - 1)

    def __call__(self, x: float) -> float:
        y = x / self.q + 0.5
        if y >= self.hi:
            return self.hi * self.q
        if y < self.lo:
            return self.lo * self.q
        if y != y:  # NaN
            return y
        return math.floor(y) * self.q
