"""Monte Carlo of a fixed compensator over rigs the identification could have missed.

Two kinds of difference between the rig and the model a compensator was designed from:

1. what the identification knows it does not know: the joint covariance of
   ``(tau_s, m_st, c_st, k_st, k_lc)`` (:mod:`forcetune.compensator.uncertainty`);
2. what no log of today shows: the rig drifting between runs
   (:mod:`forcetune.compensator.drift`: valve bandwidth, transport delay, loop gain inside
   the inner loop; the structure's stiffness, mass and damping behind the spring).

Each draw combines both: its tracking is computed from the measured FRF so changed, and
its closed-loop stability from a state-space model of the same rig
(:func:`~forcetune.compensator.stability.rig_plants`: the best identified inner-loop
model with the drawn delay and the drift applied inside its loop, the drawn structure), so
that a design stable on the nominal model is judged on that model's family.  Every corner
of :attr:`~forcetune.compensator.drift.DriftRanges.stability_factor` times the ranges (the
inner-loop corners combined with the structure corners) is checked for stability too, and
each drift alone at either end of its range gives the design's sensitivity to it.

A drift can make the rig's own position loop unstable, with no outer loop at all (a
lightly damped oil column near the inner loop's crossover, as on the RTHS benchmark's
transfer system, goes unstable with two inner samples less transport delay).  Such a rig
is not one any compensator can be asked to run: it is counted apart
(:attr:`MonteCarlo.rig_unstable`, :attr:`MonteCarlo.rig_unstable_corners`), reported, and
left out of the fractions that judge the design.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.compensator.coefficients import Coefficients
from forcetune.compensator.drift import (
    INNER_LOOP_CHANGES,
    STRUCTURE_CHANGES,
    DriftRanges,
    load_pair_change,
    vary_inner_loop,
    vary_structure,
)
from forcetune.compensator.prediction import Spec, force_ratio, spec_use
from forcetune.compensator.stability import StateSpace, closed_loop_poles, rig_plants
from forcetune.compensator.uncertainty import RigEnsemble
from forcetune.sysid.model import InnerLoopModel

#: Relative change of ``k_lc`` whose effect is reported when its drift range is zero.
K_LC_PROBE = 0.01


@dataclass(frozen=True, eq=False)
class MonteCarlo:
    """The predicted tracking of a fixed compensator over drawn rigs.

    Attributes
    ----------
    draws : int
        Rigs evaluated.
    seed : int
    rejected : int
        Draws discarded as non-physical (non-positive mass, stiffness or delay).
    error_max : ndarray, shape (draws,)
        Worst-case tracking error of each draw against the designed delay.
    magnitude_min, magnitude_max, phase_error_max_deg : ndarray, shape (draws,)
    spec_ratio : ndarray, shape (draws,)
        Fraction of the spec used by each draw.
    magnitude_band, phase_band_deg : ndarray, shape (2, L)
        2.5 and 97.5 percentiles over the draws at each line (phase against the designed
        delay).
    stable_fraction : float
        Fraction of the draws whose own position loop is stable (the rig runs without an
        outer loop) that are stable with the compensator too.
    drift : DriftRanges or None
        The drift drawn on top of the covariance (None: covariance only).
    robust_spec : Spec
        The spec of :attr:`within_fraction`.
    robust_ratio : ndarray, shape (draws,)
        Fraction of ``robust_spec`` used by each draw (infinite when unstable).
    corners_stable : bool or None
        All corners of the stability ranges whose own position loop is stable are stable
        with the compensator (None without drift).
    unstable : list of dict
        Up to five draws or corners unstable with the compensator, with their parameters.
    rig_unstable : ndarray of bool, shape (draws,)
        Draws whose own position loop is unstable (no compensator at fault): left out of
        :attr:`stable_fraction` and :attr:`within_fraction`.
    rig_unstable_corners : list of dict
        The corners of the stability ranges whose own position loop is unstable, with the
        frequency of the unstable pole (``at_hz``).
    sensitivity : dict of str to dict
        Each drift alone at either end of its range, on the nominal rig: how far it moves
        ``|f/f_des|`` and its phase from the nominal rig's (``magnitude_change_max``,
        ``phase_change_max_deg``), the largest ``| |f/f_des| - 1 |`` and phase error on the
        drifted rig (``magnitude_error_max``, ``phase_error_max_deg``), the robust spec's
        use and where (``valve_bandwidth``, ``transport_delay``, ``loop_gain``, ``k_st``,
        ``m_st``, ``c_st``, ``k_lc``).
    """

    draws: int
    seed: int
    rejected: int
    error_max: np.ndarray
    magnitude_min: np.ndarray
    magnitude_max: np.ndarray
    phase_error_max_deg: np.ndarray
    spec_ratio: np.ndarray
    magnitude_band: np.ndarray
    phase_band_deg: np.ndarray
    stable_fraction: float
    drift: DriftRanges | None = None
    robust_spec: Spec = field(default_factory=lambda: Spec(0.05, 5.0))
    robust_ratio: np.ndarray = field(default_factory=lambda: np.zeros(0))
    corners_stable: bool | None = None
    unstable: list[dict[str, float]] = field(default_factory=list)
    sensitivity: dict[str, dict[str, float]] = field(default_factory=dict)
    rig_unstable: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    rig_unstable_corners: list[dict[str, float]] = field(default_factory=list)

    @property
    def within_fraction(self) -> float:
        """Fraction of the draws whose own position loop is stable that are stable with the
        compensator and within :attr:`robust_spec`."""
        judged = self.robust_ratio if self.rig_unstable.size == 0 else self.robust_ratio[
            ~self.rig_unstable
        ]  # fmt: skip
        if judged.size == 0:
            return float("nan")
        return float(np.mean(judged <= 1.0))

    @property
    def rig_unstable_count(self) -> int:
        """Draws whose own position loop is unstable."""
        return int(np.count_nonzero(self.rig_unstable))

    @property
    def all_stable(self) -> bool:
        """Every draw and corner stable."""
        return self.stable_fraction == 1.0 and self.corners_stable is not False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (percentiles over the draws)."""
        return {
            "draws": self.draws,
            "seed": self.seed,
            "rejected": self.rejected,
            "error_max_p50": float(np.percentile(self.error_max, 50)),
            "error_max_p95": float(np.percentile(self.error_max, 95)),
            "magnitude_min_p2_5": float(np.percentile(self.magnitude_min, 2.5)),
            "magnitude_max_p97_5": float(np.percentile(self.magnitude_max, 97.5)),
            "phase_error_max_deg_p95": float(np.percentile(self.phase_error_max_deg, 95)),
            "spec_ratio_p50": float(np.percentile(self.spec_ratio, 50)),
            "spec_ratio_p95": float(np.percentile(self.spec_ratio, 95)),
            "spec_met_fraction": float(np.mean(self.spec_ratio <= 1.0)),
            "stable_fraction": self.stable_fraction,
            "drift": None if self.drift is None else self.drift.to_dict(),
            "robust_spec": {
                "magnitude": self.robust_spec.magnitude,
                "phase_deg": self.robust_spec.phase_deg,
            },
            "within_robust_spec_fraction": self.within_fraction,
            "corners_stable": self.corners_stable,
            "unstable": list(self.unstable),
            "sensitivity": dict(self.sensitivity),
            "rig_unstable_draws": self.rig_unstable_count,
            "rig_unstable_corners": list(self.rig_unstable_corners),
        }

    def dominant(self) -> tuple[str, dict[str, float]] | None:
        """The drift that moves the force most on its own (None without drift)."""
        if not self.sensitivity:
            return None
        name = max(self.sensitivity, key=lambda k: self.sensitivity[k]["spec_use"])
        return name, self.sensitivity[name]


