"""Reading a force history or a ground-motion record and preparing it for the rig.

:func:`load_history` is what ``forcetune drive`` and ``forcetune iterate`` call: read the
file (:mod:`~forcetune.history.table`, :mod:`~forcetune.history.peer`, or the bundled
record by name), scale it, correct its baseline, resample it to the rig's outer rate and
taper its ends (:mod:`~forcetune.history.conditioning`), and for a ground motion form the
effective force ``-m a_g`` (:mod:`~forcetune.history.effective_force`).
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

import numpy as np

from forcetune.errors import InputError
from forcetune.fileio import regular_file
from forcetune.history.conditioning import BASELINES, Step, remove_baseline, resample, taper
from forcetune.history.effective_force import effective_force
from forcetune.history.force_history import ForceHistory
from forcetune.history.kanai_tajimi import BUNDLED, BUNDLED_NAME, bundled_record_text
from forcetune.history.peer import parse_at2, read_at2
from forcetune.history.sampled import Sampled
from forcetune.history.table import TABLE_FORMATS, ColumnMap, read_array_table, read_csv_table
from forcetune.history.units import STANDARD_GRAVITY

KINDS = ("auto", "force", "ground-motion")
#: Default taper at each end, s.
DEFAULT_TAPER_S = 0.5
#: Default baseline correction, by quantity.
DEFAULT_BASELINE = {"force": "none", "acceleration": "linear"}


def read_record(
    path: str | os.PathLike, kind: str = "auto", columns: ColumnMap | None = None
) -> Sampled:
    """The record a file (or the bundled record's name) holds, in SI.

    Parameters
    ----------
    path : path-like
        ``.csv``/``.txt``/``.dat``, ``.npz``, ``.mat``, ``.AT2``, or ``kanai-tajimi``.
    kind : {"auto", "force", "ground-motion"}
        What the file holds; ``auto``: a ground motion for ``.AT2`` and the bundled
        record, a force otherwise.
    columns : ColumnMap, optional
        Columns and units of a table.

    Raises
    ------
    InputError
        A missing or unreadable file, an unknown suffix, a kind the format cannot hold,
        or any problem of the content (one line).
    """
    if kind not in KINDS:
        raise InputError(f"unknown history kind {kind!r}; choose {', '.join(KINDS)}")
    columns = columns or ColumnMap()
    name = str(path)
    if name == BUNDLED_NAME and not Path(name).exists():
        if kind == "force":
            raise InputError(f"{BUNDLED_NAME} is a ground-motion record, not a force history")
        text = bundled_record_text()
        g, dt, header = parse_at2(text, BUNDLED_NAME)
        header["parameters"] = BUNDLED.to_dict()
        return Sampled(
            g * STANDARD_GRAVITY, 1.0 / dt, "acceleration", BUNDLED_NAME, "bundled", 0.0,
            hashlib.sha256(text.encode("ascii")).hexdigest(), "g", header,
        )  # fmt: skip
    p = regular_file(path, "history file")
    suffix = p.suffix.lower()
    if suffix == ".at2":
        if kind == "force":
            raise InputError(f"{p}: a PEER .AT2 file is a ground acceleration, not a force")
        return read_at2(p)
    if suffix not in TABLE_FORMATS:
        raise InputError(
            f"{p}: unknown history format {p.suffix!r}; give .csv, .npz, .mat or .AT2"
            f" (or {BUNDLED_NAME!r}, the bundled record)"
        )
    quantity = "acceleration" if kind == "ground-motion" else "force"
    if TABLE_FORMATS[suffix] == "csv":
        return read_csv_table(p, quantity, columns)
    return read_array_table(p, quantity, columns)


def condition_record(
    rec: Sampled,
    sample_rate_hz: float,
    *,
    scale: float = 1.0,
    resample_to_rate: bool = True,
    baseline: str | None = None,
    taper_s: float = DEFAULT_TAPER_S,
    duration_s: float | None = None,
) -> tuple[np.ndarray, list[Step]]:
    """A record's values prepared for the rig, and what was done to them.

    Scaled, baseline-corrected, resampled to ``sample_rate_hz`` and tapered at each end
    (see :func:`load_history` for the options); with ``duration_s``, only the record's
    first ``duration_s`` seconds (cut before the taper, which then ends the cut).

    Returns
    -------
    values : ndarray
        In the record's SI unit (N or m/s^2), at ``sample_rate_hz``.
    steps : list of Step

    Raises
    ------
    InputError
        A bad baseline name, a rate mismatch without resampling, a bad taper or duration.
    """
    if baseline is None:
        baseline = DEFAULT_BASELINE[rec.quantity]
    if baseline not in BASELINES:
        raise InputError(f"unknown baseline correction {baseline!r}; choose {', '.join(BASELINES)}")
    unit = "m/s^2" if rec.quantity == "acceleration" else "N"
    steps: list[Step] = []
    x = rec.values
    if scale != 1.0:
        x = x * scale
        steps.append(Step("scale", f"values scaled by {scale:g}", 0.0, {"scale": scale}))
    x, st = remove_baseline(x, rec.sample_rate_hz, baseline, unit)
    steps.append(st)
    fs_in = rec.sample_rate_hz
    if abs(fs_in - sample_rate_hz) > 1e-9 * sample_rate_hz:
        if not resample_to_rate:
            raise InputError(
                f"{rec.source}: sampled at {fs_in:.9g} Hz but the rig's outer rate is"
                f" {sample_rate_hz:g} Hz (a rate mismatch; resampling is off)"
            )
        x, st = resample(x, fs_in, sample_rate_hz)
        steps.append(st)
    if duration_s is not None:
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise InputError(f"duration must be a positive time, got {duration_s!r} s")
        n = round(duration_s * sample_rate_hz)
        if n < x.size:
            x = x[:n]
            steps.append(Step("cut", f"the first {n / sample_rate_hz:g} s kept", 0.0,
                              {"duration_s": n / sample_rate_hz}))  # fmt: skip
    x, st = taper(x, sample_rate_hz, taper_s)
    steps.append(st)
    return x, steps


def load_history(
    path: str | os.PathLike,
    sample_rate_hz: float,
    *,
    kind: str = "auto",
    columns: ColumnMap | None = None,
    mass_kg: float | None = None,
    default_mass_kg: float | None = None,
    default_mass_source: str = "identified m_st",
    scale: float = 1.0,
    resample_to_rate: bool = True,
    baseline: str | None = None,
    taper_s: float = DEFAULT_TAPER_S,
) -> ForceHistory:
    """A force history at the rig's outer rate.

    Parameters
    ----------
    path : path-like
        See :func:`read_record`.
    sample_rate_hz : float
        The rig's outer rate, Hz.
    kind, columns
        See :func:`read_record`.
    mass_kg : float, optional
        Mass of the effective force, kg, as the user gives it (ground motions only).
    default_mass_kg : float, optional
        The mass of a ground motion when none is given (the identified ``m_st``), kg.
    default_mass_source : str
        Where the default mass comes from, for the report.
    scale : float
        Factor applied to the file's values (an acceleration or a force) before
        anything else, e.g. to scale a record to another PGA.
    resample_to_rate : bool
        Resample a record at another rate (else such a record is refused: a rate
        mismatch).
    baseline : {"none", "mean", "linear", "quadratic"}, optional
        Baseline correction; default ``linear`` for a ground motion, ``none`` for a force.
    taper_s : float
        Raised-cosine taper at each end, s (0: none).

    Returns
    -------
    ForceHistory

    Raises
    ------
    InputError
        Bad options, a bad file, a rate mismatch without resampling.
    """
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise InputError(f"the outer rate must be positive, got {sample_rate_hz!r} Hz")
    if not (math.isfinite(scale) and scale != 0):
        raise InputError(f"scale must be a non-zero number, got {scale!r}")
    rec = read_record(path, kind, columns)
    ground = rec.quantity == "acceleration"
    mass_source = "given"
    if ground and mass_kg is None and default_mass_kg is not None:
        mass_kg, mass_source = default_mass_kg, default_mass_source
    if ground and mass_kg is None:
        raise InputError(
            f"{rec.source}: a ground-motion record needs the mass of the effective force"
            " (--mass KG, or a model whose identified m_st is used)"
        )
    if not ground and mass_kg is not None:
        raise InputError(f"{rec.source}: a force history takes no mass (it is not a ground motion)")
    x, steps = condition_record(
        rec, sample_rate_hz, scale=scale, resample_to_rate=resample_to_rate,
        baseline=baseline, taper_s=taper_s,
    )  # fmt: skip
    fs_in = rec.sample_rate_hz
    pga = None
    if ground:
        pga = float(np.max(np.abs(x)))
        x = effective_force(x, mass_kg)
        steps.append(Step("effective_force", f"f_des = -m a_g with m = {mass_kg:.6g} kg"
                          f" ({mass_source})", 0.0, {"mass_kg": mass_kg}))  # fmt: skip
    if not np.any(x):
        raise InputError(f"{rec.source}: the history is zero throughout; nothing to play")
    source = {
        "file": rec.source if rec.format == "bundled" else Path(rec.source).name,
        "path": rec.source,
        "sha256": rec.sha256,
        "format": rec.format,
        "quantity": rec.quantity,
        "unit": rec.unit,
        "native_rate_hz": fs_in,
        "native_samples": rec.n,
        "header": rec.header,
    }
    return ForceHistory(
        f_des=np.asarray(x, dtype=float),
        sample_rate_hz=float(sample_rate_hz),
        source=source,
        steps=tuple(steps),
        mass_kg=float(mass_kg) if ground else None,
        mass_source=mass_source if ground else None,
        peak_ground_acceleration=pga,
    )
