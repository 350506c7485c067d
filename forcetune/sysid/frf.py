"""Nonparametric frequency responses from periodic (multisine) data.

The excitation definition says which DFT lines are excited and how the file is laid out
(transient periods, measured periods, fades).  From aligned sample arrays this module

1. finds where the excitation starts in the command channel, and which of its measured
   periods the log holds (:func:`~forcetune.sysid.locate.locate_excitation`);
2. cuts the measured periods and takes one DFT per period at the excited lines
   (:func:`periodic_spectra`), keeping the per-period spectra so that noise can be
   estimated from their scatter (Pintelon & Schoukens, *System Identification: A
   Frequency Domain Approach*, 2nd ed., sections 2.4 and 7.2);
3. forms frequency responses as ratios of the period-averaged spectra
   (:meth:`PeriodicSpectra.frf`).  Averaging the spectra before dividing removes the
   noise bias of the classical H1 estimate when the input is itself a noisy measurement
   (errors-in-variables): the remaining bias is of order ``1 / (P SNR^2)`` per line,
   with ``P`` periods and ``SNR`` the input's per-period signal-to-noise power ratio;
4. checks what the averaging assumes: that the measured periods are in steady state
   (:func:`transient_check`) and that the system is linear (:func:`nonlinear_distortion`,
   from the non-excited lines of odd and random-odd grids).

Spectra are complex amplitudes: ``X[k] = (2 / N) sum_n x[n] exp(-j 2 pi k n / N)``, so a
cosine of amplitude ``A`` at an excited line gives ``|X| = A``.  Noise estimates use the
local polynomial method on the period-to-period deviations: a transient leaks smoothly
across lines, the noise does not (Pintelon et al., "Improved (non-)parametric
identification of dynamic systems excited by periodic signals", MSSP 25, 2011).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.fft import rfft
from scipy.ndimage import median_filter
from scipy.sparse import csr_matrix
from scipy.stats import chi2

from forcetune.errors import InputError
from forcetune.excitation import Multisine, detection_lines

# Where the excitation is in a log: re-exported (callers import them from here too).
from forcetune.sysid.locate import (  # noqa: F401
    MIN_CORRELATION,
    ExcitationMatch,
    locate_excitation,
)
from forcetune.sysid.model import FRF
from forcetune.sysid.segments import Segments

#: Lines of the local polynomial (degree 2) that separates transient leakage from noise.
LPM_WINDOW = 7
LPM_DEGREE = 2


def _combination(expr: str) -> list[tuple[float, str]]:
    """Parse ``a``, ``a-b``, ``a+b-c`` into ``[(sign, name), ...]``."""
    terms = re.findall(r"([+-]?)\s*([A-Za-z_][A-Za-z_0-9]*)", expr)
    if not terms or re.sub(r"[\s+\-A-Za-z_0-9]", "", expr):
        raise InputError(f"cannot read the signal expression {expr!r}")
    return [(-1.0 if s == "-" else 1.0, n) for s, n in terms]


@dataclass(frozen=True, eq=False)
class PeriodicSpectra:
    """Per-period DFTs of several channels at the excited lines.

    Attributes
    ----------
    excitation : Multisine
    f_hz : ndarray, shape (L,)
        Line frequencies, Hz.
    lines : ndarray of int, shape (L,)
        Line indices (cycles per period).
    spectra : dict of str to ndarray, shape (P, L)
        Complex amplitude of each channel in each period, signal unit.
    start : int
        Index (in the arrays given to :func:`periodic_spectra`) of the first sample of the
        first period used.
    first_period : int
        Index of that period among the definition's measured periods (0 unless periods
        were dropped).
    detection : dict of str to ndarray, shape (P, D)
        Per-period spectra at the non-excited detection lines (see ``detection_bins``).
    detection_bins : dict of str to ndarray of int
        ``"even"`` and ``"odd"`` non-excited lines inside the excited range.
    source : str
        Name used in messages.
    """

    excitation: Multisine
    f_hz: np.ndarray
    lines: np.ndarray
    spectra: dict[str, np.ndarray]
    start: int
    first_period: int = 0
    detection: dict[str, np.ndarray] = field(default_factory=dict)
    detection_bins: dict[str, np.ndarray] = field(default_factory=dict)
    source: str = "log"

    @property
    def periods(self) -> int:
        """Number of periods ``P``."""
        return int(next(iter(self.spectra.values())).shape[0])

    @property
    def s(self) -> np.ndarray:
        """Laplace variable at the lines, ``j 2 pi f``, rad/s."""
        return 2j * np.pi * self.f_hz

    def channel(self, expr: str) -> np.ndarray:
        """Per-period spectra of a channel or a sum/difference of channels, shape (P, L)."""
        out = None
        for sign, name in _combination(expr):
            if name not in self.spectra:
                have = ", ".join(sorted(self.spectra))
                raise InputError(f"{self.source}: no signal {name!r} (analysed: {have})")
            term = sign * self.spectra[name]
            out = term if out is None else out + term
        return out

    def mean(self, expr: str) -> np.ndarray:
        """Period-averaged spectrum, shape (L,)."""
        return self.channel(expr).mean(axis=0)

    def band(self, f_lo: float, f_hi: float) -> PeriodicSpectra:
        """The lines within ``[f_lo, f_hi]`` Hz.

        Raises
        ------
        InputError
            If no excited line lies in the band.
        """
        keep = (self.f_hz >= f_lo * (1 - 1e-12)) & (self.f_hz <= f_hi * (1 + 1e-12))
        if not keep.any():
            raise InputError(
                f"{self.source}: no excited line in the band [{f_lo:g}, {f_hi:g}] Hz"
                f" (excitation {self.excitation.id} excites {self.f_hz[0]:g} -"
                f" {self.f_hz[-1]:g} Hz)"
            )
        return replace(
            self,
            f_hz=self.f_hz[keep],
            lines=self.lines[keep],
            spectra={k: v[:, keep] for k, v in self.spectra.items()},
        )

    def frf(self, output: str, input: str, unit: str) -> FRF:
        """``output / input`` as the ratio of the averaged spectra.

        The standard deviation comes from the period-to-period scatter of
        ``G input_p - output_p`` (transient leakage removed by the local polynomial
        method), propagated to first order: ``var G = var(G U - Y) / (P |U|^2)``.
        Coherence is that of one period implied by this noise,
        ``1 / (1 + P var(G) / |G|^2)``: unlike the classical segment coherence it is
        not lowered by a decaying transient.

        Parameters
        ----------
        output, input : str
            Channel names or differences such as ``x_p-x_st``.
        unit : str
            Unit of the ratio.

        Returns
        -------
        FRF
        """
        u, y = self.channel(input), self.channel(output)
        um = u.mean(axis=0)
        g = _safe_ratio(y.mean(axis=0), um)
        var_e = noise_variance(g * u - y)
        var_g = var_e / np.maximum(np.abs(um) ** 2, _tiny(um))
        coh = 1.0 / (1.0 + self.periods * var_g / np.maximum(np.abs(g) ** 2, _tiny(g)))
        return FRF(self.f_hz, g, np.sqrt(var_g), input, output, unit, coh, self.periods)


def _tiny(x: np.ndarray) -> float:
    scale = float(np.max(np.abs(x))) if x.size else 0.0
    return max(scale * 1e-30, 1e-300) ** 2


def _safe_ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den != 0, num / np.where(den != 0, den, 1.0), np.nan + 0j)


def periodic_spectra(
    signals: Mapping[str, np.ndarray],
    excitation: Multisine,
    start: int,
    *,
    drop_periods: int = 0,
    periods: int | None = None,
    source: str = "log",
) -> PeriodicSpectra:
    """Per-period DFTs at the excited lines of the measured periods.

    Parameters
    ----------
    signals : mapping of str to ndarray, shape (n,)
        Aligned sample arrays (one time base), by canonical name.
    excitation : Multisine
        The definition played; gives the period, the excited lines and where the
        measured periods are.
    start : int
        Index of the excitation file's first sample in the arrays (from
        :func:`locate_excitation`).
    drop_periods : int
        Leading measured periods to leave out (a transient that has not died out, or
        periods the log does not hold).
    periods : int, optional
        Measured periods to analyse from there (default: all the remaining ones); fewer
        for a log that ends before the excitation does
        (:attr:`~forcetune.sysid.locate.ExcitationMatch.periods`).
    source : str
        Name used in messages.

    Returns
    -------
    PeriodicSpectra

    Raises
    ------
    InputError
        If fewer than 2 measured periods remain, or the arrays end before the last
        measured period does.
    """
    names = list(signals)
    arrays = [np.asarray(signals[name], dtype=float) for name in names]
    n = min(a.size for a in arrays)
    acc = SpectraAccumulator(
        names, excitation, start, n, drop_periods=drop_periods, periods=periods, source=source
    )
    lo, hi = acc.span
    acc.feed(lo, np.vstack([a[lo:hi] for a in arrays]))
    return acc.result()


class SpectraAccumulator:
    """:func:`periodic_spectra` of signals read chunk by chunk: one DFT per measured
    period as soon as the period has been read, so only a period is held.

    Parameters
    ----------
    names : list of str
        The channels, in the order of the rows :meth:`feed` gets.
    excitation, start, drop_periods, periods, source
        As for :func:`periodic_spectra`.
    n : int
        Samples of the aligned signals.
    also : callable, optional
        ``also(samples)`` gets each measured period's samples, shape
        ``(len(names), period_samples)``, in order (e.g. a clipping check).

    Raises
    ------
    InputError
        As :func:`periodic_spectra`.
    """

    def __init__(
        self,
        names: list[str],
        excitation: Multisine,
        start: int,
        n: int,
        *,
        drop_periods: int = 0,
        periods: int | None = None,
        source: str = "log",
        also=None,
    ):
        ms = excitation
        n_per = ms.period_samples
        periods = ms.periods - drop_periods if periods is None else int(periods)
        if drop_periods < 0 or periods < 2 or drop_periods + periods > ms.periods:
            raise InputError(
                f"{source}: {periods} measured period(s) of excitation {ms.id} to analyse;"
                " at least 2 are needed to estimate the noise"
            )
        first = start + ms.measured_start + drop_periods * n_per
        stop = first + periods * n_per
        fs = ms.sample_rate_hz
        if first < 0 or stop > n:
            have = (n - start) / fs
            raise InputError(
                f"{source}: the log holds {have:.3f} s from the start of excitation {ms.id}"
                f" but its measured periods end at {ms.measured_stop / fs:g} s; the log is"
                " shorter than the excitation"
            )
        bins = detection_lines(ms.lines, (int(ms.lines[0]), int(ms.lines[-1])))
        self.names, self.excitation, self.source = list(names), ms, source
        self.first, self.drop = first, drop_periods
        self.span = (first, stop)
        self.bins = bins
        self.det_bins = np.concatenate([bins["even"], bins["odd"]]).astype(int)
        k = len(self.names)
        # Each channel's (periods, lines) array in column order, as taking the lines out
        # of a whole (periods, bins) rfft leaves it: what is computed from it is then
        # summed in the same order.
        self.spectra = [np.empty((periods, ms.lines.size), complex, order="F") for _ in range(k)]
        self.detect = [
            np.empty((periods, self.det_bins.size), complex, order="F") for _ in range(k)
        ]
        self.nonfinite = np.zeros(k, dtype=np.int64)
        self.infinite = np.zeros(k, dtype=np.int64)
        self.also = also
        ranges = [(first + p * n_per, first + (p + 1) * n_per) for p in range(periods)]
        self.segments = Segments(ranges, self._period)

    def _period(self, p: int, seg: np.ndarray) -> None:
        n_per = self.excitation.period_samples
        bad = np.count_nonzero(~np.isfinite(seg), axis=1)
        self.nonfinite += bad
        if bad.any():
            self.infinite += np.count_nonzero(np.isinf(seg), axis=1)
        spec = rfft(seg, axis=1) * (2.0 / n_per)
        for i, row in enumerate(spec):
            self.spectra[i][p] = row[self.excitation.lines]
            self.detect[i][p] = row[self.det_bins]
        if self.also is not None:
            self.also(seg)

    def feed(self, start: int, values: np.ndarray) -> None:
        """Samples ``start ... start + m`` of every channel, shape ``(len(names), m)``
        (consecutive chunks; samples outside the measured periods are passed over)."""
        lo, hi = self.span
        a, b = max(start, lo), min(start + values.shape[-1], hi)
        if a < b:
            self.segments.feed(a, values[:, a - start : b - start])

    def result(self) -> PeriodicSpectra:
        """The spectra, once every measured period has been fed.

        Raises
        ------
        InputError
            A channel holds NaN (or inf) samples in the measured periods.
        """
        if not self.segments.done:
            raise InputError(f"{self.source}: the log ended before its measured periods did")
        for name, bad, inf in zip(
            self.names, self.nonfinite.tolist(), self.infinite.tolist(), strict=True
        ):
            if bad:
                raise InputError(
                    f"{self.source}: {name} holds {_nonfinite_text(bad - inf, inf)} in the"
                    " measured periods"
                )
        ms = self.excitation
        return PeriodicSpectra(
            ms,
            ms.frequencies_hz.astype(float),
            ms.lines.copy(),
            dict(zip(self.names, self.spectra, strict=True)),
            self.first,
            self.drop,
            dict(zip(self.names, self.detect, strict=True)),
            {"even": self.bins["even"], "odd": self.bins["odd"]},
            self.source,
        )


# -- noise from the period-to-period scatter ------------------------------------------------
def _lpm_matrix(n_lines: int, window: int = LPM_WINDOW, degree: int = LPM_DEGREE):
    """The local-polynomial smoother across lines, a sparse band matrix (or ``None``).

    Row ``k`` fits a polynomial of ``degree`` to the ``window`` lines nearest to ``k``
    (shifted inwards at the edges) and evaluates it at ``k``.
    """
    w = min(window, n_lines)
    d = min(degree, w - 2)
    if d < 0:
        return None
    half = w // 2

    def row(offset: int) -> np.ndarray:
        # Fit over lines lo..lo+w-1 evaluated at lo + offset: first row of pinv(V).
        x = (np.arange(w) - offset).astype(float)
        return np.linalg.pinv(np.vander(x, d + 1, increasing=True))[0]

    rows = {offset: row(offset) for offset in range(w)}
    k = np.arange(n_lines)
    lo = np.clip(k - half, 0, n_lines - w)
    cols = lo[:, None] + np.arange(w)
    vals = np.stack([rows[int(o)] for o in k - lo])
    return csr_matrix((vals.ravel(), (np.repeat(k, w), cols.ravel())), shape=(n_lines, n_lines))


_LPM_CACHE: dict[int, tuple] = {}


def _lpm(n_lines: int):
    """LPM smoother and the variance factor of its residual, ``diag((I-S)(I-S)^T)``."""
    if n_lines not in _LPM_CACHE:
        s = _lpm_matrix(n_lines)
        if s is None:
            factor = np.ones(n_lines)
        else:
            factor = 1 - 2 * s.diagonal() + np.asarray(s.multiply(s).sum(axis=1)).ravel()
        _LPM_CACHE[n_lines] = (s, factor)
        if len(_LPM_CACHE) > 32:
            _LPM_CACHE.pop(next(iter(_LPM_CACHE)))
    return _LPM_CACHE[n_lines]


def period_deviations(x: np.ndarray, transient: str = "lpm", degree: int = 3, s=None):
    """Noise samples: per-period deviations from the mean with transient leakage removed.

    Parameters
    ----------
    x : ndarray, shape (P, L)
        Per-period spectra (or per-period residuals of a relation).
    transient : {"lpm", "polynomial", "none"}
        ``lpm``: subtract, period by period, a local quadratic across 7 lines (leakage
        of a transient is smooth across lines, noise is not); ``polynomial``: subtract
        one polynomial in ``s`` of ``degree`` with real coefficients over all lines (the
        exact leakage term of a relation such as ``f = (k + c s + m s^2) x_st``);
        ``none``: deviations only.
    degree : int
        Degree for ``polynomial``.
    s : ndarray, shape (L,)
        ``j omega`` at the lines, for ``polynomial``.

    Returns
    -------
    dev : ndarray, shape (P, L)
        Deviations scaled so that ``sum_p |dev_p|^2 / (P - 1)`` estimates the noise
        variance of one period.
    """
    x = np.asarray(x)
    n_lines = x.shape[1]
    dev = x - x.mean(axis=0)
    if transient == "lpm":
        sm, factor = _lpm(n_lines)
        if sm is not None:
            dev = (dev - (sm @ dev.T).T) / np.sqrt(factor)
    elif transient == "polynomial":
        basis = transient_basis(s, degree)
        if basis.shape[1] < 2 * n_lines:
            real = np.vstack([basis.real, basis.imag])  # (2L, n_t)
            stacked = np.hstack([dev.real, dev.imag]).T  # (2L, P)
            coef, *_ = np.linalg.lstsq(real, stacked, rcond=None)
            fitted = (basis @ coef).T
            dev = (dev - fitted) * math.sqrt(2 * n_lines / (2 * n_lines - basis.shape[1]))
    elif transient != "none":
        raise ValueError(f"unknown transient model {transient!r}")
    return dev


def transient_basis(s: np.ndarray, degree: int) -> np.ndarray:
    """Columns ``(s / s_ref)^d``, ``d = 0 ... degree``, ``s_ref`` the largest ``|s|``.

    Returns
    -------
    ndarray of complex, shape (L, degree + 1)
    """
    s = np.asarray(s)
    if degree < 0:
        return np.zeros((s.size, 0), dtype=complex)
    ref = float(np.max(np.abs(s))) or 1.0
    return np.column_stack([(s / ref) ** d for d in range(degree + 1)])


def noise_variance(x: np.ndarray, transient: str = "lpm", **kw) -> np.ndarray:
    """Variance of the period average of ``x`` (shape (P, L)) at each line.

    ``sum_p |dev_p|^2 / (P (P - 1))`` with :func:`period_deviations`.
    """
    p = x.shape[0]
    dev = period_deviations(x, transient, **kw)
    return np.sum(np.abs(dev) ** 2, axis=0) / (p * (p - 1))


def running_variance(variance: np.ndarray, periods: int, window: int) -> np.ndarray:
    """Line variances estimated from ``periods`` periods, smoothed across lines.

    A running median over ``2 window + 1`` lines (the whole band if that is wider),
    divided by the median of a chi-square variable of ``2 (periods - 1)`` degrees of
    freedom over its mean, so that it estimates the variance and a cluster of up to
    ``window`` inflated lines does not move it.

    Parameters
    ----------
    variance : ndarray, shape (L,) or (L, C)
        Raw variance at each line (lines along axis 0, in frequency order).
    periods : int
        Periods the raw variances come from (>= 2).
    window : int

    Returns
    -------
    ndarray, same shape as ``variance``
    """
    variance = np.asarray(variance, dtype=float)
    n_lines = variance.shape[0]
    nu = 2 * (periods - 1)
    wide = min(2 * window + 1, n_lines)
    if wide >= n_lines:
        smooth = np.broadcast_to(np.median(variance, axis=0), variance.shape)
    else:
        size = (wide,) + (1,) * (variance.ndim - 1)
        smooth = median_filter(variance, size=size, mode="nearest")
    return smooth / (chi2.median(nu) / nu)


def noise_covariance(arrays: list[np.ndarray], window: int | None = 15) -> np.ndarray:
    """Noise covariance of period-averaged spectra at each line, smoothed across lines.

    Local-polynomial deviations (transient leakage removed) give one covariance matrix
    per line with ``P - 1`` degrees of freedom.  Sensor noise is broadband, so its spectrum
    is smooth across lines, while the leakage of a lightly damped transient, which the
    local polynomial cannot follow next to the pole, inflates a cluster of lines.  So:

    * the variances are a running median over ``2 window + 1`` lines (corrected for the
      median of a chi-square variable), which a cluster of up to ``window`` bad lines
      does not move;
    * the correlations between the signals are a running mean over ``window`` lines of
      the lines whose variances are within 5 times that median.

    Parameters
    ----------
    arrays : list of ndarray, shape (P, L)
        Per-period spectra of ``C`` signals (channels or combinations of them).
    window : int or None
        Lines of the running mean; ``None``: one covariance for the whole band (median
        of the variances and mean of the correlations over all lines), for fits whose
        result should not depend on the random fluctuation of local noise estimates
        (a model that does not fit to the noise, such as the pure delay).

    Returns
    -------
    ndarray of complex, shape (L, C, C)
        ``E[dX dX^H]`` of the period-averaged spectra (positive semi-definite).
    """
    p, n_lines = arrays[0].shape
    if window is None:
        window = n_lines
    devs = np.stack([period_deviations(a) for a in arrays], axis=-1)  # P, L, C
    cov = np.einsum("plc,pld->lcd", devs, devs.conj()) / (p * (p - 1))
    diag = np.einsum("lcc->lc", cov).real
    var = running_variance(diag, p, window)
    good = np.all(diag <= 5 * np.maximum(var, 1e-300), axis=1).astype(float)
    flat = (cov * good[:, None, None]).reshape(n_lines, -1)
    if window >= n_lines:
        weight = np.full(n_lines, good.sum())
        smooth = np.broadcast_to(flat.sum(axis=0), flat.shape)
    else:
        kernel = np.ones(window)
        weight = np.convolve(good, kernel, mode="same")
        smooth = np.stack([np.convolve(col, kernel, mode="same") for col in flat.T], axis=1)
    smooth = smooth.reshape(cov.shape) / np.maximum(weight, 1.0)[:, None, None]
    sd = np.sqrt(np.maximum(np.einsum("lcc->lc", smooth).real, 1e-300))
    corr = smooth / (sd[:, :, None] * sd[:, None, :])
    corr[weight == 0] = np.eye(len(arrays))
    scale = np.sqrt(np.maximum(var, 0.0))
    return corr * scale[:, :, None] * scale[:, None, :]


# -- checks ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TransientCheck:
    """Does the first analysed period differ from the others by more than noise?

    Attributes
    ----------
    channel : str
    ratio : float
        Mean over lines of ``|X_1 - mean(X_2..P)|^2`` divided by what noise alone gives
        (about 1 in steady state).
    level : float
        RMS over lines of the excess difference, relative to the RMS of the averaged
        spectrum (fraction).
    threshold : float
        Ratio above which the transient is significant (99.9 % point under noise only).
    checked : bool
        False with 2 periods (no independent noise estimate).
    floor : float
        The ``level`` at which a transient would just reach ``threshold`` over the
        measured noise alone (the median line noise, which the lines a lightly damped
        transient inflates do not move), fraction: how far the transient must decay.
    """

    channel: str
    ratio: float
    level: float
    threshold: float
    checked: bool = True
    floor: float = float("nan")

    @property
    def significant(self) -> bool:
        """Transient above the noise."""
        return self.checked and self.ratio > self.threshold

    def periods_to_settle(self, decay_time_s: float, period_s: float) -> int:
        """Transient periods to add so that the first measured period is within the noise.

        The transient's amplitude decays as ``exp(-t / decay_time_s)``: from ``level`` to
        ``floor`` it takes ``decay_time_s ln(level / floor)``.  (``ratio`` cannot say it:
        while the transient lasts, the later periods carry it too and it inflates the
        noise estimate the ratio divides by.  On paper-case1 with 2 s periods the check
        shows 3.8x noise after 1, 8 and 12 transient periods; this gives 24, and 24 is
        the first count that passes.)

        Parameters
        ----------
        decay_time_s : float
            Decay time of the slowest mode, s (a structure's ``2 m_st / c_st``).
        period_s : float
            Length of one period, s.

        Returns
        -------
        int
            At least 1 when the transient is significant, else 0.
        """
        if not self.significant:
            return 0
        if not (self.floor > 0 and math.isfinite(self.floor)):
            return 1
        excess = math.log(max(self.level / self.floor, 1.0))
        return max(1, math.ceil(decay_time_s * excess / period_s))

    def to_dict(self) -> dict[str, float | bool | str]:
        """JSON-ready form."""
        return {
            "channel": self.channel,
            "ratio": self.ratio,
            "level": self.level,
            "threshold": self.threshold,
            "checked": self.checked,
            "floor": self.floor,
            "significant": self.significant,
        }


def transient_check(ps: PeriodicSpectra, channel: str) -> TransientCheck:
    """Compare the first period with the others (Pintelon & Schoukens, section 2.4).

    With noise only, ``d = X_1 - mean(X_2..P)`` has variance ``sigma^2 P / (P - 1)``;
    ``sigma^2`` comes from the local-polynomial scatter of periods 2..P pooled over lines.
    A decaying transient makes the first period differ most.
    """
    x = ps.channel(channel)
    p, n_lines = x.shape
    if p < 3:
        return TransientCheck(channel, float("nan"), float("nan"), float("nan"), False)
    rest = x[1:]
    d = x[0] - rest.mean(axis=0)
    var1 = np.sum(np.abs(period_deviations(rest)) ** 2, axis=0) / (p - 2)
    sigma2 = float(np.mean(var1))
    expected = sigma2 * p / (p - 1)
    power = float(np.mean(np.abs(d) ** 2))
    ratio = power / expected if expected > 0 else (np.inf if power > 0 else 1.0)
    # Mean of L exponential variables (chi^2_2 / 2) has std 1/sqrt(L); pooled sigma2 has
    # 2 L (P - 2) degrees of freedom.  Threshold at about 3.1 sigma of both together.
    spread = math.sqrt(1.0 / n_lines + 1.0 / (n_lines * (p - 2)))
    threshold = 1.0 + 3.1 * spread
    signal = float(np.sqrt(np.mean(np.abs(x.mean(axis=0)) ** 2)))
    excess = max(power - expected, 0.0)
    level = math.sqrt(excess) / signal if signal > 0 else 0.0
    line_noise = float(np.median(noise_variance(x))) * p  # one period's, per line
    floor = math.sqrt((threshold - 1) * line_noise * p / (p - 1)) / signal if signal > 0 else 0.0
    return TransientCheck(channel, float(ratio), float(level), float(threshold), True, floor)


def nonlinear_distortion(ps: PeriodicSpectra, channel: str) -> dict[str, float | int | None]:
    """Level of nonlinear distortion on the non-excited lines of an odd or random-odd grid.

    At a detection line the averaged spectrum holds nonlinear distortion plus the noise
    of the average; the noise variance there comes from the period scatter.  The
    distortion power is what exceeds the noise.

    Returns
    -------
    dict
        For ``even`` and ``odd`` detection lines: their number, the RMS of the averaged
        spectrum, the noise RMS, the distortion relative to the RMS of the excited lines
        (``*_relative``, in dB as ``*_db``; ``None`` where not detected above noise), and
        the ratio of the detection-line power to noise.
    """
    out: dict[str, float | int | None] = {"channel": channel}  # type: ignore[dict-item]
    excited = float(np.sqrt(np.mean(np.abs(ps.mean(channel)) ** 2)))
    n_even = ps.detection_bins.get("even", np.zeros(0)).size
    spans = {"even": slice(0, n_even), "odd": slice(n_even, None)}
    x = _detection(ps, channel)
    p = x.shape[0]
    for kind, sl in spans.items():
        xs = x[:, sl]
        out[f"{kind}_lines"] = int(xs.shape[1])
        if xs.shape[1] == 0:
            out[f"{kind}_relative"] = None
            out[f"{kind}_db"] = None
            out[f"{kind}_ratio"] = None
            continue
        mean = xs.mean(axis=0)
        noise = np.sum(np.abs(xs - mean) ** 2, axis=0) / (p * (p - 1))
        power = float(np.mean(np.abs(mean) ** 2))
        npow = float(np.mean(noise))
        ratio = power / npow if npow > 0 else (np.inf if power > 0 else 1.0)
        # Mean of D exponentials: significant beyond ~3.1/sqrt(D) above 1.
        detected = ratio > 1 + 3.1 * math.sqrt(1.0 / xs.shape[1] + 1.0 / (xs.shape[1] * (p - 1)))
        rel = math.sqrt(max(power - npow, 0.0)) / excited if excited > 0 else 0.0
        out[f"{kind}_ratio"] = float(ratio)
        out[f"{kind}_relative"] = float(rel) if detected else None
        out[f"{kind}_db"] = float(20 * math.log10(rel)) if detected and rel > 0 else None
        out[f"{kind}_noise_relative"] = math.sqrt(npow) / excited if excited > 0 else 0.0
    return out


def _detection(ps: PeriodicSpectra, expr: str) -> np.ndarray:
    out = None
    for sign, name in _combination(expr):
        term = sign * ps.detection[name]
        out = term if out is None else out + term
    return out


def _nonfinite_text(nan: int, inf: int) -> str:
    """``3 NaN samples``, ``1 inf sample``, ``2 NaN and 1 inf samples``."""
    parts = [f"{n} {what}" for n, what in ((nan, "NaN"), (inf, "inf")) if n]
    return " and ".join(parts) + (" sample" if nan + inf == 1 else " samples")
