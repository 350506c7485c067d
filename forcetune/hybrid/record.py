"""The ground acceleration a hybrid test plays, prepared as ``forcetune drive`` prepares a
record (:func:`forcetune.history.load.condition_record`), and played with a quiet tail."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from forcetune.errors import InputError
from forcetune.history import ColumnMap, read_record
from forcetune.history.conditioning import Step
from forcetune.history.load import condition_record
from forcetune.hybrid.substructure import GroundMotion

#: Quiet time after the record by default, s (the coupled modes ring down).
DEFAULT_TAIL_S = 2.0


@dataclass(frozen=True, eq=False)
class GroundAcceleration:
    """A ground acceleration at the rig's outer rate, ready to play.

    Attributes
    ----------
    a_g : ndarray, shape (n,)
        m/s^2, the record then the tail's zeros.
    sample_rate_hz : float
    record_samples : int
        Samples of the record (the rest is the tail).
    source : dict
        The file (name, path, SHA-256, format, native rate).
    steps : tuple of Step
        What was done to the record's values.
    scale : float
        Factor applied to the file's accelerations.
    """

    a_g: np.ndarray
    sample_rate_hz: float
    record_samples: int
    source: dict[str, Any]
    steps: tuple[Step, ...]
    scale: float

    @property
    def n(self) -> int:
        """Samples."""
        return int(self.a_g.size)

    @property
    def duration_s(self) -> float:
        """Duration with the tail, s."""
        return self.n / self.sample_rate_hz

    @property
    def peak(self) -> float:
        """Peak ground acceleration as played, m/s^2."""
        return float(np.max(np.abs(self.a_g)))

    def scaled(self, factor: float) -> GroundAcceleration:
        """The same record scaled by ``factor`` more."""
        step = Step("scale", f"scaled by {factor:.6g} to the rig's limits", 0.0,
                    {"scale": factor})  # fmt: skip
        return replace(self, a_g=self.a_g * factor, steps=(*self.steps, step),
                       scale=self.scale * factor)  # fmt: skip

    def summary(self) -> dict[str, Any]:
        """JSON-ready description (no samples)."""
        return {
            **self.source,
            "sample_rate_hz": self.sample_rate_hz,
            "samples": self.n,
            "record_samples": self.record_samples,
            "duration_s": self.duration_s,
            "scale": self.scale,
            "peak_m_s2": self.peak,
            "peak_g": self.peak / 9.80665,
            "steps": [s.to_dict() for s in self.steps],
        }


def ground_acceleration(
    spec: GroundMotion,
    sample_rate_hz: float,
    *,
    scale: float | None = None,
    duration_s: float | None = None,
    tail_s: float = DEFAULT_TAIL_S,
) -> GroundAcceleration:
    """The ground acceleration of a substructure's ``[ground_motion]``.

    Parameters
    ----------
    spec : GroundMotion
    sample_rate_hz : float
        The rig's outer rate, Hz.
    scale, duration_s : float, optional
        Instead of the file's.
    tail_s : float
        Zeros after the record, s.

    Raises
    ------
    InputError
        The record cannot be read, is not an acceleration, or an option is bad.
    """
    if not (math.isfinite(tail_s) and 0 <= tail_s <= 600):
        raise InputError(f"the tail must be 0 to 600 s, got {tail_s!r}")
    scale = spec.scale if scale is None else scale
    if not (math.isfinite(scale) and scale != 0):
        raise InputError(f"the record's scale must be a non-zero number, got {scale!r}")
    cols = spec.columns
    columns = ColumnMap(
        time=cols.get("time_column"),
        value=cols.get("value_column"),
        time_unit=cols.get("time_unit"),
        value_unit=cols.get("value_unit"),
    )
    rec = read_record(spec.record, "ground-motion", columns)
    if rec.quantity != "acceleration":
        raise InputError(f"{rec.source}: a hybrid test's record is a ground acceleration")
    x, steps = condition_record(
        rec, sample_rate_hz, scale=scale, baseline=spec.baseline, taper_s=spec.taper_s,
        duration_s=duration_s if duration_s is not None else spec.duration_s,
    )  # fmt: skip
    if not np.any(x):
        raise InputError(f"{rec.source}: the record is zero throughout; nothing to play")
    tail = round(tail_s * sample_rate_hz)
    source = {
        "file": rec.source if rec.format == "bundled" else Path(rec.source).name,
        "path": rec.source,
        "sha256": rec.sha256,
        "format": rec.format,
        "native_rate_hz": rec.sample_rate_hz,
        "native_samples": rec.n,
    }
    return GroundAcceleration(
        np.concatenate([x, np.zeros(tail)]), float(sample_rate_hz), int(x.size), source,
        tuple(steps), float(scale),
    )  # fmt: skip