def monte_carlo(
    coefficients: Coefficients,
    plant_inner_loop: InnerLoopModel,
    ensemble: RigEnsemble,
    designed_delay_s: float,
    spec: Spec,
    drift: DriftRanges | None,
    robust_spec: Spec,
    inner_loop_measured: np.ndarray,
    delay_method: str = "thiran",
    delay_order: int = 3,
    load_path: np.ndarray | None = None,
    executor: Any = None,
) -> MonteCarlo:
    """Predicted tracking and stability of ``coefficients`` on the drawn rigs.

    Parameters
    ----------
    coefficients : Coefficients
    plant_inner_loop : InnerLoopModel
        Model of the rig's inner loop for the stability checks (the best one identified);
        each draw moves its delay by the drawn deviation of the pure-delay fit.
    ensemble : RigEnsemble
        Rigs drawn from the model covariance, at the lines of the prediction.
    designed_delay_s : float
    spec, robust_spec : Spec
    drift : DriftRanges or None
        Drift drawn on top (seeded by the ensemble's seed); resolved (numbers only).
    inner_loop_measured : ndarray of complex
        The measured FRF at the ensemble's lines (the sensitivities' nominal rig).
    delay_method, delay_order :
        The delay element of the state-space models.
    load_path : ndarray of complex, optional
        The actuator model's ``H_l`` at the lines: each draw's structure and spring move
        the measured inner loop's load pair
        (:func:`~forcetune.compensator.drift.load_pair_change`).
    executor : forcetune.parallel.ExecutorOptions, optional
        Where the draws' stability checks run (:func:`forcetune.parallel.run_map`, in
        chunks of :data:`DRAWS_PER_ITEM`): a local pool or a Dask cluster for a large
        ensemble; default this process (the same verdicts, bit for bit).
    """
    if drift is not None and drift.none:
        drift = None
    f_hz = ensemble.f_hz
    w = 2 * np.pi * f_hz
    g_r, g_y, g_f = coefficients.response(f_hz)
    n = ensemble.size
    rng = np.random.default_rng([ensemble.seed, 11])
    if drift is not None:
        il_changes, st_changes = drift.draw(n, rng)
    else:
        il_changes, st_changes = np.zeros((n, 3)), np.zeros((n, 3))
    il = ensemble.inner_loop
    compliance = ensemble.compliance
    theta = ensemble.parameters.copy()
    if drift is not None:
        theta[:, 1] *= 1 + st_changes[:, 0]  # m_st
        theta[:, 3] *= 1 + st_changes[:, 1]  # k_st
        theta[:, 2] *= 1 + st_changes[:, 2]  # c_st
        s = 1j * w[None, :]
        compliance = 1.0 / (theta[:, 1:2] * s**2 + theta[:, 2:3] * s + theta[:, 3:4])
    if load_path is not None:
        _, m0, c0, k0, kl0 = ensemble.nominal
        il = il * load_pair_change(load_path, f_hz, (m0, c0, k0, kl0), theta[:, [1, 2, 3, 4]])
    if drift is not None:
        il = vary_inner_loop(il, f_hz, drift.valve_hz, il_changes)
    ratio = force_ratio(g_r[None, :], g_y[None, :], compliance, ensemble.k_lc, il, g_f[None, :])
    rel = ratio * np.exp(1j * w[None, :] * designed_delay_s)
    mag = np.abs(ratio)
    phase = np.degrees(np.angle(rel))
    tau_ref = ensemble.nominal[0]
    valve_hz = drift.valve_hz if drift is not None else 1.0
    filters_ok = coefficients.is_stable()

    check = _StabilityCheck(
        coefficients, plant_inner_loop, tau_ref, valve_hz, delay_method, max(delay_order, 1)
    )
    ok = np.zeros(n, dtype=bool)
    rig_bad = np.zeros(n, dtype=bool)
    unstable: list[dict[str, float]] = []
    if filters_ok:
        verdict = _stable_draws(check, theta, il_changes, executor)
        ok, rig_bad = verdict > 0, np.isnan(verdict)
        for i in np.flatnonzero(~ok & ~rig_bad)[:5]:
            unstable.append(_describe(theta[i], il_changes[i], st_changes[i], "draw"))
    rig_bad_corners: list[dict[str, float]] = []
    corners_stable = None
    if drift is not None:
        corners_stable = filters_ok
        nominal = ensemble.nominal
        il_corners = drift.inner_loop_corners(drift.stability_factor)
        st_corners = drift.structure_corners(drift.stability_factor)
        if not len(il_corners):
            il_corners = np.zeros((1, 3))
        if not len(st_corners):
            st_corners = np.zeros((1, 3))
        rows, changes, structures = [], [], []
        for ilc in il_corners:
            for stc in st_corners:
                t = nominal.copy()
                t[1] *= 1 + stc[0]
                t[3] *= 1 + stc[1]
                t[2] *= 1 + stc[2]
                rows.append(t)
                changes.append(ilc)
                structures.append(stc)
        if filters_ok:
            at = _stable_draws(check, np.array(rows), np.array(changes), executor)
            corners_stable = bool(np.all(at[~np.isnan(at)] > 0))
            for i in np.flatnonzero(at == 0):
                if len(unstable) < 5:
                    unstable.append(_describe(rows[i], changes[i], structures[i], "corner"))
            seen = set()
            for i in np.flatnonzero(np.isnan(at)):
                key = tuple(changes[i])  # the inner loop alone: one entry per its change
                if key not in seen:
                    seen.add(key)
                    d = _describe(rows[i], changes[i], structures[i], "corner")
                    d["at_hz"] = check.unstable_inner_loop_hz(rows[i], changes[i])
                    rig_bad_corners.append(d)
    robust = spec_use(f_hz, ratio, designed_delay_s, robust_spec).max(axis=1)
    robust = np.where(ok, robust, np.inf)
    robust = np.where(rig_bad, np.nan, robust)
    sensitivity = (
        {}
        if drift is None
        else _sensitivity(
            coefficients,
            ensemble,
            inner_loop_measured,
            drift,
            designed_delay_s,
            robust_spec,
            load_path,
        )
    )
    return MonteCarlo(
        draws=n,
        seed=ensemble.seed,
        rejected=ensemble.rejected,
        error_max=np.max(np.abs(rel - 1.0), axis=1),
        magnitude_min=mag.min(axis=1),
        magnitude_max=mag.max(axis=1),
        phase_error_max_deg=np.max(np.abs(phase), axis=1),
        spec_ratio=spec_use(f_hz, ratio, designed_delay_s, spec).max(axis=1),
        magnitude_band=np.percentile(mag, [2.5, 97.5], axis=0),
        phase_band_deg=np.percentile(phase, [2.5, 97.5], axis=0),
        stable_fraction=(float(np.mean(ok[~rig_bad])) if np.any(~rig_bad) else math.nan)
        if filters_ok
        else 0.0,
        drift=drift,
        robust_spec=robust_spec,
        robust_ratio=robust,
        corners_stable=corners_stable,
        unstable=unstable,
        sensitivity=sensitivity,
        rig_unstable=rig_bad,
        rig_unstable_corners=rig_bad_corners,
    )


