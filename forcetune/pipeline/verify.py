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
import datetime as _dt
import hashlib
import json
import math
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from forcetune import __version__
from forcetune.compensator import Coefficients, c2_one, load_coefficients
from forcetune.compensator.prediction import Spec, TrackingError, tracking_error
from forcetune.errors import InputError
from forcetune.excitation import Multisine
from forcetune.fileio import check_new, jsonable, write_outputs
from forcetune.history import load_history
from forcetune.logs import write_log
from forcetune.rig import Rig, load_rig
from forcetune.simulator import force_frf, force_loop_poles
from forcetune.sysid.model import IdentifiedModel, load_model
from forcetune.verify.check import (
    ForceCheck,
    ForceRun,
    loop_instability,
    measure_multisine,
    measure_random,
    run_force_test,
)
from forcetune.verify.history import HistoryCheck, check_history
from forcetune.verify.model_match import rig_model_mismatch
from forcetune.verify.perturb import EnsembleCheck, check_count, parse_ranges, perturbed_rigs
from forcetune.verify.plan import LIMIT_FRACTION, ForcePlan, limit_uses, plan_force
from forcetune.verify.signals import force_multisine, random_force, scaled

FORMAT = "forcetune.verify/1"
RESULT_FILE = "verify.json"
#: Log files written with ``out_dir``, by run.
LOG_FILES = {
    "compensated_multisine": "force-multisine.mcap",
    "compensated_random": "force-random.mcap",
    "baseline_multisine": "baseline-multisine.mcap",
    "baseline_random": "baseline-random.mcap",
}
#: Logs of a force history's runs (``history``), by role.
HISTORY_LOG_FILES = {
    "history_tuned": "history-tuned.mcap",
    "history_c2_one": "history-c2one.mcap",
    "history_zero_delay_drive": "history-drive.mcap",
    "history_iterated_drive": "history-iterated.mcap",
}
DEFAULT_BAND_HZ = (0.5, 20.0)
DEFAULT_PERIOD_S = 8.0
#: Measured periods.  On the paper rig, at the ~80 N that half its acceleration limit
#: allows, the largest standard deviation of |f/f_des| over the 157 lines is about 0.15 %
#: with 16 periods (0.25 % with 8), so noise moves the worst line by about 0.4 % (0.7 %)
#: against case 2's +-1 % target, of which the inner loop's own ripple already uses 0.75 %
#: (measured with benchmarks/chain.py over seeds).
DEFAULT_PERIODS = 16
DEFAULT_TRANSIENT_PERIODS = 2
RANDOM_PERIOD_S = 16.0
#: Points of the exact linear response per line spacing, between the measured lines.
DENSE = 8


# -- what the check is judged against ---------------------------------------------------
def _model_bands(coefficients: Coefficients) -> tuple[tuple | None, tuple | None]:
    """(model band, design band) recorded in a coefficient file, Hz (None if absent)."""
    m = coefficients.model if isinstance(coefficients.model, dict) else {}

    def pair(v: Any) -> tuple[float, float] | None:
        try:
            lo, hi = (float(x) for x in v)
        except (TypeError, ValueError):
            return None
        return (lo, hi) if math.isfinite(lo) and math.isfinite(hi) and lo < hi else None

    prov = m.get("provenance") if isinstance(m.get("provenance"), dict) else {}
    il = m.get("inner_loop") if isinstance(m.get("inner_loop"), dict) else {}
    design = m.get("design") if isinstance(m.get("design"), dict) else {}
    model_band = pair(prov.get("band_hz")) or pair(il.get("band_hz"))
    design_band = pair(design.get("band_hz"))
    return model_band, design_band


