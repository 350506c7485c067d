"""One step of drive iteration: the measured FRF and the regularised inverse update.

The next drive is ``D + dD`` with, at each frequency of the drive's FFT grid,

    dD = g R W coh^2 E / H_m

* ``E``: the spectrum of the force error over the drive, ``w (f_target - f)``, with ``w``
  the error window of :mod:`forcetune.drive.layout`;
* ``H_m``: the measured FRF from drive to force: the model's ``H`` times a correction
  ``C`` measured from the run, the local least-squares ratio of the measured force to the
  model's prediction for the drive that was played, over :data:`DEFAULT_SMOOTHING_HZ`
  (the model carries the narrow resonances, so the ratio is smooth), taken in with the
  weight of the coherence: ``H_m = H (1 + coh^2 (C - 1))``;
* ``coh^2``: the coherence of the measured force with the prediction over the same
  band, ``|sum F conj(P)|^2 / (sum |F|^2 sum |P|^2)``: where the force is mostly noise
  the measured FRF is not trusted and the error not corrected;
* ``W = max(0, 1 - N / <|E|^2>)``: the share of the error's power above the noise
  ``N`` (white, from the noise estimate of the run), locally averaged: an error that is
  noise does not repeat, and correcting it would only move the noise into the drive;
* ``g < 1`` the gain, and ``R`` the roll-off of the command above the band.

With an exact FRF a step leaves ``(1 - g W coh^2)`` of the correctable error; with a
relative FRF error ``d`` it leaves ``|1 - g (1 + d)|``, so the iteration converges for
any FRF within a factor ``2/g - 1`` in magnitude and 90 degrees in phase.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.ndimage import uniform_filter1d

#: Default gain of a step.
DEFAULT_GAIN = 0.7
#: Default width of the local averages (FRF correction, coherence, error power), Hz.
DEFAULT_SMOOTHING_HZ = 0.05


def local_mean(x: np.ndarray, bins: int) -> np.ndarray:
    """Running mean over ``bins`` neighbouring bins (complex values allowed)."""
    if bins <= 1:
        return x
    if np.iscomplexobj(x):
        return uniform_filter1d(x.real, bins, mode="nearest") + 1j * uniform_filter1d(
            x.imag, bins, mode="nearest"
        )
    return uniform_filter1d(x, bins, mode="nearest")


@dataclass(frozen=True, eq=False)
class MeasuredFRF:
    """The FRF an update inverts, with its coherence.

    Attributes
    ----------
    h : ndarray of complex, shape (K,)
        Drive to force, measured (``H (1 + coh^2 (C - 1))``).
    correction : ndarray of complex, shape (K,)
        ``C``, measured over model.
    coherence : ndarray, shape (K,)
        ``coh^2`` (0 ... 1).
    """

    h: np.ndarray
    correction: np.ndarray
    coherence: np.ndarray

    def describe(self, inside: np.ndarray, weight: np.ndarray) -> dict[str, Any]:
        """Power-weighted figures over the bins ``inside``."""
        w = weight[inside]
        tot = float(np.sum(w)) or 1.0
        c = self.correction[inside]
        return {
            "coherence_weighted": float(np.sum(w * self.coherence[inside]) / tot),
            "correction_rms": float(np.sqrt(np.sum(w * np.abs(c - 1) ** 2) / tot)),
            "correction_max": float(np.max(np.abs(c - 1) * (w > 1e-6 * np.max(w))))
            if w.size
            else 0.0,
        }


def measured_frf(
    model_h: np.ndarray, predicted: np.ndarray, measured: np.ndarray, bins: int
) -> MeasuredFRF:
    """The measured FRF (see the module docstring).

    Parameters
    ----------
    model_h : ndarray of complex, shape (K,)
        The model's drive-to-force response.
    predicted, measured : ndarray of complex, shape (K,)
        Spectra of the model's predicted force for the played drive and of the measured
        force, over the same samples.
    bins : int
        Width of the local averages.
    """
    cross = local_mean(measured * np.conj(predicted), bins)
    p_pow = local_mean(np.abs(predicted) ** 2, bins)
    m_pow = local_mean(np.abs(measured) ** 2, bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(p_pow > 0, cross / p_pow, 1.0)
        coh = np.where(p_pow * m_pow > 0, np.abs(cross) ** 2 / (p_pow * m_pow), 0.0)
    coh = np.clip(np.nan_to_num(coh), 0.0, 1.0)
    c = np.where(np.isfinite(c), c, 1.0)
    return MeasuredFRF(model_h * (1 + coh * (c - 1)), c, coh)


def error_weight(error: np.ndarray, noise_power: float, bins: int) -> np.ndarray:
    """``W``: the share of the error's local power above the noise power per bin."""
    power = local_mean(np.abs(error) ** 2, bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(power > 0, 1.0 - noise_power / power, 0.0)
    return np.clip(w, 0.0, 1.0)


def drive_update(
    error: np.ndarray, frf: MeasuredFRF, weight: np.ndarray, gain: float, rolloff: np.ndarray
) -> np.ndarray:
    """``dD = g R W coh^2 E / H_m`` (zero where ``R`` or ``H_m`` vanish)."""
    scale = gain * rolloff * weight * frf.coherence
    out = np.zeros(error.shape, dtype=complex)
    ok = (scale > 0) & (np.abs(frf.h) > 0)
    out[ok] = scale[ok] * error[ok] / frf.h[ok]
    return out
