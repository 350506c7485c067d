"""The hybrid stage: a real-time hybrid simulation on the simulated rig, or the score of
a logged one.

:func:`hybrid` loads the numerical substructure, the identified model, the compensator
and the rig, decides the test (:func:`forcetune.hybrid.plan.plan_hybrid`: the record
scaled to the rig's limits, the delay compensation, the coupled loop's stability),
refuses one predicted unstable unless forced, runs it on the simulator with its log
written as it goes, scores it (J1-J9 against the references) and writes, into one
directory::

    hybrid.json        forcetune.hybrid/1: the plan, the stability analysis, the scores
    hybrid.mcap        the log: the rig's signals, f_des, every numerical DOF, f_int, a_g
    integrator.json    the real-time step for the controller (forcetune.hybrid_step/1)
    integrator.h       the same as a C header with an allocation-free step function
    integrator.mat     the same for MATLAB/Simulink

:func:`score_log` scores a hybrid test logged by another rig's controller (any log
forcetune reads, through a channel map), against the reference of its substructure.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forcetune import __version__
from forcetune.compensator import Coefficients, load_coefficients
from forcetune.errors import InputError, Refused
from forcetune.fileio import check_new, jsonable, write_outputs
from forcetune.hybrid.export import c_header, mat_bytes, step_json
from forcetune.hybrid.file import load_substructure
from forcetune.hybrid.plan import HybridOptions, HybridPlan, plan_hybrid
from forcetune.hybrid.run import HybridEvaluation, HybridRun, evaluate, evaluate_series
from forcetune.hybrid.substructure import NumericalSubstructure
from forcetune.pipeline.simulate import ExtraSignals, SimulateRun, write_run
from forcetune.progress import Progress, step
from forcetune.rig import Rig, load_rig
from forcetune.sysid.model import IdentifiedModel, load_model

FORMAT = "forcetune.hybrid/1"
RESULT_FILE = "hybrid.json"
#: The files of a hybrid test's directory, by role.
FILES = {
    "result": RESULT_FILE,
    "log": "hybrid.mcap",
    "integrator": "integrator.json",
    "c_header": "integrator.h",
    "matlab": "integrator.mat",
}
#: Attachments of the log besides the simulator's.
SUBSTRUCTURE_ATTACHMENT = "substructure.toml"
INTEGRATOR_ATTACHMENT = "integrator.json"

#: The steps of :func:`hybrid`, with what each one does (for progress displays).
STEPS = {
    "plan": "decide the test: the record at the rig's limits, the delay compensation, the"
    " coupled loop's stability over the drift ranges",
    "simulate": "run the hybrid test on the simulated rig (the log is written as it goes)",
    "write": "close the log",
    "evaluate": "score it against the references (J1-J9)",
    "export": "write the result and the integrator (JSON, C header, .mat)",
}


def output_paths(out_dir: str | os.PathLike) -> dict[str, Path]:
    """The files :func:`hybrid` writes into ``out_dir``, by role."""
    d = Path(out_dir)
    return {role: d / name for role, name in FILES.items()}


@dataclass(eq=False)
class HybridResult:
    """What :func:`hybrid` did.

    Attributes
    ----------
    plan : HybridPlan
    evaluation : HybridEvaluation
    run : SimulateRun
    files : dict of str to Path
    wall_s : float
    """

    plan: HybridPlan
    evaluation: HybridEvaluation
    run: SimulateRun
    files: dict[str, Path] = field(default_factory=dict)
    wall_s: float = float("nan")

    @property
    def stopped(self) -> bool:
        """The interlock stopped the test."""
        return self.run.result.interlock is not None

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary: the content of ``hybrid.json`` and of ``--json``."""
        r = self.run.result
        run = {
            "rig": r.rig.name,
            "model": "nonlinear" if r.log.metadata.get("model") == "nonlinear" else "linear",
            "samples": self.evaluation.samples,
            "planned_samples": self.evaluation.planned,
            "duration_s": self.evaluation.samples / r.log.signal("x_st").sample_rate_hz,
            "wall_s": r.wall_s,
            "realtime_factor": r.realtime_factor,
            "stopped": self.stopped,
            "interlock": r.interlock.message if r.interlock else None,
            "stopped_at_s": self.evaluation.stopped_at_s,
        }
        return {
            "format": FORMAT,
            "toolkit_version": __version__,
            "kind": "simulated",
            **self.plan.summary(),
            "run": run,
            "scores": self.evaluation.to_dict(),
            "files": {k: str(p) for k, p in self.files.items()},
            "wall_s": self.wall_s,
        }


