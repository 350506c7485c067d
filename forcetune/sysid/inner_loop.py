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
    the pole-zero pair a resonant load (the structure on its spring) puts into the loop.

  The candidates are fitted from several starts and the one with the smallest
  description length (cost + ``n log(2 L)``, ``L`` lines) among the well-determined fits
  is kept.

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
from forcetune.sysid.model import InnerLoopModel
from forcetune.sysid.relation import RelationData, RelationFit, fit_relation

#: Tolerances of "the pure delay describes the loop".
MAGNITUDE_TOLERANCE = 0.01
PHASE_TOLERANCE_DEG = 1.0

FACTORS = {
    "lag": ("f_c_hz",),
    "lowpass2": ("f_c_hz", "zeta"),
    "pair": ("f_z_hz", "zeta_z", "f_p_hz", "zeta_p"),
}

#: Candidate structures of the ``delay-rational`` kind, simplest first.
CANDIDATES: tuple[tuple[str, ...], ...] = (
    ("lag",),
    ("lowpass2",),
    ("lag", "pair"),
    ("lowpass2", "pair"),
)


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
    """

    def __init__(self, factors: Sequence[str]):
        self.factors = tuple(factors)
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
        h = self.response(theta, s)
        rows = [h / theta[0], -s * h]
        for _, dlogs in self._factor_logs(theta, s):
            rows += [h * d for d in dlogs]
        return np.vstack(rows)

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


def _errors(fit: RelationFit, data: Sequence[RelationData]) -> tuple[float, float, np.ndarray]:
    """Max magnitude error, max phase error (deg) and the relative errors."""
    rel = fit.relative_errors()
    ratio = rel + 1
    mag = np.abs(np.abs(ratio) - 1)
    ph = np.degrees(np.abs(np.angle(ratio)))
    return float(mag.max()), float(ph.max()), rel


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
            f" tau {tau * 1e3:.4g} ms"
        )
    mag, ph, _ = _errors(fit, data)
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


def _starts(structure: tuple[str, ...], fitted: dict, f_hi: float):
    """Starting vectors for one candidate structure.

    ``fitted`` maps the structures already fitted to ``(theta, f_peak)``: their estimate
    and the frequency of their largest relative residual.  A structure with a ``pair``
    starts from its base structure's estimate and the pair at that frequency.
    """
    model = DelayRational(structure)
    gain, tau = fitted[()][0][:2]
    if structure[-1] == "pair":
        if structure[:-1] not in fitted:
            return
        base, f_peak = fitted[structure[:-1]]
        for a, b in ((0.98, 1.02), (1.02, 0.98)):
            yield np.asarray([*base, f_peak * a, 0.05, f_peak * b, 0.05])
        return
    if structure == ("lag",):
        options = [(2 * f_hi,), (8 * f_hi,)]
    elif structure == ("lowpass2",):
        options = [(2.5 * f_hi, 0.7)]
        if ("lag",) in fitted:
            options.append((float(fitted[("lag",)][0][2]), 1.0))
    else:
        options = []
    for opt in options:
        theta = np.asarray([gain, tau, *opt], dtype=float)
        # Keep the low-frequency delay of the pure-delay fit.
        theta[1] = tau - (model.low_frequency_delay(theta) - theta[1])
        yield theta


def _peak(fit: RelationFit) -> float:
    """Frequency of the largest relative residual of a fit, Hz."""
    f = fit.f_hz()
    return float(f[int(np.argmax(np.abs(fit.relative_errors())))])


def fit_delay_rational(
    data: Sequence[RelationData],
    pure: InnerLoopFit,
    candidates: Sequence[tuple[str, ...]] = CANDIDATES,
    transient_degree: int = 3,
) -> InnerLoopFit | None:
    """The best-supported delay with low-order dynamics, or ``None`` if none is usable.

    Each candidate of :data:`CANDIDATES` is fitted from a few starts (the pure delay's
    gain and low-frequency delay with cut-off frequencies a few times the band's top; a
    structure with a pole-zero pair starts from its base structure's fit and the pair
    at that fit's largest residual); fits whose parameters are not determined
    (relative standard deviation above 1, a parameter on a bound, or a failed
    optimisation) are dropped; the remaining one with the smallest ``cost + n log(2 L)``
    is kept.
    """
    f = pure.fit.f_hz()
    f_hi = float(f.max())
    n_lines = f.size
    fitted: dict[tuple[str, ...], tuple[np.ndarray, float]] = {
        (): (pure.fit.theta, _peak(pure.fit))
    }
    best: InnerLoopFit | None = None
    for structure in candidates:
        model = DelayRational(structure)
        n_par = len(model.names)
        if 2 * n_lines <= n_par + len(data) * (transient_degree + 1) + 2:
            continue
        lower, upper = _bounds(model, f_hi)
        chosen: RelationFit | None = None
        for theta0 in _starts(structure, fitted, f_hi):
            try:
                fit = fit_relation(
                    data,
                    model,
                    theta0,
                    transient_degree=transient_degree,
                    bounds=(lower, upper),
                    passes=1,
                    max_nfev=60,
                    tol=1e-8,
                )
            except (np.linalg.LinAlgError, ValueError):
                continue
            if chosen is None or fit.cost < chosen.cost:
                chosen = fit
        if chosen is None:
            continue
        # Final pass with the noise model at the chosen estimate.
        chosen = fit_relation(
            data, model, chosen.theta, transient_degree=transient_degree, bounds=(lower, upper)
        )
        theta, std = chosen.theta, chosen.std
        on_bound = np.any(np.isclose(theta[2:], lower[2:], rtol=1e-6)) or np.any(
            np.isclose(theta[2:], upper[2:], rtol=1e-6)
        )
        determined = np.all(std[2:] < np.abs(theta[2:]))
        if not (np.all(np.isfinite(theta)) and determined and not on_bound and theta[0] > 0):
            continue
        fitted[structure] = (theta, _peak(chosen))
        criterion = chosen.cost + chosen.n_full * math.log(2 * n_lines)
        if best is None or criterion < best.criterion:
            mag, ph, _ = _errors(chosen, data)
            num, den = model.polynomials(theta)
            params = dict(zip(model.names[2:], theta[2:].tolist(), strict=True))
            params_std = dict(zip(model.names[2:], std[2:].tolist(), strict=True))
            params["low_frequency_delay_s"] = model.low_frequency_delay(theta)
            inner = InnerLoopModel(
                kind="delay-rational",
                tau_s=float(theta[1]),
                tau_std_s=float(std[1]),
                gain=float(theta[0]),
                gain_std=float(std[0]),
                band_hz=(float(f.min()), float(f.max())),
                residual=chosen.residual,
                num=tuple(float(v) for v in num),
                den=tuple(float(v) for v in den),
                params=params,
                params_std=params_std,
                max_magnitude_error=mag,
                max_phase_error_deg=ph,
            )
            best = InnerLoopFit(inner, chosen, structure, criterion)
    return best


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
