"""Monte Carlo of a fixed compensator over rigs the identification could have missed.

Two kinds of difference between the rig and the model a compensator was designed from:

1. what the identification knows it does not know: the joint covariance of
   ``(tau_s, m_st, c_st, k_st, k_lc)`` (:mod:`forcetune.compensator.uncertainty`);
2. what no log of today shows: the rig changing between runs.  A servovalve's bandwidth
   moves with oil temperature and supply pressure (+-10 %), the transport delay of a
   digital controller by a sample (+-1 inner sample), the loop gain with the valve's flow
   gain (+-3 %).  :class:`RigVariation` holds these ranges.

The second kind acts *inside* the inner loop, not on its output: with ``IL`` the measured
(unity-feedback) position loop, its open loop is ``L = IL / (1 - IL)``, and a rig that
differs is

    L' = (1 + g) V(s) exp(-s dtau) L,    IL' = L' / (1 + L'),
    V(s) = (1 + s / w_v) / (1 + s / ((1 + dv) w_v))

for a valve of bandwidth ``w_v`` (the rig file's, when one is given).  This reproduces the
simulator's own inner loop with the valve bandwidth, transport delay and gain changed to
within 1-6 % of the change on the bundled rigs (``tests/test_equaliser.py``), without
needing the rig's hydraulics.  Each draw combines both kinds; its tracking is computed
from the measured FRF so changed, and its closed-loop stability from a discrete model of
the same change applied to the inner-loop model (so that a design stable on the nominal
model is judged on that model's family, not on a pure delay).  The corners of the
variation ranges are checked for stability as well as the random draws.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.compensator.prediction import Spec, force_ratio, spec_use
from forcetune.compensator.predictor import CompensatorDesign
from forcetune.compensator.stability import closed_loop_poles, rig_plant
from forcetune.compensator.uncertainty import RigEnsemble
from forcetune.errors import InputError
from forcetune.sysid.model import InnerLoopModel

#: The robustness check's spec is the tracking spec widened this many times (the
#: +-2 % spec becomes +-5 %).
ROBUST_SPEC_FACTOR = 2.5


@dataclass(frozen=True)
class RigVariation:
    """Ranges of rig changes the identified model cannot see (uniform, +- each).

    Attributes
    ----------
    valve_bandwidth : float
        Relative change of the servovalve bandwidth (0.10: +-10 %).
    transport_delay_s : float
        Change of the transport delay inside the inner loop, s (one inner sample).
    loop_gain : float
        Relative change of the inner loop's gain (0.03: +-3 %).
    valve_hz : float
        Valve bandwidth the change is applied to, Hz.
    valve_source : str
        Where ``valve_hz`` came from (for people).
    """

    valve_bandwidth: float = 0.10
    transport_delay_s: float = 1.0 / 4096.0
    loop_gain: float = 0.03
    valve_hz: float = 80.0
    valve_source: str = "assumed"

    def __post_init__(self) -> None:
        for name in ("valve_bandwidth", "transport_delay_s", "loop_gain"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"rig variation {name} must be non-negative, got {v!r}")
        if self.valve_bandwidth >= 1 or self.loop_gain >= 1:
            raise InputError(
                "rig variations of the valve bandwidth and loop gain must be below 100 %"
            )
        if self.transport_delay_s > 0.01:
            raise InputError(
                f"a transport delay variation of {self.transport_delay_s:g} s is not a rig"
                " changing between runs (at most 10 ms)"
            )
        if not (math.isfinite(self.valve_hz) and self.valve_hz > 0):
            raise InputError(f"valve bandwidth must be positive, got {self.valve_hz!r} Hz")

    @property
    def none(self) -> bool:
        """All ranges are zero."""
        return not (self.valve_bandwidth or self.transport_delay_s or self.loop_gain)

    def draw(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` draws of ``(dv, dtau, g)``, shape (n, 3)."""
        scale = np.array([self.valve_bandwidth, self.transport_delay_s, self.loop_gain])
        return rng.uniform(-1.0, 1.0, (n, 3)) * scale

    def corners(self) -> np.ndarray:
        """The ``2^3`` corners of the ranges, shape (8, 3)."""
        scale = np.array([self.valve_bandwidth, self.transport_delay_s, self.loop_gain])
        return np.array(list(itertools.product((-1.0, 1.0), repeat=3))) * scale

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "valve_bandwidth": self.valve_bandwidth,
            "transport_delay_s": self.transport_delay_s,
            "loop_gain": self.loop_gain,
            "valve_hz": self.valve_hz,
            "valve_source": self.valve_source,
        }


