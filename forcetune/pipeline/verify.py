"""The verify stage: does a coefficient file make the simulated rig track force?

:func:`verify` plays force tests on the rig simulator (the physical rig model of the rig
file, with its sensor noise; not the model the compensator was tuned on) with the
compensator in the loop and, side by side, with ``C2 = 1``:

1. a flat force multisine over the band (the identification grid, Schroeder phases;
   2 transient and 8 measured periods of 8 s by default) whose ``f/f_des`` is
   measured with the identification's periodic FRF estimator and compared with the spec:
   ``| |f/f_des| - 1 | <= magnitude tolerance`` and ``|angle(f/f_des) + 2 pi f tau_d| <=
   phase tolerance`` at every line of the band, ``tau_d`` the delay the coefficient file
   was designed for (``delay.designed_delay_s``);
2. a band-limited random force (16 s of Gaussian noise after one transient copy) scored by
   the RTHS benchmark's J1 (delay of the cross-correlation peak), J2 (normalised RMS
   error) and J3 (normalised peak error);
3. with ``perturb > 0``, the compensated multisine again on rigs drawn around the nominal
   one (:mod:`forcetune.verify.perturb`), for the distribution of the worst-case errors;
4. with ``nonlinear``, tests 1 and 2 on the nonlinear simulator too.

The peak force is chosen from the rig's limits (half of each, on every rig and with
either compensator: :mod:`forcetune.verify.plan`) unless given.  The check passes when
the compensated multisine meets the spec and no compensated run hits a limit (and, when
asked, on the nonlinear rig and on enough perturbed rigs).  Besides the measurement the
result holds the simulator's exact linear ``f/f_des`` at the lines and between them, so a
failure can be told apart from noise and from a resonance between the lines.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from forcetune.compensator import Coefficients, load_coefficients
from forcetune.compensator.prediction import Spec
from forcetune.errors import InputError
from forcetune.fileio import check_new, jsonable, write_outputs
from forcetune.history import load_history
from forcetune.logs import write_log
from forcetune.parallel import ExecutorOptions, check_reachable, run_map
from forcetune.progress import Progress, Steps
from forcetune.rig import Rig, load_rig
from forcetune.sysid.model import IdentifiedModel, load_model
from forcetune.verify.band import baseline_law, designed_delay, verification_band
from forcetune.verify.exact import exact_response
from forcetune.verify.history import HistoryCheck, check_history
from forcetune.verify.model_match import rig_model_mismatch
from forcetune.verify.perturb import EnsembleCheck, PerturbedRun, parse_ranges, perturbed_rigs
from forcetune.verify.plan import LIMIT_FRACTION, limit_uses, plan_force
from forcetune.verify.result import (
    HISTORY_LOG_FILES,
    VerifyResult,
    history_role,
    log_names,
)
from forcetune.verify.runs import (
    PerturbedItem,
    VerificationRuns,
    check_options,
    measure_perturbed,
    verdict_notes,
)
from forcetune.verify.signals import force_multisine, random_force, scaled

RESULT_FILE = "verify.json"
DEFAULT_PERIOD_S = 8.0
#: Measured periods.  On the paper rig, at the ~80 N that half its acceleration limit
#: allows, the largest standard deviation of |f/f_des| over the 157 lines is about 0.15 %
#: with 16 periods (0.25 % with 8), so noise moves the worst line by about 0.4 % (0.7 %)
#: against case 2's +-1 % target, of which the inner loop's own ripple already uses 0.75 %
#: (measured with benchmarks/chain.py over seeds).
DEFAULT_PERIODS = 16
DEFAULT_TRANSIENT_PERIODS = 2
RANDOM_PERIOD_S = 16.0


# -- what the check is judged against ---------------------------------------------------


# -- result ------------------------------------------------------------------------------


# -- the stage ---------------------------------------------------------------------------


#: The steps of :func:`verify`, with what each one does (for progress displays); a run
#: takes only those its options ask for.
STEPS = {
    "plan": "read the files, scale the force signals within the rig's limits",
    "verify": "verify force control on the simulator (vs C2 = 1)",
    "nonlinear": "the same on the nonlinear rig",
    "perturbed": "the compensator on perturbed rigs",
    "history": "the force history: compensator, C2 = 1, zero-delay and iterated drives",
    "write": "write verify.json and the logs",
}


def verify(
    coefficients: Coefficients | str | os.PathLike,
    rig: Rig | str | os.PathLike,
    *,
    band_hz: tuple[float, float] | None = None,
    spec: Spec | None = None,
    peak_force: float | None = None,
    seed: int = 0,
    noise: bool = True,
    nonlinear: bool = False,
    perturb: int = 0,
    perturb_ranges: dict[str, float] | list[str] | None = None,
    perturb_pass: float | None = None,
    period_s: float = DEFAULT_PERIOD_S,
    periods: int = DEFAULT_PERIODS,
    transient_periods: int = DEFAULT_TRANSIENT_PERIODS,
    random_period_s: float = RANDOM_PERIOD_S,
    phase_method: str = "schroeder",
    history: str | os.PathLike | None = None,
    history_scale: float = 1.0,
    model: str | os.PathLike | IdentifiedModel | None = None,
    iterations: int = 0,
    mass_kg: float | None = None,
    out_dir: str | os.PathLike | None = None,
    force: bool = False,
    executor: ExecutorOptions | None = None,
    progress: Progress | None = None,
) -> VerifyResult:
    """Verify a compensator on the rig simulator against a force-tracking spec.

    Parameters
    ----------
    coefficients : Coefficients or path-like
        The compensator (``forcetune.coefficients/1``); its rate must be the rig's outer
        rate.
    rig : Rig, str or path-like
        The simulated rig (a bundled rig's name or a rig file).
    band_hz : (float, float), optional
        Band of the check, Hz; default the band the coefficients were designed over.
        Must lie within the band of the model they were designed from.
    spec : Spec, optional
        Magnitude tolerance (fraction) and phase tolerance (degrees, against the designed
        delay); default +-2 % and +-3 degrees.
    peak_force : float, optional
        Peak of the force histories, N; default the largest within half of every rig limit.
    seed : int
        Seed of the excitations, the sensor noise and the perturbed rigs.
    noise : bool
        Sensor noise on (the ADCs quantise either way).
    nonlinear : bool
        Also run the nominal tests on the nonlinear simulator.
    perturb : int
        Perturbed rigs to repeat the compensated multisine on (0: none).
    perturb_ranges : dict or list of str, optional
        Ranges of the perturbation (:func:`forcetune.verify.perturb.parse_ranges`).
    perturb_pass : float, optional
        Fraction of the perturbed rigs that must pass for the verification to pass.
    period_s, periods, transient_periods : float, int, int
        The force multisine's period (line spacing ``1 / period_s``), measured periods and
        periods before them.
    random_period_s : float
        Length of the analysed random-force record, s (0: no random-force test).
    phase_method : {"schroeder", "optimised", "random"}
        Phases of the multisine.
    history : path-like, optional
        A force history or ground-motion record (or ``kanai-tajimi``,
        :func:`forcetune.history.load_history`) played too, with the compensator and
        with ``C2 = 1``, and with ``model`` as the zero-delay drive and the iterated drive
        (:mod:`forcetune.verify.history`); scored by J1-J3 over the record.
    history_scale : float
        Factor on the history's values (as ``drive --scale``).
    model : path-like or IdentifiedModel, optional
        The identified model, for the drives of ``history``.
    iterations : int
        Runs of the iterated drive after the zero-delay one.
    mass_kg : float, optional
        Mass of a ground motion's effective force, kg (default the model's, else the
        coefficient file's ``m_st``).
    out_dir : path-like, optional
        Directory for ``verify.json`` and the force-run logs.
    force : bool
        Replace existing files in ``out_dir``.
    executor : ExecutorOptions, optional
        Where the perturbed rigs' runs go (:func:`forcetune.parallel.run_map`; default the
        local process pool).  Each rig has its own noise seed, so the result is the same
        on every executor.
    progress : callable, optional
        ``progress(step, "start" | "done")`` around each step of :data:`STEPS` it takes
        (and the counts of the perturbed rigs done).

    Returns
    -------
    VerifyResult

    Raises
    ------
    InputError
        Unknown rig, unreadable coefficient file, coefficients at another rate than the
        rig's outer rate, a band outside the model's band, bad options, or existing
        outputs without ``force``.
    """
    t0 = time.perf_counter()
    if out_dir is not None:  # before anything is read: no output may replace an input
        names = [RESULT_FILE, *log_names(nonlinear).values()]
        if random_period_s == 0:
            names = [n for n in names if "random" not in n]
        if history is not None:
            names += list(HISTORY_LOG_FILES.values())
        read = [x for x in (coefficients, rig, history, model) if isinstance(x, (str, os.PathLike))]
        check_new([Path(out_dir) / n for n in names], force, inputs=read)
    steps = Steps(progress)
    steps("plan")
    coeffs, source, coeff_file = _load_coefficients(coefficients)
    rig = load_rig(rig) if not isinstance(rig, Rig) else rig
    fs = rig.controller.outer_rate_hz
    if abs(coeffs.sample_rate_hz - fs) > 1e-9 * fs:
        raise InputError(
            f"{source} runs at {coeffs.sample_rate_hz:g} Hz but rig {rig.name} runs its outer"
            f" loop at {fs:g} Hz"
        )
    spec = spec or Spec()
    check_options(periods, transient_periods, perturb, perturb_pass, random_period_s)
    if perturb:
        check_reachable(executor)
    ranges = parse_ranges(perturb_ranges)
    band, warnings = verification_band(coeffs, band_hz, fs, source)
    tau_file = designed_delay(coeffs)
    baseline = baseline_law(coeffs, rig, source, warnings)
    warnings += rig_model_mismatch(rig, coeffs.model, band, source)

    # The force histories, scaled within the limits of every rig and compensator run.
    ms = force_multisine(
        fs,
        band,
        period_s=period_s,
        periods=int(periods),
        transient_periods=int(transient_periods),
        seed=seed,
        phase_method=phase_method,
    )
    ensemble_rigs = perturbed_rigs(rig, int(perturb), seed, ranges) if perturb else []
    pairs = {"compensated": coeffs, "baseline": baseline}
    uses = [u for label, c in pairs.items() for u in limit_uses(rig, c, ms, label)]
    for pr in ensemble_rigs:
        uses += limit_uses(pr.rig, coeffs, ms, "compensated")
    plan = plan_force(uses, peak_force, LIMIT_FRACTION, "the force multisine")
    ms = scaled(ms, plan.peak_force)
    random_plan, rnd = plan, None
    if random_period_s:
        rnd = random_force(fs, band, period_s=random_period_s, seed=seed)
        r_uses = [u for label, c in pairs.items() for u in limit_uses(rig, c, rnd, label)]
        random_plan = plan_force(r_uses, peak_force, LIMIT_FRACTION, "the random force")
        rnd = scaled(rnd, random_plan.peak_force)

    steps("verify")
    tests = VerificationRuns(rig, pairs, ms, rnd, band, spec, seed, noise)
    compensated, base_check, tau_d = tests.checks(nonlinear=False, tau_file=tau_file)
    if tau_file is not None:
        delay_source = "coefficient file"
    elif tau_d is not None:
        delay_source = "fitted"
        warnings.append(
            f"{source} records no designed delay (delay.designed_delay_s): the phase is judged"
            f" against the delay fitted to the measured f/f_des ({1e3 * tau_d:.4g} ms)"
        )
    else:
        delay_source = "none"
    nl_checks = None
    if nonlinear:
        steps("nonlinear")
        nl_comp, nl_base, _ = tests.checks(nonlinear=True, tau_file=tau_d)
        nl_checks = {"compensated": nl_comp, "baseline": nl_base}
    ensemble = None
    if ensemble_rigs:
        steps.done()
        items = [PerturbedItem(tests, pr.rig, i, tau_d) for i, pr in enumerate(ensemble_rigs)]
        mapped = run_map(
            measure_perturbed, items, executor=executor, progress=progress, step="perturbed"
        )
        runs = [
            o.value if o.ok else PerturbedRun(f"perturbed rig {pr.rig.name}", failure=o.error)
            for pr, o in zip(ensemble_rigs, mapped.outcomes, strict=True)
        ]
        ensemble = EnsembleCheck(ensemble_rigs, runs, seed, ranges, perturb_pass)
    exact = exact_response(rig, coeffs, baseline, ms, band, tau_d, spec, compensated.multisine)
    warnings += verdict_notes(compensated, [base_check, *(nl_checks or {}).values()], exact)
    hist_check = None
    if history is not None:
        steps("history")
        hist_check = _history(
            rig, history, model, coeffs, baseline, iterations, mass_kg, seed, noise, nonlinear,
            history_scale,
        )  # fmt: skip
        warnings += [
            f"force history, {r.method}: {r.failure}" for r in hist_check.runs if r.failure
        ]

    result = VerifyResult(
        coefficients=coeffs,
        coefficients_file=coeff_file,
        baseline_coefficients=baseline,
        rig=rig,
        spec=spec,
        band_hz=band,
        designed_delay_s=tau_d,
        delay_source=delay_source,
        compensated=compensated,
        baseline=base_check,
        nonlinear=nl_checks,
        ensemble=ensemble,
        plan=plan,
        random_plan=random_plan,
        exact=exact,
        seed=seed,
        noise=noise,
        history=hist_check,
        warnings=warnings,
    )
    steps("write")
    files = _write(result, Path(out_dir), force) if out_dir is not None else []
    steps.done()
    return dataclasses.replace(result, files=files, wall_s=time.perf_counter() - t0)


def _load_coefficients(
    coefficients: Coefficients | str | os.PathLike,
) -> tuple[Coefficients, str, dict[str, Any]]:
    """The coefficients, their name for messages, and their file name and SHA-256."""
    if isinstance(coefficients, Coefficients):
        digest = hashlib.sha256(coefficients.to_json().encode()).hexdigest()
        return coefficients, "coefficients", {"file": None, "sha256": digest}
    path = Path(coefficients)
    coeffs = load_coefficients(path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return coeffs, str(path), {"file": path.name, "sha256": digest}


def _history(
    rig: Rig,
    history: str | os.PathLike,
    model: str | os.PathLike | IdentifiedModel | None,
    coeffs: Coefficients,
    baseline: Coefficients,
    iterations: int,
    mass_kg: float | None,
    seed: int,
    noise: bool,
    nonlinear: bool,
    scale: float = 1.0,
) -> HistoryCheck:
    """Load the history (and model) and play it every way."""
    mod = None
    if model is not None:
        mod = model if isinstance(model, IdentifiedModel) else load_model(model)
    st = (coeffs.model or {}).get("structure") if isinstance(coeffs.model, dict) else None
    m_st = mod.structure.m_st if mod is not None else (st or {}).get("m_st")
    hist = load_history(
        history,
        rig.controller.outer_rate_hz,
        mass_kg=mass_kg,
        default_mass_kg=m_st if isinstance(m_st, int | float) else None,
        scale=scale,
    )
    pairs = {"tuned": coeffs, "C2 = 1": baseline}
    return check_history(
        rig, hist, pairs, model=mod, iterations=iterations, seed=seed + 200, noise=noise,
        nonlinear=nonlinear,
    )  # fmt: skip


def _write(result: VerifyResult, out_dir: Path, force: bool) -> list[Path]:
    """verify.json and the nominal runs' logs, all or none."""
    logs = {k: r.log for k, r in result.runs.items()}
    if result.history is not None:
        logs.update({history_role(r.method): r.log for r in result.history.runs if r.log})
    names = {**log_names(result.nonlinear is not None), **HISTORY_LOG_FILES}
    names = {k: v for k, v in names.items() if k in logs}
    with tempfile.TemporaryDirectory(prefix="forcetune-verify-") as tmp:
        staged = {}
        for key, name in names.items():
            staged[out_dir / name] = write_log(logs[key], Path(tmp) / name)
        final = [out_dir / RESULT_FILE, *staged]
        d = dataclasses.replace(result, files=final).to_dict()
        text = (json.dumps(jsonable(d), indent=2, allow_nan=False) + "\n").encode("utf-8")
        writers = {out_dir / RESULT_FILE: lambda fh: fh.write(text)}
        for dest, src in staged.items():
            writers[dest] = lambda fh, src=src: fh.write(Path(src).read_bytes())
        return write_outputs(writers, force=force)
