"""Reading the verify result file (``forcetune.verify/1``) that ``forcetune verify`` writes.

The layout (``verify.json``; ``forcetune verify --json`` prints the same without the FRF
arrays)::

    {"format": "forcetune.verify/1", "pass": true, "band_hz": [0.5, 20.0],
     "magnitude_min": ..., "magnitude_max": ..., "phase_error_max_deg": ...,
     "nrms_error": ..., "peak_error": ..., "delay_ms": ...,
     "spec": {"magnitude_tolerance": 0.02, "phase_tolerance_deg": 3.0,
              "designed_delay_s": 0.006, "band_hz": [0.5, 20.0]},
     "baseline": {... the same keys for C2 = 1 ...},
     "rig": {"name": ..., "source": ..., "sha256": ...},
     "coefficients": {"file": ..., "sha256": ...},
     "sample_rate_hz": 1024.0,
     "perturb": null | {"n": ..., "seed": ..., "ranges": {...},
                        "worst_magnitude_error": [...], "worst_phase_error_deg": [...],
                        "pass_fraction": ..., "percentiles": {...}},
     "frf": {"compensated": FRF.to_dict(), "baseline": FRF.to_dict()},
     "logs": {"compensated_multisine": ..., "compensated_random": ...,
              "baseline_multisine": ..., "baseline_random": ...},
     "toolkit_version": ..., "created": ...}

Log paths are relative to the directory of ``verify.json``.  Besides those keys a
``warnings`` (or ``notes``) list of strings is read when present.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forcetune.errors import InputError
from forcetune.fileio import read_json
from forcetune.sysid.model import FRF

FORMAT = "forcetune.verify/1"

#: The figures of one run (compensated, or the C2 = 1 baseline).
RESULT_KEYS = (
    "magnitude_min",
    "magnitude_max",
    "phase_error_max_deg",
)
#: The random-force figures of one run: null in the file when verify ran no random force
#: (``--random-period 0``), NaN here then.
RANDOM_KEYS = ("nrms_error", "peak_error", "delay_ms")

#: Figures of one run that older verify files do not hold (read when present).
OPTIONAL_RESULT_KEYS = ("nrms_error_aligned", "peak_error_aligned")

#: Roles of the force-run logs, in the order the report shows them.
LOG_ROLES = ("compensated_multisine", "compensated_random", "baseline_multisine", "baseline_random")


@dataclass(frozen=True)
class RunResult:
    """The verify figures of one compensator.

    Attributes
    ----------
    passed : bool or None
        Whether it met the spec (``None`` if the file does not say).
    magnitude_min, magnitude_max : float
        Extremes of ``|f/f_des|`` over the band.
    phase_error_max_deg : float
        Largest ``|angle(f/f_des) + 2 pi f tau_d|``, degrees.
    nrms_error, peak_error : float
        J2 and J3 of the random-force run (NaN: no random force was run).
    delay_ms : float
        J1 of the random-force run, ms (NaN: none).
    nrms_error_aligned, peak_error_aligned : float or None
        J2 and J3 after ``f_des`` is delayed by J1 (``None``: not in the file).
    magnitude_min_hz, magnitude_max_hz : float or None
        Where the extremes of ``|f/f_des|`` are, Hz (``None``: not in the file).
    """

    passed: bool | None
    magnitude_min: float
    magnitude_max: float
    phase_error_max_deg: float
    nrms_error: float
    peak_error: float
    delay_ms: float
    nrms_error_aligned: float | None = None
    peak_error_aligned: float | None = None
    magnitude_min_hz: float | None = None
    magnitude_max_hz: float | None = None


@dataclass(frozen=True, eq=False)
class VerifyRecord:
    """A ``forcetune.verify/1`` file.

    Attributes
    ----------
    passed : bool
        The compensated run met the spec.
    band_hz : (float, float)
    compensated : RunResult
    baseline : RunResult or None
        ``C2 = 1``.
    spec : dict
        ``magnitude_tolerance``, ``phase_tolerance_deg``, ``designed_delay_s``, ``band_hz``.
    rig, coefficients : dict
        What was verified: the rig (``name``, ``source``, ``sha256``) and the coefficient
        file (``file``, ``sha256``).
    sample_rate_hz : float
    perturb : dict or None
    frf : dict of str to FRF
        ``compensated`` and ``baseline`` ``f/f_des`` with standard deviations.
    logs : dict of str to Path
        Force-run logs by role (see :data:`LOG_ROLES`), resolved against the file's
        directory.
    toolkit_version, created : str or None
    warnings : list of str
    source : str
        The file read.
    """

    passed: bool
    band_hz: tuple[float, float]
    compensated: RunResult
    baseline: RunResult | None
    spec: dict[str, Any]
    rig: dict[str, Any] = field(default_factory=dict)
    coefficients: dict[str, Any] = field(default_factory=dict)
    sample_rate_hz: float | None = None
    perturb: dict[str, Any] | None = None
    frf: dict[str, FRF] = field(default_factory=dict)
    logs: dict[str, Path] = field(default_factory=dict)
    toolkit_version: str | None = None
    created: str | None = None
    warnings: list[str] = field(default_factory=list)
    source: str = "verify"

    @property
    def rig_name(self) -> str | None:
        """Name of the rig verified on."""
        return self.rig.get("name")

    @property
    def designed_delay_s(self) -> float | None:
        """``tau_d`` of the spec, s."""
        v = self.spec.get("designed_delay_s")
        return None if v is None else float(v)

    @classmethod
    def from_dict(
        cls, d: dict[str, Any], source: str = "verify", base_dir: str | os.PathLike = "."
    ) -> VerifyRecord:
        """Read and validate the file's content.

        Raises
        ------
        InputError
            Wrong format, a missing key, or a value of the wrong type (naming the key).
        """
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise InputError(f"{source}: not a {FORMAT} file (format is {got!r})")
        try:
            compensated = _run(d, source, "")
            baseline = _table(d, "baseline", source)
            baseline = _run(baseline, source, "baseline.") if baseline else None
            band = _band(d["band_hz"], source, "band_hz")
            spec = d["spec"]
            if not isinstance(spec, dict):
                raise InputError(f"{source}: spec must be a table, got {spec!r}")
            for key in ("magnitude_tolerance", "phase_tolerance_deg"):
                _number(spec.get(key), source, f"spec.{key}", positive=True)
            if spec.get("designed_delay_s") is not None:
                _number(spec["designed_delay_s"], source, "spec.designed_delay_s")
            frf = {}
            for key, value in _table(d, "frf", source).items():
                try:
                    frf[key] = FRF.from_dict(value)
                except (KeyError, TypeError, ValueError) as exc:
                    raise InputError(f"{source}: frf.{key} is not an FRF ({exc})") from None
            logs = {}
            for role, rel in _table(d, "logs", source).items():
                if rel is None:
                    continue
                if not isinstance(rel, str):
                    raise InputError(f"{source}: logs.{role} must be a path, got {rel!r}")
                p = Path(rel)
                logs[role] = p if p.is_absolute() else Path(base_dir) / p
            fs = d.get("sample_rate_hz")
            warnings = [str(w) for w in _list(d, "warnings", source) + _list(d, "notes", source)]
            return cls(
                passed=_bool(d["pass"], source, "pass"),
                band_hz=band,
                compensated=compensated,
                baseline=baseline,
                spec=dict(spec),
                rig=_table(d, "rig", source),
                coefficients=_table(d, "coefficients", source),
                sample_rate_hz=None if fs is None else _number(fs, source, "sample_rate_hz", True),
                perturb=d.get("perturb"),
                frf=frf,
                logs=logs,
                toolkit_version=d.get("toolkit_version"),
                created=d.get("created"),
                warnings=warnings,
                source=source,
            )
        except KeyError as exc:
            raise InputError(f"{source}: missing key {exc.args[0]!r}") from None


def _number(v: Any, source: str, key: str, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{source}: {key} must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise InputError(f"{source}: {key} must be positive, got {v!r}")
    return float(v)


def _table(d: dict, key: str, source: str) -> dict:
    """``d[key]`` as a table (empty if absent or null)."""
    v = d.get(key)
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise InputError(f"{source}: {key} must be a table, got {v!r:.60}")
    return dict(v)


def _list(d: dict, key: str, source: str) -> list:
    """``d[key]`` as a list (empty if absent or null)."""
    v = d.get(key)
    if v is None:
        return []
    if not isinstance(v, list):
        raise InputError(f"{source}: {key} must be a list, got {v!r:.60}")
    return v


def _bool(v: Any, source: str, key: str) -> bool:
    if not isinstance(v, bool):
        raise InputError(f"{source}: {key} must be true or false, got {v!r}")
    return v


def _band(v: Any, source: str, key: str) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise InputError(f"{source}: {key} must be [f_lo, f_hi], got {v!r}")
    lo, hi = (_number(x, source, key) for x in v)
    if not 0 <= lo < hi:
        raise InputError(f"{source}: {key} = [{lo:g}, {hi:g}] is not an increasing band")
    return lo, hi


def _run(d: dict[str, Any], source: str, prefix: str) -> RunResult:
    if not isinstance(d, dict):
        raise InputError(f"{source}: {prefix.rstrip('.') or 'result'} must be a table")
    values = {}
    for key in RESULT_KEYS:
        if key not in d:
            raise KeyError(prefix + key)
        values[key] = _number(d[key], source, prefix + key)
    for key in RANDOM_KEYS:
        if key not in d:
            raise KeyError(prefix + key)
        v = d[key]
        values[key] = math.nan if v is None else _number(v, source, prefix + key)
    for key in (*OPTIONAL_RESULT_KEYS, "magnitude_min_hz", "magnitude_max_hz"):
        v = d.get(key)
        # NaN is how verify writes a figure it could not measure.
        if v is not None and not (isinstance(v, float) and math.isnan(v)):
            values[key] = _number(v, source, prefix + key)
    passed = d.get("pass")
    return RunResult(
        passed=None if passed is None else _bool(passed, source, prefix + "pass"), **values
    )


def load_verify(path: str | os.PathLike) -> VerifyRecord:
    """Read a ``forcetune.verify/1`` file (log paths resolved against its directory).

    Raises
    ------
    InputError
        If the file is missing, not JSON, or not a valid verify result.
    """
    path = Path(path)
    d = read_json(path, "verify file")
    return VerifyRecord.from_dict(d, source=str(path), base_dir=path.parent)
