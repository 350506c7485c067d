"""The tune stage: load an identified model, design the compensator, write its files.

The design and every check (:func:`forcetune.compensator.design.design`) live in the
compensator package; :func:`tune` loads the model (and a force excitation), calls it and
writes the coefficient file, the ``C2 = 1`` baseline, the C header and the MATLAB file,
all or none.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

from forcetune.compensator.design import design, model_record
from forcetune.compensator.export import c_header
from forcetune.compensator.matlab import mat_bytes
from forcetune.compensator.options import DEFAULT_MAX_COMMAND_GAIN, DEFAULT_MC_DRAWS, TuneOptions
from forcetune.compensator.tune_result import Prediction, SpecNotMet, TuneResult
from forcetune.excitation import load_excitation
from forcetune.fileio import check_new, write_outputs
from forcetune.parallel import ExecutorOptions
from forcetune.progress import Progress, step
from forcetune.rig import Rig
from forcetune.sysid.model import check_for_design, load_model

__all__ = [
    "DEFAULT_MAX_COMMAND_GAIN",
    "DEFAULT_MC_DRAWS",
    "Prediction",
    "SpecNotMet",
    "TuneOptions",
    "TuneResult",
    "default_outputs",
    "design",
    "model_record",
    "tune",
]


def default_outputs(out: str | os.PathLike) -> tuple[Path, Path, Path, Path]:
    """Default baseline, header and MATLAB names next to the coefficient file ``out``.

    ``coeffs.json`` -> ``coeffs.json``, ``coeffs-c2one.json``, ``coeffs.h``, ``coeffs.mat``.
    """
    out = Path(out)
    stem = out.name[: -len(out.suffix)] if out.suffix else out.name
    return (
        out,
        out.with_name(f"{stem}-c2one.json"),
        out.with_name(f"{stem}.h"),
        out.with_name(f"{stem}.mat"),
    )


#: The steps of :func:`tune`, with what each one does (for progress displays).
STEPS = {
    "tune": "design the compensator (robust synthesis, today's forms, checks on drifted rigs)",
    "write": "write the coefficients, the C header and the MATLAB file",
}


def tune(
    model_path: str | os.PathLike,
    out: str | os.PathLike = "coefficients.json",
    *,
    options: TuneOptions | None = None,
    rig: Rig | str | os.PathLike | None = None,
    excitation_path: str | os.PathLike | None = None,
    baseline_out: str | os.PathLike | None = None,
    header: str | os.PathLike | None = None,
    matlab: str | os.PathLike | None = None,
    force: bool = False,
    replace: bool | None = None,
    progress: Progress | None = None,
    executor: ExecutorOptions | None = None,
) -> TuneResult:
    """Load a model, design and check the compensator, write its files (all or none).

    Parameters
    ----------
    model_path : path-like
        ``forcetune.model/1`` file.
    out : path-like
        Coefficient file (``forcetune.coefficients/1``, or ``/2`` with force feedback).
    options : TuneOptions, optional
        The design's options (:class:`~forcetune.compensator.options.TuneOptions`).
    rig : Rig or str or path-like, optional
        The rig whose outer rate, limits, inner rate and valve the design uses.
    excitation_path : path-like, optional
        Force excitation definition whose stroke is checked.
    baseline_out, header, matlab : path-like, optional
        ``C2 = 1`` coefficient file, C header and MATLAB file
        (:mod:`forcetune.compensator.matlab`); default ``STEM-c2one.json``, ``STEM.h`` and
        ``STEM.mat`` next to ``out``.
    force : bool
        Write a design that fails a check (``--force`` on the command line also replaces
        files).
    replace : bool, optional
        Replace existing files (default ``force``).
    progress : callable, optional
        ``progress(step, "start" | "done")`` around each step of :data:`STEPS`.
    executor : ExecutorOptions, optional
        Where the Monte Carlo's stability checks run (:mod:`forcetune.parallel`); default
        this process.
    """
    t0 = time.perf_counter()
    replace = force if replace is None else replace
    out, default_base, default_header, default_mat = default_outputs(out)
    baseline_out = Path(baseline_out) if baseline_out is not None else default_base
    header = Path(header) if header is not None else default_header
    matlab = Path(matlab) if matlab is not None else default_mat
    # Refuse before any work if an output exists.
    read = [model_path, excitation_path, rig if isinstance(rig, str | os.PathLike) else None]
    check_new([out, baseline_out, header, matlab], replace, inputs=read)
    model = load_model(model_path)
    check_for_design(model, str(model_path))
    excitation = load_excitation(excitation_path) if excitation_path is not None else None
    with step(progress, "tune"):
        result = design(
            model, options, rig=rig, excitation=excitation, force=force,
            model_source=model_path, executor=executor,
        )  # fmt: skip
    text = result.coefficients.to_json().encode()
    base_text = result.baseline.to_json().encode()
    h_text = c_header(result.coefficients, prefix=_prefix(out), source=out.name).encode()
    mat = mat_bytes(result.coefficients, source=out.name)
    with step(progress, "write"):
        files = write_outputs(
            {
                out: lambda fh: fh.write(text),
                baseline_out: lambda fh: fh.write(base_text),
                header: lambda fh: fh.write(h_text),
                matlab: lambda fh: fh.write(mat),
            },
            force=replace,
        )
    return dataclasses.replace(result, files=files, wall_s=time.perf_counter() - t0)


def _prefix(out: Path) -> str:
    stem = out.name[: -len(out.suffix)] if out.suffix else out.name
    return f"forcetune_{stem}"
