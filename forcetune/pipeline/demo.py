"""The whole method on a bundled rig, one call: what ``forcetune demo`` runs.

excite -> simulate (position) -> identify -> tune -> verify (force runs on the simulator,
with the new coefficients and with ``C2 = 1``) -> report.  Every step is the same
pipeline function the individual commands call, and writes the same files, into one
directory::

    excitation.json, excitation.csv    the position multisine the rig plays
    position.mcap                      its simulated log
    model.json                         the identified model
    coeffs.json, coeffs-c2one.json     compensator coefficients and the C2 = 1 baseline
    coeffs.h, coeffs.mat               the coefficients as a C header and for MATLAB
    verify/verify.json, verify/*.mcap  the closed-loop check and its force-run logs
    report.html                        the post-test report

Nothing is taken from the rig file beyond what a lab knows of its own rig (the outer
rate and the limits); the structure, k_LC and the inner loop are identified from the log.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forcetune.compensator.levers import LEVER_KINDS, Lever
from forcetune.compensator.prediction import Spec
from forcetune.errors import InputError, Refused
from forcetune.fileio import check_new
from forcetune.history import load_history
from forcetune.pipeline.excite import ExciteResult, excite
from forcetune.pipeline.hybrid import HybridResult
from forcetune.pipeline.hybrid import output_paths as hybrid_paths
from forcetune.pipeline.identify import IdentifyResult, identify, read_logs
from forcetune.pipeline.report import ReportResult, report
from forcetune.pipeline.simulate import SimulateRun, simulate_to_log
from forcetune.pipeline.tune import SpecNotMet, TuneOptions, TuneResult, tune
from forcetune.pipeline.verify import verify
from forcetune.progress import Progress
from forcetune.progress import step as progress_step
from forcetune.rig import DEFAULT_RIG, Rig, load_rig
from forcetune.simulator.response import true_parameters
from forcetune.sysid.model import IdentifiedModel
from forcetune.verify.history import DRIVE_LIMIT_FRACTION, history_scale_within_limits
from forcetune.verify.result import HISTORY_LOG_FILES, LOG_FILES, VerifyResult

#: The steps, in order, with what each one does (for progress displays).
STEPS = {
    "excite": "design the position multisine",
    "simulate": "play it on the simulated rig (position mode)",
    "identify": "identify inner loop, structure and k_LC",
    "tune": "tune the compensator",
    "verify": "verify force control on the simulator (vs C2 = 1; and the bundled"
    " ground-motion record as a force history, also as zero-delay and iterated drives)",
    "hybrid": "a real-time hybrid simulation: the bundled three-storey frame on the rig's"
    " structure under the bundled record, scored against the reference (J1-J9)",
    "report": "write the report",
}

#: The numerical substructure of the demo's hybrid step, and the share of the rig's
#: tightest limit its record is scaled to.
DEMO_SUBSTRUCTURE = "three-storey-frame"
DEMO_LIMIT_USE = 0.5

#: The force history of the demo's effective-force step: the bundled record, whose effective
#: force on the identified mass is played with the compensator, with C2 = 1, and as the
#: zero-delay drive iterated on the rig.
DEMO_HISTORY = "kanai-tajimi"
#: Runs of the iterated drive after the zero-delay one.
HISTORY_ITERATIONS = 3

#: Acceptance targets of the bundled rigs (issue 6): magnitude and phase tolerance.
TARGETS = {"paper-case1": Spec(0.02, 3.0), "paper-case2": Spec(0.01, 2.0)}
#: Transient periods of the demo's position multisine when its first run shows a
#: start-up transient.  The structure of paper-case1 (the default rig) rings down slowly:
#: its first measured period differs from the later ones in x_st by 16 % after one
#: transient period of 8 s, 3.7 % after two, 0.18 % after four (still 31x the noise),
#: 0.04 % (4.5x) after five and below the noise (0.8x) after six.  The other bundled
#: rigs settle within one, and keep the excitation of ``forcetune excite``'s defaults.
SETTLED_TRANSIENT_PERIODS = 6


def start_up_transient(model: IdentifiedModel) -> str | None:
    """What identify found of a start-up transient in the measured periods, or None.

    Parameters
    ----------
    model : IdentifiedModel
        Its ``quality["transient"]`` entries (one per log and channel).
    """
    sig = [t for t in model.quality.get("transient", []) if t.get("significant")]
    if not sig:
        return None
    worst = max(sig, key=lambda t: t["level"])
    return (
        f"the first measured period differed from the others by {100 * worst['level']:.3g} %"
        f" in {worst['channel']} ({worst['ratio']:.3g}x noise): the structure had not settled"
    )


#: Spec for any other rig.
DEFAULT_SPEC = Spec(0.02, 3.0)

#: Parameters compared with the rig's truth in the summary, with their units.
PARAMETERS = {
    "tau_s": "s",
    "m_st": "kg",
    "c_st": "N s/m",
    "k_st": "N/m",
    "f_n_hz": "Hz",
    "zeta": "",
    "k_lc": "N/m",
}



def output_paths(out_dir: str | os.PathLike) -> dict[str, Path]:
    """The files the demo writes into ``out_dir``, by role."""
    d = Path(out_dir)
    return {
        "excitation": d / "excitation.json",
        "excitation_csv": d / "excitation.csv",
        "position_log": d / "position.mcap",
        "model": d / "model.json",
        "coefficients": d / "coeffs.json",
        "baseline_coefficients": d / "coeffs-c2one.json",
        "c_header": d / "coeffs.h",
        "matlab": d / "coeffs.mat",
        "verify": d / "verify" / "verify.json",
        "hybrid": d / "hybrid" / "hybrid.json",
        "report": d / "report.html",
    }


@dataclass(eq=False)
class DemoResult:
    """Everything :func:`demo` produced.

    Attributes
    ----------
    rig : Rig
    spec : Spec
        The acceptance spec the force control was verified against.
    truth : dict
        The rig's true parameters (:func:`forcetune.simulator.true_parameters`).
    excitation, position, identified, tuned, verified, reported
        The results of the steps.
    hybridised : HybridResult or None
        The hybrid step's (None when it did not run: the notes say why).
    files : dict of str to Path
        The artefacts by role (see :func:`output_paths`), plus the verify logs.
    notes : list of str
        What the chain decided on its own (a band narrowed to what the rig can track).
    step_s : dict of str to float
        Wall time of each step, s.
    wall_s : float
        Wall time of the whole chain, s.
    """

    rig: Rig
    spec: Spec
    truth: dict[str, float]
    excitation: ExciteResult
    position: SimulateRun
    identified: IdentifyResult
    tuned: TuneResult
    verified: VerifyResult
    reported: ReportResult | None
    hybridised: HybridResult | None = None
    files: dict[str, Path] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    step_s: dict[str, float] = field(default_factory=dict)
    wall_s: float = float("nan")

    @property
    def passed(self) -> bool:
        """Force control met the spec on the simulator."""
        return self.verified.passed

    def parameters(self) -> dict[str, dict[str, float]]:
        """Identified against true values: ``{name: {identified, std, true, error}}``.

        ``error`` is relative (identified / true - 1); ``tau_s`` is the pure-delay fit,
        compared with the same fit of the simulator's exact inner-loop FRF.
        """
        m = self.identified.model
        st, std = m.structure, m.structure.std
        ident = {
            "tau_s": (m.inner_loop.tau_s, m.inner_loop.tau_std_s),
            "m_st": (st.m_st, std["m_st"]),
            "c_st": (st.c_st, std["c_st"]),
            "k_st": (st.k_st, std["k_st"]),
            "f_n_hz": (st.f_n_hz, std["f_n_hz"]),
            "zeta": (st.zeta, std["zeta"]),
            "k_lc": (m.compliance.k_lc, m.compliance.k_lc_std),
        }
        return {
            name: {
                "identified": value,
                "std": sd,
                "true": self.truth[name],
                "error": value / self.truth[name] - 1.0,
                "unit": PARAMETERS[name],
            }
            for name, (value, sd) in ident.items()
        }

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (what ``forcetune demo --json`` prints)."""
        v = self.verified.summary()
        keys = ("pass", "magnitude_min", "magnitude_max", "phase_error_max_deg",
                "nrms_error", "peak_error", "nrms_error_aligned", "peak_error_aligned",
                "delay_ms")  # fmt: skip
        b = v["baseline"]
        t = self.tuned.summary()
        return {
            "rig": self.rig.name,
            "pass": self.passed,
            "spec": {"magnitude": self.spec.magnitude, "phase_deg": self.spec.phase_deg},
            "band_hz": v["band_hz"],
            "parameters": self.parameters(),
            "force_tracking": {
                "compensated": {k: v[k] for k in keys},
                "baseline": {k: b[k] for k in keys if k in b},
                "baseline_at_hz": b.get("magnitude_min_hz"),
                "designed_delay_s": v["spec"]["designed_delay_s"],
            },
            "tune": {
                "form": t["form"],
                "format": t["format"],
                "force_feedback": t["force_feedback"],
                "designed_delay_s": t["designed_delay_s"],
                "robust_fraction": t["robust_fraction"],
                "least_distance_to_minus_one": t["robustness"]["least_distance_to_minus_one"],
                "within_robust_spec_fraction": None
                if t["monte_carlo"] is None
                else t["monte_carlo"]["within_robust_spec_fraction"],
            },
            "reasons": v["reasons"],
            "force_history": v.get("history"),
            "hybrid": None if self.hybridised is None else _hybrid_summary(self.hybridised),
            "notes": list(self.notes),
            "warnings": list(self.identified.model.warnings) + list(v["warnings"]),
            "report_bytes": None if self.reported is None else self.reported.size_bytes,
            "steps_s": dict(self.step_s),
            "wall_s": self.wall_s,
            "files": {k: str(p) for k, p in self.files.items()},
        }