def verification_band(
    coefficients: Coefficients,
    band_hz: tuple[float, float] | None,
    sample_rate_hz: float,
    source: str,
) -> tuple[tuple[float, float], list[str]]:
    """The band to verify over and notes on how it was chosen.

    Default: the band the coefficients were designed over, else the model's band, else
    :data:`DEFAULT_BAND_HZ`.  A band given must lie within the model's band (a
    compensator says nothing outside the band its model was identified on).

    Raises
    ------
    InputError
        A band that is not increasing and positive, reaches Nyquist, or leaves the
        model's band.
    """
    notes: list[str] = []
    model_band, design_band = _model_bands(coefficients)
    if band_hz is None:
        band = design_band or model_band
        if band is None:
            band = DEFAULT_BAND_HZ
            notes.append(
                f"{source} records no model or design band: verified over"
                f" {band[0]:g}-{band[1]:g} Hz"
            )
    else:
        band = (float(band_hz[0]), float(band_hz[1]))
    lo, hi = band
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise InputError(f"band {lo:g}-{hi:g} Hz is not an increasing pair of positive frequencies")
    if hi >= sample_rate_hz / 2:
        raise InputError(f"band top {hi:g} Hz is not below Nyquist ({sample_rate_hz / 2:g} Hz)")
    if band_hz is not None and model_band is not None:
        m_lo, m_hi = model_band
        tol = 1e-9 * max(1.0, m_hi)
        if lo < m_lo - tol or hi > m_hi + tol:
            raise InputError(
                f"band {lo:g}-{hi:g} Hz is outside the band of the model {source} was"
                f" designed from ({m_lo:g}-{m_hi:g} Hz)"
            )
    return (float(lo), float(hi)), notes


def designed_delay(coefficients: Coefficients) -> float | None:
    """``delay.designed_delay_s`` of a coefficient file, s (None if absent or invalid)."""
    v = coefficients.delay.get("designed_delay_s") if isinstance(coefficients.delay, dict) else None
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) and v >= 0 else None


def _model_k_lc(coefficients: Coefficients) -> float | None:
    comp = coefficients.model.get("compliance") if isinstance(coefficients.model, dict) else None
    try:
        k = float(comp["k_lc"])  # type: ignore[index]
    except (TypeError, KeyError, ValueError):
        return None
    return k if math.isfinite(k) and k > 0 else None