def vary_inner_loop(
    inner_loop: np.ndarray, f_hz: np.ndarray, valve_hz: float, changes: np.ndarray
) -> np.ndarray:
    """The inner-loop FRF of rigs changed by ``changes`` (see the module docstring).

    Parameters
    ----------
    inner_loop : ndarray of complex, shape (..., L)
        ``IL`` at ``f_hz`` (one FRF, or one per draw).
    f_hz : ndarray, shape (L,)
    valve_hz : float
    changes : ndarray, shape (D, 3)
        ``(dv, dtau, g)`` per draw.

    Returns
    -------
    ndarray of complex, shape (D, L)
    """
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)[None, :]
    dv, dtau, g = (changes[:, i : i + 1] for i in range(3))
    w_v = 2 * math.pi * valve_hz
    with np.errstate(divide="ignore", invalid="ignore"):
        loop = inner_loop / (1.0 - inner_loop)
        loop = loop * (1 + g) * (1 + s / w_v) / (1 + s / ((1 + dv) * w_v)) * np.exp(-s * dtau)
        out = loop / (1.0 + loop)
    # Where IL is exactly 1 (DC) the loop is infinite and the changed loop is 1 too.
    return np.where(np.isfinite(out), out, 1.0)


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
        Fraction of draws whose closed loop with the compensator is stable.
    variation : RigVariation or None
        The rig changes drawn on top of the covariance (None: covariance only).
    robust_spec : Spec
        The spec of :attr:`within_fraction`.
    robust_ratio : ndarray, shape (draws,)
        Fraction of ``robust_spec`` used by each draw.
    corners_stable : bool or None
        All corners of the variation ranges stable (None without variation).
    unstable : list of dict
        Up to five unstable draws or corners, with their parameters.
    sensitivity : dict of str to dict
        Each rig change alone at either end of its range, on the nominal rig: the largest
        ``| |f/f_des| - 1 |`` and phase error it causes and where (``valve_bandwidth``,
        ``transport_delay``, ``loop_gain``).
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
    variation: RigVariation | None = None
    robust_spec: Spec = field(default_factory=lambda: Spec(0.05, 7.5))
    robust_ratio: np.ndarray = field(default_factory=lambda: np.zeros(0))
    corners_stable: bool | None = None
    unstable: list[dict[str, float]] = field(default_factory=list)
    sensitivity: dict[str, dict[str, float]] = field(default_factory=dict)

    @property
    def within_fraction(self) -> float:
        """Fraction of draws that are stable and within :attr:`robust_spec`."""
        if self.robust_ratio.size == 0:
            return float("nan")
        return float(np.mean(self.robust_ratio <= 1.0))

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
            "rig_variation": None if self.variation is None else self.variation.to_dict(),
            "robust_spec": {
                "magnitude": self.robust_spec.magnitude,
                "phase_deg": self.robust_spec.phase_deg,
            },
            "within_robust_spec_fraction": self.within_fraction,
            "corners_stable": self.corners_stable,
            "unstable": list(self.unstable),
            "sensitivity": dict(self.sensitivity),
        }

    def dominant(self) -> tuple[str, dict[str, float]] | None:
        """The rig change that moves the force most on its own (None without variation)."""
        if not self.sensitivity:
            return None
        name = max(self.sensitivity, key=lambda k: self.sensitivity[k]["spec_use"])
        return name, self.sensitivity[name]


