"""Drift of the identified rig across a campaign, and when the compensator needs re-tuning.

The trends are those of ``f_n``, ``zeta``, ``k_st``, ``m_st``, ``k_lc`` and the inner-loop
delay ``tau_s`` (the pure-delay fit of ``x_p/x_cmd`` over the band), each identification
run's value with its standard deviation.  Each run is compared with a **reference**: the
model the compensator in force was designed from (recorded in its coefficient file), or,
where the file records none or no compensator is registered yet, the first identification
run under it.  A change counts when it exceeds its threshold by ``coverage`` standard
deviations of the change (the run's and the reference's uncertainty together: a change
within the noise is not a change); the run where it first does is **flagged**, with
"re-tune before the next force run", the force run that follows and any force run that ran
while it stood.

The thresholds (:class:`~forcetune.campaign.config.DriftRules`) are relative ones stated
in ``campaign.toml`` for the structure and ``k_lc``, and for the inner-loop delay by default
the compensator's **robustness range**: the drift ``tune`` designs for (valve bandwidth
+-10 %, transport delay +-1 inner sample, loop gain +-3 %;
:class:`forcetune.compensator.drift.DriftRanges`, read from the coefficient file's recorded
design where it is there) applied to the reference's inner-loop model at the corners of the
ranges (:func:`forcetune.compensator.drift.vary_inner_loop`), as the
largest change of the delay identification would then report
(:func:`delay_range`).  On the paper rig that is +-0.29 ms, set by the loop gain (a 3 %
lower gain is 0.17 ms more delay); one more sample of transport delay is only 0.04 ms of
it, because the loop's delay is mostly its own lag.

**Predicted tracking.**  On every identification run under a compensator, its tracking is
predicted from that run's model, independently of the design code: ``G_r`` and ``G_y`` of
the coefficient file at the measured lines of the compensator's band, the run's
*measured* inner-loop FRF, its identified structure and ``k_lc``, through
:func:`forcetune.compensator.prediction.force_ratio`, scored by
:func:`~forcetune.compensator.prediction.tracking_error` against the designed delay and
the spec it was designed for.  A prediction beyond the spec is flagged like a parameter.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.campaign.config import PARAMETERS, DriftRules
from forcetune.compensator import Coefficients
from forcetune.compensator.drift import DriftRanges, resolve_drift, vary_inner_loop
from forcetune.compensator.prediction import (
    Spec,
    TrackingError,
    force_ratio,
    ls_phase_delay,
    tracking_error,
)
from forcetune.sysid.model import FRF, InnerLoopModel, StructureModel

DRIFT_FORMAT = "forcetune.campaign_drift/1"
TRACKING = "tracking"

#: Spacing of the lines :func:`delay_range` evaluates the inner loop at, Hz.
DELAY_LINE_SPACING_HZ = 0.125
#: Default inner rate, when neither the coefficient file nor the rig says, Hz.
DEFAULT_INNER_RATE_HZ = 4096.0


# -- inputs ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Estimate:
    """A value with its standard deviation."""

    value: float
    std: float


def estimates(model: dict[str, Any]) -> dict[str, Estimate]:
    """The followed parameters of a model (``forcetune.model/1`` or the summary a
    coefficient file records); a parameter the model lacks is left out."""
    st = model.get("structure") or {}
    il = model.get("inner_loop") or {}
    lc = model.get("compliance") or {}
    where = {
        "f_n": (st, "f_n_hz", "f_n_hz_std"),
        "zeta": (st, "zeta", "zeta_std"),
        "k_st": (st, "k_st", "k_st_std"),
        "m_st": (st, "m_st", "m_st_std"),
        "k_lc": (lc, "k_lc", "k_lc_std"),
        "tau_s": (il, "tau_s", "tau_std_s"),
    }
    out = {}
    for name, (d, key, key_std) in where.items():
        v, s = d.get(key), d.get(key_std)
        if isinstance(v, (int, float)) and math.isfinite(v):
            std = float(s) if isinstance(s, (int, float)) and math.isfinite(s) else 0.0
            out[name] = Estimate(float(v), std)
    return out


@dataclass(frozen=True)
class IdentifiedRun:
    """An identification run, in campaign order.

    Attributes
    ----------
    run_id : str
    number : int
        Its place in the campaign (1 = first run in time).
    time_ns : int
    compensator : str or None
        Id of the compensator in force for it.
    model : dict
        Its identified model (``forcetune.model/1``, with the measured FRFs).
    """

    run_id: str
    number: int
    time_ns: int
    compensator: str | None
    model: dict[str, Any]


@dataclass(frozen=True)
class ForceRunRef:
    """A force run, in campaign order (for the advice and the predictions)."""

    run_id: str
    number: int
    time_ns: int
    compensator: str | None


@dataclass(frozen=True)
class RigHint:
    """What the logs say of the rig, for the default rig variation.

    Attributes
    ----------
    inner_rate_hz : float, optional
        The inner controller's rate (one sample is the default transport-delay range).
    valve_hz : float, optional
        The servovalve's bandwidth.
    """

    inner_rate_hz: float | None = None
    valve_hz: float | None = None


# -- thresholds ------------------------------------------------------------------------
@dataclass(frozen=True)
class Threshold:
    """How large a change of one parameter may be.

    Attributes
    ----------
    value : float
        Fraction of the reference (``relative``), or in the parameter's unit.
    relative : bool
    basis : str
        Where it comes from, for people.
    """

    value: float
    relative: bool
    basis: str


def recorded_variation(coefficients: Coefficients) -> DriftRanges | None:
    """The drift a coefficient file records for its design, if it does.

    Looked for under ``model.design.drift`` (the form of
    :meth:`~forcetune.compensator.drift.DriftRanges.to_dict`, which ``tune`` writes).
    """
    m = coefficients.model if isinstance(coefficients.model, dict) else {}
    design = m.get("design") if isinstance(m.get("design"), dict) else {}
    d = design.get("drift")
    if not isinstance(d, dict):
        return None
    try:
        return DriftRanges(
            **{k: (str(v) if k == "valve_source" else float(v)) for k, v in d.items()}
        )
    except (TypeError, ValueError):
        return None


def assumed_variation(
    inner_loop: InnerLoopModel, band_hz: tuple[float, float], hint: RigHint
) -> DriftRanges:
    """``tune``'s default drift for a file that records none
    (:func:`~forcetune.compensator.drift.resolve_drift` with the rig attached to the
    logs: one inner sample of transport delay, its valve, else inferred)."""
    return resolve_drift(
        DriftRanges(),
        hint.inner_rate_hz or DEFAULT_INNER_RATE_HZ,
        hint.valve_hz,
        "attached to the logs",
        inner_loop.params,
        band_hz[1],
    )


def delay_range(
    inner_loop: InnerLoopModel, band_hz: tuple[float, float], variation: DriftRanges
) -> float:
    """Largest change of the identified inner-loop delay within a rig variation, s.

    The inner-loop model is changed at the ``2^3`` corners of the variation
    (:func:`~forcetune.compensator.robustness.vary_inner_loop`) and each changed loop's
    least-squares phase-slope delay over the band is compared with the model's own.
    """
    lo, hi = band_hz
    f = np.arange(math.ceil(lo / DELAY_LINE_SPACING_HZ), math.floor(hi / DELAY_LINE_SPACING_HZ) + 1)
    f = f * DELAY_LINE_SPACING_HZ
    f = f[f > 0]
    il = inner_loop.response(f)
    changed = vary_inner_loop(il, f, variation.valve_hz, variation.inner_loop_corners())
    base = ls_phase_delay(f, il)
    return float(max(abs(ls_phase_delay(f, h) - base) for h in changed))


# -- references ------------------------------------------------------------------------
@dataclass(frozen=True)
class Reference:
    """What the runs under one compensator (or under none) are compared with.

    Attributes
    ----------
    compensator : str or None
    label : str
        For people: "the model c01 was designed from", "run r0001".
    values : dict of str to Estimate
    thresholds : dict of str to Threshold
    coefficients : Coefficients, optional
    band_hz : (float, float), optional
        The compensator's band (predictions are made over its lines).
    designed_delay_s : float, optional
    spec : Spec
        What the predicted tracking is judged against.
    """

    compensator: str | None
    label: str
    values: dict[str, Estimate]
    thresholds: dict[str, Threshold]
    coefficients: Coefficients | None = None
    band_hz: tuple[float, float] | None = None
    designed_delay_s: float | None = None
    spec: Spec = field(default_factory=Spec)


def _inner_loop_model(model: dict[str, Any]) -> InnerLoopModel | None:
    il = model.get("inner_loop") or {}
    d = il.get("dynamic") if isinstance(il.get("dynamic"), dict) else il
    try:
        return InnerLoopModel.from_dict(d)
    except (KeyError, TypeError, ValueError):
        return None


def _thresholds(
    rules: DriftRules,
    model: dict[str, Any],
    coefficients: Coefficients | None,
    band: tuple[float, float] | None,
    hint: RigHint,
) -> dict[str, Threshold]:
    out = {
        name: Threshold(v, True, f"stated threshold +-{100 * v:g} % (campaign.toml)")
        for name, v in rules.thresholds.items()
    }
    if rules.tau_s is not None:
        out["tau_s"] = Threshold(
            rules.tau_s, False, f"stated threshold +-{1e3 * rules.tau_s:g} ms (campaign.toml)"
        )
        return out
    il = _inner_loop_model(model)
    if il is None:
        return out
    band = band or tuple(il.band_hz)
    variation = None if coefficients is None else recorded_variation(coefficients)
    recorded = variation is not None
    if variation is None:
        variation = assumed_variation(il, band, hint)
    rng = delay_range(il, band, variation)
    out["tau_s"] = Threshold(
        rng,
        False,
        f"the compensator's robustness range, +-{1e3 * rng:.3g} ms of identified delay"
        f" (rig variation {'recorded in its file' if recorded else 'tune designs for'}: valve"
        f" bandwidth +-{100 * variation.valve_bandwidth:g} % of {variation.valve_hz:.3g} Hz,"
        f" transport delay +-{1e3 * variation.transport_delay_s:.3g} ms, loop gain"
        f" +-{100 * variation.loop_gain:g} %)",
    )
    return out


def reference_for(
    compensator: str | None,
    coefficients: Coefficients | None,
    first_run: IdentifiedRun | None,
    rules: DriftRules,
    hint: RigHint,
    spec: Spec | None,
) -> Reference | None:
    """The reference of the runs under ``compensator`` (None when there is nothing to
    compare with: no model in its file and no identification run under it)."""
    from forcetune.campaign.work import design_spec
    from forcetune.verify.band import designed_delay, verification_band

    record = (
        coefficients.model
        if coefficients is not None and isinstance(coefficients.model, dict)
        else {}
    )
    values = estimates(record)
    if len(values) == len(PARAMETERS):
        label, model = f"the model {compensator} was designed from", record
    elif first_run is not None:
        label, model = f"run {first_run.run_id}", first_run.model
        values = estimates(model)
    else:
        return None
    band = delay = None
    if coefficients is not None:
        band, _ = verification_band(
            coefficients, None, coefficients.sample_rate_hz, compensator or "compensator"
        )
        delay = designed_delay(coefficients)
        spec = spec or design_spec(coefficients)
    return Reference(
        compensator,
        label,
        values,
        _thresholds(rules, model, coefficients, band, hint),
        coefficients,
        band,
        delay,
        spec or Spec(),
    )


# -- the trends ------------------------------------------------------------------------
@dataclass(frozen=True)
class Change:
    """One parameter of one run against its reference.

    Attributes
    ----------
    value, std : float
    reference, reference_std : float
    change : float
        Relative to the reference (``relative`` thresholds), else in the unit.
    change_std : float
    threshold : Threshold
    beyond : bool
        ``|change| > threshold + coverage change_std``.
    """

    value: float
    std: float
    reference: float
    reference_std: float
    change: float
    change_std: float
    threshold: Threshold
    beyond: bool

    def to_dict(self) -> dict[str, Any]:
        return {
            "value": self.value,
            "std": self.std,
            "reference": self.reference,
            "reference_std": self.reference_std,
            "change": self.change,
            "change_std": self.change_std,
            "relative": self.threshold.relative,
            "threshold": self.threshold.value,
            "beyond": self.beyond,
        }


def change_of(x: Estimate, ref: Estimate, threshold: Threshold, coverage: float) -> Change:
    """``x`` against ``ref``: the change, its standard deviation, beyond the threshold?"""
    if threshold.relative:
        d = x.value / ref.value - 1.0
        s = math.hypot(x.std / ref.value, x.value * ref.std / ref.value**2)
    else:
        d = x.value - ref.value
        s = math.hypot(x.std, ref.std)
    beyond = abs(d) > threshold.value + coverage * s
    return Change(x.value, x.std, ref.value, ref.std, d, s, threshold, beyond)


def predicted_tracking(model: dict[str, Any], ref: Reference) -> TrackingError | None:
    """The compensator of ``ref`` predicted on a run's model (None without one, or
    without a measured inner-loop FRF in its band)."""
    c = ref.coefficients
    frf_d = (model.get("frf") or {}).get("inner_loop")
    if c is None or ref.band_hz is None or not isinstance(frf_d, dict):
        return None
    il = FRF.from_dict(frf_d).band(*ref.band_hz)
    if il.f_hz.size < 2:
        return None
    st = StructureModel.from_dict(model["structure"])
    k_lc = float(model["compliance"]["k_lc"])
    g_r, g_y, g_f = c.response(il.f_hz)
    ratio = force_ratio(g_r, g_y, st.compliance(il.f_hz), k_lc, il.h, g_f)
    return tracking_error(il.f_hz, ratio, ref.designed_delay_s, ref.spec)


@dataclass(frozen=True)
class TrendPoint:
    """One identification run in the trends.

    Attributes
    ----------
    run : IdentifiedRun
    reference : str
        The reference's label.
    changes : dict of str to Change
    predicted : TrackingError, optional
        The compensator in force predicted on this run's model.
    """

    run: IdentifiedRun
    reference: str
    changes: dict[str, Change]
    predicted: TrackingError | None = None

    @property
    def beyond(self) -> list[str]:
        """Parameters (and ``tracking``) beyond their thresholds at this run."""
        out = [k for k, c in self.changes.items() if c.beyond]
        if self.predicted is not None and self.predicted.spec_ratio > 1.0:
            out.append(TRACKING)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "run": self.run.run_id,
            "number": self.run.number,
            "time_ns": self.run.time_ns,
            "compensator": self.run.compensator,
            "reference": self.reference,
            "changes": {k: c.to_dict() for k, c in self.changes.items()},
            "predicted": None if self.predicted is None else self.predicted.to_dict(),
            "beyond": self.beyond,
        }


@dataclass(frozen=True)
class Flag:
    """A change beyond its threshold, at the run where it first was.

    Attributes
    ----------
    parameter : str
        A name of :data:`~forcetune.campaign.config.PARAMETERS` or ``tracking``.
    run : IdentifiedRun
    reference : str
    change : Change or None
        The change (None for ``tracking``).
    predicted : TrackingError or None
        The predicted tracking at the run (``tracking``).
    basis : str
        The threshold's origin.
    next_force_run : str or None
        The first force run after it, under the same compensator.
    stale_force_runs : list of str
        Force runs that ran under the same compensator while the change stood.
    cleared_at : str or None
        The identification run where it was back within its threshold.
    """

    parameter: str
    run: IdentifiedRun
    reference: str
    change: Change | None
    predicted: TrackingError | None
    basis: str
    next_force_run: str | None = None
    stale_force_runs: list[str] = field(default_factory=list)
    cleared_at: str | None = None

    @property
    def pending(self) -> bool:
        return self.cleared_at is None

    def describe(self) -> str:
        """One line: what changed, where, against what, and what to do."""
        where = f"run {self.run.run_id} (#{self.run.number})"
        if self.parameter == TRACKING:
            p = self.predicted
            what = (
                f"compensator {self.run.compensator} is predicted out of its spec on {where}:"
                f" {p.spec_ratio:.2f} of it (|f/f_des| {p.magnitude_min:.4f}-{p.magnitude_max:.4f},"
                f" phase error {p.phase_error_max_deg:.2f} deg)"
            )
        else:
            c = self.change
            name = PARAMETERS[self.parameter][0]
            if c.threshold.relative:
                size = f"{100 * c.change:+.2f} % (+-{100 * c.change_std:.2f} %)"
                limit = f"+-{100 * c.threshold.value:.3g} %"
            else:
                size = f"{1e3 * c.change:+.3f} ms (+-{1e3 * c.change_std:.3f} ms)"
                limit = f"+-{1e3 * c.threshold.value:.3g} ms"
            what = (
                f"{name} ({self.parameter}) changed by {size} against {self.reference} at"
                f" {where}, beyond {limit} ({self.basis})"
            )
        todo = "re-tune before the next force run"
        if self.next_force_run is not None:
            todo += f" ({self.next_force_run})"
        if self.stale_force_runs:
            todo += f"; ran with the old compensator: {', '.join(self.stale_force_runs)}"
        if self.cleared_at is not None:
            todo = f"back within it at run {self.cleared_at}"
        return f"{what}: {todo}"

    def to_dict(self) -> dict[str, Any]:
        return {
            "parameter": self.parameter,
            "run": self.run.run_id,
            "number": self.run.number,
            "time_ns": self.run.time_ns,
            "compensator": self.run.compensator,
            "reference": self.reference,
            "change": None if self.change is None else self.change.to_dict(),
            "predicted": None if self.predicted is None else self.predicted.to_dict(),
            "basis": self.basis,
            "next_force_run": self.next_force_run,
            "stale_force_runs": list(self.stale_force_runs),
            "cleared_at": self.cleared_at,
            "pending": self.pending,
            "message": self.describe(),
        }


@dataclass(frozen=True)
class ForcePrediction:
    """A force run next to the prediction of its compensator on the latest model before it."""

    run: ForceRunRef
    model_run: str | None
    predicted: TrackingError | None
    due: list[str]

    def to_dict(self) -> dict[str, Any]:
        return {
            "run": self.run.run_id,
            "model_run": self.model_run,
            "predicted": None if self.predicted is None else self.predicted.to_dict(),
            "re_tune_due": list(self.due),
        }


@dataclass(frozen=True)
class DriftAnalysis:
    """The campaign's trends, flags and advice.

    Attributes
    ----------
    points : list of TrendPoint
        Every identification run with a reference, in campaign order.
    flags : list of Flag
        In the order they were raised.
    references : dict
        Reference of each compensator id (None: the runs before any compensator).
    force : list of ForcePrediction
    notes : list of str
        What could not be analysed and why.
    current : str or None
        The compensator in force for the next run.
    current_check : TrendPoint or None
        The latest identification run against the current compensator, when that is not
        the one the run was made under (a re-tune registered since): its model against
        the new compensator's reference, and the new compensator's predicted tracking.
    """

    points: list[TrendPoint]
    flags: list[Flag]
    references: dict[str | None, Reference]
    force: list[ForcePrediction]
    notes: list[str] = field(default_factory=list)
    current: str | None = None
    current_check: TrendPoint | None = None

    @property
    def pending(self) -> list[Flag]:
        """What stands against the compensator in force for the next run: its flags not
        cleared since, or, after a re-tune, the latest run's changes against the new one."""
        if self.current_check is not None:
            pt = self.current_check
            ref = self.references[self.current]
            return [_flag(name, pt, ref) for name in pt.beyond]
        return [f for f in self.flags if f.pending and f.run.compensator == self.current]

    @property
    def advice(self) -> list[str]:
        """What to do now (empty: nothing)."""
        return [f.describe() for f in self.pending]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": DRIFT_FORMAT,
            "parameters": {k: {"what": w, "unit": u} for k, (w, u) in PARAMETERS.items()},
            "references": {
                str(k): {
                    "label": r.label,
                    "values": {p: {"value": e.value, "std": e.std} for p, e in r.values.items()},
                    "thresholds": {
                        p: {"value": t.value, "relative": t.relative, "basis": t.basis}
                        for p, t in r.thresholds.items()
                    },
                    "band_hz": None if r.band_hz is None else list(r.band_hz),
                    "designed_delay_s": r.designed_delay_s,
                    "spec": {"magnitude": r.spec.magnitude, "phase_deg": r.spec.phase_deg},
                }
                for k, r in self.references.items()
            },
            "points": [p.to_dict() for p in self.points],
            "flags": [f.to_dict() for f in self.flags],
            "force_runs": [f.to_dict() for f in self.force],
            "current_compensator": self.current,
            "current_check": None if self.current_check is None else self.current_check.to_dict(),
            "pending": [f.to_dict() for f in self.pending],
            "advice": self.advice,
            "notes": list(self.notes),
        }