def _hybrid_summary(h: HybridResult) -> dict[str, Any]:
    """The demo's summary of its hybrid step."""
    s = h.summary()
    return {
        "substructure": s["substructure"]["name"],
        "record": {k: s["record"][k] for k in ("file", "scale", "peak_g", "duration_s")},
        "compensation": s["compensation"]["description"],
        "stability": {
            k: s["stability"][k]
            for k in ("stable", "critical_added_delay_s", "stability_margin", "stable_within_ranges")
        },
        "run": {k: s["run"][k] for k in ("duration_s", "realtime_factor", "stopped", "interlock")},
        "J": {ref: s["scores"][ref]["J"] for ref in ("identified", "truth") if ref in s["scores"]},
        "criteria": {
            "J1": "tracking delay f vs f_des (ms)",
            "J2": "f vs f_des, RMS",
            "J3": "f vs f_des, peak",
            **{
                st[f"{key}_index"]: f"{st['label']}, {kind}"
                for st in s["scores"]["identified"]["storeys"]
                for key, kind in (("rms", "RMS"), ("peak", "peak"))
            },
        },
        "J2_aligned": s["scores"]["identified"]["J2_aligned"],
        "coupling_rms_error": s["scores"]["identified"]["coupling_rms_error"],
    }


def hybrid_step(
    out_dir: Path,
    rig: Rig,
    *,
    model: Path,
    coefficients: Path,
    seed: int,
    force: bool,
    substructure: str = DEMO_SUBSTRUCTURE,
) -> tuple[HybridResult | None, str | None]:
    """The demo's hybrid simulation: the bundled frame on the rig's structure, the bundled
    record scaled to :data:`DEMO_LIMIT_USE` of the rig's tightest limit.

    Returns
    -------
    result : HybridResult or None
    note : str or None
        Why it did not run (a frame that does not suit the rig, a test predicted
        unstable), or that the interlock stopped it.
    """
    from forcetune.hybrid.plan import HybridOptions
    from forcetune.pipeline.hybrid import hybrid

    try:
        result = hybrid(
            substructure, model=model, coefficients=coefficients, rig=rig, out_dir=out_dir,
            options=HybridOptions(limit_use=DEMO_LIMIT_USE), seed=seed, force=force,
        )  # fmt: skip
    except Refused as exc:
        return None, f"hybrid: {exc}"
    except InputError as exc:
        return None, f"hybrid: not run on {rig.name}: {exc}"
    if result.stopped:
        return result, f"hybrid: {result.run.result.interlock.message}"
    return result, None


