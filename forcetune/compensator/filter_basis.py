"""Discrete filters linear in their parameters: a fixed denominator and a free FIR numerator.

The robust design (:mod:`forcetune.compensator.synthesis`) searches ``G_r``, ``G_y`` and
``G_f`` of the form

    G(z) = N(z^-1) / D(z^-1),    N(z^-1) = sum_i n_i z^-i,

with ``D`` fixed (stable by construction: the identified structure's poles where a filter
must hold them, and a Butterworth roll-off) and the FIR coefficients ``n_i`` free, so that
every response on the frequency grid is linear in the parameters.  The denominator stays
of low order with well separated poles (the contract's direct form cannot hold more:
clustered poles near ``z = 1`` move by more than their distance to the unit circle when
their polynomial is rounded); the numerator, a FIR filter, can be long without any such
risk.

At an outer rate of 1 kHz a band of 20 Hz sees only a few independent combinations of the
FIR taps (``z^-i`` barely changes over it), so the raw taps make an ill-conditioned set of
unknowns.  :meth:`FilterBasis.build` orthonormalises them over the design grid, weighted
by how much each frequency matters (the plant the filter acts through), and the design
works with the orthonormal combinations; :meth:`FilterBasis.numerator` maps them back to
taps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forcetune.compensator.coefficients import DiscreteTF

#: Singular values below this fraction of the largest are dropped when orthonormalising.
RANK_TOLERANCE = 1e-6
#: Grid weights are clipped from below at this fraction of the largest (a plant that rolls
#: off to nothing near Nyquist must not blow its directions up).
WEIGHT_FLOOR = 1e-2


def polynomial_response(p: np.ndarray, f_hz: np.ndarray, sample_rate_hz: float) -> np.ndarray:
    """``p(z^-1)`` at ``z = exp(j 2 pi f / fs)``; ``p`` in ascending powers of ``z^-1``."""
    zi = np.exp(-2j * np.pi * np.asarray(f_hz, dtype=float) / sample_rate_hz)
    return np.polyval(np.asarray(p, dtype=float)[::-1], zi)


@dataclass(frozen=True, eq=False)
class FilterBasis:
    """A filter family ``N(z^-1)/D(z^-1)`` with ``N = transform @ theta``.

    Attributes
    ----------
    den : ndarray, shape (d + 1,)
        Fixed denominator in ascending powers of ``z^-1``, ``den[0] == 1``.
    transform : ndarray, shape (taps, p)
        FIR taps per parameter.
    unit : str
        Unit of the filter (``m/N`` or ``m/m``).
    sample_rate_hz : float
    spacing : int
        Samples between the FIR taps (1: every sample).  At a rate far above the band a
        tap every few samples holds the same responses with fewer unknowns; the images of
        the coarser FIR lie at multiples of ``sample_rate_hz / spacing``, above the
        roll-off.
    """

    den: np.ndarray
    transform: np.ndarray
    unit: str
    sample_rate_hz: float
    spacing: int = 1

    @property
    def size(self) -> int:
        """Number of parameters."""
        return int(self.transform.shape[1])

    @property
    def taps(self) -> int:
        """Length of the FIR numerator."""
        return int(self.transform.shape[0])

    def matrix(self, f_hz: np.ndarray) -> np.ndarray:
        """Response of each parameter's filter at ``f_hz``, shape (F, p), complex."""
        zi = np.exp(-2j * np.pi * np.asarray(f_hz, dtype=float) / self.sample_rate_hz)
        taps = zi[:, None] ** (self.spacing * np.arange(self.taps))[None, :]
        return (taps @ self.transform) / polynomial_response(self.den, f_hz, self.sample_rate_hz)[
            :, None
        ]

    def numerator(self, theta: np.ndarray) -> np.ndarray:
        """The numerator's coefficients (powers of ``z^-1``) for parameters ``theta``."""
        taps = self.transform @ np.asarray(theta, dtype=float)
        if self.spacing == 1:
            return taps
        out = np.zeros(self.spacing * (taps.size - 1) + 1)
        out[:: self.spacing] = taps
        return out

    def tf(self, theta: np.ndarray) -> DiscreteTF:
        """The filter for ``theta`` as a contract transfer function."""
        num = self.numerator(theta)
        nz = np.flatnonzero(num)
        num = num[: nz[-1] + 1] if nz.size else np.zeros(1)
        return DiscreteTF(num, self.den, self.unit)

    @classmethod
    def build(
        cls,
        den: np.ndarray,
        taps: int,
        f_hz: np.ndarray,
        weight: np.ndarray,
        sample_rate_hz: float,
        unit: str,
        spacing: int = 1,
    ) -> FilterBasis:
        """Orthonormalise ``z^-i / D``, ``i < taps``, over the grid ``f_hz``.

        Parameters
        ----------
        den : ndarray
            Denominator, ascending powers of ``z^-1``, normalised to ``den[0] = 1`` here.
        taps : int
            Length of the FIR numerator.
        f_hz : ndarray, shape (F,)
            Design grid, Hz.
        weight : ndarray, shape (F,)
            How much each frequency matters (e.g. ``|plant|`` the filter acts through).
        sample_rate_hz : float
        unit : str
        spacing : int
            Samples between the taps.
        """
        den = np.asarray(den, dtype=float)
        den = den / den[0]
        raw = cls(den, np.eye(int(taps)), unit, float(sample_rate_hz), int(spacing))
        a = raw.matrix(f_hz)
        w = np.abs(np.asarray(weight, dtype=float))
        w = np.maximum(w, WEIGHT_FLOOR * w.max())
        stacked = np.vstack([(a * w[:, None]).real, (a * w[:, None]).imag])
        _, sv, vt = np.linalg.svd(stacked, full_matrices=False)
        keep = sv > RANK_TOLERANCE * sv[0]
        return cls(den, vt[keep].T / sv[keep], unit, float(sample_rate_hz), int(spacing))