def monte_carlo(
    design: CompensatorDesign,
    plant_inner_loop: InnerLoopModel,
    ensemble: RigEnsemble,
    designed_delay_s: float,
    spec: Spec | None = None,
    variation: RigVariation | None = None,
    robust_spec: Spec | None = None,
    pure_delay_tau_s: float | None = None,
    inner_loop_measured: np.ndarray | None = None,
) -> MonteCarlo:
    """Predicted tracking and stability of ``design`` on the drawn rigs.

    Parameters
    ----------
    design : CompensatorDesign
    plant_inner_loop : InnerLoopModel
        Model of the rig's inner loop for the stability check (the best one identified);
        each draw moves its delay by the drawn deviation of the pure-delay fit.
    ensemble : RigEnsemble
        Rigs drawn from the model covariance, at the lines of the prediction.
    designed_delay_s : float
    spec : Spec, optional
        Tracking spec of ``spec_ratio`` (default +-2 %, +-3 deg).
    variation : RigVariation, optional
        Rig changes drawn on top (seeded by the ensemble's seed).
    robust_spec : Spec, optional
        Spec of the robustness fraction (default :data:`ROBUST_SPEC_FACTOR` times ``spec``).
    pure_delay_tau_s : float, optional
        The pure-delay fit's delay the ensemble's delays deviate from (default the plant
        model's).
    inner_loop_measured : ndarray of complex, optional
        The measured FRF at the ensemble's lines, for the one-at-a-time sensitivities
        (default the plant model's response).
    """
    spec = spec or Spec()
    robust_spec = robust_spec or Spec(
        ROBUST_SPEC_FACTOR * spec.magnitude, ROBUST_SPEC_FACTOR * spec.phase_deg
    )
    if variation is not None and variation.none:
        variation = None
    f_hz = ensemble.f_hz
    w = 2 * np.pi * f_hz
    g_r, g_y = design.response(f_hz)
    n = ensemble.size
    il_nominal = (
        plant_inner_loop.response(f_hz) if inner_loop_measured is None else inner_loop_measured
    )
    rng = np.random.default_rng([ensemble.seed, 11])
    changes = variation.draw(n, rng) if variation is not None else np.zeros((n, 3))
    il = ensemble.inner_loop
    if variation is not None:
        il = vary_inner_loop(il, f_hz, variation.valve_hz, changes)
    ratio = force_ratio(g_r[None, :], g_y[None, :], ensemble.compliance, ensemble.k_lc, il)
    rel = ratio * np.exp(1j * w[None, :] * designed_delay_s)
    mag = np.abs(ratio)
    phase = np.degrees(np.angle(rel))
    tau_ref = plant_inner_loop.tau_s if pure_delay_tau_s is None else pure_delay_tau_s
    valve_hz = variation.valve_hz if variation is not None else 1.0
    stable = np.zeros(n, dtype=bool)
    unstable: list[dict[str, float]] = []
    filters_ok = design.is_stable()

    def check(theta: np.ndarray, change: np.ndarray) -> bool:
        t, mm, cc, kk, kl = theta
        model = _with_delay(plant_inner_loop, plant_inner_loop.tau_s + (t - tau_ref))
        plant = rig_plant(
            mm,
            cc,
            kk,
            kl,
            model,
            design.sample_rate_hz,
            design.delay.method,
            max(design.delay.order, 1),
            valve_hz,
            change,
        )
        poles = closed_loop_poles(design.g_y, plant)
        return bool(poles.size == 0 or np.max(np.abs(poles)) < 1.0)

    if filters_ok:
        for i, theta in enumerate(ensemble.parameters):
            stable[i] = check(theta, changes[i])
            if not stable[i] and len(unstable) < 5:
                unstable.append(_describe(theta, changes[i], "draw"))
    corners_stable = None
    if variation is not None:
        nominal = ensemble.nominal
        corners_stable = filters_ok
        for change in variation.corners():
            if filters_ok and not check(nominal, change):
                corners_stable = False
                if len(unstable) < 5:
                    unstable.append(_describe(nominal, change, "corner"))
    robust = spec_use(f_hz, ratio, designed_delay_s, robust_spec).max(axis=1)
    robust = np.where(stable, robust, np.inf)
    sensitivity = {}
    if variation is not None:
        sensitivity = _sensitivity(
            design, ensemble, il_nominal, variation, designed_delay_s, robust_spec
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
        stable_fraction=float(np.mean(stable)) if filters_ok else 0.0,
        variation=variation,
        robust_spec=robust_spec,
        robust_ratio=robust,
        corners_stable=corners_stable,
        unstable=unstable,
        sensitivity=sensitivity,
    )


#: The rig changes, in the order of :meth:`RigVariation.draw`'s columns.
CHANGES = ("valve_bandwidth", "transport_delay", "loop_gain")


def _sensitivity(design, ensemble, il_nominal, variation, designed_delay_s, robust_spec):
    """Each change alone at both ends of its range, on the nominal rig's measured FRF."""
    f_hz = ensemble.f_hz
    g_r, g_y = design.response(f_hz)
    scale = [variation.valve_bandwidth, variation.transport_delay_s, variation.loop_gain]
    out = {}
    for i, name in enumerate(CHANGES):
        if not scale[i]:
            continue
        changes = np.zeros((2, 3))
        changes[:, i] = [-scale[i], scale[i]]
        il = vary_inner_loop(il_nominal[None, :], f_hz, variation.valve_hz, changes)
        ratio = force_ratio(
            g_r[None, :], g_y[None, :], ensemble.nominal_compliance, ensemble.nominal[4], il
        )
        use = spec_use(f_hz, ratio, designed_delay_s, robust_spec)
        k = np.unravel_index(int(np.argmax(use)), use.shape)
        rel = ratio * np.exp(2j * np.pi * f_hz * designed_delay_s)
        out[name] = {
            "range": float(scale[i]),
            "spec_use": float(use[k]),
            "at_hz": float(f_hz[k[1]]),
            "sign": float(np.sign(changes[k[0], i])),
            "magnitude_error_max": float(np.max(np.abs(np.abs(ratio) - 1.0))),
            "phase_error_max_deg": float(np.degrees(np.max(np.abs(np.angle(rel))))),
        }
    return out


def _with_delay(model: InnerLoopModel, tau_s: float) -> InnerLoopModel:
    return dataclasses.replace(model, tau_s=max(float(tau_s), 0.0))


def _describe(theta: np.ndarray, change: np.ndarray, kind: str) -> dict[str, float]:
    t, m, c, k, kl = (float(v) for v in theta)
    return {
        "kind": kind,
        "tau_s": t,
        "m_st": m,
        "c_st": c,
        "k_st": k,
        "k_lc": kl,
        "valve_bandwidth_change": float(change[0]),
        "transport_delay_change_s": float(change[1]),
        "loop_gain_change": float(change[2]),
    }
