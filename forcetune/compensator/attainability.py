"""Whether a tracking spec can be met over a band, and if not, why and where it can.

A compensator cannot make every rig track every band: an inner loop that droops to
``|IL| = 0.3`` at the top of the band needs more than three times the command there and
more still above the band for a flat response, which the command-gain limit may forbid;
a test may need more stroke than the rig has.  The tuner then says so in one line: the
factor that limits, the best tracking predicted over the band asked for, and the widest
band from its bottom that does meet the spec (found by redesigning over shorter bands, a
bisection over the measured lines).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from forcetune.compensator.prediction import Spec, TrackingError

#: Factors that can limit the band (the ``limiting`` key).
LIMITING_FACTORS = (
    "inner-loop droop",
    "command gain",
    "stroke",
    "margins",
    "inner-loop model",
    "robustness",
)


@dataclass(frozen=True)
class Attainability:
    """What the spec allows over the band asked for.

    Attributes
    ----------
    requested_band_hz : (float, float)
    spec : Spec
    met : bool
        The written design meets the spec over the requested band (nominal prediction).
    best : TrackingError
        The written design's predicted tracking over the requested band.
    attainable_band_hz : (float, float) or None
        The widest band from the bottom of the requested one whose redesign meets the
        spec (the requested band when met; None when not even the lowest lines do).
    limiting : str or None
        One of :data:`LIMITING_FACTORS` (None when met).
    reason : str
        One line: what limits and by how much.
    searched : bool
        Whether the attainable band was searched (not when the design was fixed, e.g. by
        a given internal delay).
    """

    requested_band_hz: tuple[float, float]
    spec: Spec
    met: bool
    best: TrackingError
    attainable_band_hz: tuple[float, float] | None = None
    limiting: str | None = None
    reason: str = ""
    searched: bool = True

    def message(self) -> str:
        """The warning (or refusal) line."""
        lo, hi = self.requested_band_hz
        b = self.best
        tracking = (
            f"|f/f_des| {b.magnitude_min:.4f}-{b.magnitude_max:.4f}, phase error up to"
            f" {b.phase_error_max_deg:.2f} deg ({b.spec_ratio:.2g}x the spec)"
        )
        if self.limiting == "robustness" and b.spec_ratio <= 1.0:
            text = (
                f"the design is not robust over {lo:g}-{hi:g} Hz: it tracks the identified rig"
                f" to {tracking}, but not the rigs it may drift to"
            )
        else:
            text = (
                f"the spec (+-{100 * self.spec.magnitude:g} %, +-{self.spec.phase_deg:g} deg) is"
                f" not met over {lo:g}-{hi:g} Hz: best predicted {tracking}"
            )
        if self.limiting:
            text += f"; limited by {self.limiting}: {self.reason}"
        if not self.searched:
            text += " (no other band was searched: the design was fixed by the options)"
        elif self.attainable_band_hz is not None:
            a, z = self.attainable_band_hz
            text += f"; it is met over {a:g}-{z:g} Hz (--band {a:g} {z:g})"
        else:
            text += "; no band from its bottom meets it"
        return text

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "met": self.met,
            "requested_band_hz": list(self.requested_band_hz),
            "attainable_band_hz": None
            if self.attainable_band_hz is None
            else list(self.attainable_band_hz),
            "limiting_factor": self.limiting,
            "reason": self.reason,
            "searched": self.searched,
            "best": self.best.to_dict(),
            "message": None if self.met else self.message(),
        }


def widest_band(line_index: np.ndarray, meets: Callable[[int], bool], known_good: int) -> int:
    """The largest ``j`` in ``line_index`` with ``meets(j)``, by bisection.

    Parameters
    ----------
    line_index : ndarray of int
        Candidate top indices (the measured lines), increasing.
    meets : callable
        ``j -> bool``: a design over the points up to ``j`` meets the spec there.
    known_good : int
        An index known to meet it (or -1 when none is known).

    Returns
    -------
    int
        The index found, or -1 when no candidate meets it.
    """
    pos = np.searchsorted(line_index, known_good, side="right") - 1 if known_good >= 0 else -1
    lo, hi = pos, line_index.size  # invariant: lo meets (or -1), hi fails (or past the end)
    if hi - 1 > lo and meets(int(line_index[-1])):
        return int(line_index[-1])
    hi = line_index.size - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if meets(int(line_index[mid])):
            lo = mid
        else:
            hi = mid
    return int(line_index[lo]) if lo >= 0 else -1


def prefix_meeting(spec_use_per_point: np.ndarray) -> int:
    """Last index of the longest prefix whose points all use at most the spec (-1: none)."""
    bad = np.flatnonzero(spec_use_per_point > 1.0)
    return int(bad[0]) - 1 if bad.size else spec_use_per_point.size - 1