def _load(
    substructure: NumericalSubstructure | str | os.PathLike,
    model: IdentifiedModel | str | os.PathLike,
    coefficients: Coefficients | str | os.PathLike,
) -> tuple[NumericalSubstructure, IdentifiedModel, Coefficients]:
    sub = (
        substructure
        if isinstance(substructure, NumericalSubstructure)
        else load_substructure(substructure)
    )
    mdl = model if isinstance(model, IdentifiedModel) else load_model(model)
    coeffs = (
        coefficients if isinstance(coefficients, Coefficients) else load_coefficients(coefficients)
    )
    return sub, mdl, coeffs


def _paths(*items: Any) -> list[str | os.PathLike]:
    return [x for x in items if isinstance(x, (str, os.PathLike)) and Path(x).exists()]


def hybrid(
    substructure: NumericalSubstructure | str | os.PathLike,
    *,
    model: IdentifiedModel | str | os.PathLike,
    coefficients: Coefficients | str | os.PathLike,
    rig: Rig | str | os.PathLike,
    out_dir: str | os.PathLike = "hybrid",
    options: HybridOptions | None = None,
    seed: int | None = 0,
    noise: bool = True,
    nonlinear: bool = False,
    force: bool = False,
    progress: Progress | None = None,
    start_time_ns: int | None = None,
) -> HybridResult:
    """Run a hybrid test on the simulated rig and write its files.

    Parameters
    ----------
    substructure : NumericalSubstructure, str or path-like
        A substructure file or a bundled one's name (``three-storey-frame``).
    model : IdentifiedModel or path-like
        The identified model of the rig (``forcetune.model/1``): the physical DOF as
        identified, ``k_lc`` and the inner loop, which the delay compensation and the
        stability analysis use.
    coefficients : Coefficients or path-like
        The compensator the test runs (``forcetune.coefficients/1`` or ``/2``).
    rig : Rig, str or path-like
        The simulated rig (its structure is the physical substructure's truth).
    out_dir : path-like
    options : HybridOptions, optional
    seed, noise, nonlinear
        Of the simulated run (:func:`forcetune.simulator.simulate`).
    force : bool
        Run a test predicted unstable, and replace existing files.
    progress : callable, optional
        ``progress(step, "start" | "done")`` around each step of :data:`STEPS`.
    start_time_ns : int, optional
        Time stamp of the log's first sample.

    Returns
    -------
    HybridResult
        Also when the interlock stopped the test (:attr:`HybridResult.stopped`).

    Raises
    ------
    InputError
        A bad input (one line, nothing written).
    Refused
        A test predicted unstable (without ``force``), nothing written.
    """
    t0 = time.perf_counter()
    files = output_paths(out_dir)
    if Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise InputError(f"{out_dir} is not a directory")
    check_new(files.values(), force, inputs=_paths(substructure, model, coefficients, rig))
    with step(progress, "plan"):
        sub, mdl, coeffs = _load(substructure, model, coefficients)
        rig = rig if isinstance(rig, Rig) else load_rig(rig)
        st = rig.structure
        plan = plan_hybrid(sub, mdl, coeffs, rig, options, truth=(st.m_st, st.c_st, st.k_st))
    if plan.refused and not force:
        raise UnstableHybrid(plan)
    hybrid_run = HybridRun(plan, seed=seed, noise=noise, nonlinear=nonlinear,
                           start_time_ns=start_time_ns)  # fmt: skip
    run = hybrid_run.run
    integrator = step_json(plan.step)
    run.metadata.update(hybrid_metadata(plan))
    run.attachments[SUBSTRUCTURE_ATTACHMENT] = (sub.text or "").encode("utf-8")
    run.attachments[INTEGRATOR_ATTACHMENT] = integrator.encode("utf-8")
    files["log"].parent.mkdir(parents=True, exist_ok=True)
    extra = ExtraSignals(hybrid_run.units, hybrid_run.numerical_values)
    simulated = write_run(run, files["log"], force, None, progress, extra, hybrid_run.keep)
    with step(progress, "evaluate"):
        evaluation = evaluate(plan, hybrid_run.series())
    result = HybridResult(plan, evaluation, simulated, files)
    with step(progress, "export"):
        result.wall_s = time.perf_counter() - t0
        text = json.dumps(jsonable(result.summary()), indent=2, allow_nan=False) + "\n"
        header = c_header(plan.step, source=files["integrator"].name)
        mat = mat_bytes(plan.step, source=files["integrator"].name)
        write_outputs(
            {
                files["result"]: lambda fh: fh.write(text.encode()),
                files["integrator"]: lambda fh: fh.write(integrator.encode()),
                files["c_header"]: lambda fh: fh.write(header.encode()),
                files["matlab"]: lambda fh: fh.write(mat),
            },
            force=force,
        )
    return result


