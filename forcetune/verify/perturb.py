"""Rigs drawn around a nominal one: how robust is a compensator to what was not identified?

Each parameter is scaled by a factor drawn uniformly from ``[1 - r, 1 + r]`` (``r`` its
range, a fraction), independently and from one seeded generator, so the same seed and
ranges give the same rigs.  The parameters, named after the physics:

=========================== =============================== ===============
name                        what                            default range
=========================== =============================== ===============
``m_st``                    structure mass                  0.03
``k_st``                    structure stiffness             0.03
``c_st``                    structure damping               0.5
``valve_bandwidth``         servovalve spool bandwidth      0.1
``k_lc``                    added-compliance stiffness      0 (not varied)
``loop_gain``               the position controller's gains 0 (not varied)
                            (``kp``, ``ki``, ``kd`` together)
``transport_delay_samples`` the controller's transport      0 (not varied)
                            delay, in inner samples
=========================== =============================== ===============

``k_lc`` is identified directly from ``f / (x_p - x_st)`` to a fraction of a percent, so it
is not varied unless asked.  The transport delay is a whole number of inner samples: its
range is in samples, not a fraction, and each rig adds a draw from ``[-r, r]`` rounded to
the nearest sample (drawn from a generator of its own, so that the other parameters' draws
do not depend on whether it is varied).  With ``loop_gain`` and ``transport_delay_samples``
the ensemble covers tune's drift ranges (:mod:`forcetune.compensator.drift`) on the
simulator's own rig.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.compensator.prediction import TrackingError
from forcetune.errors import InputError
from forcetune.rig import Rig
from forcetune.sysid.model import FRF
from forcetune.verify.check import ForceRun

#: Most perturbed rigs one verification runs: a pass fraction to about +-1.6 % (the
#: binomial standard error at 50 %), each rig one simulated run of the multisine, so
#: the ensemble stays a matter of minutes; a larger count is refused before any run.
MAX_PERTURBED_RIGS = 1000

#: Default ranges (fractions of the nominal value).
DEFAULT_RANGES = {"m_st": 0.03, "k_st": 0.03, "c_st": 0.5, "valve_bandwidth": 0.1, "k_lc": 0.0}
#: Parameters drawn apart from the factors above: the controller's loop gain (a fraction)
#: and its transport delay (inner samples, added).
CONTROLLER_RANGES = {"loop_gain": 0.0, "transport_delay_samples": 0.0}
#: The most inner samples of transport delay a perturbation may add or remove.
MAX_DELAY_SAMPLES = 64

_WHERE = {
    "m_st": ("structure", "m_st"),
    "k_st": ("structure", "k_st"),
    "c_st": ("structure", "c_st"),
    "valve_bandwidth": ("servovalve", "bandwidth_hz"),
    "k_lc": ("compliance", "k_lc"),
}


def parse_ranges(items: Mapping[str, float] | list[str] | None) -> dict[str, float]:
    """Ranges from ``{"m_st": 0.05}`` or ``["m_st=0.05", "c_st=0.3"]``, over the defaults.

    Raises
    ------
    InputError
        Unknown parameter, unreadable item, or a range outside ``[0, 1)``.
    """
    ranges = {**DEFAULT_RANGES, **CONTROLLER_RANGES}
    if not items:
        return ranges
    if isinstance(items, Mapping):
        pairs = list(items.items())
    else:
        pairs = []
        for item in items:
            name, sep, value = str(item).partition("=")
            if not sep:
                raise InputError(
                    f"perturbation range {item!r} is not NAME=FRACTION (e.g. m_st=0.03)"
                )
            try:
                pairs.append((name.strip(), float(value)))
            except ValueError:
                raise InputError(
                    f"perturbation range {item!r}: {value!r} is not a number"
                ) from None
    for name, value in pairs:
        if name not in ranges:
            raise InputError(
                f"unknown perturbation parameter {name!r}; choose {', '.join(ranges)}"
            )
        value = float(value)
        if name == "transport_delay_samples":
            if not (math.isfinite(value) and 0.0 <= value <= MAX_DELAY_SAMPLES):
                raise InputError(
                    "perturbation range of transport_delay_samples must be between 0 and"
                    f" {MAX_DELAY_SAMPLES} inner samples, got {value!r}"
                )
        elif not (math.isfinite(value) and 0.0 <= value < 1.0):
            raise InputError(
                f"perturbation range of {name} must be a fraction in [0, 1), got {value!r}"
            )
        ranges[name] = value
    return ranges


@dataclass(frozen=True)
class PerturbedRig:
    """One rig of the ensemble.

    Attributes
    ----------
    rig : Rig
    factors : dict of str to float
        Scale of each parameter against the nominal rig.
    """

    rig: Rig
    factors: dict[str, float] = field(default_factory=dict)


def check_count(n: int) -> None:
    """Refuse a number of perturbed rigs that is negative, fractional or over the cap.

    Raises
    ------
    InputError
        Naming :data:`MAX_PERTURBED_RIGS` and why it is there.
    """
    if int(n) != n or n < 0:
        raise InputError(
            f"the number of perturbed rigs must be a non-negative whole number, got {n!r}"
        )
    if n > MAX_PERTURBED_RIGS:
        raise InputError(
            f"{n} perturbed rigs is more than {MAX_PERTURBED_RIGS}, the most one verification"
            " runs (each is a simulated run; 1000 give the pass fraction to +-1.6 %)"
        )


def perturbed_rigs(
    rig: Rig, n: int, seed: int = 0, ranges: Mapping[str, float] | None = None
) -> list[PerturbedRig]:
    """``n`` rigs with parameters drawn uniformly within ``ranges`` around ``rig``'s.

    Parameters
    ----------
    rig : Rig
        The nominal rig.
    n : int
        Number of rigs.
    seed : int
        Seed of the draws.
    ranges : mapping, optional
        Range of each parameter (fraction); default :data:`DEFAULT_RANGES`.

    Returns
    -------
    list of PerturbedRig
        Named ``<rig>~<i>``.
    """
    check_count(n)
    ranges = parse_ranges(ranges)
    names = list(DEFAULT_RANGES)  # fixed draw order: the same seed gives the same rigs
    rng = np.random.default_rng(seed)
    controller_rng = np.random.default_rng([seed, 7])
    out = []
    for i in range(n):
        u = rng.uniform(-1.0, 1.0, size=len(names))
        factors = {name: 1.0 + ranges[name] * u[j] for j, name in enumerate(names)}
        parts = {}
        for name, (part, attr) in _WHERE.items():
            obj = parts.get(part, getattr(rig, part))
            parts[part] = dataclasses.replace(obj, **{attr: getattr(obj, attr) * factors[name]})
        g, d = controller_rng.uniform(-1.0, 1.0, size=2)
        gain = 1.0 + ranges["loop_gain"] * g
        shift = round(float(ranges["transport_delay_samples"] * d))
        if gain != 1.0 or shift:
            ctl = rig.controller
            parts["controller"] = dataclasses.replace(
                ctl, kp=ctl.kp * gain, ki=ctl.ki * gain, kd=ctl.kd * gain,
                transport_delay_samples=max(ctl.transport_delay_samples + shift, 0),
            )  # fmt: skip
            if ranges["loop_gain"] > 0:
                factors["loop_gain"] = gain
            if ranges["transport_delay_samples"] > 0:
                factors["transport_delay_samples"] = float(shift)
        new = dataclasses.replace(
            rig,
            name=f"{rig.name}~{i + 1}",
            description=f"{rig.name} with "
            + ", ".join(
                f"transport delay {v:+.0f} samples" if k == "transport_delay_samples"
                else f"{k} x{v:.4f}"
                for k, v in factors.items() if ranges[k] > 0
            ),
            source=None,
            text=None,
            **parts,
        )
        out.append(PerturbedRig(new, {k: v for k, v in factors.items() if ranges[k] > 0}))
    return out


@dataclass(frozen=True)
class PerturbedRun:
    """What was measured on one perturbed rig (its log is not kept: 200 rigs' logs of
    the default 146 s multisine would be 1.6 GB).

    Attributes
    ----------
    name : str
    frf : FRF, optional
        ``f/f_des`` at the lines of the band.
    tracking : TrackingError, optional
        ``frf`` scored against the spec.
    failure : str, optional
        Why the run fails whatever it measured (instability, interlock, limit events,
        unusable log, or the reason its work item failed).
    notes : tuple of str
    """

    name: str
    frf: FRF | None = None
    tracking: TrackingError | None = None
    failure: str | None = None
    notes: tuple[str, ...] = ()

    @classmethod
    def of(cls, run: ForceRun) -> PerturbedRun:
        """The measurement of a force run, without its simulation."""
        return cls(run.name, run.frf, run.tracking, run.failure, run.notes)


#: Percentiles of the worst-case errors reported over the ensemble.
PERCENTILES = (50, 95)


@dataclass(frozen=True, eq=False)
class EnsembleCheck:
    """The compensated multisine check repeated on perturbed rigs.

    Attributes
    ----------
    rigs : list of PerturbedRig
    runs : list of PerturbedRun
        One measured multisine run per rig.
    seed : int
    ranges : dict of str to float
    pass_rule : float, optional
        Fraction of the rigs that must pass for the verification to pass (None: the
        ensemble is reported, not judged).
    """

    rigs: list[PerturbedRig]
    runs: list[PerturbedRun]
    seed: int
    ranges: dict[str, float]
    pass_rule: float | None = None

    @property
    def n(self) -> int:
        return len(self.runs)

    def _of(self, attr: str) -> np.ndarray:
        return np.array(
            [getattr(r.tracking, attr) if r.tracking else np.nan for r in self.runs], dtype=float
        )

    @property
    def worst_magnitude_error(self) -> np.ndarray:
        """``max | |f/f_des| - 1 |`` over the band, per rig (NaN: not measured)."""
        lo, hi = self._of("magnitude_min"), self._of("magnitude_max")
        return np.maximum(np.abs(lo - 1), np.abs(hi - 1))

    @property
    def worst_phase_error_deg(self) -> np.ndarray:
        """Largest phase error against the designed delay, per rig, degrees."""
        return self._of("phase_error_max_deg")

    @property
    def spec_ratio(self) -> np.ndarray:
        """Fraction of the spec used, per rig."""
        return self._of("spec_ratio")

    @property
    def passed_each(self) -> np.ndarray:
        """Whether each rig met the spec, stable and without a limit event."""
        return np.array(
            [r.failure is None and r.tracking is not None and r.tracking.spec_ratio <= 1.0
             for r in self.runs],
            dtype=bool,
        )  # fmt: skip

    @property
    def pass_fraction(self) -> float:
        return float(np.mean(self.passed_each)) if self.n else float("nan")

    @property
    def passed(self) -> bool | None:
        """The pass rule's verdict (None without a rule)."""
        if self.pass_rule is None:
            return None
        return self.pass_fraction >= self.pass_rule

    def to_dict(self) -> dict[str, Any]:
        """The ``perturb`` entry of the verify result."""

        def pct(x: np.ndarray) -> dict[str, float]:
            ok = x[np.isfinite(x)]
            return {str(p): float(np.percentile(ok, p)) if ok.size else None for p in PERCENTILES}

        mag, ph = self.worst_magnitude_error, self.worst_phase_error_deg
        return {
            "n": self.n,
            "seed": self.seed,
            "ranges": dict(self.ranges),
            "distribution": "uniform within +-range (fraction of the nominal value)",
            "pass_rule": self.pass_rule,
            "pass": self.passed,
            "passed": int(self.passed_each.sum()),
            "pass_fraction": self.pass_fraction,
            "worst_magnitude_error": mag,
            "worst_phase_error_deg": ph,
            "spec_ratio": self.spec_ratio,
            "percentiles": pct(mag),
            "phase_percentiles_deg": pct(ph),
            "rigs": [
                {
                    "name": pr.rig.name,
                    "factors": pr.factors,
                    "pass": bool(ok),
                    "failure": run.failure,
                }
                for pr, run, ok in zip(self.rigs, self.runs, self.passed_each, strict=True)
            ],
        }
