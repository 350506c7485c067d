"""What a design found: the chosen compensator, its checks and the summary ``tune`` prints.

:class:`TuneResult` is the plain record :func:`forcetune.compensator.design.design`
returns; :meth:`TuneResult.summary` is the ``--json`` document of ``forcetune tune``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from forcetune.compensator.assessment import Assessment
from forcetune.compensator.attainability import Attainability
from forcetune.compensator.candidate import Candidate
from forcetune.compensator.coefficients import Coefficients
from forcetune.compensator.drift import DriftRanges
from forcetune.compensator.levers import Lever
from forcetune.compensator.prediction import TrackingError
from forcetune.compensator.robustness import MonteCarlo
from forcetune.compensator.sensor_noise import CommandNoise
from forcetune.compensator.stability import LoopStability
from forcetune.compensator.stroke import StrokeCheck
from forcetune.compensator.synthesis import Requirements
from forcetune.errors import Refused


class SpecNotMet(Refused):
    """The specs cannot be met over the band; carries the :class:`Attainability` and the
    levers that would meet them."""

    def __init__(
        self,
        message: str,
        attainability: Attainability,
        levers: list[Lever] | None = None,
        details: dict[str, Any] | None = None,
    ):
        super().__init__(message, details=details)
        self.attainability = attainability
        self.levers = list(levers or [])

    @property
    def details(self) -> dict[str, Any]:
        """JSON-ready fields of the refusal (merged into the one ``--json`` document): a
        limit refusal's keys where a limit is exceeded too, the attainability, the levers."""
        return {
            **super().details,
            **self.attainability.to_dict(),
            "attainability": self.attainability.to_dict(),
            "levers": [lv.to_dict() for lv in self.levers],
        }


@dataclass(frozen=True, eq=False)
class Prediction:
    """A predicted ``f/f_des`` over the band and its score.

    Attributes
    ----------
    name : str
        ``chosen``, a candidate's name, or ``c2_one``.
    description : str
    ratio : ndarray of complex, shape (L,)
    tracking : TrackingError
        Against its own designed delay.
    stable : bool or None
    margin : float or None
        Least distance of the nominal loop to -1 up to Nyquist.
    robust_fraction : float or None
        Fraction of the robust spec the worst stated-range rig uses.
    """

    name: str
    description: str
    ratio: np.ndarray
    tracking: TrackingError
    stable: bool | None = None
    margin: float | None = None
    robust_fraction: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        d: dict[str, Any] = {"description": self.description, **self.tracking.to_dict()}
        for key in ("stable", "margin", "robust_fraction"):
            if getattr(self, key) is not None:
                d[key] = getattr(self, key)
        return d


def prediction(
    name: str, description: str, a: Assessment, band: np.ndarray, stable: bool | None
) -> Prediction:
    """A :class:`Prediction` from an assessment (the nominal rig over the band)."""
    return Prediction(
        name, description, a.ratio[0, band], a.tracking, stable, a.margins.get("nominal"),
        a.robust_fraction,
    )  # fmt: skip


