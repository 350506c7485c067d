"""The spring stage: which added compliance to fit, as a table, a JSON file and a plot.

:func:`spring` loads an identified model (with its actuator model) and a force excitation,
calls :func:`forcetune.compensator.spring.spring_sweep` and writes what was asked.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from forcetune.compensator.options import TuneOptions
from forcetune.compensator.spring import SpringSweep, spring_sweep
from forcetune.excitation import load_excitation
from forcetune.fileio import check_new, jsonable, write_outputs
from forcetune.progress import Progress, step
from forcetune.rig import Rig
from forcetune.sysid.model import check_for_design, load_model

#: The steps of :func:`spring`, with what each one does (for progress displays).
STEPS = {
    "sweep": "design on each spring (the inner loop carried by the actuator model)",
    "write": "write the table and the plot",
}

FORMAT = "forcetune.spring/1"


@dataclass(frozen=True)
class SpringResult:
    """What :func:`spring` found and wrote."""

    sweep: SpringSweep
    files: list[Path] = field(default_factory=list)

    def summary(self) -> dict:
        """JSON-ready summary (what ``forcetune spring --json`` prints)."""
        return {"format": FORMAT, **self.sweep.to_dict(), "files": [str(f) for f in self.files]}


def spring(
    model_path: str | os.PathLike,
    *,
    k_values: list[float] | None = None,
    options: TuneOptions | None = None,
    rig: Rig | str | os.PathLike | None = None,
    excitation_path: str | os.PathLike | None = None,
    out: str | os.PathLike | None = None,
    plot: str | os.PathLike | None = None,
    force: bool = False,
    progress: Progress | None = None,
) -> SpringResult:
    """Sweep the springs and write the table (``out``, JSON) and a plot (``plot``, PNG).

    Parameters
    ----------
    model_path : path-like
        ``forcetune.model/1`` file with an actuator model.
    k_values : list of float, optional
        Springs, N/m (default a sweep around the identified one).
    options : TuneOptions, optional
        The design's options, as for ``tune``.
    rig : Rig or str or path-like, optional
    excitation_path : path-like, optional
        Force excitation whose stroke, velocity and peak force are judged on each spring.
    out, plot : path-like, optional
    force : bool
        Replace existing files.
    progress : callable, optional
    """
    outputs = [p for p in (out, plot) if p is not None]
    read = [model_path, excitation_path, rig if isinstance(rig, str | os.PathLike) else None]
    check_new(outputs, force, inputs=read)
    model = load_model(model_path)
    check_for_design(model, str(model_path))
    excitation = load_excitation(excitation_path) if excitation_path is not None else None
    with step(progress, "sweep"):
        sweep = spring_sweep(model, k_values, options, rig=rig, excitation=excitation)
    writers = {}
    if out is not None:
        text = json.dumps(jsonable({"format": FORMAT, **sweep.to_dict()}), indent=2) + "\n"
        writers[Path(out)] = lambda fh: fh.write(text.encode())
    if plot is not None:
        png = _plot(sweep)
        writers[Path(plot)] = lambda fh: fh.write(png)
    files = []
    if writers:
        with step(progress, "write"):
            files = write_outputs(writers, force=force)
    return SpringResult(sweep, files)


def _plot(sweep: SpringSweep) -> bytes:
    """The sweep as a PNG: robust fraction and stroke against k_LC."""
    import io

    from forcetune.plotting import new_figure

    fig, ax = new_figure(figsize=(7.0, 4.5))
    k = [o.k_lc / 1e3 for o in sweep.options]
    ax.semilogx(k, [o.robust_fraction for o in sweep.options], "o-", label="robust spec used")
    ax.semilogx(k, [o.nominal_fraction for o in sweep.options], "s--", label="spec used")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("k_LC (kN/m)")
    ax.set_ylabel("fraction of the spec")
    ax.set_yscale("log")
    strokes = [o.stroke_m for o in sweep.options]
    if any(s is not None for s in strokes):
        ax2 = ax.twinx()
        ax2.semilogx(k, [1e3 * s if s is not None else float("nan") for s in strokes], "^:",
                     color="tab:red", label="stroke needed")  # fmt: skip
        ax2.set_ylabel("stroke needed (mm)", color="tab:red")
    if sweep.recommended is not None:
        ax.axvline(sweep.recommended.k_lc / 1e3, color="tab:green", lw=1.5, label="recommended")
    ax.legend(loc="best", fontsize=8)
    ax.set_title("The spring as a design variable")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return buf.getvalue()