#: Draws per work item when the stability checks run on an executor.
DRAWS_PER_ITEM = 25


@dataclass(frozen=True, eq=False)
class _StabilityCheck:
    """Whether a compensator's loop is stable on a drawn rig (picklable, for workers)."""

    coefficients: Coefficients
    inner_loop: InnerLoopModel
    tau_ref: float
    valve_hz: float
    delay_method: str
    delay_order: int

    def plants(self, theta: np.ndarray, change: np.ndarray) -> tuple[StateSpace, StateSpace]:
        """``x_st / x_cmd`` and ``f / x_cmd`` of the drawn rig."""
        tau, mm, cc, kk, kl = theta
        il = self.inner_loop
        model = dataclasses.replace(il, tau_s=max(il.tau_s + (tau - self.tau_ref), 0.0))
        return rig_plants(
            mm, cc, kk, kl, model, self.coefficients.sample_rate_hz, self.delay_method,
            self.delay_order, self.valve_hz, change,
        )  # fmt: skip

    def __call__(self, theta: np.ndarray, change: np.ndarray) -> float:
        """1 stable with the compensator, 0 unstable with it, NaN unstable without it (the
        rig's own position loop)."""
        x_plant, f_plant = self.plants(theta, change)
        if _radius(x_plant.poles()) >= 1.0:
            return math.nan
        c = self.coefficients
        return float(_radius(closed_loop_poles(c.g_y, x_plant, c.g_f, f_plant)) < 1.0)

    def unstable_inner_loop_hz(self, theta: np.ndarray, change: np.ndarray) -> float:
        """Frequency of the drawn rig's own most unstable pole, Hz."""
        p = self.plants(theta, change)[0].poles()
        q = p[np.argmax(np.abs(p))]
        return float(abs(np.angle(q)) * self.coefficients.sample_rate_hz / (2 * math.pi))