@dataclass(frozen=True, eq=False)
class TuneResult:
    """Everything :func:`~forcetune.compensator.design.design` found.

    Attributes
    ----------
    coefficients : Coefficients
        The coefficient file's content (version 2 with force feedback).
    baseline : Coefficients
        ``C2 = 1``.
    chosen : Candidate
        The design written.
    candidates : list of Candidate
        Every design considered.
    f_hz : ndarray, shape (L,)
        The band's points (measured lines and points between them), Hz.
    inner_loop_measured : ndarray of complex, shape (L,)
    predictions : dict of str to Prediction
        ``chosen``, each candidate by name, ``c2_one``.
    stability : LoopStability
        The chosen design with the identified rig's state-space model.
    monte_carlo : MonteCarlo or None
    stroke : StrokeCheck or None
    attainability : Attainability
    levers : list of Lever
        What would meet the specs where they are not met.
    drift : DriftRanges
        The drift designed for (widened to the fit's uncertainty).
    requirements : Requirements
    conditioning : dict
        Relative error of the filters' direct form in single precision.
    costs : dict
        Closed-loop command and noise gains above the band.
    sensor_noise : CommandNoise or None
        The command and piston motion the rig's sensor noise makes through the design
        (with a rig file).
    rig : str or None
    lines : int
        Measured lines of the band.
    choice_reason : str
    warnings : list of str
    files : list of Path
    wall_s : float
    """

    coefficients: Coefficients
    baseline: Coefficients
    chosen: Candidate
    candidates: list[Candidate]
    f_hz: np.ndarray
    inner_loop_measured: np.ndarray
    predictions: dict[str, Prediction]
    stability: LoopStability
    monte_carlo: MonteCarlo | None
    stroke: StrokeCheck | None
    attainability: Attainability
    levers: list[Lever]
    drift: DriftRanges
    requirements: Requirements
    conditioning: dict[str, float]
    costs: dict[str, float]
    sensor_noise: CommandNoise | None = None
    rig: str | None = None
    lines: int = 0
    choice_reason: str = ""
    warnings: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def designed_delay_s(self) -> float:
        """The delay the force is designed to arrive with, s."""
        return self.chosen.assessment.designed_delay_s

    @property
    def spec_met(self) -> bool:
        """The written design meets the nominal and the robust spec over the band."""
        return self.attainability.met

    @property
    def control_met(self) -> bool:
        """The design meets both specs and the chosen candidate's requirements, and no
        check of the control (stability, robustness, C2 = 1, the designed delay) had to be
        overridden to write it; the stroke and velocity are judged apart (``stroke``)."""
        overridden = [
            w for w in self.warnings
            if w.startswith("written despite")
            and not w.startswith(("written despite: over-stroke", "written despite: over-velocity"))
        ]  # fmt: skip
        return self.chosen.meets(self.requirements) and self.spec_met and not overridden

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune tune --json``)."""
        chosen = self.predictions["chosen"]
        t = chosen.tracking
        a = self.chosen.assessment
        mc = self.monte_carlo
        resp: dict[str, Any] = {
            "f_hz": self.f_hz,
            "magnitude": np.abs(chosen.ratio),
            "phase_error_deg": np.degrees(
                np.angle(chosen.ratio * np.exp(2j * np.pi * self.f_hz * t.designed_delay_s))
            ),
            "c2_one_magnitude": np.abs(self.predictions["c2_one"].ratio),
        }
        if mc is not None:
            resp.update(
                magnitude_p2_5=mc.magnitude_band[0],
                magnitude_p97_5=mc.magnitude_band[1],
                phase_error_deg_p2_5=mc.phase_band_deg[0],
                phase_error_deg_p97_5=mc.phase_band_deg[1],
            )
        syn = self.chosen.synthesis
        return {
            "format": self.coefficients.format,
            "form": self.chosen.name,
            "description": self.chosen.description,
            "force_feedback": self.chosen.force_feedback,
            "rig": self.rig,
            "sample_rate_hz": self.coefficients.sample_rate_hz,
            "band_hz": [float(self.f_hz[0]), float(self.f_hz[-1])],
            "lines": self.lines,
            "points": int(self.f_hz.size),
            "designed_delay_s": t.designed_delay_s,
            "spec": {"magnitude": t.spec.magnitude, "phase_deg": t.spec.phase_deg},
            "robust_spec": {
                "magnitude": self.requirements.robust_spec.magnitude,
                "phase_deg": self.requirements.robust_spec.phase_deg,
            },
            "spec_met": self.spec_met,
            "spec_ratio": t.spec_ratio,
            "robust_fraction": a.robust_fraction,
            "error_max": t.error_max,
            "magnitude_min": t.magnitude_min,
            "magnitude_max": t.magnitude_max,
            "phase_error_max_deg": t.phase_error_max_deg,
            "attainability": self.attainability.to_dict(),
            "levers": [lv.to_dict() for lv in self.levers],
            "robustness": {
                "drift": self.drift.to_dict(),
                "margins": dict(a.margins),
                "margins_required": {
                    **{r: self.requirements.margins.of(r) for r in ("nominal", "stated", "twice")},
                    "band": self.requirements.margins.band,
                },
                "margin_use": dict(a.margin_use),
                "least_distance_to_minus_one": a.margins.get("nominal"),
                "least_distance_hz": a.margin_hz,
                "meaning": margin_meaning(a.margins.get("nominal", float("nan"))),
                "worst_drifted_rig": a.worst_rig,
                "worst_drifted_hz": a.worst_hz,
                "sensitivity": {} if mc is None else dict(mc.sensitivity),
            },
            "design": self.coefficients.model.get("design", {})
            if isinstance(self.coefficients.model, dict)
            else {},
            "synthesis": None if syn is None else syn.to_dict(),
            "choice": {
                "reason": self.choice_reason,
                "candidates": [c.to_dict(self.requirements) for c in self.candidates],
            },
            "stability": self.stability.to_dict(),
            "predicted": {k: v.to_dict() for k, v in self.predictions.items()},
            "monte_carlo": None if mc is None else mc.to_dict(),
            "stroke": None if self.stroke is None else self.stroke.to_dict(),
            "conditioning": self.conditioning,
            "costs": dict(self.costs),
            "sensor_noise": None if self.sensor_noise is None else self.sensor_noise.to_dict(),
            "response": resp,
            "warnings": list(self.warnings),
            "files": [str(f) for f in self.files],
            "wall_s": self.wall_s,
        }


def margin_meaning(margin: float) -> str:
    """What a least distance to -1 means for the force, one sentence."""
    if not np.isfinite(margin) or margin <= 0:
        return "the loop touches -1: unstable or on the edge"
    return (
        f"the loop stays {margin:.2g} from -1: a relative error of the inner loop moves the"
        f" force by at most {1 / margin:.2g} times itself, and the loop stays stable for any"
        f" change of the loop by less than {100 * margin:.0f} % of |1 + L| (gain margin at least"
        f" {1 / (1 - min(margin, 0.999)):.2g}, phase margin at least"
        f" {np.degrees(2 * np.arcsin(min(margin, 2.0) / 2)):.0f} deg)"
    )