# -- result ------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class VerifyResult:
    """What :func:`verify` found.

    Attributes
    ----------
    coefficients : Coefficients
    coefficients_file : dict
        ``file`` (name) and ``sha256`` of the coefficient file.
    baseline_coefficients : Coefficients
        The ``C2 = 1`` law run side by side.
    rig : Rig
    spec : Spec
    band_hz : (float, float)
    designed_delay_s : float or None
        ``tau_d`` the phase is judged against, s.
    delay_source : str
        ``coefficient file``, ``fitted`` (minimax fit of the measured phase) or ``none``
        (no designed delay and no measurement to fit one to).
    compensated, baseline : ForceCheck
        Linear simulator.
    nonlinear : dict of str to ForceCheck, optional
        ``compensated`` and ``baseline`` on the nonlinear simulator.
    ensemble : EnsembleCheck, optional
    plan, random_plan : ForcePlan
        Peak force of the multisine and of the random force.
    exact : dict
        The simulator's exact linear ``f/f_des`` (at the lines, and between them).
    seed : int
    noise : bool
    history : HistoryCheck, optional
        A force history played every way (:mod:`forcetune.verify.history`).
    warnings : list of str
    files : list of Path
    wall_s : float
    """

    coefficients: Coefficients
    coefficients_file: dict[str, Any]
    baseline_coefficients: Coefficients
    rig: Rig
    spec: Spec
    band_hz: tuple[float, float]
    designed_delay_s: float | None
    delay_source: str
    compensated: ForceCheck
    baseline: ForceCheck
    nonlinear: dict[str, ForceCheck] | None
    ensemble: EnsembleCheck | None
    plan: ForcePlan
    random_plan: ForcePlan
    exact: dict[str, Any]
    seed: int
    noise: bool
    history: HistoryCheck | None = None
    warnings: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    wall_s: float = float("nan")

    @property
    def passed(self) -> bool:
        """The verdict: compensated runs meet the spec, and every asked criterion holds."""
        ok = self.compensated.passed
        if self.nonlinear is not None:
            ok = ok and self.nonlinear["compensated"].passed
        if self.ensemble is not None and self.ensemble.passed is not None:
            ok = ok and self.ensemble.passed
        return bool(ok)

    @property
    def runs(self) -> dict[str, ForceRun]:
        """The nominal rig's runs by name (``compensated_multisine``, ...)."""
        out = {}
        for prefix, checks in (("", self._linear), ("nonlinear_", self.nonlinear or {})):
            for label, check in checks.items():
                out[f"{prefix}{label}_multisine"] = check.multisine
                if check.random is not None:
                    out[f"{prefix}{label}_random"] = check.random
        return out

    @property
    def _linear(self) -> dict[str, ForceCheck]:
        return {"compensated": self.compensated, "baseline": self.baseline}

    def reasons(self) -> list[str]:
        """Why the verification failed (empty when it passed)."""
        out = []
        checks = [("", self.compensated)]
        if self.nonlinear is not None:
            checks.append(("nonlinear simulator: ", self.nonlinear["compensated"]))
        for where, c in checks:
            t = c.multisine.tracking
            if t is not None and t.spec_ratio > 1.0:
                out.append(
                    f"{where}f/f_des outside the spec (+-{100 * self.spec.magnitude:g} %,"
                    f" +-{self.spec.phase_deg:g} deg): |f/f_des| {t.magnitude_min:.4f} at"
                    f" {t.magnitude_min_hz:g} Hz to {t.magnitude_max:.4f} at"
                    f" {t.magnitude_max_hz:g} Hz, phase error up to {t.phase_error_max_deg:.3g} deg"
                )
            out += [where + f for f in c.failures]
        e = self.ensemble
        if e is not None and e.passed is False:
            out.append(
                f"perturbed rigs: {int(e.passed_each.sum())} of {e.n} pass"
                f" ({100 * e.pass_fraction:.0f} %), the rule asks {100 * e.pass_rule:.0f} %"
            )
        return out

    def _excitations(self) -> dict[str, Any]:
        ms, rnd = self.compensated.multisine.excitation, self.compensated.random
        d = {"multisine": _excitation_summary(ms, self.plan)}
        if rnd is not None:
            d["random"] = _excitation_summary(rnd.excitation, self.random_plan)
        return d

    def summary(self) -> dict[str, Any]:
        """What ``verify --json`` prints: :meth:`to_dict` without the FRF arrays."""
        d = self.to_dict()
        d.pop("frf")
        return d

    def to_dict(self) -> dict[str, Any]:
        """The ``forcetune.verify/1`` result (``verify.json``), JSON-ready."""
        comp = self.compensated.summary()
        d: dict[str, Any] = {"format": FORMAT, "pass": self.passed}
        for key in ("band_hz", "magnitude_min", "magnitude_max", "phase_error_max_deg",
                    "nrms_error", "peak_error", "delay_ms"):  # fmt: skip
            d[key] = comp.pop(key)
        d["band_hz"] = list(self.band_hz)
        d.update(comp)
        d["reasons"] = self.reasons()
        d["spec"] = {
            "magnitude_tolerance": self.spec.magnitude,
            "phase_tolerance_deg": self.spec.phase_deg,
            "designed_delay_s": self.designed_delay_s,
            "designed_delay_source": self.delay_source,
            "band_hz": list(self.band_hz),
        }
        d["baseline"] = self.baseline.summary()
        d["nonlinear"] = (
            None
            if self.nonlinear is None
            else {
                **self.nonlinear["compensated"].summary(),
                "baseline": self.nonlinear["baseline"].summary(),
            }
        )
        d["rig"] = {
            "name": self.rig.name,
            "source": self.rig.source,
            "sha256": hashlib.sha256(self.rig.to_toml().encode("utf-8")).hexdigest(),
        }
        d["coefficients"] = dict(self.coefficients_file)
        d["sample_rate_hz"] = self.rig.controller.outer_rate_hz
        d["seed"] = self.seed
        d["noise"] = self.noise
        d["excitation"] = self._excitations()
        d["exact_linear"] = self.exact
        d["perturb"] = None if self.ensemble is None else self.ensemble.to_dict()
        d["history"] = None if self.history is None else self.history.to_dict()
        d["frf"] = {}
        for prefix, checks in (("", self._linear), ("nonlinear_", self.nonlinear or {})):
            for label, check in checks.items():
                frf = check.multisine.frf
                d["frf"][prefix + label] = None if frf is None else frf.to_dict()
        written = {Path(f).name for f in self.files}
        names = {**_log_names(self.nonlinear is not None), **HISTORY_LOG_FILES}
        logs = {k: v for k, v in names.items() if v in written}
        d["logs"] = logs or None
        d["warnings"] = list(self.warnings)
        d["toolkit_version"] = __version__
        d["created"] = (
            _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds").replace("+00:00", "Z")
        )
        d["wall_s"] = self.wall_s
        d["files"] = [str(f) for f in self.files]
        return jsonable(d)


