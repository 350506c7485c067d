"""What would give the specs when a design cannot: the levers a test engineer can pull.

Near a lightly damped resonance the force's sensitivity to any error of the inner loop is
about ``k_lc / (c_st w_n)`` (``physics.md`` section 6): physics, not the compensator.  When
the robust spec and the nominal spec cannot both be had, the design names what would give
them, each with its predicted result:

* force feedback (``--force-feedback on``), if it was not tried;
* a softer spring (its stiffness), when the actuator model predicts the inner loop on it
  (:mod:`forcetune.compensator.spring`);
* a narrower band (the widest band from the bottom that meets both).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

LEVER_KINDS = ("force feedback", "softer spring", "narrower band")


@dataclass(frozen=True)
class Lever:
    """One way to meet the specs.

    Attributes
    ----------
    kind : str
        One of :data:`LEVER_KINDS`.
    text : str
        One line for people, with what to do.
    option : str
        The command-line option that applies it (empty when the rig must change).
    meets : bool
        Whether the prediction meets both specs with it.
    values : dict
        Its numbers (e.g. ``k_lc_n_per_m``, ``band_hz``, ``peak_gain``).
    predicted : dict
        ``nominal_fraction`` and ``robust_fraction`` predicted with it.
    """

    kind: str
    text: str
    option: str
    meets: bool
    values: dict[str, Any] = field(default_factory=dict)
    predicted: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "kind": self.kind,
            "text": self.text,
            "option": self.option,
            "meets": self.meets,
            "values": dict(self.values),
            "predicted": dict(self.predicted),
        }