def _radius(poles: np.ndarray) -> float:
    return float(np.max(np.abs(poles))) if poles.size else 0.0


def _check_chunk(item: tuple[_StabilityCheck, np.ndarray, np.ndarray]) -> list[float]:
    """A work item of :func:`_stable_draws`: the verdicts of a chunk of draws."""
    check, thetas, changes = item
    return [check(t, c) for t, c in zip(thetas, changes, strict=True)]


def _stable_draws(
    check: _StabilityCheck, thetas: np.ndarray, changes: np.ndarray, executor: Any
) -> np.ndarray:
    """``check`` on every draw, here or on an executor (:func:`forcetune.parallel.run_map`):
    1 stable, 0 unstable with the compensator, NaN the rig's own loop unstable."""
    if executor is None or len(thetas) <= DRAWS_PER_ITEM:
        return np.array(_check_chunk((check, thetas, changes)), dtype=float)
    from forcetune.errors import InputError
    from forcetune.parallel import run_map

    items = [
        (check, thetas[i : i + DRAWS_PER_ITEM], changes[i : i + DRAWS_PER_ITEM])
        for i in range(0, len(thetas), DRAWS_PER_ITEM)
    ]
    result = run_map(_check_chunk, items, executor=executor)
    out = []
    for o in result.outcomes:
        if not o.ok:
            raise InputError(f"a Monte Carlo stability check failed on a worker: {o.error}")
        out.extend(o.value)
    return np.array(out, dtype=float)