def _excitation_summary(ms: Multisine, plan: ForcePlan) -> dict[str, Any]:
    return {
        "id": ms.id,
        "lines": int(ms.lines.size),
        "f_lo_hz": float(ms.frequencies_hz[0]),
        "f_hi_hz": float(ms.frequencies_hz[-1]),
        "period_s": ms.period_s,
        "periods": ms.periods,
        "transient_periods": ms.transient_periods,
        "duration_s": ms.duration_s,
        "peak_n": ms.peak,
        "rms_n": ms.rms,
        "crest_factor": ms.crest_factor,
        "plan": plan.to_dict(),
    }


def _log_names(nonlinear: bool) -> dict[str, str]:
    names = dict(LOG_FILES)
    if nonlinear:
        names.update({f"nonlinear_{k}": f"nonlinear-{v}" for k, v in LOG_FILES.items()})
    return names


# -- the stage ---------------------------------------------------------------------------
def _exact(
    rig: Rig,
    coefficients: Coefficients,
    baseline: Coefficients,
    ms: Multisine,
    band: tuple[float, float],
    tau_d: float | None,
    spec: Spec,
    measured: ForceRun,
) -> dict[str, Any]:
    """The simulator's exact linear f/f_des at the lines and between them, and its poles."""
    f = ms.frequencies_hz
    f = f[(f >= band[0] * (1 - 1e-12)) & (f <= band[1] * (1 + 1e-12))]
    out: dict[str, Any] = {}
    for label, c in (("compensated", coefficients), ("baseline", baseline)):
        h = force_frf(rig, c, f)["f"]
        out[label] = _tracking_dict(tracking_error(f, h, tau_d, spec))
        if label == "compensated" and measured.frf is not None:
            dev = measured.frf.h / h - 1.0
            out["measured_deviation_max"] = float(np.max(np.abs(dev)))
            out["measured_deviation_max_sigma"] = float(
                np.max(np.abs(measured.frf.h - h) / np.maximum(measured.frf.std, 1e-300))
            )
    poles = force_loop_poles(rig, coefficients)
    out["max_pole_radius"] = float(
        max(np.max(np.abs(poles)), np.max(np.abs(coefficients.g_r.poles()), initial=0.0))
    )
    out["stable"] = out["max_pole_radius"] < 1.0
    step = ms.frequency_resolution_hz / DENSE
    dense = np.arange(band[0], band[1] + 0.5 * step, step)
    dense = dense[dense <= band[1] * (1 + 1e-12)]
    out["between_lines"] = _tracking_dict(
        tracking_error(dense, force_frf(rig, coefficients, dense)["f"], tau_d, spec)
    )
    out["between_lines"]["points"] = int(dense.size)
    return out


def _tracking_dict(t: TrackingError) -> dict[str, Any]:
    d = t.to_dict()
    d.pop("spec")
    return d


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
    model: str | os.PathLike | IdentifiedModel | None = None,
    iterations: int = 0,
    mass_kg: float | None = None,
    out_dir: str | os.PathLike | None = None,
    force: bool = False,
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
        names = [RESULT_FILE, *_log_names(nonlinear).values()]
        if random_period_s == 0:
            names = [n for n in names if "random" not in n]
        if history is not None:
            names += list(HISTORY_LOG_FILES.values())
        read = [x for x in (coefficients, rig, history, model) if isinstance(x, (str, os.PathLike))]
        check_new([Path(out_dir) / n for n in names], force, inputs=read)
    coeffs, source, coeff_file = _load_coefficients(coefficients)
    rig = load_rig(rig) if not isinstance(rig, Rig) else rig
    fs = rig.controller.outer_rate_hz
    if abs(coeffs.sample_rate_hz - fs) > 1e-9 * fs:
        raise InputError(
            f"{source} runs at {coeffs.sample_rate_hz:g} Hz but rig {rig.name} runs its outer"
            f" loop at {fs:g} Hz"
        )
    spec = spec or Spec()
    _check_options(periods, transient_periods, perturb, perturb_pass, random_period_s)
    ranges = parse_ranges(perturb_ranges)
    band, warnings = verification_band(coeffs, band_hz, fs, source)
    tau_file = designed_delay(coeffs)
    baseline = _baseline(coeffs, rig, source, warnings)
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

    tests = _Tests(rig, pairs, ms, rnd, band, spec, seed, noise)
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
        nl_comp, nl_base, _ = tests.checks(nonlinear=True, tau_file=tau_d)
        nl_checks = {"compensated": nl_comp, "baseline": nl_base}
    ensemble = None
    if ensemble_rigs:
        runs = [tests.perturbed(pr.rig, i, tau_d) for i, pr in enumerate(ensemble_rigs)]
        ensemble = EnsembleCheck(ensemble_rigs, runs, seed, ranges, perturb_pass)
    exact = _exact(rig, coeffs, baseline, ms, band, tau_d, spec, compensated.multisine)
    warnings += _notes(compensated, [base_check, *(nl_checks or {}).values()], exact)
    hist_check = None
    if history is not None:
        hist_check = _history(
            rig, history, model, coeffs, baseline, iterations, mass_kg, seed, noise, nonlinear
        )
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
    files = _write(result, Path(out_dir), force) if out_dir is not None else []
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


