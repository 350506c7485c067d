"""Everything a hybrid test is, decided before it runs.

:func:`plan_hybrid` takes the numerical substructure, the identified model, the
compensator and the rig's limits and returns a :class:`HybridPlan`: the ground
acceleration as played (scaled to the rig's limits if asked), the delay compensation and
the real-time step, the reference solutions, the predicted peaks against the rig's
limits, and the coupled loop's stability (:mod:`forcetune.hybrid.coupled`).  What it
refuses (one line, exit 2): modes of the whole structure far outside the force band, a
record over the rig's limits.  A test predicted unstable is the caller's to refuse
(:attr:`HybridPlan.refused`), since ``--force`` overrides it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.compensator import Coefficients
from forcetune.compensator.drift import DriftRanges, resolve_drift
from forcetune.drive.limits import LimitPeak, refuse_over_limits
from forcetune.errors import InputError
from forcetune.hybrid import reference
from forcetune.hybrid.controller import COMPENSATIONS, Compensation, HybridStep, hybrid_step
from forcetune.hybrid.coupled import CoupledStability, analyse, loop_delay, rig_loop
from forcetune.hybrid.record import DEFAULT_TAIL_S, GroundAcceleration, ground_acceleration
from forcetune.hybrid.reference import Reference, reference_response
from forcetune.hybrid.substructure import NumericalSubstructure
from forcetune.report.gather import is_c2_one
from forcetune.rig import Rig
from forcetune.rig.limits import LIMIT_QUANTITIES, largest_scale
from forcetune.sysid.model import IdentifiedModel

#: A mode is "far" outside the force band beyond this factor of its edges.
FAR_OUTSIDE = 2.0


@dataclass(frozen=True)
class HybridOptions:
    """How a hybrid test is run.

    Attributes
    ----------
    compensation : {"auto", "model", "extrapolation", "off"}
        Delay compensation (:mod:`forcetune.hybrid.prediction`); ``auto``: ``model`` with a
        tuned compensator, ``off`` with ``C2 = 1`` (whose force is not a delayed copy of
        ``f_des`` to compensate).
    delay_s : float, optional
        The force path's delay to compensate, s (default: the compensated loop's own at
        the structure's modes, predicted from the identified models).
    added_delay_s : float
        Of that delay, how much to leave uncompensated, s (a stability sweep).
    scale : float, optional
        Factor on the record's accelerations (default the substructure file's).
    limit_use : float, optional
        Scale the record so that its tightest predicted limit use is this fraction.
    duration_s : float, optional
        Play only the record's first seconds.
    tail_s : float
        Quiet time after the record, s.
    drift : DriftRanges
        The rig drift the coupled loop must stay stable over (tune's defaults).
    """

    compensation: str = "auto"
    delay_s: float | None = None
    added_delay_s: float = 0.0
    scale: float | None = None
    limit_use: float | None = None
    duration_s: float | None = None
    tail_s: float = DEFAULT_TAIL_S
    drift: DriftRanges = field(default_factory=DriftRanges)

    def __post_init__(self) -> None:
        if self.compensation not in ("auto", *COMPENSATIONS):
            raise InputError(
                f"unknown delay compensation {self.compensation!r}; choose auto,"
                f" {', '.join(COMPENSATIONS)}"
            )
        if self.delay_s is not None and not (
            math.isfinite(self.delay_s) and 0 <= self.delay_s <= 0.1
        ):
            raise InputError(f"the delay to compensate must be 0 to 0.1 s, got {self.delay_s!r}")
        if not (math.isfinite(self.added_delay_s) and 0 <= self.added_delay_s <= 0.1):
            raise InputError(f"the added delay must be 0 to 0.1 s, got {self.added_delay_s!r}")
        if self.scale is not None and self.limit_use is not None:
            raise InputError("give either a scale or a limit use, not both")
        if self.limit_use is not None and not (
            math.isfinite(self.limit_use) and 0 < self.limit_use <= 1
        ):
            raise InputError(f"the limit use must be above 0 and at most 1, got {self.limit_use!r}")


@dataclass(frozen=True, eq=False)
class HybridPlan:
    """A hybrid test, decided before it runs.

    Attributes
    ----------
    substructure : NumericalSubstructure
    model : IdentifiedModel
    coefficients : Coefficients
    rig : Rig
    record : GroundAcceleration
        As played (scaled, with its tail).
    step : HybridStep
    stability : CoupledStability
    references : dict of str to Reference
        ``identified``, and ``truth`` when the rig's structure is known (a simulated rig).
    peaks : list of LimitPeak
        Predicted (identified reference) against the rig's limits.
    band_hz : (float, float)
        The force band the compensator was tuned over.
    notes, warnings : list of str
    """

    substructure: NumericalSubstructure
    model: IdentifiedModel
    coefficients: Coefficients
    rig: Rig
    record: GroundAcceleration
    step: HybridStep
    stability: CoupledStability
    references: dict[str, Reference]
    peaks: list[LimitPeak]
    band_hz: tuple[float, float]
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def refused(self) -> bool:
        """Predicted unstable (:attr:`CoupledStability.refused`)."""
        return self.stability.refused

    def summary(self) -> dict[str, Any]:
        """JSON-ready description of the plan."""
        return {
            "substructure": self.substructure.summary(),
            "record": self.record.summary(),
            "band_hz": list(self.band_hz),
            "compensator": {
                "format": self.coefficients.format,
                "designed_delay_s": self.coefficients.delay.get("designed_delay_s"),
                "c2_one": is_c2_one(self.coefficients),
            },
            "compensation": self.step.to_dict()["compensation"],
            "physical_identified": dict(
                zip(("m_st", "c_st", "k_st"), self.step.physical, strict=True)
            ),
            "whole_modes_hz": self.stability.modes_hz,
            "stability": self.stability.to_dict(),
            "limits": [p.to_dict() for p in self.peaks],
            "notes": list(self.notes),
            "warnings": list(self.warnings),
        }


def force_band(model: IdentifiedModel, coefficients: Coefficients) -> tuple[float, float]:
    """The band the compensator was tuned over (its design record), else the model's."""
    band = (coefficients.model.get("design") or {}).get("band_hz")
    if band and len(band) == 2:
        return float(band[0]), float(band[1])
    return tuple(float(v) for v in model.structure.band_hz)


def check_modes(modes_hz: np.ndarray, band: tuple[float, float], source: str) -> list[str]:
    """Refuse modes far outside the force band; warn of those just outside it.

    Raises
    ------
    InputError
        A mode below ``band[0] / FAR_OUTSIDE`` or above ``FAR_OUTSIDE band[1]``.
    """
    lo, hi = band
    warnings = []
    for j, f in enumerate(modes_hz, 1):
        if f > FAR_OUTSIDE * hi or f < lo / FAR_OUTSIDE:
            where = "above" if f > hi else "below"
            raise InputError(
                f"{source}: mode {j} of the whole structure is at {f:.4g} Hz, far {where} the"
                f" force band {lo:g}-{hi:g} Hz the compensator tracks (beyond a factor"
                f" {FAR_OUTSIDE:g}); the test cannot apply its interface force (condense or"
                " change the numerical model, or tune over a band that holds its modes)"
            )
        if not lo <= f <= hi:
            warnings.append(
                f"mode {j} of the whole structure ({f:.4g} Hz) lies outside the force band"
                f" {lo:g}-{hi:g} Hz: its share of the interface force is tracked less well"
            )
    return warnings


def predicted_peaks(reference: Reference, rig: Rig, k_lc: float, fs: float) -> list[LimitPeak]:
    """The piston's motion and the force the test needs, against the rig's limits.

    ``x_p = x_st + f / k_lc`` (the spring's stretch) and ``f`` from the reference with the
    physical DOF as identified; velocity and acceleration by central differences (the
    record is far below the sample rate, and the structure is still moving when the run
    ends, which a spectral derivative would take for a jump).
    """
    x_st = reference.displacement[:, 0]
    f = reference.interface_force
    x_p = x_st + f / k_lc
    limits = rig.limits.given()
    dt = 1.0 / fs
    series = {
        ("stroke", "x_p"): x_p,
        ("force", "f"): f,
    }
    if "velocity" in limits or "acceleration" in limits:
        v = np.gradient(x_p, dt)
        series["velocity", "x_p"] = v
        series["acceleration", "x_p"] = np.gradient(v, dt)
    out = []
    for (quantity, name), x in series.items():
        if quantity not in limits:
            continue
        i = int(np.argmax(np.abs(x)))
        unit = LIMIT_QUANTITIES[quantity].unit
        out.append(LimitPeak(quantity, name, float(abs(x[i])), float(limits[quantity]), unit,
                             i * dt, 0.0, True))  # fmt: skip
    return out


def plan_hybrid(
    substructure: NumericalSubstructure,
    model: IdentifiedModel,
    coefficients: Coefficients,
    rig: Rig,
    options: HybridOptions | None = None,
    *,
    truth: tuple[float, float, float] | None = None,
) -> HybridPlan:
    """Decide a hybrid test.

    Parameters
    ----------
    substructure : NumericalSubstructure
    model : IdentifiedModel
        The identified rig: the physical DOF as identified, ``k_lc``, the inner loop.
    coefficients : Coefficients
        The compensator the test runs; its rate must be the rig's outer rate.
    rig : Rig
        The rig's limits, outer and inner rates and valve (and, on the simulator, its
        true structure: ``truth``).
    options : HybridOptions, optional
    truth : (float, float, float), optional
        The physical DOF's true ``m_st, c_st, k_st`` (a simulated rig), for the second
        reference.

    Raises
    ------
    InputError
        Rates that differ, modes far outside the force band, a record over the rig's
        limits (naming the largest scale that passes), bad options.
    """
    options = options or HybridOptions()
    fs = rig.controller.outer_rate_hz
    if abs(coefficients.sample_rate_hz - fs) > 1e-9 * fs:
        raise InputError(
            f"the coefficients run at {coefficients.sample_rate_hz:g} Hz but rig {rig.name}"
            f" runs its outer loop at {fs:g} Hz"
        )
    s = model.structure
    physical = (s.m_st, s.c_st, s.k_st)
    whole = substructure.whole(*physical)
    modes, _ = whole.modes()
    band = force_band(model, coefficients)
    warnings = check_modes(modes, band, substructure.source)
    notes: list[str] = []
    record = ground_acceleration(
        substructure.ground_motion, fs, scale=options.scale, duration_s=options.duration_s,
        tail_s=options.tail_s,
    )  # fmt: skip
    ident = reference_response(whole, record.a_g, fs, physical=physical, label="identified")
    peaks = predicted_peaks(ident, rig, model.compliance.k_lc, fs)
    if options.limit_use is not None:
        factor = options.limit_use * largest_scale((p.value, p.limit) for p in peaks)
        record = record.scaled(factor)
        ident = reference_response(whole, record.a_g, fs, physical=physical, label="identified")
        peaks = predicted_peaks(ident, rig, model.compliance.k_lc, fs)
        notes.append(
            f"record scaled by {factor:.4g} (to {record.scale:.4g} of the file's accelerations,"
            f" PGA {record.peak / 9.80665:.3g} g) so that its tightest predicted limit is"
            f" {100 * options.limit_use:g} % used"
        )
    refuse_over_limits(peaks, "the record", peak=record.peak, peak_unit="m/s^2",
                       peak_name="peak ground acceleration", scale=record.scale,
                       scaled="the record")  # fmt: skip
    references = {"identified": ident}
    if truth is not None:
        references.update(reference.references(substructure, record.a_g, fs, {"truth": truth}))
    method = options.compensation
    c2 = is_c2_one(coefficients)
    if method == "auto":
        method = "off" if c2 else "model"
        if c2:
            notes.append("C2 = 1: no delay compensation (its force is not a delayed copy of f_des)")
    _, f_path = rig_loop(model, coefficients)
    delay = options.delay_s if options.delay_s is not None else loop_delay(f_path, modes, fs)
    designed = coefficients.delay.get("designed_delay_s")
    if options.delay_s is None and method != "off" and designed is not None:
        notes.append(
            f"delay compensated: {1e3 * delay:.4g} ms, the compensated loop's own delay at the"
            f" structure's modes (predicted from the identified models; designed delay"
            f" {1e3 * designed:.4g} ms)"
        )
    compensation = Compensation(method, max(delay, 0.0), options.added_delay_s)
    step = hybrid_step(substructure, physical, s.m_st, 1.0 / fs, compensation)
    drift = resolve_drift(
        options.drift, rig.controller.inner_rate_hz, rig.servovalve.bandwidth_hz, rig.name,
        (model.inner_loop_dynamic.params if model.inner_loop_dynamic else {}), band[1],
    )  # fmt: skip
    stability = analyse(step, model, coefficients, drift)
    if stability.stable and stability.stable_within_ranges and not stability.stable_within_factor:
        warnings.append(
            f"the coupled loop is unstable at a corner of {drift.stability_factor:g} times the"
            " drift ranges (stable within them)"
        )
    if stability.rig_unstable_corners:
        warnings.append(stability.rig_unstable_text())
    return HybridPlan(
        substructure=substructure,
        model=model,
        coefficients=coefficients,
        rig=rig,
        record=record,
        step=step,
        stability=stability,
        references=references,
        peaks=peaks,
        band_hz=band,
        notes=notes,
        warnings=warnings,
    )