def _sensitivity(
    coefficients: Coefficients,
    ensemble: RigEnsemble,
    il_nominal: np.ndarray,
    drift: DriftRanges,
    designed_delay_s: float,
    robust_spec: Spec,
    load_path: np.ndarray | None = None,
) -> dict[str, dict[str, float]]:
    """Each drift alone at both ends of its range, on the nominal rig's measured FRF (its
    load pair moved with the structure and the spring where ``load_path`` is given)."""
    f_hz = ensemble.f_hz
    g_r, g_y, g_f = coefficients.response(f_hz)
    _, m, c, k, k_lc = ensemble.nominal
    compliance = ensemble.nominal_compliance
    rigs: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, float, bool]] = {}
    for i, name in enumerate(INNER_LOOP_CHANGES):
        r = drift.inner_loop_scale[i]
        if r:
            ch = np.zeros((2, 3))
            ch[:, i] = [-r, r]
            rigs[name] = (vary_inner_loop(il_nominal[None, :], f_hz, drift.valve_hz, ch),
                          np.array([compliance] * 2), np.full((2, 1), k_lc), r, False)  # fmt: skip
    nominal = (m, c, k, k_lc)
    for i, name in enumerate(STRUCTURE_CHANGES):
        r = drift.structure_scale[i]
        if r:
            ch = np.zeros((2, 3))
            ch[:, i] = [-r, r]
            mck = np.column_stack([m * (1 + ch[:, 0]), c * (1 + ch[:, 2]), k * (1 + ch[:, 1]),
                                   np.full(2, k_lc)])  # fmt: skip
            il = il_nominal[None, :] * load_pair_change(load_path, f_hz, nominal, mck)
            rigs[name] = (il, vary_structure(m, c, k, f_hz, ch), np.full((2, 1), k_lc), r, False)
    r_k = drift.k_lc or K_LC_PROBE
    springs = np.array([k_lc * (1 - r_k), k_lc * (1 + r_k)])
    il = il_nominal[None, :] * load_pair_change(
        load_path,
        f_hz,
        nominal,
        np.column_stack([np.full(2, m), np.full(2, c), np.full(2, k), springs]),
    )
    rigs["k_lc"] = (il, np.array([compliance] * 2), springs[:, None], r_k, not drift.k_lc)
    nominal_ratio = force_ratio(
        g_r[None, :], g_y[None, :], np.array([compliance]), np.full((1, 1), k_lc),
        il_nominal[None, :], g_f[None, :],
    )[0]  # fmt: skip
    out = {}
    for name, (il, comp, kk, r, probe) in rigs.items():
        ratio = force_ratio(g_r[None, :], g_y[None, :], comp, kk, il, g_f[None, :])
        change = ratio / nominal_ratio
        use = spec_use(f_hz, ratio, designed_delay_s, robust_spec)
        j = np.unravel_index(int(np.argmax(use)), use.shape)
        rel = ratio * np.exp(2j * np.pi * f_hz * designed_delay_s)
        out[name] = {
            "range": float(r),
            "probe": bool(probe),
            "spec_use": float(use[j]),
            "at_hz": float(f_hz[j[1]]),
            "sign": -1.0 if j[0] == 0 else 1.0,
            "magnitude_error_max": float(np.max(np.abs(np.abs(ratio) - 1.0))),
            "phase_error_max_deg": float(np.degrees(np.max(np.abs(np.angle(rel))))),
            "magnitude_change_max": float(np.max(np.abs(np.abs(change) - 1.0))),
            "phase_change_max_deg": float(np.degrees(np.max(np.abs(np.angle(change))))),
        }
    return out


def _describe(
    theta: np.ndarray, il_change: np.ndarray, st_change: np.ndarray, kind: str
) -> dict[str, float | str]:
    t, m, c, k, kl = (float(v) for v in theta)
    return {
        "kind": kind,
        "tau_s": t,
        "m_st": m,
        "c_st": c,
        "k_st": k,
        "k_lc": kl,
        "valve_bandwidth_change": float(il_change[0]),
        "transport_delay_change_s": float(il_change[1]),
        "loop_gain_change": float(il_change[2]),
        "m_st_change": float(st_change[0]),
        "k_st_change": float(st_change[1]),
        "c_st_change": float(st_change[2]),
    }
