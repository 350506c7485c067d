"""A candidate compensator of a design, judged on the design's rigs.

Every design ``tune`` considers (the robust synthesis with or without force feedback,
today's predictive and Smith forms) becomes a :class:`Candidate`: its coefficients, how it
does on the plant set (:class:`~forcetune.compensator.assessment.Assessment`), whether its
loop with the identified rig's state-space model is stable, and whether it meets the
requirements.  :func:`rank` orders candidates for the choice.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from forcetune.compensator.assessment import Assessment
from forcetune.compensator.classic import ClassicDesign
from forcetune.compensator.coefficients import Coefficients
from forcetune.compensator.synthesis import Requirements, Synthesis

#: A margin within this fraction of its requirement counts as met (the grid's own
#: resolution of the least distance).
MARGIN_TOLERANCE = 0.02


@dataclass(frozen=True, eq=False)
class Candidate:
    """One compensator a design considered.

    Attributes
    ----------
    name : str
        ``robust``, ``robust, force feedback``, ``predictive`` or ``smith``.
    description : str
        For people.
    coefficients : Coefficients
        The filters (the model record is added to the one written).
    assessment : Assessment
        On the design's rigs.
    stable : bool
        Filters and loop with the identified rig's state-space model stable.
    synthesis : Synthesis or None
        The robust synthesis it came from.
    classic : ClassicDesign or None
        Today's form it came from (its design and internal-model search).
    """

    name: str
    description: str
    coefficients: Coefficients
    assessment: Assessment
    stable: bool
    synthesis: Synthesis | None = None
    classic: ClassicDesign | None = None

    @property
    def force_feedback(self) -> bool:
        """It feeds back the measured force (a version-2 coefficient file)."""
        return self.coefficients.g_f is not None

    def margins_met(self, requirements: Requirements) -> bool:
        """Every rig role keeps its modulus margin (within the grid's resolution)."""
        use = self.assessment.margin_use
        return all(u <= 1 + MARGIN_TOLERANCE for u in use.values())

    def limits_met(self, requirements: Requirements) -> bool:
        """Within the command-gain and noise-gain limits above the band."""
        a = self.assessment
        tol = 1 + MARGIN_TOLERANCE
        return (
            a.command_gain <= tol * requirements.max_command_gain
            and max(a.x_st_noise_gain, a.f_noise_gain) <= tol * requirements.max_noise_gain
        )

    def meets(self, requirements: Requirements) -> bool:
        """Stable, within its margins and limits, the nominal spec and the robust spec."""
        a = self.assessment
        return (
            self.stable
            and self.margins_met(requirements)
            and self.limits_met(requirements)
            and a.nominal_met
            and a.robust_met
        )

    def shortfalls(self, requirements: Requirements) -> list[str]:
        """What keeps it from :meth:`meets`, one phrase each (empty: nothing)."""
        a = self.assessment
        out = [] if self.stable else ["unstable with the identified rig"]
        for role, use in a.margin_use.items():
            if use > 1 + MARGIN_TOLERANCE:
                out.append(
                    f"least distance to -1 {a.margins[role]:.2g} on the {role} rigs, under"
                    f" the {requirements.margins.of(role):.2g} asked"
                )
        if not self.limits_met(requirements):
            out.append(
                f"command gain {a.command_gain:.3g} / noise gain"
                f" {max(a.x_st_noise_gain, a.f_noise_gain):.3g} over the limits"
                f" ({requirements.max_command_gain:g} / {requirements.max_noise_gain:g})"
            )
        if not a.nominal_met:
            out.append(f"{a.nominal_fraction:.2g} of the spec")
        if not a.robust_met:
            out.append(f"{a.robust_fraction:.2g} of the robust spec")
        return out

    def to_dict(self, requirements: Requirements) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "name": self.name,
            "description": self.description,
            "stable": self.stable,
            "force_feedback": self.force_feedback,
            "margins_met": self.margins_met(requirements),
            "limits_met": self.limits_met(requirements),
            "meets": self.meets(requirements),
            **self.assessment.to_dict(),
        }


def rank(candidate: Candidate, requirements: Requirements) -> tuple:
    """Sort key of the choice (smallest first).

    Stable first; then within the margins; then within the command and noise limits;
    then within the nominal spec; then within the
    robust spec, or as close to it as any; then without force feedback (a version-1 file
    every controller runs) when both meet everything; then the smaller robust fraction,
    then the better nominal tracking.
    """
    a = candidate.assessment
    robust = max(a.robust_fraction, 1.0)
    return (
        not candidate.stable,
        not candidate.margins_met(requirements),
        not candidate.limits_met(requirements),
        not a.nominal_met,
        robust,
        candidate.force_feedback,
        round(a.robust_fraction, 3),
        a.nominal_fraction,
    )