def analyse_drift(
    identified: list[IdentifiedRun],
    force_runs: list[ForceRunRef],
    compensators: dict[str, Coefficients],
    rules: DriftRules,
    hint: RigHint = RigHint(),
    spec: Spec | None = None,
    current: str | None = ...,
) -> DriftAnalysis:
    """Trends, flags and advice of a campaign.

    Parameters
    ----------
    identified : list of IdentifiedRun
        Identification runs, in campaign order.
    force_runs : list of ForceRunRef
        Force runs, in campaign order.
    compensators : dict of str to Coefficients
        The registered compensators by id.
    rules : DriftRules
    hint : RigHint
        The rig's inner rate and valve bandwidth (default rig variation).
    spec : Spec, optional
        The tracking spec of the predictions (default: each compensator's design spec).
    current : str or None, optional
        The compensator in force for the next run (default: the last run's).

    Returns
    -------
    DriftAnalysis
    """
    last = max([*identified, *force_runs], key=lambda r: r.number, default=None)
    if current is ...:
        current = None if last is None else last.compensator
    cids = [*(r.compensator for r in identified), *(r.compensator for r in force_runs), current]
    references, notes = _references(cids, identified, compensators, rules, hint, spec)
    points = [
        _point(run, references[run.compensator], rules)
        for run in identified
        if references.get(run.compensator) is not None
    ]
    flags = _raise_flags(points, references)
    flags = [_with_force_runs(f, points, force_runs) for f in flags]
    force = [_force_prediction(r, identified, references, flags) for r in force_runs]
    check = None
    if identified and current != identified[-1].compensator and references.get(current):
        latest = dataclasses.replace(identified[-1], compensator=current)
        check = _point(latest, references[current], rules)
    known = {k: v for k, v in references.items() if v}
    return DriftAnalysis(points, flags, known, force, notes, current, check)


