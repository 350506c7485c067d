"""The desired force of a test: what a drive is computed for."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.history.conditioning import Step


@dataclass(frozen=True, eq=False)
class ForceHistory:
    """A desired force ``f_des(t)`` at the rig's outer rate, ready to be played.

    Attributes
    ----------
    f_des : ndarray of float64, shape (n,)
        Desired force, N.
    sample_rate_hz : float
        The rig's outer rate, Hz.
    source : dict
        The file (``file``, ``sha256``, ``format``), its quantity (``force`` or
        ``acceleration``), unit and native rate, and what its header says.
    steps : tuple of Step
        What was done to the file's values, in order.
    mass_kg : float, optional
        Mass of the effective force ``f_des = -m a_g`` (ground-motion records), kg.
    mass_source : str, optional
        Where the mass came from (``given``, ``identified m_st``).
    peak_ground_acceleration : float, optional
        PGA of the record as played (after scaling and conditioning), m/s^2.
    """

    f_des: np.ndarray
    sample_rate_hz: float
    source: dict[str, Any]
    steps: tuple[Step, ...] = ()
    mass_kg: float | None = None
    mass_source: str | None = None
    peak_ground_acceleration: float | None = None
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def n(self) -> int:
        """Samples."""
        return int(self.f_des.size)

    @property
    def duration_s(self) -> float:
        """Duration, s."""
        return self.n / self.sample_rate_hz

    @property
    def rms(self) -> float:
        """RMS of ``f_des``, N."""
        return float(np.sqrt(np.mean(self.f_des**2)))

    @property
    def peak(self) -> float:
        """Largest ``|f_des|``, N."""
        return float(np.max(np.abs(self.f_des)))

    def time(self) -> np.ndarray:
        """Sample times from the first sample, s."""
        return np.arange(self.n) / self.sample_rate_hz

    def summary(self) -> dict[str, Any]:
        """JSON-ready description (no samples)."""
        return {
            **self.source,
            "sample_rate_hz": self.sample_rate_hz,
            "samples": self.n,
            "duration_s": self.duration_s,
            "rms_N": self.rms,
            "peak_N": self.peak,
            "mass_kg": self.mass_kg,
            "mass_source": self.mass_source,
            "peak_ground_acceleration_m_s2": self.peak_ground_acceleration,
            "conditioning": [s.to_dict() for s in self.steps],
            "warnings": list(self.warnings),
        }
