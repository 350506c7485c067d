"""What a compensator costs besides tracking: command gain and noise gains.

``C2 = 1`` (``x_cmd = f_des / k_lc + x_st``) is the reference: its command gain
``|G_r k_lc|`` is 1 and its noise gain from the ``x_st`` sensor is 1.  A compensator that
predicts ``x_st`` or equalises the inner loop asks for more command per newton, and passes
more of the sensors' noise into ``x_cmd``; these are the figures a test engineer weighs
against the tracking it buys.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from forcetune.compensator.coefficients import DiscreteTF


def _grid(sample_rate_hz: float, points: int, f_hz: np.ndarray | None) -> np.ndarray:
    grid = np.geomspace(0.01, 0.999 * sample_rate_hz / 2, points)
    if f_hz is not None:
        grid = np.concatenate([grid, np.asarray(f_hz, dtype=float)])
    return grid


def peak_gain(
    tf: DiscreteTF, sample_rate_hz: float, f_hz: np.ndarray | None = None, points: int = 600
) -> tuple[float, float]:
    """Peak of ``|H|`` from DC to Nyquist and where it is (Hz).

    Evaluated on a logarithmic grid from 0.01 Hz to 0.999 Nyquist plus ``f_hz``.
    """
    grid = _grid(sample_rate_hz, points, f_hz)
    mag = np.abs(tf.frequency_response(grid, sample_rate_hz))
    i = int(np.argmax(mag))
    return float(mag[i]), float(grid[i])


def rms_gain(tf: DiscreteTF, sample_rate_hz: float, points: int = 4096) -> float:
    """RMS gain for white noise: ``sqrt(mean |H|^2)`` over a uniform grid to Nyquist."""
    f = (np.arange(points) + 0.5) * (sample_rate_hz / 2) / points
    return float(np.sqrt(np.mean(np.abs(tf.frequency_response(f, sample_rate_hz)) ** 2)))


def command_gain(g_r: DiscreteTF, k_lc: float, sample_rate_hz: float, f_hz=None) -> float:
    """Peak of ``|G_r k_lc|`` from DC to Nyquist (1 for ``C2 = 1``)."""
    return peak_gain(g_r, sample_rate_hz, f_hz)[0] * k_lc


def costs(
    g_r: DiscreteTF,
    g_y: DiscreteTF,
    k_lc: float,
    sample_rate_hz: float,
    f_hz: np.ndarray,
) -> dict[str, Any]:
    """Command gain and noise gains of a compensator, JSON-ready.

    Returns
    -------
    dict
        ``command_gain`` (peak of ``|G_r k_lc|``, with ``command_gain_hz``) and
        ``command_gain_band`` (its peak over ``f_hz``); ``x_st_noise_gain`` (RMS of
        ``G_y`` for white noise on the ``x_st`` sensor) and ``f_des_noise_gain`` (RMS of
        ``G_r k_lc`` for white noise on ``f_des``), each 1 for ``C2 = 1``.
    """
    peak, at = peak_gain(g_r, sample_rate_hz, f_hz)
    band = float(np.max(np.abs(g_r.frequency_response(f_hz, sample_rate_hz)))) * k_lc
    return {
        "command_gain": peak * k_lc,
        "command_gain_hz": at,
        "command_gain_band": band,
        "x_st_noise_gain": rms_gain(g_y, sample_rate_hz),
        "f_des_noise_gain": rms_gain(g_r, sample_rate_hz) * k_lc,
    }