def _references(cids, identified, compensators, rules, hint, spec):
    references: dict[str | None, Reference | None] = {}
    notes = []
    for cid in dict.fromkeys(cids):
        first = next((r for r in identified if r.compensator == cid), None)
        coeffs = compensators.get(cid) if cid is not None else None
        references[cid] = reference_for(cid, coeffs, first, rules, hint, spec)
        if references[cid] is None:
            under = f"compensator {cid}" if cid is not None else "no compensator"
            notes.append(
                f"nothing to compare the runs under {under} with (no identified run or model"
                " to measure their drift from)"
            )
    return references, notes


def _point(run: IdentifiedRun, ref: Reference, rules: DriftRules) -> TrendPoint:
    values = estimates(run.model)
    changes = {
        p: change_of(values[p], ref.values[p], ref.thresholds[p], rules.coverage)
        for p in PARAMETERS
        if p in values and p in ref.values and p in ref.thresholds
    }
    predicted = predicted_tracking(run.model, ref) if rules.tracking else None
    return TrendPoint(run, ref.label, changes, predicted)


def _flag(name: str, pt: TrendPoint, ref: Reference) -> Flag:
    """The flag of ``name`` at ``pt``, which is beyond its threshold there."""
    change = pt.changes.get(name)
    basis = (
        f"its spec +-{100 * ref.spec.magnitude:g} % / +-{ref.spec.phase_deg:g} deg"
        if name == TRACKING
        else change.threshold.basis
    )
    return Flag(name, pt.run, pt.reference, change, pt.predicted, basis)


