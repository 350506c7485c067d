"""A drive: the signal the rig plays, and what it was made for and from."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.fft import rfft

from forcetune.drive.band import DriveBand
from forcetune.drive.force_error import ForceError
from forcetune.drive.layout import DriveLayout
from forcetune.drive.limits import LimitPeak, refuse_over_limits
from forcetune.drive.response import SIGNAL, DriveResponse


@dataclass(frozen=True, eq=False)
class Drive:
    """A drive file's content.

    Attributes
    ----------
    kind : {"position", "force"}
        ``x_cmd`` for the inner loop, or ``f_des`` for a rig running the compensator.
    signal : ndarray, shape (samples,)
        The drive, m (position) or N (force), at the outer rate.
    f_target : ndarray, shape (samples,)
        The desired force over the drive (the record, zero in lead and tail), N.
    layout : DriveLayout
    band : DriveBand
    response : DriveResponse
        The model's responses per unit of drive on the ``rfft`` grid of ``layout.n_fft``.
    predicted_force : ndarray, shape (samples,)
        The force the drive is predicted to give, N (from the models for the zero-delay
        drive; the measured force plus the predicted change for an iterated one).
    predicted : ForceError
        ``predicted_force`` scored against the record.
    limits : list of LimitPeak
    rig_limits : dict of str to float
        The rig's limits the drive is checked against (``stroke`` m, ``velocity`` m/s,
        ``acceleration`` m/s^2, ``force`` N).
    iteration : int
        0 for the zero-delay drive, k after k measured runs.
    gain : float, optional
        Update gain that made it (iterated drives).
    retry : bool
        Made from an earlier drive with a reduced gain after a run got worse.
    runs : tuple of dict
        The measured runs of the drives before it (their errors and verdicts).
    basis : (ndarray, ndarray), optional
        The drive and the measured force the update started from (an iteration that
        gets worse steps back to them).
    provenance : dict
        History, model, coefficients, rig, inner-loop estimate.
    warnings : tuple of str
    """

    kind: str
    signal: np.ndarray
    f_target: np.ndarray
    layout: DriveLayout
    band: DriveBand
    response: DriveResponse
    predicted_force: np.ndarray
    predicted: ForceError
    limits: list[LimitPeak]
    rig_limits: dict[str, float] = field(default_factory=dict)
    iteration: int = 0
    gain: float | None = None
    retry: bool = False
    runs: tuple[dict[str, Any], ...] = ()
    basis: tuple[np.ndarray, np.ndarray] | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    @property
    def sample_rate_hz(self) -> float:
        """Outer rate, Hz."""
        return self.layout.sample_rate_hz

    @property
    def signal_name(self) -> str:
        """``x_cmd`` or ``f_des``."""
        return SIGNAL[self.kind][0]

    @property
    def unit(self) -> str:
        """``m`` or ``N``."""
        return SIGNAL[self.kind][1]

    @property
    def record(self) -> np.ndarray:
        """The desired force over the record, N."""
        return self.f_target[self.layout.record_slice]

    def time(self) -> np.ndarray:
        """Sample times from the drive's start, s."""
        return np.arange(self.layout.samples) / self.sample_rate_hz

    def spectrum(self) -> np.ndarray:
        """``rfft`` of the drive over ``layout.n_fft`` samples."""
        return rfft(self.signal, self.layout.n_fft)

    def limits_given(self) -> dict[str, float]:
        """The rig's limits the drive is checked against."""
        return dict(self.rig_limits)

    def refuse_over_limits(self) -> None:
        """Raise :class:`~forcetune.errors.InputError` if any limit is exceeded, naming
        the largest factor of the record (and the ``--scale``) that passes every limit."""
        refuse_over_limits(
            self.limits, f"the {self.signal_name} drive (iteration {self.iteration})",
            peak=float(np.max(np.abs(self.record))) if self.record.size else None,
            scale=self.history_scale,
        )  # fmt: skip

    @property
    def history_scale(self) -> float:
        """The ``--scale`` the history was loaded with (1 when not scaled)."""
        steps = (self.provenance.get("history") or {}).get("conditioning") or []
        scale = 1.0
        for step in steps:
            if isinstance(step, dict) and step.get("name") == "scale":
                scale *= float(step.get("scale", 1.0))
        return scale

    def summary(self) -> dict[str, Any]:
        """JSON-ready description (no samples)."""
        return {
            "kind": self.kind,
            "signal": self.signal_name,
            "unit": self.unit,
            "sample_rate_hz": self.sample_rate_hz,
            "iteration": self.iteration,
            "gain": self.gain,
            "retry": self.retry,
            "layout": self.layout.describe(),
            **self.band.to_dict(),
            "peak": float(np.max(np.abs(self.signal))),
            "predicted": self.predicted.to_dict(),
            "limits": [p.to_dict() for p in self.limits],
            "rig_limits": dict(self.rig_limits),
            "runs": list(self.runs),
            "provenance": self.provenance,
            "warnings": list(self.warnings),
        }