class UnstableHybrid(Refused):
    """A hybrid test predicted unstable: refused unless forced (exit 1)."""

    def __init__(self, plan: HybridPlan):
        s = plan.stability
        margin = (
            f"; the critical added delay is {1e3 * s.critical_added_delay_s:.3g} ms"
            if s.critical_added_delay_s
            else ""
        )
        super().__init__(
            f"hybrid test refused: {s.reason()}{margin}; --force runs it anyway (the interlock"
            " stops it when it diverges)"
        )
        self.plan = plan

    @property
    def details(self) -> dict:
        return {"stability": self.plan.stability.to_dict(), "compensation":
                self.plan.step.to_dict()["compensation"]}  # fmt: skip


def hybrid_metadata(plan: HybridPlan) -> dict[str, str]:
    """The ``forcetune.run`` metadata a hybrid test adds to its log."""
    step_ = plan.step
    return {
        "hybrid": "true",
        "substructure": plan.substructure.name,
        "numerical_dofs": str(step_.n),
        "dof_labels": json.dumps(list(plan.substructure.labels)),
        "integrator_numerical": "CR (Chen & Ricles 2008), explicit, unconditionally stable",
        "delay_compensation": step_.compensation.describe(),
        "record": plan.record.source.get("file", ""),
        "record_sha256": plan.record.source.get("sha256", ""),
        "record_scale": repr(plan.record.scale),
    }


