"""The excite stage: design a multisine, check it against the rig's limits, write its files."""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from forcetune.errors import InputError
from forcetune.excitation import (
    LimitCheck,
    Multisine,
    RigLimits,
    design_multisine,
    enforce_limits,
    write_excitation,
)
from forcetune.excitation.export import DEFAULT_FORMATS, output_paths
from forcetune.excitation.spectrum import load_amplitudes
from forcetune.fileio import check_new
from forcetune.progress import Progress, step
from forcetune.rig import Rig, load_rig

#: Sample rate when neither a rate nor a rig is given, Hz.
DEFAULT_SAMPLE_RATE_HZ = 1024.0


@dataclass(frozen=True)
class ExciteResult:
    """What :func:`excite` produced.

    Attributes
    ----------
    excitation : Multisine
        The definition written (with its limit report).
    checks : list of LimitCheck
        The rig limits it was checked against, with margins.
    files : list of Path
        Files written.
    wall_s : float
        Wall time of design and writing, s.
    """

    excitation: Multisine
    checks: list[LimitCheck]
    files: list[Path]
    wall_s: float

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune excite --json``)."""
        ms = self.excitation
        return {
            "id": ms.id,
            "kind": ms.kind,
            "signal": ms.signal_name,
            "unit": ms.unit,
            "crest_factor": ms.crest_factor,
            "crest_factor_intersample": ms.crest_factor_intersample,
            "lines": int(ms.lines.size),
            "f_lo_hz": float(ms.frequencies_hz[0]),
            "f_hi_hz": float(ms.frequencies_hz[-1]),
            "frequency_resolution_hz": ms.frequency_resolution_hz,
            "grid": ms.grid,
            "periods": ms.periods,
            "transient_periods": ms.transient_periods,
            "duration_s": ms.duration_s,
            "peak": ms.peak,
            "peak_intersample": ms.peak_intersample,
            "rms": ms.rms,
            "limits": {c.quantity: c.to_dict() for c in self.checks},
            "files": [str(f) for f in self.files],
            "wall_s": self.wall_s,
        }


#: The steps of :func:`excite`, with what each one does (for progress displays).
STEPS = {
    "excite": "design the multisine (crest-factor search)",
    "write": "check it against the rig's limits and write its files",
}


def excite(
    out: str | os.PathLike,
    *,
    limits: RigLimits | None = None,
    rig: Rig | str | os.PathLike | None = None,
    formats: Iterable[str] = DEFAULT_FORMATS,
    plot: bool = False,
    force: bool = False,
    progress: Progress | None = None,
    **design: Any,
) -> ExciteResult:
    """Design, check and write an excitation.

    Parameters
    ----------
    out : path-like
        Output stem (``STEM.json``, ``STEM.csv``, ...).
    limits : RigLimits, optional
        Rig limits; a signal over any of them is refused with
        :class:`~forcetune.errors.InputError` before anything is written.
    rig : Rig, str or path-like, optional
        A rig (or a bundled rig's name, or a rig file) whose limits (those that apply to the excitation's kind) are checked, and
        whose outer-loop rate is the default sample rate; limits given in ``limits``
        override the rig's one by one.
    formats, plot, force
        See :func:`~forcetune.excitation.write_excitation`.
    progress : callable, optional
        ``progress(step, "start" | "done")`` around each step of :data:`STEPS`.
    **design
        Keyword arguments of :func:`~forcetune.excitation.design_multisine`; ``shape``
        may also be a :class:`~pathlib.Path` of a user amplitude file
        (:func:`~forcetune.excitation.spectrum.load_amplitudes`).

    Returns
    -------
    ExciteResult
    """
    t0 = time.perf_counter()
    read = [rig if isinstance(rig, (str, os.PathLike)) else None]
    amplitude_file = isinstance(design.get("shape"), os.PathLike)  # a str names a shape
    if amplitude_file:
        read.append(design["shape"])
    # Refuse unknown formats, existing files and outputs naming an input before anything
    # is read, and before the (seconds-long) phase search.
    check_new(output_paths(out, formats, plot).values(), force, inputs=read)
    if amplitude_file:
        design["shape"] = load_amplitudes(design["shape"])
    if rig is not None and not isinstance(rig, Rig):
        rig = load_rig(rig)
    if design.get("sample_rate_hz") is None:
        design["sample_rate_hz"] = rig.controller.outer_rate_hz if rig else DEFAULT_SAMPLE_RATE_HZ
    if rig is not None:
        base = rig.limits.for_kind(design.get("kind", "position"))
        given = limits.given() if limits else {}
        for name, value in given.items():
            rig_value = getattr(base, name, None)
            if rig_value is not None and value > rig_value:
                raise InputError(
                    f"a {name} limit of {value:g} is beyond rig {rig.name}'s {rig_value:g}:"
                    " options can tighten a rig's limits, not widen them (edit the rig file)"
                )
        limits = dataclasses.replace(base, **given)
    with step(progress, "excite"):
        ms = design_multisine(**design)
    with step(progress, "write"):
        checks = enforce_limits(ms, limits or RigLimits())
        ms = dataclasses.replace(ms, limits={c.quantity: c.to_dict() for c in checks})
        files = write_excitation(ms, out, formats=formats, plot=plot, force=force)
    return ExciteResult(ms, checks, files, time.perf_counter() - t0)