def _raise_flags(points: list[TrendPoint], references) -> list[Flag]:
    """A flag where a parameter goes beyond its threshold; cleared where it comes back."""
    flags: list[Flag] = []
    open_flags: dict[tuple[str | None, str], int] = {}
    for pt in points:
        cid = pt.run.compensator
        beyond = set(pt.beyond)
        for name in (*PARAMETERS, TRACKING):
            key = (cid, name)
            if name in beyond and key not in open_flags:  # it goes beyond here
                open_flags[key] = len(flags)
                flags.append(_flag(name, pt, references[cid]))
            measured = pt.predicted is not None if name == TRACKING else name in pt.changes
            if name not in beyond and key in open_flags and measured:
                i = open_flags.pop(key)
                f = flags[i]
                flags[i] = Flag(
                    f.parameter,
                    f.run,
                    f.reference,
                    f.change,
                    f.predicted,
                    f.basis,
                    cleared_at=pt.run.run_id,
                )
    return flags


def _with_force_runs(flag: Flag, points: list[TrendPoint], force_runs: list[ForceRunRef]) -> Flag:
    """The force run after the flag, and those that ran while it stood."""
    cid = flag.run.compensator
    end = math.inf
    if flag.cleared_at is not None:
        end = next(p.run.number for p in points if p.run.run_id == flag.cleared_at)
    after = [r for r in force_runs if r.compensator == cid and r.number > flag.run.number]
    stale = [r.run_id for r in after if r.number < end]
    nxt = after[0].run_id if after else None
    return Flag(
        flag.parameter, flag.run, flag.reference, flag.change, flag.predicted, flag.basis,
        nxt, stale, flag.cleared_at,
    )  # fmt: skip


def _force_prediction(run: ForceRunRef, identified, references, flags) -> ForcePrediction:
    before = [r for r in identified if r.number < run.number]
    ref = references.get(run.compensator)
    due = [f.parameter for f in flags if run.run_id in f.stale_force_runs]
    if not before or ref is None:
        return ForcePrediction(run, None, None, due)
    latest = before[-1]
    return ForcePrediction(run, latest.run_id, predicted_tracking(latest.model, ref), due)