@dataclass(eq=False)
class LoggedHybrid:
    """A logged hybrid test scored by :func:`score_log`.

    Attributes
    ----------
    log : str
        The log's path.
    substructure : NumericalSubstructure
    series : HybridSeries
    references : dict of str to Reference
    evaluation : HybridEvaluation
    replayed : bool
        The numerical DOFs were replayed through the integrator (not logged).
    replay_mismatch : float or None
        Largest ``|f_des|`` difference between the log and the replay, N (0: the log's
        controller ran this step bit for bit).
    physical : dict
        The physical DOF of the identified reference (and of the truth, if known).
    notes, warnings : list of str
    files : dict of str to Path
    """

    log: str
    substructure: NumericalSubstructure
    series: Any
    references: dict[str, Any]
    evaluation: HybridEvaluation
    replayed: bool
    replay_mismatch: float | None
    physical: dict[str, Any]
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    files: dict[str, Path] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (``hybrid.json`` of a logged test)."""
        return {
            "format": FORMAT,
            "toolkit_version": __version__,
            "kind": "logged",
            "log": self.log,
            "substructure": self.substructure.summary(),
            "substructure_text": self.substructure.text,
            "physical": self.physical,
            "replayed": self.replayed,
            "replay_mismatch_N": self.replay_mismatch,
            "scores": self.evaluation.to_dict(),
            "notes": list(self.notes),
            "warnings": list(self.warnings),
            "files": {k: str(p) for k, p in self.files.items()},
        }


def score_log(
    log_path: str | os.PathLike,
    substructure: NumericalSubstructure | str | os.PathLike | None = None,
    *,
    model: IdentifiedModel | str | os.PathLike,
    channel_map: str | os.PathLike | None = None,
    integrator: str | os.PathLike | None = None,
    scale: float | None = None,
    duration_s: float | None = None,
    out: str | os.PathLike | None = None,
    force: bool = False,
    progress: Progress | None = None,
) -> LoggedHybrid:
    """Score a logged hybrid test (any log forcetune reads) against its reference.

    The log must hold ``x_st``, ``f`` and ``f_des`` (mapped with ``channel_map``); the
    numerical DOFs are its ``x_num_<j>`` signals, or, without them, replayed through the
    integrator the controller ran (``integrator``, or the log's own attachment) from the
    logged ``x_st`` (:func:`forcetune.hybrid.logged.logged_series`).

    Parameters
    ----------
    log_path : path-like
    substructure : NumericalSubstructure, str or path-like, optional
        Default: the one the log carries (a forcetune log).
    model : IdentifiedModel or path-like
        The identified rig (the physical DOF of the reference).
    channel_map : path-like, optional
    integrator : path-like, optional
        ``forcetune.hybrid_step/1`` file, for a log without its numerical DOFs.
    scale, duration_s : float, optional
        Scale of the record and how much of it was played, for a log without ``a_g``
        (default the substructure file's).
    out : path-like, optional
        Write the result (``forcetune.hybrid/1``) there.
    force : bool
        Replace ``out``.
    progress : callable, optional

    Raises
    ------
    InputError
        A log without the signals, a substructure or integrator that does not fit.
    """
    from forcetune.fileio import strict_json
    from forcetune.hybrid.controller import HybridStep
    from forcetune.hybrid.file import parse_substructure
    from forcetune.hybrid.logged import logged_series
    from forcetune.hybrid.reference import references
    from forcetune.logs import open_log
    from forcetune.rig import parse_rig

    outputs = [out] if out is not None else []
    check_new(outputs, force, inputs=_paths(log_path, substructure, model, channel_map, integrator))
    with step(progress, "plan"):
        log = open_log(log_path, channel_map)
        mdl = model if isinstance(model, IdentifiedModel) else load_model(model)
        if substructure is None:
            text = log.attachment_text(SUBSTRUCTURE_ATTACHMENT)
            if text is None:
                raise InputError(f"{log_path}: the log carries no substructure; give its file")
            sub = parse_substructure(text, f"{log_path}:{SUBSTRUCTURE_ATTACHMENT}")
        else:
            sub = (
                substructure
                if isinstance(substructure, NumericalSubstructure)
                else load_substructure(substructure)
            )
        if integrator is not None:
            from forcetune.fileio import read_json

            step_doc, step_source = read_json(integrator, "integrator file"), str(integrator)
        elif INTEGRATOR_ATTACHMENT in log.attachments:
            step_doc = strict_json(log.attachment_text(INTEGRATOR_ATTACHMENT))
            step_source = f"{log_path}:{INTEGRATOR_ATTACHMENT}"
        else:
            step_doc = None
        hstep = None if step_doc is None else HybridStep.from_dict(step_doc, sub, step_source)
        s = mdl.structure
        logged = logged_series(
            log, sub, step=hstep, scale=scale, duration_s=duration_s, effective_mass=s.m_st
        )
    with step(progress, "evaluate"):
        physical = {"identified": (s.m_st, s.c_st, s.k_st)}
        rig_text = log.attachment_text("rig.toml")
        if rig_text is not None:
            t = parse_rig(rig_text, "rig").structure
            physical["truth"] = (t.m_st, t.c_st, t.k_st)
        refs = references(sub, logged.series.a_g, logged.series.sample_rate_hz, physical)
        evaluation = evaluate_series(logged.series, refs, ("physical", *sub.labels))
    result = LoggedHybrid(
        str(log_path), sub, logged.series, refs, evaluation, logged.replayed,
        logged.replay_mismatch,
        {k: dict(zip(("m_st", "c_st", "k_st"), v, strict=True)) for k, v in physical.items()},
        logged.notes, logged.warnings,
    )  # fmt: skip
    if out is not None:
        with step(progress, "export"):
            text = json.dumps(jsonable(result.summary()), indent=2, allow_nan=False) + "\n"
            result.files["result"] = Path(out)
            write_outputs({Path(out): lambda fh: fh.write(text.encode())}, force=force)
    return result