def demo_record_scale(rig: Rig, history: str | os.PathLike, model: IdentifiedModel) -> float:
    """The factor the demo plays its force history by: 1, or less where the zero-delay
    drive of the record would exceed the rig's limits
    (:func:`~forcetune.verify.history.history_scale_within_limits`)."""
    hist = load_history(
        history, rig.controller.outer_rate_hz, default_mass_kg=model.structure.m_st
    )
    return history_scale_within_limits(rig, hist, model)


def lever_to_pull(levers: list[Lever]) -> Lever | None:
    """The lever the demo pulls when tune names some: the first that meets both specs of
    force feedback, a softer spring (the full band kept) and a narrower band."""
    for kind in LEVER_KINDS:
        for lever in levers:
            if lever.kind == kind and lever.meets:
                return lever
    return None


def demo(
    rig: Rig | str | os.PathLike = DEFAULT_RIG,
    out_dir: str | os.PathLike = "forcetune-demo",
    *,
    seed: int = 0,
    spec: Spec | None = None,
    write_report: bool = True,
    history: str | os.PathLike | None = DEMO_HISTORY,
    substructure: str | None = DEMO_SUBSTRUCTURE,
    force: bool = False,
    progress: Progress | None = None,
) -> DemoResult:
    """Run the whole chain on a rig's simulator and write every artefact into ``out_dir``.

    Parameters
    ----------
    rig : Rig, str or path-like
        A bundled rig name (``forcetune rigs``) or a rig file.
    out_dir : path-like
        Directory for the artefacts (created if missing).
    seed : int
        Seed of the excitations and sensor noise (runs repeat exactly).
    spec : Spec, optional
        Force-tracking acceptance spec; default :data:`TARGETS` for the bundled rigs,
        else :data:`DEFAULT_SPEC`.
    write_report : bool
        Write ``report.html`` (the slowest step).
    history : path-like or None
        The force history of the effective-force step (default the bundled record,
        :data:`DEMO_HISTORY`; None: no such step).
    substructure : str or None
        The numerical substructure of the hybrid step (default the bundled frame,
        :data:`DEMO_SUBSTRUCTURE`; None: no such step).
    force : bool
        Replace artefacts of an earlier demo in ``out_dir``.
    progress : callable, optional
        ``progress(step, "start" | "done")`` around each step of :data:`STEPS`.

    Returns
    -------
    DemoResult

    Raises
    ------
    InputError
        Unknown rig, or an artefact that exists (without ``force``).
    """
    t_all = time.perf_counter()
    files = output_paths(out_dir)
    if Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise InputError(f"{out_dir} is not a directory")
    check_new(
        [p for k, p in files.items() if (write_report or k != "report") and k != "hybrid"]
        + [
            files["verify"].parent / name
            for name in (*LOG_FILES.values(), *HISTORY_LOG_FILES.values())
        ]
        + ([] if substructure is None else list(hybrid_paths(files["hybrid"].parent).values())),
        force,
        inputs=[rig if isinstance(rig, (str, os.PathLike)) else None],
    )
    rig = rig if isinstance(rig, Rig) else load_rig(rig)
    spec = spec or TARGETS.get(rig.name, DEFAULT_SPEC)
    step_s: dict[str, float] = {}

    def step(name: str, fn: Callable[[], Any]) -> Any:
        with progress_step(progress, name):
            t0 = time.perf_counter()
            out = fn()
            step_s[name] = step_s.get(name, 0.0) + time.perf_counter() - t0
        return out

    stem = files["excitation"].with_suffix("")
    notes: list[str] = []

    def position_run(
        transient_periods: int, replace: bool
    ) -> tuple[ExciteResult, SimulateRun, IdentifyResult]:
        ex = step(
            "excite",
            lambda: excite(
                stem, rig=rig, formats=("csv",), seed=seed, force=replace,
                transient_periods=transient_periods,
            ),
        )  # fmt: skip
        run = step(
            "simulate",
            lambda: simulate_to_log(
                files["position_log"], rig=rig, excitation=ex.excitation, seed=seed + 1,
                force=replace,
            ),
        )  # fmt: skip
        ident = step(
            "identify",
            lambda: identify(read_logs([run.path]), out=files["model"], force=replace),
        )
        return ex, run, ident

    periods = 1
    ex, run, ident = position_run(periods, force)
    transient = start_up_transient(ident.model)
    if transient is not None:
        # What identify's warning asks for: more transient periods (these files are the
        # demo's own, written a moment ago).
        notes.append(
            f"identify: {transient}; excited again with {SETTLED_TRANSIENT_PERIODS} transient"
            " periods"
        )
        periods = SETTLED_TRANSIENT_PERIODS
        ex, run, ident = position_run(periods, True)

    def tune_on(options: TuneOptions, replace: bool) -> TuneResult:
        return tune(
            files["model"], files["coefficients"], options=options,
            baseline_out=files["baseline_coefficients"], header=files["c_header"],
            matlab=files["matlab"], rig=rig, replace=replace,
        )  # fmt: skip

    def run_tune() -> TuneResult:
        nonlocal rig, ex, run, ident
        options = TuneOptions(spec=spec, seed=seed)
        try:
            return tune_on(options, force)
        except SpecNotMet as exc:
            lever = lever_to_pull(exc.levers)
            if lever is None:
                raise
            # What a test engineer does next: pull the lever tune names, and say so.
            notes.append(f"tune: {exc.attainability.message()}; pulled the lever: {lever.text}")
            if lever.kind == "softer spring":
                # The spring is changed on the rig and the chain run again from the
                # position test: the new spring's inner loop is identified, not assumed.
                k = float(lever.values["k_lc_n_per_m"])
                rig = dataclasses.replace(rig, compliance=dataclasses.replace(rig.compliance,
                                                                              k_lc=k))  # fmt: skip
                ex, run, ident = position_run(periods, True)
                return tune_on(options, True)
            if lever.kind == "force feedback":
                return tune_on(options.replace(force_feedback="on"), True)
            lo, hi = lever.values["band_hz"]
            return tune_on(options.replace(band_hz=(lo, hi)), True)

    tuned = step("tune", run_tune)
    record_scale = 1.0
    if history is not None:
        record_scale = demo_record_scale(rig, history, ident.model)
        if record_scale < 1.0:
            notes.append(
                f"verify: the record's zero-delay drive would exceed this rig's limits at full"
                f" scale; it is played scaled by {record_scale:.3g}"
                f" ({100 * DRIVE_LIMIT_FRACTION:.0f} % of the largest scale within them)"
            )
    ver = step(
        "verify",
        lambda: verify(
            files["coefficients"],
            rig,
            spec=spec,
            seed=seed + 2,
            history=history,
            history_scale=record_scale,
            model=files["model"] if history is not None else None,
            iterations=HISTORY_ITERATIONS if history is not None else 0,
            out_dir=files["verify"].parent,
            force=force,
        ),
    )
    hyb = None
    if substructure is not None:
        hyb, note = step(
            "hybrid",
            lambda: hybrid_step(
                files["hybrid"].parent, rig, model=files["model"],
                coefficients=files["coefficients"], seed=seed + 3, force=force,
                substructure=substructure,
            ),
        )  # fmt: skip
        if note:
            notes.append(note)
    if hyb is None:
        files.pop("hybrid")
    else:
        files.update({f"hybrid_{role}": p for role, p in hyb.files.items() if role != "result"})
    rep = None
    if write_report:
        rep = step(
            "report",
            lambda: report(
                [run.path],
                out=files["report"],
                model=files["model"],
                coefficients=files["coefficients"],
                verify=files["verify"],
                hybrid=files["hybrid"] if hyb is not None else None,
                force=force,
            ),
        )
    else:
        files.pop("report")
    files.update(
        {f"verify_{Path(f).stem}": Path(f) for f in ver.files if Path(f).suffix == ".mcap"}
    )
    truth = true_parameters(rig, ex.excitation.frequencies_hz)
    return DemoResult(
        rig=rig,
        spec=spec,
        truth=truth,
        excitation=ex,
        position=run,
        identified=ident,
        tuned=tuned,
        verified=ver,
        reported=rep,
        hybridised=hyb,
        files=files,
        notes=notes,
        step_s=step_s,
        wall_s=time.perf_counter() - t_all,
    )