def _check_options(
    periods: int,
    transient_periods: int,
    perturb: int,
    perturb_pass: float | None,
    random_period_s: float,
) -> None:
    for name, v, lo in (("periods", periods, 2), ("transient periods", transient_periods, 1)):
        if int(v) != v or v < lo:
            raise InputError(f"{name} must be a whole number of at least {lo}, got {v!r}")
    check_count(perturb)
    if perturb_pass is not None and not (0.0 < perturb_pass <= 1.0):
        raise InputError(f"--perturb-pass must be a fraction in (0, 1], got {perturb_pass!r}")
    if perturb_pass is not None and perturb == 0:
        raise InputError("--perturb-pass needs perturbed rigs (--perturb N)")
    if not (math.isfinite(random_period_s) and random_period_s >= 0):
        raise InputError(f"random-force period must be non-negative, got {random_period_s!r} s")


def _baseline(coeffs: Coefficients, rig: Rig, source: str, warnings: list[str]) -> Coefficients:
    """``C2 = 1`` with the k_lc the coefficients were designed with (else the rig's)."""
    k_lc = _model_k_lc(coeffs)
    if k_lc is None:
        k_lc = rig.compliance.k_lc
        warnings.append(
            f"{source} records no k_lc: the C2 = 1 baseline uses rig {rig.name}'s ({k_lc:g} N/m)"
        )
    prov = coeffs.model.get("provenance") if isinstance(coeffs.model, dict) else None
    designed_on = prov.get("rig") if isinstance(prov, dict) else None
    if designed_on and designed_on != rig.name:
        warnings.append(
            f"{source} was designed from logs of rig {designed_on!r}; verifying on {rig.name}"
        )
    return c2_one(k_lc, rig.controller.outer_rate_hz, {"compliance": {"k_lc": k_lc}})


