"""The inner loop ``x_p / x_cmd``: a pure delay, and a delay with low-order dynamics.

A servo-hydraulic actuator under its own position control behaves, over the band of a
force test, almost like a pure delay: the model the Smith predictor needs.  Two model
kinds are fitted to the measured FRF by the weighted (errors-in-variables) nonlinear
least squares of :func:`~forcetune.sysid.relation.fit_relation`:

* ``delay``: ``K exp(-s tau)``, started from the weighted phase slope;
* ``delay-rational``: ``K exp(-s tau) R(s)`` with ``R`` a product of low-order factors,
  each normalised to ``R(0) = 1``:

  - ``lag``: ``1 / (1 + s / w_c)``;
  - ``lowpass2``: ``1 / (1 + 2 zeta s / w_c + s^2 / w_c^2)``;
  - ``pair``: ``(1 + 2 zeta_z s / w_z + s^2 / w_z^2) / (1 + 2 zeta_p s / w_p + s^2 / w_p^2)``,
    the pole-zero pair a resonant load (the structure on its spring) puts into the loop;
  - ``load``: a ``pair`` whose zeros are fixed (the structure on its spring; used by
    :mod:`forcetune.sysid.loaded_inner_loop`).

  The model order comes from the data: the candidates of :data:`CANDIDATES` (one or two
  actuator factors, none, one or two pairs) are fitted in order of their number of
  parameters, each from the fits it extends by one factor; a pair starts at the largest
  residual of the fit it extends and, given the identified structure and ``k_lc``
  (:class:`LoadResonance`), at the coupled resonance ``sqrt((k_st + k_lc) / m_st)``
  where the structure puts its pole-zero pair into the loop.  The well-determined fit
  with the smallest description length (cost + ``n log(2 L)``, ``L`` lines) is kept.
  Every model records how well it explains the measured FRF (:func:`fit_quality`):
  ``chi2`` against the measurement's own noise and the line where it misfits most, so
  that a model that does not fit the data (``fits_data`` false) is never mistaken for
  one that does.

:func:`pure_delay_valid_to_hz` says where a pure delay stops describing the loop: the
highest frequency ``f`` such that a pure delay fitted on ``[f_lo, f]`` stays within
1 % and 1 degree of the measured FRF at every line up to ``f`` (beyond two standard
deviations of the measurement).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from forcetune.errors import InputError
from forcetune.sysid.model import FitQuality, InnerLoopModel, StructureModel
from forcetune.sysid.order import description_length, worth_fitting
from forcetune.sysid.relation import RelationData, RelationFit, fit_relation

#: Tolerances of "the pure delay describes the loop".
MAGNITUDE_TOLERANCE = 0.01
PHASE_TOLERANCE_DEG = 1.0

FACTORS = {
    "lag": ("f_c_hz",),
    "lowpass2": ("f_c_hz", "zeta"),
    "pair": ("f_z_hz", "zeta_z", "f_p_hz", "zeta_p"),
    "load": ("f_p_hz", "zeta_p"),
}

#: Candidate structures of the ``delay-rational`` kind: one or two actuator factors
#: (valve, velocity loop, oil column), and none, one or two pole-zero pairs (the load
#: pair of the structure on its spring, and another one: an oil column or valve
#: resonance that a second-order factor alone does not hold).
CANDIDATES: tuple[tuple[str, ...], ...] = (
    ("lag",),
    ("lowpass2",),
    ("lag", "lowpass2"),
    ("lag", "pair"),
    ("lowpass2", "pair"),
    ("lag", "lowpass2", "pair"),
    ("lag", "pair", "pair"),
    ("lowpass2", "pair", "pair"),
    ("lag", "lowpass2", "pair", "pair"),
)
#: Evaluations of each start of a structure (a good start converges in fewer; with 30 a
#: two-pair start from a poor base did not get near its minimum on peaking-loop's log).
START_EVALUATIONS = 60
#: A structure's best start is converged to the final tolerance only if its description
#: length is below this factor times the best one's so far, and only fits within it are
#: extended to larger structures.
FINAL_PASS_MARGIN = 2.0
#: Evaluations of that final pass.
FINAL_PASS_EVALUATIONS = 100


class PureDelay:
    """``K exp(-s tau)`` with ``theta = (gain, tau_s)``."""

    names = ("gain", "tau_s")

    def response(self, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        return theta[0] * np.exp(-s * theta[1])

    def jacobian(self, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        e = np.exp(-s * theta[1])
        return np.vstack([e, -s * theta[0] * e])


def _quad(s: np.ndarray, f: float, zeta: float) -> np.ndarray:
    w = 2 * np.pi * f
    return 1 + 2 * zeta * s / w + (s / w) ** 2


class DelayRational:
    """``K exp(-s tau) R(s)`` with ``R`` a product of :data:`FACTORS`.

    Parameters
    ----------
    factors : tuple of str
        Names of the factors, e.g. ``("lag", "pair")``.
    load_zeros : array_like, optional
        The fixed zeros of a ``load`` factor, a polynomial in ``s`` (highest power first,
        normalised here to 1 at ``s = 0``): the structure on its spring.  A ``load`` factor
        is a ``pair`` whose zeros are these and whose poles are free.
    """

    def __init__(self, factors: Sequence[str], load_zeros: np.ndarray | None = None):
        self.factors = tuple(factors)
        if "load" in self.factors and load_zeros is None:
            raise ValueError("a load factor needs its zeros")
        self.load_zeros = None if load_zeros is None else np.asarray(load_zeros, float)
        if self.load_zeros is not None:
            self.load_zeros = self.load_zeros / self.load_zeros[-1]
        names = ["gain", "tau_s"]
        for i, fac in enumerate(self.factors):
            suffix = "" if self.factors.count(fac) == 1 else f"_{i}"
            names += [f"{fac}.{p}{suffix}" for p in FACTORS[fac]]
        self.names = tuple(names)

    def _factor_logs(self, theta: np.ndarray, s: np.ndarray):
        """Each factor's value and the derivatives of its log w.r.t. its parameters."""
        i = 2
        for fac in self.factors:
            p = theta[i : i + len(FACTORS[fac])]
            if fac == "lag":
                w = 2 * np.pi * p[0]
                val = 1 / (1 + s / w)
                # d log(1/(1 + s/w)) / d f = (s / (w f)) / (1 + s / w)
                dlogs = [(s / (w * p[0])) / (1 + s / w)]
            elif fac == "lowpass2":
                q = _quad(s, p[0], p[1])
                val = 1 / q
                dlogs = [-_dquad_df(s, p[0], p[1]) / q, -_dquad_dz(s, p[0]) / q]
            elif fac == "load":
                qp = _quad(s, p[0], p[1])
                val = np.polyval(self.load_zeros, s) / qp
                dlogs = [-_dquad_df(s, p[0], p[1]) / qp, -_dquad_dz(s, p[0]) / qp]
            else:
                qz, qp = _quad(s, p[0], p[1]), _quad(s, p[2], p[3])
                val = qz / qp
                dlogs = [
                    _dquad_df(s, p[0], p[1]) / qz,
                    _dquad_dz(s, p[0]) / qz,
                    -_dquad_df(s, p[2], p[3]) / qp,
                    -_dquad_dz(s, p[2]) / qp,
                ]
            yield val, dlogs
            i += len(FACTORS[fac])

    def response(self, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        h = theta[0] * np.exp(-s * theta[1])
        for val, _ in self._factor_logs(theta, s):
            h = h * val
        return h

    def jacobian(self, theta: np.ndarray, s: np.ndarray) -> np.ndarray:
        return self.response_and_jacobian(theta, s)[1]

    def response_and_jacobian(self, theta: np.ndarray, s: np.ndarray):
        """``G`` and ``dG/dtheta`` from one pass over the factors."""
        h = theta[0] * np.exp(-s * theta[1])
        dlogs_all = []
        for val, dlogs in self._factor_logs(theta, s):
            h = h * val
            dlogs_all += dlogs
        rows = [h / theta[0], -s * h] + [h * d for d in dlogs_all]
        return h, np.vstack(rows)

    def polynomials(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``num``, ``den`` of ``R(s)`` in ``s`` (highest power first, value 1 at s = 0)."""
        num, den = np.array([1.0]), np.array([1.0])
        i = 2
        for fac in self.factors:
            p = theta[i : i + len(FACTORS[fac])]
            if fac == "lag":
                den = np.polymul(den, [1 / (2 * np.pi * p[0]), 1.0])
            elif fac == "lowpass2":
                den = np.polymul(den, _quad_poly(p[0], p[1]))
            elif fac == "load":
                num = np.polymul(num, self.load_zeros)
                den = np.polymul(den, _quad_poly(p[0], p[1]))
            else:
                num = np.polymul(num, _quad_poly(p[0], p[1]))
                den = np.polymul(den, _quad_poly(p[2], p[3]))
            i += len(FACTORS[fac])
        return num, den

    def low_frequency_delay(self, theta: np.ndarray) -> float:
        """Group delay at ``s -> 0``: ``tau + den'(0) - num'(0)``, s."""
        num, den = self.polynomials(theta)
        d1 = den[-2] if den.size > 1 else 0.0
        n1 = num[-2] if num.size > 1 else 0.0
        return float(theta[1] + d1 - n1)


def _dquad_df(s: np.ndarray, f: float, zeta: float) -> np.ndarray:
    w = 2 * np.pi * f
    return (-2 * zeta * s / w - 2 * (s / w) ** 2) / f


def _dquad_dz(s: np.ndarray, f: float) -> np.ndarray:
    return 2 * s / (2 * np.pi * f)


def _quad_poly(f: float, zeta: float) -> np.ndarray:
    w = 2 * np.pi * f
    return np.array([1 / w**2, 2 * zeta / w, 1.0])


@dataclass(frozen=True)
class InnerLoopFit:
    """An inner-loop model with the fit it came from."""

    model: InnerLoopModel
    fit: RelationFit
    structure: tuple[str, ...] = ()
    criterion: float = float("nan")


def fit_quality(fit: RelationFit) -> FitQuality:
    """How well a relation fit explains its FRF: ``chi2`` and the line where it misfits
    most in standard deviations of the measurement (the residual over the noise
    variance the fit weighted it with)."""
    sigma = np.concatenate([np.abs(b.e) / np.sqrt(b.v) for b in fit.blocks])
    return FitQuality.from_residuals(fit.f_hz(), fit.relative_errors(), sigma, fit.chi2)


def _phase_slope_start(data: Sequence[RelationData]) -> np.ndarray:
    """``(K, tau)`` from the weighted slope of the unwrapped phase through the origin."""
    w_all, ph_all, mag_all, wt_all = [], [], [], []
    for d in data:
        h = d.y.mean(axis=0) / d.u.mean(axis=0)
        w = d.s.imag
        ph = np.unwrap(np.angle(h))
        # Unwrapping starts at the first line; make the phase at w -> 0 zero.
        ph = ph - 2 * np.pi * np.round((ph[0] + 0.0) / (2 * np.pi))
        w_all.append(w)
        ph_all.append(ph)
        mag_all.append(np.abs(h))
        wt_all.append(np.abs(d.u.mean(axis=0)) ** 2)
    w, ph, mag, wt = (np.concatenate(v) for v in (w_all, ph_all, mag_all, wt_all))
    tau = -float(np.sum(wt * w * ph) / np.sum(wt * w * w))
    gain = float(np.sum(wt * mag) / np.sum(wt))
    return np.array([gain, tau])


def fit_pure_delay(data: Sequence[RelationData], start: np.ndarray | None = None) -> InnerLoopFit:
    """``K exp(-s tau)`` by weighted nonlinear least squares.

    Raises
    ------
    InputError
        If the fit gives a non-positive gain or a delay outside [0, 1) s.
    """
    theta0 = _phase_slope_start(data) if start is None else start
    # A pure delay does not fit the loop to within the noise: where it lands depends on
    # the weights, so they are one noise level for the band, not local estimates whose
    # random fluctuation would move the delay from run to run.
    fit = fit_relation(
        data,
        PureDelay(),
        theta0,
        transient_degree=-1,
        bounds=(np.array([0.0, -1.0]), np.array([np.inf, 1.0])),
        smoothing="global",
    )
    gain, tau = fit.theta
    if not (gain > 0 and 0 <= tau < 1):
        raise InputError(
            f"the inner loop x_p/x_cmd does not look like a delay: fit gives gain {gain:.4g},"
            f" delay {tau * 1e3:.4g} ms"
        )
    ratio = fit.relative_errors() + 1
    mag = float(np.max(np.abs(np.abs(ratio) - 1)))
    ph = float(np.degrees(np.max(np.abs(np.angle(ratio)))))
    f = fit.f_hz()
    std = fit.std
    model = InnerLoopModel(
        kind="delay",
        tau_s=float(tau),
        tau_std_s=float(std[1]),
        gain=float(gain),
        gain_std=float(std[0]),
        band_hz=(float(f.min()), float(f.max())),
        residual=fit.residual,
        max_magnitude_error=mag,
        max_phase_error_deg=ph,
        quality=fit_quality(fit),
    )
    return InnerLoopFit(model, fit, ())


def _bounds(model: DelayRational, f_hi: float) -> tuple[np.ndarray, np.ndarray]:
    n_par = len(model.names)
    lower, upper = np.zeros(n_par), np.full(n_par, np.inf)
    lower[1], upper[1] = -1.0, 1.0
    for i, name in enumerate(model.names[2:], start=2):
        if "zeta" in name:
            lower[i], upper[i] = 1e-4, 20.0
        else:
            lower[i], upper[i] = 1e-3 * f_hi, 1e3 * f_hi
    return lower, upper


@dataclass(frozen=True)
class LoadResonance:
    """Where the structure on its spring puts its pole-zero pair into the inner loop.

    Attributes
    ----------
    f_hz : float
        ``sqrt((k_st + k_lc) / m_st) / 2 pi``, Hz.
    zeta : float
        ``c_st / (2 sqrt(m_st (k_st + k_lc)))``.
    """

    f_hz: float
    zeta: float

    @classmethod
    def of(cls, structure: StructureModel, k_lc: float) -> LoadResonance:
        """From the identified structure and added compliance."""
        return cls(*structure.coupled_resonance(k_lc))


def _new_factor_params(
    fac: str, base_theta: np.ndarray, base: tuple[str, ...], f_peak: float, f_hi: float,
    load: LoadResonance | None,
) -> list[tuple[float, ...]]:  # fmt: skip
    """Starting parameters of a factor added to a fitted structure (``base``; empty: the
    pure delay)."""
    if fac == "lag":
        return [(2 * f_hi,), (8 * f_hi,)] if not base else [(2 * f_hi,)]
    if fac == "lowpass2":
        return [(2.5 * f_hi, 0.7)]
    out = []
    if load is not None and not _has_pair_near(base, base_theta, load.f_hz):
        out.append((load.f_hz, max(load.zeta, 1e-3)))
    out.append((f_peak, 0.05))
    return [(f0, z0, f0 * 1.02, z0) for f0, z0 in out]


def _has_pair_near(structure: tuple[str, ...], theta: np.ndarray, f_hz: float) -> bool:
    """A pair of ``structure`` has its zeros within 5 % of ``f_hz``."""
    i = 2
    for fac in structure:
        if fac == "pair" and abs(theta[i] / f_hz - 1) < 0.05:
            return True
        i += len(FACTORS[fac])
    return False


@dataclass(frozen=True)
class _Fitted:
    """A structure fitted so far: its estimate, the frequency of its largest relative
    residual, and its description length."""

    theta: np.ndarray
    f_peak: float
    criterion: float


def _starts(
    structure: tuple[str, ...],
    fitted: dict[tuple[str, ...], _Fitted],
    f_hi: float,
    load: LoadResonance | None = None,
    base_limit: float = math.inf,
):
    """Starting vectors for one candidate structure.

    A structure starts from each fitted structure it extends by one factor whose
    description length is below ``base_limit`` (a base far behind the best fit would
    need the optimiser to repair everything else first; if none is, from the best of
    them), with that factor inserted: a
    ``lag`` or ``lowpass2`` above the band, a ``pair`` at the load resonance (if the base
    has no pair there) and at the base's largest residual.  The delay is adjusted so that
    the low-frequency delay stays the base's.
    """
    model = DelayRational(structure)
    bases = [structure[:j] + structure[j + 1 :] for j in range(len(structure))]
    known = [b for b in bases if b in fitted]
    if known and all(b and fitted[b].criterion > base_limit for b in known):
        # No base near the best: the best of them, so that every structure gets a start.
        best_base = min(known, key=lambda b: fitted[b].criterion)
        base_limit = fitted[best_base].criterion
    seen = set()
    for j, fac in enumerate(structure):
        base = bases[j]
        if base in seen or base not in fitted or (base and fitted[base].criterion > base_limit):
            continue
        seen.add(base)
        theta_b, f_peak = fitted[base].theta, fitted[base].f_peak
        lfd = DelayRational(base).low_frequency_delay(theta_b) if base else theta_b[1]
        offset = 2 + sum(len(FACTORS[f]) for f in structure[:j])
        for params in _new_factor_params(fac, theta_b, base, f_peak, f_hi, load):
            theta = np.concatenate([theta_b[:offset], params, theta_b[offset:]])
            theta[1] = lfd - (model.low_frequency_delay(theta) - theta[1])
            yield theta


def _peak(fit: RelationFit) -> float:
    """Frequency of the largest relative residual of a fit, Hz."""
    f = fit.f_hz()
    return float(f[int(np.argmax(np.abs(fit.relative_errors())))])


def _noise_cost(fit: RelationFit) -> float:
    """The cost that noise alone gives a model of this fit's weights and its lines."""
    if not (math.isfinite(fit.chi2) and fit.chi2 > 0):
        return 0.0
    return fit.cost / (fit.chi2 * max(1.0 - fit.n_full / (2 * fit.n_lines), 1e-3))


def _criterion(fit: RelationFit) -> float:
    """Description length of a relation fit (its transient terms count as parameters)."""
    return description_length(fit.cost, fit.n_full, fit.n_lines)


def _worth_trying(n_par: int, best: InnerLoopFit | None, n_lines: int) -> bool:
    """Whether a structure of ``n_par`` parameters could beat ``best``'s description length
    (:func:`~forcetune.sysid.order.worth_fitting`; the noise floor is the noise cost
    times ``1 - n_full / 2L``)."""
    if best is None:
        return True
    fit = best.fit
    dn = n_par - fit.theta.size
    floor = _noise_cost(fit) * max(1.0 - (fit.n_full + dn) / (2 * n_lines), 1e-3)
    return worth_fitting(fit.cost, floor, dn, n_lines)


def fit_delay_rational(
    data: Sequence[RelationData],
    pure: InnerLoopFit,
    candidates: Sequence[tuple[str, ...]] = CANDIDATES,
    transient_degree: int = 3,
    load: LoadResonance | None = None,
) -> InnerLoopFit | None:
    """The best-supported delay with low-order dynamics, or ``None`` if none is usable.

    The candidates of :data:`CANDIDATES` are fitted in order of their number of
    parameters, each from the starts of :func:`_starts` (the pure delay's gain and
    low-frequency delay with cut-off frequencies a few times the band's top; a
    structure that adds a pole-zero pair starts from its base structure's fit and the
    pair at the load resonance and at that fit's largest residual; only bases within
    :data:`FINAL_PASS_MARGIN` of the best description length are extended).  Fits whose
    parameters are not determined (relative standard deviation above 1, a parameter on
    a bound, or a failed optimisation) are dropped; the remaining one with the smallest
    description length (:mod:`forcetune.sysid.order`) is kept.  A candidate that could
    not beat the best so far even if it explained everything the noise does not is
    skipped (:func:`_worth_trying`).

    Parameters
    ----------
    data : sequence of RelationData
        ``x_cmd -> x_p`` per log.
    pure : InnerLoopFit
        The pure-delay fit (start and band).
    candidates : sequence of tuple of str
        Structures to consider, simplest first.
    transient_degree : int
        Degree of the transient polynomial per log.
    load : LoadResonance, optional
        The structure on its spring (from the identified structure and ``k_lc``): pairs
        also start there.
    """
    f = pure.fit.f_hz()
    f_hi = float(f.max())
    n_lines = f.size
    fitted = {(): _Fitted(pure.fit.theta, _peak(pure.fit), _criterion(pure.fit))}
    best: InnerLoopFit | None = None
    for structure in sorted(candidates, key=lambda c: len(DelayRational(c).names)):
        model = DelayRational(structure)
        n_par = len(model.names)
        if 2 * n_lines <= n_par + len(data) * (transient_degree + 1) + 2:
            continue
        if not _worth_trying(n_par, best, n_lines):
            continue
        lower, upper = _bounds(model, f_hi)
        chosen: RelationFit | None = None
        limit = math.inf if best is None else FINAL_PASS_MARGIN * best.criterion
        for theta0 in _starts(structure, fitted, f_hi, load, limit):
            try:
                fit = fit_relation(
                    data,
                    model,
                    np.clip(theta0, lower, upper),
                    transient_degree=transient_degree,
                    bounds=(lower, upper),
                    passes=1,
                    max_nfev=START_EVALUATIONS,
                    tol=1e-8,
                )
            except (np.linalg.LinAlgError, ValueError):
                continue
            if chosen is None or fit.cost < chosen.cost:
                chosen = fit
        if chosen is None or not np.all(np.isfinite(chosen.theta)):
            continue
        if best is None or _criterion(chosen) < FINAL_PASS_MARGIN * best.criterion:
            # Converge the best start to the final tolerance.
            chosen = fit_relation(
                data,
                model,
                chosen.theta,
                transient_degree=transient_degree,
                bounds=(lower, upper),
                passes=1,
                max_nfev=FINAL_PASS_EVALUATIONS,
            )
        theta, std = chosen.theta, chosen.std
        if not np.all(np.isfinite(theta)):
            continue
        fitted[structure] = _Fitted(theta, _peak(chosen), _criterion(chosen))
        on_bound = np.any(np.isclose(theta[2:], lower[2:], rtol=1e-6)) or np.any(
            np.isclose(theta[2:], upper[2:], rtol=1e-6)
        )
        determined = np.all(std[2:] < np.abs(theta[2:]))
        if not (determined and not on_bound and theta[0] > 0):
            continue
        criterion = _criterion(chosen)
        if best is None or criterion < best.criterion:
            inner = delay_rational_model(
                model, theta, std, f, chosen.relative_errors(), fit_quality(chosen)
            )
            best = InnerLoopFit(inner, chosen, structure, criterion)
    return best


def delay_rational_model(
    model: DelayRational,
    theta: np.ndarray,
    std: np.ndarray,
    f_hz: np.ndarray,
    relative_errors: np.ndarray,
    quality: FitQuality,
) -> InnerLoopModel:
    """The :class:`InnerLoopModel` of a delay-rational fit.

    Parameters
    ----------
    model : DelayRational
    theta, std : ndarray, shape (n,)
        Estimates and their standard deviations.
    f_hz : ndarray, shape (L,)
        Lines fitted, Hz.
    relative_errors : ndarray of complex, shape (L,)
        ``H_measured / H_model - 1`` at the lines.
    quality : FitQuality
    """
    ratio = relative_errors + 1
    num, den = model.polynomials(theta)
    params = dict(zip(model.names[2:], theta[2:].tolist(), strict=True))
    params_std = dict(zip(model.names[2:], std[2:].tolist(), strict=True))
    params["low_frequency_delay_s"] = model.low_frequency_delay(theta)
    return InnerLoopModel(
        kind="delay-rational",
        tau_s=float(theta[1]),
        tau_std_s=float(std[1]),
        gain=float(theta[0]),
        gain_std=float(std[0]),
        band_hz=(float(f_hz.min()), float(f_hz.max())),
        residual=float(np.sqrt(np.mean(np.abs(relative_errors) ** 2))),
        num=tuple(float(v) for v in num),
        den=tuple(float(v) for v in den),
        params=params,
        params_std=params_std,
        max_magnitude_error=float(np.max(np.abs(np.abs(ratio) - 1))),
        max_phase_error_deg=float(np.degrees(np.max(np.abs(np.angle(ratio))))),
        factors=tuple(model.factors),
        quality=quality,
    )


def factors_of(model: InnerLoopModel) -> tuple[str, ...]:
    """The factors of a ``delay-rational`` model: recorded, or (a file written before
    they were) read from its parameter names (``lag.f_c_hz``, ``pair.f_z_hz_2``, ...)."""
    if model.factors or model.kind != "delay-rational":
        return tuple(model.factors)
    out: list[tuple[str, str]] = []
    for key in model.params:
        fac, _, rest = key.partition(".")
        if fac not in FACTORS:
            continue
        names = FACTORS[fac]
        suffix = next((rest[len(n) :] for n in names if rest.startswith(n)), None)
        if suffix is not None and (fac, suffix) not in out:
            out.append((fac, suffix))
    return tuple(fac for fac, _ in out)


def theta_of(model: InnerLoopModel, structure: DelayRational) -> np.ndarray | None:
    """``(gain, tau, factor parameters)`` of a model in ``structure``'s order; None when
    a parameter is missing."""
    try:
        extra = [model.params[n] for n in structure.names[2:]]
    except KeyError:
        return None
    return np.array([model.gain, model.tau_s, *extra], dtype=float)


def pure_delay_valid_to_hz(
    data: Sequence[RelationData],
    magnitude_tolerance: float = MAGNITUDE_TOLERANCE,
    phase_tolerance_deg: float = PHASE_TOLERANCE_DEG,
    min_lines: int = 3,
) -> float | None:
    """Highest frequency up to which a pure delay describes the measured loop.

    A pure delay is fitted on the lines from the bottom of the band up to ``f``; it
    "describes the loop" if at every one of those lines the magnitude error is within
    ``magnitude_tolerance`` and the phase error within ``phase_tolerance_deg``, after
    allowing two standard deviations of the measured FRF.  The largest such ``f`` is
    found by bisection over the lines.

    Returns
    -------
    float or None
        Hz; ``None`` if not even the lowest ``min_lines`` lines are described.
    """
    f_all = np.unique(np.concatenate([d.f_hz for d in data]))
    if f_all.size < min_lines:
        return None

    def valid(j: int) -> bool:
        f_top = f_all[j]
        sub = [_sub(d, f_top) for d in data]
        sub = [d for d in sub if d.s.size]
        try:
            fit = fit_pure_delay(sub).fit
        except InputError:
            return False
        ratio = fit.relative_errors() + 1
        # Relative standard deviation of the measured FRF at each line.
        rel_std = np.concatenate(
            [np.sqrt(b.residual_variance) / np.abs(b.g * b.data.u.mean(axis=0)) for b in fit.blocks]
        )
        mag = np.abs(np.abs(ratio) - 1) - 2 * rel_std
        ph = np.degrees(np.abs(np.angle(ratio)) - 2 * rel_std)
        return bool(np.all(mag <= magnitude_tolerance) and np.all(ph <= phase_tolerance_deg))

    lo = min_lines - 1
    if not valid(lo):
        return None
    hi = f_all.size - 1
    if valid(hi):
        return float(f_all[hi])
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if valid(mid):
            lo = mid
        else:
            hi = mid
    return float(f_all[lo])


def _sub(d: RelationData, f_top: float) -> RelationData:
    keep = d.f_hz <= f_top * (1 + 1e-12)
    return RelationData(
        d.s[keep], d.u[:, keep], d.y[:, keep], d.lines[keep], d.name, d.noise_transient
    )
