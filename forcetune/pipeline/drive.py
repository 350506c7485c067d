"""The drive stage: load a force history, the identified model and the rig, write the drive.

:func:`make_drive` reads the history (:func:`forcetune.history.load_history`), the model
and optionally the coefficient file of a rig that runs the real-time compensator,
computes the zero-delay drive (:func:`forcetune.drive.design_drive`), refuses it if it
exceeds any rig limit, and writes the drive directory (:func:`forcetune.drive.save_drive`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forcetune.compensator import Coefficients, load_coefficients
from forcetune.drive import Drive, design_drive, drive_paths, save_drive
from forcetune.fileio import check_new
from forcetune.history import DEFAULT_TAPER_S, ColumnMap, ForceHistory, load_history
from forcetune.rig import Rig, load_rig
from forcetune.sysid.model import IdentifiedModel, load_model

#: Largest relative difference between the structure in a coefficient file's model
#: record and the model given, before a warning.
MODEL_MATCH_TOLERANCE = 1e-6


def file_record(path: str | os.PathLike | None) -> dict[str, Any] | None:
    """``{"file", "sha256"}`` of an input file (None for None or a name that is no file)."""
    if path is None:
        return None
    p = Path(path)
    if not p.is_file():
        return {"file": str(path)}
    return {"file": p.name, "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}


def coefficients_warnings(coefficients: Coefficients, model: IdentifiedModel) -> list[str]:
    """A line when the coefficients were designed from another structure or k_lc."""
    rec = coefficients.model or {}
    st, cl = rec.get("structure") or {}, rec.get("compliance") or {}
    pairs = [
        ("m_st", st.get("m_st"), model.structure.m_st),
        ("k_st", st.get("k_st"), model.structure.k_st),
        ("k_lc", cl.get("k_lc"), model.compliance.k_lc),
    ]
    off = [
        f"{name} {a:.6g} vs {b:.6g}"
        for name, a, b in pairs
        if isinstance(a, (int, float)) and abs(a / b - 1) > MODEL_MATCH_TOLERANCE
    ]
    if not off:
        return []
    return [
        "the coefficients were designed from another model than the one given ("
        + ", ".join(off)
        + "): the drive predicts the force with the model given"
    ]


@dataclass(eq=False)
class DriveResult:
    """What :func:`make_drive` did.

    Attributes
    ----------
    drive : Drive
    history : ForceHistory
    directory : Path
    files : list of Path
    wall_s : float
        Wall time of the whole stage (reading, computing, writing), s.
    compute_s : float
        Wall time of the drive computation alone, s.
    """

    drive: Drive
    history: ForceHistory
    directory: Path
    files: list[Path] = field(default_factory=list)
    wall_s: float = float("nan")
    compute_s: float = float("nan")

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune drive --json``)."""
        d = self.drive.summary()
        return {
            "directory": str(self.directory),
            "kind": d["kind"],
            "signal": d["signal"],
            "samples": self.drive.layout.samples,
            "duration_s": self.drive.layout.samples / self.drive.sample_rate_hz,
            "predicted": d["predicted"],
            "limits": d["limits"],
            "history": self.history.summary(),
            "layout": d["layout"],
            "band_hz": d["band_hz"],
            "rolloff_end_hz": d["rolloff_end_hz"],
            "provenance": d["provenance"],
            "warnings": d["warnings"],
            "files": [str(f) for f in self.files],
            "compute_s": self.compute_s,
            "wall_s": self.wall_s,
        }


def make_drive(
    history: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    model: str | os.PathLike | IdentifiedModel,
    rig: Rig | str | os.PathLike,
    coefficients: str | os.PathLike | Coefficients | None = None,
    kind: str = "auto",
    columns: ColumnMap | None = None,
    mass_kg: float | None = None,
    scale: float = 1.0,
    resample: bool = True,
    baseline: str | None = None,
    taper_s: float = DEFAULT_TAPER_S,
    band_hz: tuple[float, float] | None = None,
    rolloff_end_hz: float | None = None,
    lead_s: float = 1.0,
    tail_s: float | None = None,
    fade_s: float = 2.0,
    force: bool = False,
) -> DriveResult:
    """Compute the zero-delay drive of a history and write its directory.

    Parameters
    ----------
    history : path-like
        The force history or ground-motion record (see :func:`forcetune.history.
        read_record`), or ``kanai-tajimi``.
    out_dir : path-like
        The drive directory to write.
    model : path-like or IdentifiedModel
        The identified model (``forcetune.model/1``).
    rig : Rig, str or path-like
        The rig: its outer rate and its limits (nothing else is taken from it).
    coefficients : path-like or Coefficients, optional
        The compensator the rig runs: write the pre-shaped ``f_des`` instead of ``x_cmd``.
    kind, columns, scale, resample, baseline, taper_s
        See :func:`forcetune.history.load_history`.
    mass_kg : float, optional
        Mass of a ground motion's effective force; default the model's identified m_st.
    band_hz, rolloff_end_hz, lead_s, tail_s, fade_s
        See :func:`forcetune.drive.design_drive`.
    force : bool
        Replace the files of an existing drive directory (never an input).

    Raises
    ------
    InputError
        Bad input, a drive over a rig limit, or an existing file without ``force``.
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    inputs = [p for p in (history, model, coefficients, rig) if isinstance(p, (str, os.PathLike))]
    check_new(drive_paths(out).values(), force, inputs=inputs)
    rig_obj = rig if isinstance(rig, Rig) else load_rig(rig)
    mod = model if isinstance(model, IdentifiedModel) else load_model(model)
    coeffs = coefficients
    if coeffs is not None and not isinstance(coeffs, Coefficients):
        coeffs = load_coefficients(coeffs)
    fs = rig_obj.controller.outer_rate_hz
    hist = load_history(
        history, fs, kind=kind, columns=columns, mass_kg=mass_kg,
        default_mass_kg=mod.structure.m_st, scale=scale, resample_to_rate=resample,
        baseline=baseline, taper_s=taper_s,
    )  # fmt: skip
    prov = {
        "history": hist.summary(),
        "model": file_record(model) if not isinstance(model, IdentifiedModel) else {"file": "model"},
        "coefficients": None
        if coefficients is None
        else (file_record(coefficients) if not isinstance(coefficients, Coefficients) else {"file": "coefficients"}),
        "rig": {"name": rig_obj.name, "outer_rate_hz": fs},
    }  # fmt: skip
    t1 = time.perf_counter()
    drive = design_drive(
        hist, mod, rig_obj.limits.given(), coefficients=coeffs, band_hz=band_hz,
        rolloff_end_hz=rolloff_end_hz, lead_s=lead_s, tail_s=tail_s, fade_s=fade_s,
        provenance=prov,
    )  # fmt: skip
    if coeffs is not None:
        drive = _with_warnings(drive, coefficients_warnings(coeffs, mod))
    compute = time.perf_counter() - t1
    drive.refuse_over_limits()
    files = save_drive(drive, out, force=force, inputs=inputs)
    return DriveResult(drive, hist, out, files, time.perf_counter() - t0, compute)


def _with_warnings(drive: Drive, extra: list[str]) -> Drive:
    return dataclasses.replace(drive, warnings=(*drive.warnings, *extra)) if extra else drive