@dataclass(frozen=True, eq=False)
class _Tests:
    """The runs of one verification: what is played, where, and their noise seeds.

    Run ``k`` gets the noise seed ``SeedSequence([seed, k])``: nominal linear runs 0-3,
    nonlinear 4-7, perturbed rig ``i`` 100 + i.
    """

    rig: Rig
    pairs: dict[str, Coefficients]
    multisine: Multisine
    random: Multisine | None
    band: tuple[float, float]
    spec: Spec
    seed: int
    noise: bool

    def _seed(self, k: int) -> int:
        return int(np.random.SeedSequence([self.seed, k]).generate_state(1)[0])

    def checks(
        self, nonlinear: bool, tau_file: float | None
    ) -> tuple[ForceCheck, ForceCheck, float | None]:
        """Compensated and ``C2 = 1`` checks on the nominal rig, and the delay judged against."""
        prefix = "nonlinear " if nonlinear else ""
        k = 4 if nonlinear else 0
        sims = {}
        for label, c in self.pairs.items():
            for kind, exc in (("multisine", self.multisine), ("random", self.random)):
                if exc is not None:
                    sims[label, kind] = run_force_test(
                        self.rig, exc, c, seed=self._seed(k), noise=self.noise,
                        nonlinear=nonlinear,
                    )  # fmt: skip
                    k += 1
        comp = measure_multisine(
            f"{prefix}compensated_multisine",
            sims["compensated", "multisine"],
            self.multisine,
            self.band,
            tau_file,
            self.spec,
        )
        # C2 = 1 is judged against the same delay (its own fit if the compensated run
        # could not be measured and the file records none).
        tau = comp.tracking.designed_delay_s if comp.tracking is not None else tau_file
        base = measure_multisine(
            f"{prefix}baseline_multisine",
            sims["baseline", "multisine"],
            self.multisine,
            self.band,
            tau,
            self.spec,
        )
        out = []
        for label, m in (("compensated", comp), ("baseline", base)):
            r = None
            if self.random is not None:
                r = measure_random(f"{prefix}{label}_random", sims[label, "random"], self.random)
            out.append(ForceCheck(label, m, r, loop_instability(self.rig, self.pairs[label])))
        return out[0], out[1], tau

    def perturbed(self, rig: Rig, i: int, tau: float | None) -> ForceRun:
        """The compensated multisine on perturbed rig ``i``."""
        c = self.pairs["compensated"]
        sim = run_force_test(rig, self.multisine, c, seed=self._seed(100 + i), noise=self.noise)
        run = measure_multisine(
            f"perturbed rig {rig.name}", sim, self.multisine, self.band, tau, self.spec
        )
        unstable = loop_instability(rig, c)
        return dataclasses.replace(run, failure=unstable) if unstable else run


def _history_role(method: str) -> str:
    """``history_<method>`` with the method's name made an identifier."""
    return "history_" + {"C2 = 1": "c2_one"}.get(method, method.replace(" ", "_").replace("-", "_"))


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
    )
    pairs = {"tuned": coeffs, "C2 = 1": baseline}
    return check_history(
        rig, hist, pairs, model=mod, iterations=iterations, seed=seed + 200, noise=noise,
        nonlinear=nonlinear,
    )  # fmt: skip


def _notes(compensated: ForceCheck, others: list[ForceCheck], exact: dict) -> list[str]:
    """Warnings: the runs' own, a verdict within the noise, the spec left between lines."""
    out = [n for check in (compensated, *others) for r in check.runs for n in r.notes]
    if not compensated.conclusive:
        lo, hi = compensated.spec_ratio_bounds
        out.append(
            "the verdict is within the measurement noise: with every line moved by two"
            f" standard deviations the compensated run uses {lo:.2f} to {hi:.2f} of the spec"
            f" (measured {compensated.multisine.tracking.spec_ratio:.2f}); a larger peak force"
            " (--peak-force) or more periods (--periods) would settle it"
        )
    between, at_lines = exact["between_lines"], exact["compensated"]
    if between["spec_ratio"] > 1.0 >= at_lines["spec_ratio"]:
        out.append(
            "between the measured lines the rig's exact linear response leaves the spec"
            f" (|f/f_des| {between['magnitude_min']:.4f}-{between['magnitude_max']:.4f}, phase"
            f" error {between['phase_error_max_deg']:.3g} deg): a longer period (--period)"
            " would put lines there"
        )
    return out


def _write(result: VerifyResult, out_dir: Path, force: bool) -> list[Path]:
    """verify.json and the nominal runs' logs, all or none."""
    logs = {k: r.log for k, r in result.runs.items()}
    if result.history is not None:
        logs.update({_history_role(r.method): r.log for r in result.history.runs if r.log})
    names = {**_log_names(result.nonlinear is not None), **HISTORY_LOG_FILES}
    names = {k: v for k, v in names.items() if k in logs}
    with tempfile.TemporaryDirectory(prefix="forcetune-verify-") as tmp:
        staged = {}
        for key, name in names.items():
            staged[out_dir / name] = write_log(logs[key], Path(tmp) / name)
        final = [out_dir / RESULT_FILE, *staged]
        d = dataclasses.replace(result, files=final).to_dict()
        text = (json.dumps(d, indent=2) + "\n").encode("utf-8")
        writers = {out_dir / RESULT_FILE: lambda fh: fh.write(text)}
        for dest, src in staged.items():
            writers[dest] = lambda fh, src=src: fh.write(Path(src).read_bytes())
        return write_outputs(writers, force=force)
