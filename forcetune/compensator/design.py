"""Designing a compensator for an identified rig, and checking it before anything is written.

:func:`design` is what ``forcetune tune`` runs, without touching files.  It reads as its
steps:

1. :func:`resolve_setting`: the compensator rate, the rig's limits, the drift ranges filled
   in from the rig (one inner sample of transport delay, its valve);
2. the design grid and the rigs to design for (:mod:`forcetune.compensator.plant_set`):
   the identified rig with its measured inner loop, the corners of the stated drift
   ranges, the corners of twice them;
3. :func:`candidates`: the robust synthesis (:mod:`forcetune.compensator.synthesis`,
   :mod:`forcetune.compensator.robust_design`), without and, where it is needed (or
   asked), with force feedback, and today's predictive or Smith form
   (:mod:`forcetune.compensator.classic`), each judged on the same rigs
   (:mod:`forcetune.compensator.assessment`) and checked for stability on the identified
   rig's state-space model;
4. :func:`choose`: the candidate that is stable, within its margins and meets both specs,
   preferring no force feedback when both do, then the more robust
   (:func:`~forcetune.compensator.candidate.rank`);
5. :func:`check`: stability and margins with the identified model, a Monte Carlo over the
   model's covariance and the stated drift (with every corner of twice the ranges), the
   stroke and velocity of the force test, the direct form's precision, and that the
   design is nowhere worse than ``C2 = 1`` and arrives with a non-negative delay;
6. :func:`attainability` and the levers when the specs are not met;
7. :func:`refusals`: what keeps the design from being written without ``force``.

An unstable design (nominal, on a drawn rig or at a corner), an over-stroke design, one
that misses the nominal or the robust spec, is worse than ``C2 = 1`` somewhere in the band
or has a negative designed delay raises :class:`~forcetune.errors.Refused` (the spec cases
as :class:`SpecNotMet`, carrying the attainable band and the levers) unless ``force``.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from forcetune.compensator.assessment import Assessment, assess, worse_than
from forcetune.compensator.attainability import Attainability
from forcetune.compensator.candidate import Candidate, rank
from forcetune.compensator.classic import classic_design
from forcetune.compensator.coefficients import Coefficients, c2_one
from forcetune.compensator.drift import DriftRanges, resolve_drift
from forcetune.compensator.levers import Lever
from forcetune.compensator.options import (
    DEFAULT_MAX_COMMAND_GAIN,
    DEFAULT_MC_DRAWS,
    TuneOptions,
)
from forcetune.compensator.plant_set import (
    DesignGrid,
    PlantSet,
    actuator_load_path,
    coverage_shortfalls,
    design_grid,
    plant_set,
)
from forcetune.compensator.robust_design import low_frequency_delay, search_designed_delay
from forcetune.compensator.robustness import MonteCarlo, monte_carlo
from forcetune.compensator.sensor_noise import CommandNoise, command_noise
from forcetune.compensator.stability import (
    LoopStability,
    inner_loop_stays_stable,
    loop_is_stable,
    loop_stability,
    rig_plants,
)
from forcetune.compensator.stroke import StrokeCheck, stroke_check
from forcetune.compensator.synthesis import Requirements, Synthesis
from forcetune.compensator.tune_result import Prediction, SpecNotMet, TuneResult, prediction
from forcetune.compensator.uncertainty import RigEnsemble, rig_ensemble
from forcetune.errors import InputError, Refused
from forcetune.excitation import Multisine
from forcetune.rig import Rig, load_rig
from forcetune.sysid.loaded_inner_loop import LoadedFit, fit_loaded_inner_loop
from forcetune.sysid.model import IdentifiedModel, InnerLoopModel

DEFAULT_SAMPLE_RATE_HZ = 1024.0
#: Fraction of the stated-range draws that must stay within the robust spec.
ROBUST_DRAWS_REQUIRED = 0.95
#: Single-precision error of the direct-form coefficients above which the user is told
#: to run the filters in double precision.
SINGLE_PRECISION_WARNING = 1e-3
#: A design may be worse than C2 = 1 by this much (complex error) before it is refused:
#: the measurement's own noise at a line.
NO_WORSE_TOLERANCE = 1e-3
#: The fraction of the stroke or velocity limit the sensors' noise alone (its peaks:
#: :data:`~forcetune.compensator.sensor_noise.PEAK_FACTOR` RMS) may use before tune warns,
#: and before it refuses the design (the test's own motion needs the rest).
NOISE_WARN_FRACTION = 0.25
NOISE_REFUSE_FRACTION = 0.5

__all__ = [
    "DEFAULT_MAX_COMMAND_GAIN",
    "DEFAULT_MC_DRAWS",
    "Prediction",
    "SpecNotMet",
    "TuneOptions",
    "TuneResult",
    "design",
    "model_record",
]


@dataclass(frozen=True, eq=False)
class Setting:
    """What a design takes from the options, the model and the rig.

    Attributes
    ----------
    sample_rate_hz : float
    rig : Rig or None
    stroke, velocity : float or None
        The limits checked (the options', else the rig's).
    reference : InnerLoopModel
        The best inner-loop model (used outside the band and in the stability checks).
    loaded : LoadedFit or None
        The inner loop refitted with its load zeros (the equaliser's model).
    warnings : list of str
    """

    sample_rate_hz: float
    rig: Rig | None
    stroke: float | None
    velocity: float | None
    reference: InnerLoopModel
    loaded: LoadedFit | None
    warnings: list[str]


def model_record(model: IdentifiedModel, source: str | os.PathLike | None = None) -> dict:
    """What a coefficient file records under ``model``: the model without its FRF arrays."""
    d = model.summary()
    if source is not None:
        p = Path(source)
        d["source"] = {"file": p.name}
        if p.is_file():
            d["source"]["sha256"] = hashlib.sha256(p.read_bytes()).hexdigest()
    return d


def resolve_setting(
    model: IdentifiedModel, options: TuneOptions, rig: Rig | str | os.PathLike | None
) -> Setting:
    """Rate, limits and reference inner loop of a design."""
    warnings: list[str] = []
    fs = options.sample_rate_hz
    model_fs = model.provenance.get("sample_rate_hz")
    stroke, velocity = options.stroke, options.velocity
    if rig is not None:
        rig = load_rig(rig)
        rig_fs = rig.controller.outer_rate_hz
        if fs is not None and abs(float(fs) - rig_fs) > 1e-9 * rig_fs:
            raise InputError(
                f"the sample rate {float(fs):g} Hz differs from rig {rig.name}'s outer rate"
                f" {rig_fs:g} Hz"
            )
        fs = rig_fs
        stroke = rig.limits.stroke if stroke is None else stroke
        velocity = rig.limits.velocity if velocity is None else velocity
    if fs is None:
        fs = float(model_fs) if model_fs else DEFAULT_SAMPLE_RATE_HZ
    fs = float(fs)
    prewarp = options.classic.prewarp_hz
    if prewarp is not None and prewarp >= fs / 2:
        raise InputError(f"prewarp frequency {prewarp:g} Hz is not below Nyquist ({fs / 2:g} Hz)")
    if model_fs and abs(float(model_fs) - fs) > 1e-9 * fs:
        warnings.append(
            f"the model's FRFs were measured at {float(model_fs):g} Hz but the compensator"
            f" runs at {fs:g} Hz: the sample-and-hold inside the measured inner loop differs"
        )
    loaded = None
    frf = model.frf.get("inner_loop")
    if frf is not None and frf.f_hz.size:
        loaded = fit_loaded_inner_loop(
            frf,
            model.structure,
            model.compliance.k_lc,
            model.inner_loop_dynamic or model.inner_loop,
        )
    reference = reference_inner_loop(model, loaded)
    return Setting(fs, rig, stroke, velocity, reference, loaded, warnings)


def reference_inner_loop(model: IdentifiedModel, loaded: LoadedFit | None) -> InnerLoopModel:
    """The identified inner-loop model that fits the measured FRF best (least chi2).

    It stands for the inner loop outside the band and in the state-space checks; of the
    pure delay, the delay-rational fit and the refit with the load zeros, the one whose
    residual is smallest against the measurement's own standard deviation.
    """
    cands = [
        m
        for m in (loaded.model if loaded else None, model.inner_loop_dynamic, model.inner_loop)
        if m is not None
    ]
    frf = model.frf.get("inner_loop")
    if frf is None or not frf.f_hz.size:
        return cands[0]
    sd = np.maximum(np.asarray(frf.std, dtype=float), 1e-12 * np.abs(frf.h).max())

    def chi2(m: InnerLoopModel) -> float:
        r = np.abs(frf.h - m.response(frf.f_hz)) / sd
        return float(np.mean(r**2)) if np.all(np.isfinite(r)) else math.inf

    return min(cands, key=chi2)


#: The refit with the load zeros is the equaliser's model when its chi2 is below this
#: (it fits the measured inner loop about as well as the free fit; on a rig whose load
#: pair the actuator factor cannot hold it is millions).
LOADED_FIT_CHI2 = 10.0


def equaliser_model(setting: Setting) -> InnerLoopModel | None:
    """The inner loop refitted with its load zeros, where it fits (today's equaliser)."""
    loaded = setting.loaded
    return loaded.model if loaded is not None and loaded.chi2 <= LOADED_FIT_CHI2 else None


def requirements_of(options: TuneOptions) -> Requirements:
    """The synthesis's requirements from the options."""
    return Requirements(
        spec=options.spec,
        robust_spec=options.robust_spec,
        margins=options.margins,
        max_command_gain=options.max_command_gain,
        max_noise_gain=options.max_noise_gain,
    )


def drift_of(options: TuneOptions, setting: Setting, band_top_hz: float) -> DriftRanges:
    """The drift ranges with the rig's delay step and valve filled in."""
    rig = setting.rig
    return resolve_drift(
        options.drift,
        rig.controller.inner_rate_hz if rig is not None else None,
        rig.servovalve.bandwidth_hz if rig is not None and rig.servovalve is not None else None,
        rig.name if rig is not None else None,
        setting.reference.params,
        band_top_hz,
    )


def _state_space(model: IdentifiedModel, setting: Setting, options: TuneOptions):
    """``x_st / x_cmd`` and ``f / x_cmd`` of the identified rig (state space)."""
    st = model.structure
    return rig_plants(
        st.m_st, st.c_st, st.k_st, model.compliance.k_lc, setting.reference,
        setting.sample_rate_hz, options.classic.delay_method, max(options.classic.delay_order, 1),
    )  # fmt: skip


def _candidate(
    name: str,
    description: str,
    coefficients: Coefficients,
    plants: PlantSet,
    options: TuneOptions,
    plant_pair,
    designed_delay_s: float | None = None,
    synthesis: Synthesis | None = None,
    classic=None,
) -> Candidate:
    a = assess(
        coefficients, plants, options.spec, options.robust_spec, designed_delay_s,
        options.margins,
    )  # fmt: skip
    x_plant, f_plant = plant_pair
    stable = loop_is_stable(coefficients.g_r, coefficients.g_y, x_plant, coefficients.g_f, f_plant)
    return Candidate(name, description, coefficients, a, stable, synthesis, classic)


def _synthesised(
    model: IdentifiedModel,
    plants: PlantSet,
    options: TuneOptions,
    setting: Setting,
    plant_pair,
    force_feedback: bool,
    quick: bool,
) -> Candidate:
    """The robust synthesis over the delay search, as a candidate."""
    req = requirements_of(options)
    tau = low_frequency_delay(setting.reference)
    search = search_designed_delay(
        model.structure, plants, req, tau, force_feedback, stop_if_not_robust=quick
    )
    s = search.chosen
    g_r, g_y, g_f = s.filters()
    coeffs = Coefficients(
        setting.sample_rate_hz,
        g_r,
        g_y,
        delay={"method": "thiran", "order": 0, "designed_delay_s": s.designed_delay_s},
        g_f=g_f,
    )
    name = "robust, force feedback" if force_feedback else "robust"
    text = f"robust synthesis on {plants.size} rigs (nominal, stated drift, twice the drift)" + (
        ", with force feedback" if force_feedback else ""
    )
    return _candidate(name, text, coeffs, plants, options, plant_pair, s.designed_delay_s, s)


def candidates(
    model: IdentifiedModel,
    grid: DesignGrid,
    plants: PlantSet,
    options: TuneOptions,
    setting: Setting,
    ensemble: RigEnsemble | None,
) -> list[Candidate]:
    """Every design that competes (see the module docstring)."""
    out: list[Candidate] = []
    pair = _state_space(model, setting, options)
    req = requirements_of(options)
    if options.form in ("auto", "robust"):
        if options.force_feedback != "on":
            plain = _synthesised(
                model, plants, options, setting, pair, False, quick=options.force_feedback == "auto"
            )
            out.append(plain)
        if options.force_feedback == "on" or (
            options.force_feedback == "auto" and not out[-1].meets(req)
        ):
            out.append(_synthesised(model, plants, options, setting, pair, True, quick=False))
            if options.force_feedback == "auto" and not out[-1].meets(req):
                # Neither meets: finish the plain design too, so that the better is a
                # complete design.
                out[0] = _synthesised(model, plants, options, setting, pair, False, quick=False)
    if options.form in ("auto", "predictive", "smith"):
        form = "smith" if options.form == "smith" else "predictive"
        band = grid.in_band
        f_band, il_band = grid.f_hz[band], grid.inner_loop[band]
        classic_options = options.classic
        if options.form == "auto" and classic_options.equalise == "auto":
            # The synthesis equalises the inner loop wherever that helps; today's form
            # competes as the plain predictor (its equaliser's roll-off grid is the slow
            # part of its search and never beats the synthesis on a drifting rig).
            classic_options = replace(classic_options, equalise="off")
        c = classic_design(
            model, f_band, il_band, form, classic_options, setting.sample_rate_hz, options.spec,
            ensemble, options.max_command_gain, pair[0],
            equaliser_model(setting),
        )  # fmt: skip
        d = c.design
        eq = ", equalised" if d.equaliser is not None else ""
        out.append(
            _candidate(
                form,
                f"{form}{eq} ({d.inner_loop.kind} internal model), {c.how}",
                d.coefficients(),
                plants,
                options,
                pair,
                classic=c,
            )
        )
    return out


def choose(cands: list[Candidate], req: Requirements) -> tuple[Candidate, str]:
    """The best candidate by :func:`~forcetune.compensator.candidate.rank`, and why."""
    best = min(cands, key=lambda c: rank(c, req))
    a = best.assessment
    if best.meets(req):
        why = (
            f"{best.name}: stable, within its margins, the spec ({a.nominal_fraction:.2g} of it)"
            f" and the robust spec on every stated drift ({a.robust_fraction:.2g} of it)"
        )
        others = [c.name for c in cands if c is not best and c.meets(req)]
        if others:
            why += f"; {', '.join(others)} too, " + (
                "with force feedback" if best.force_feedback is False and any(
                    c.force_feedback for c in cands if c.name in others) else "less robust"
            )  # fmt: skip
    else:
        why = f"{best.name}: no candidate meets every requirement; this one comes closest"
    return best, why


@dataclass(frozen=True, eq=False)
class Checks:
    """The checks of the chosen design (see :func:`check`)."""

    stability: LoopStability
    monte_carlo: MonteCarlo | None
    stroke: StrokeCheck | None
    conditioning: dict[str, float]
    worse_than_c2_one: tuple[float, float] | None
    c2_one: Assessment
    drift: DriftRanges
    sensor_noise: CommandNoise | None = None


def conditioning(coefficients: Coefficients, f_hz: np.ndarray) -> dict[str, float]:
    """Largest relative error of each filter over ``f_hz`` with its coefficients rounded to
    single precision (``single``), what a single-precision controller would run."""
    fs = coefficients.sample_rate_hz
    worst = 0.0
    for tf in coefficients.filters().values():
        ref = tf.frequency_response(f_hz, fs)
        zi = np.exp(-2j * np.pi * f_hz / fs)
        num = tf.num.astype(np.float32).astype(float)
        den = tf.den.astype(np.float32).astype(float)
        h = np.polyval(num[::-1], zi) / np.polyval(den[::-1], zi)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.abs(h / ref - 1.0)
        worst = max(worst, float(np.nanmax(np.where(np.abs(ref) > 0, rel, 0.0))))
    return {"double": 0.0, "single": worst}


def check(
    chosen: Candidate,
    model: IdentifiedModel,
    grid: DesignGrid,
    plants: PlantSet,
    options: TuneOptions,
    setting: Setting,
    ensemble: RigEnsemble | None,
    excitation: Multisine | None,
    executor: Any = None,
) -> Checks:
    """Stability, Monte Carlo, stroke, precision and the comparison with ``C2 = 1``."""
    c = chosen.coefficients
    x_plant, f_plant = _state_space(model, setting, options)
    stab = loop_stability(c.g_r, c.g_y, x_plant, setting.sample_rate_hz, c.g_f, f_plant)
    band = grid.in_band
    f_band, il_band = grid.f_hz[band], grid.inner_loop[band]
    mc = None
    if ensemble is not None:
        mc = monte_carlo(
            c, setting.reference, ensemble, chosen.assessment.designed_delay_s, options.spec,
            plants.drift, options.robust_spec, il_band, options.classic.delay_method,
            options.classic.delay_order, actuator_load_path(model, f_band), executor,
        )  # fmt: skip
    st = stroke_check(
        c, model, f_band, il_band, excitation=excitation, peak_force=options.peak_force,
        limit_m=setting.stroke, velocity_limit=setting.velocity,
        inner_loop_model=setting.reference,
    )  # fmt: skip
    base = assess(
        c2_one(model.compliance.k_lc, setting.sample_rate_hz), plants, options.spec,
        options.robust_spec,
    )  # fmt: skip
    worse = worse_than(chosen.assessment, base, plants, NO_WORSE_TOLERANCE)
    noise = None
    if setting.rig is not None:
        noise = command_noise(c, plants, setting.rig, setting.stroke, setting.velocity)
    return Checks(stab, mc, st, conditioning(c, f_band), worse, base, plants.drift, noise)


def attainability(
    chosen: Candidate, plants: PlantSet, options: TuneOptions, searched: bool
) -> Attainability:
    """Whether both specs are met over the band, what limits, and the widest band that meets them.

    The band is the widest prefix of the band's points where the chosen design keeps the
    nominal rig within the spec and every stated-range rig within the robust spec.
    """
    a = chosen.assessment
    grid = plants.grid
    band = grid.in_band
    f = grid.f_hz[band]
    requested = (float(f[0]), float(f[-1]))
    met = a.nominal_met and a.robust_met
    if met:
        return Attainability(requested, options.spec, True, a.tracking, requested)
    from forcetune.compensator.attainability import prefix_meeting
    from forcetune.compensator.prediction import spec_use

    tau = a.designed_delay_s
    use = spec_use(f, a.ratio[0, band], tau, options.spec)
    stated = plants.indices("stated")
    if stated.size:
        r = spec_use(f, a.ratio[np.ix_(stated, np.flatnonzero(band))], tau, options.robust_spec)
        use = np.maximum(use, r.max(axis=0))
    j = prefix_meeting(use)
    lines = np.flatnonzero(grid.is_line[band])
    top = lines[lines <= j]
    attainable = (float(f[0]), float(f[top[-1]])) if top.size >= 3 else None
    if not a.robust_met:
        limiting = "robustness"
        why = (
            f"the drifted rig {a.worst_rig} uses {a.robust_fraction:.3g} of the robust spec"
            f" (+-{100 * options.robust_spec.magnitude:g} % / +-{options.robust_spec.phase_deg:g}"
            f" deg) at {a.worst_hz:.4g} Hz"
        )
    else:
        limiting = "inner-loop model"
        why = f"no design within the checks tracks to the spec near {a.tracking.error_max_hz:g} Hz"
    return Attainability(
        requested, options.spec, False, a.tracking, attainable, limiting, why, searched
    )


def _lever_of(
    kind: str, text: str, option: str, c: Candidate, req: Requirements, **values: Any
) -> Lever:
    a = c.assessment
    return Lever(
        kind, text, option, c.meets(req), values,
        {"nominal_fraction": a.nominal_fraction, "robust_fraction": a.robust_fraction},
    )  # fmt: skip


def force_feedback_lever(
    model: IdentifiedModel,
    cands: list[Candidate],
    plants: PlantSet,
    options: TuneOptions,
    setting: Setting,
) -> Lever | None:
    """Force feedback as a lever: the force-feedback design (made now if it was not)."""
    req = requirements_of(options)
    ff = next((c for c in cands if c.force_feedback), None)
    if ff is None:
        if options.form not in ("auto", "robust"):
            return None
        pair = _state_space(model, setting, options)
        ff = _synthesised(model, plants, options, setting, pair, True, quick=False)
    fs = ff.coefficients.sample_rate_hz
    f = np.geomspace(0.1, 0.45 * fs, 400)
    peak = float(np.max(np.abs(ff.coefficients.g_f.frequency_response(f, fs))))
    k_lc = float(plants.k_lc[0])
    a = ff.assessment
    return _lever_of(
        "force feedback",
        f"feed back the measured force (--force-feedback on; peak |k_LC G_f| {peak * k_lc:.3g}):"
        f" predicted {a.nominal_fraction:.2g} of the spec and {a.robust_fraction:.2g} of the"
        " robust spec on the drifted rigs",
        "--force-feedback on",
        ff,
        req,
        peak_g_f_m_per_n=peak,
    )


#: A spring lever's first try is this fraction of the spring whose sensitivity
#: ``k_lc / (c_st w_n)`` is one over the band's modulus margin; the second is softer still
#: by :data:`SPRING_LEVER_STEP`.
SPRING_LEVER_MARGIN = 0.9
SPRING_LEVER_STEP = 0.6


def spring_factors(model: IdentifiedModel, options: TuneOptions) -> list[float]:
    """The springs (factors on the identified ``k_lc``) a spring lever tries.

    A design that cancels the inner loop at the structure's resonance keeps
    ``|1 + L| = c_st w_n / k_lc`` there (``physics.md`` section 6): the spring whose
    sensitivity is one over the band's modulus margin is the stiffest such a design may
    use; it is tried a little softer, then softer again.
    """
    from forcetune.compensator.spring import sensitivity

    first = SPRING_LEVER_MARGIN / (options.margins.band * sensitivity(model, model.compliance.k_lc))
    first = min(first, 0.5)
    return [first, first * SPRING_LEVER_STEP]


def spring_lever(
    model: IdentifiedModel,
    options: TuneOptions,
    setting: Setting,
    excitation: Multisine | None,
) -> Lever | None:
    """A softer spring as a lever: the stiffer of :func:`spring_factors` whose design meets
    both specs (the inner loop carried to it by the actuator model), else the softest
    tried."""
    from forcetune.compensator.spring import respring, sensitivity

    if getattr(model, "actuator", None) is None or "inner_loop" not in model.frf:
        return None
    k0 = model.compliance.k_lc
    tried = None
    for factor in spring_factors(model, options):
        k = factor * k0
        r = design(respring(model, k), options, rig=setting.rig, excitation=excitation,
                   force=True, find_levers=False)  # fmt: skip
        ok = r.control_met and (r.stroke is None or r.stroke.ok is not False)
        a = r.chosen.assessment
        stroke = "" if r.stroke is None else f"; on that spring {r.stroke.describe()}"
        tried = Lever(
            "softer spring",
            f"fit a softer spring, k_LC = {k:.4g} N/m ({factor:.2g} of {k0:.4g}; sensitivity"
            f" k_LC/(c_st w_n) {sensitivity(model, k):.3g} instead of"
            f" {sensitivity(model, k0):.3g}): predicted {a.nominal_fraction:.2g} of the spec and"
            f" {a.robust_fraction:.2g} of the robust spec{stroke} (forcetune spring for the"
            " table)",
            "",
            ok,
            {"k_lc_n_per_m": k, "factor": factor},
            {"nominal_fraction": a.nominal_fraction, "robust_fraction": a.robust_fraction},
        )
        if ok:
            return tried
    return tried


#: Redesigns a band lever may make: each narrows the band to what the last one met.
BAND_LEVER_TRIES = 3


def band_lever(
    model: IdentifiedModel,
    attain: Attainability,
    options: TuneOptions,
    setting: Setting,
    excitation: Multisine | None,
) -> Lever | None:
    """A narrower band as a lever, checked by designing for it.

    The attainable band is where the design made for the whole band meets both specs; a
    design made for the narrower band is a different design (its filters, its choice), so
    it is made and judged as ``tune --band`` would (with its Monte Carlo and checks).  If it
    misses, the band it does meet is tried in turn, up to :data:`BAND_LEVER_TRIES` designs;
    the lever says ``meets`` only of a design that was made and met both specs.
    """
    if attain.met or attain.attainable_band_hz is None:
        return None
    band = attain.attainable_band_hz
    tried = None
    for _ in range(BAND_LEVER_TRIES):
        lo, hi = (float(v) for v in band)
        try:
            r = design(model, replace(options, band_hz=(lo, hi)), rig=setting.rig,
                       excitation=excitation, force=True, find_levers=False)  # fmt: skip
        except InputError:  # too few lines left in the band
            break
        a = r.chosen.assessment
        ok = r.control_met and (r.stroke is None or r.stroke.ok is not False)
        tried = Lever(
            "narrower band",
            f"track over {lo:g}-{hi:g} Hz (--band {lo:g} {hi:g}): designed for that band,"
            f" predicted {a.nominal_fraction:.2g} of the spec and {a.robust_fraction:.2g} of"
            " the robust spec" + ("" if ok else " (still short: " + _short_of(r) + ")"),
            f"--band {lo:g} {hi:g}",
            ok,
            {"band_hz": [lo, hi]},
            {"nominal_fraction": a.nominal_fraction, "robust_fraction": a.robust_fraction},
        )
        nxt = r.attainability.attainable_band_hz
        if ok or nxt is None or tuple(nxt) == (lo, hi) or nxt[1] >= hi:
            break
        band = nxt
    return tried


def _short_of(result: TuneResult) -> str:
    """Why a lever's design does not meet both specs, in a few words."""
    overridden = [w[len("written despite: "):] for w in result.warnings
                  if w.startswith("written despite: ")]  # fmt: skip
    return "; ".join(overridden + result.chosen.shortfalls(result.requirements))


def _levers(
    model: IdentifiedModel,
    cands: list[Candidate],
    chosen: Candidate,
    attain: Attainability,
    plants: PlantSet,
    options: TuneOptions,
    setting: Setting,
    excitation: Multisine | None,
) -> list[Lever]:
    """What would meet the specs: force feedback, a softer spring, a narrower band."""
    out = []
    if not chosen.force_feedback:
        lever = force_feedback_lever(model, cands, plants, options, setting)
        if lever is not None:
            out.append(lever)
    if options.force_feedback == "off" or not any(lv.meets for lv in out):
        lever = spring_lever(model, options, setting, excitation)
        if lever is not None:
            out.append(lever)
    lever = band_lever(model, attain, options, setting, excitation)
    if lever is not None:
        out.append(lever)
    return out


def robustness_shortfalls(checks: Checks) -> list[str]:
    """Where the design is not robust enough (empty: it is): unstable on a corner of the
    stability ranges, or fewer than :data:`ROBUST_DRAWS_REQUIRED` of the drawn rigs
    within the robust spec."""
    out = []
    mc = checks.monte_carlo
    if mc is None or not checks.stability.stable:
        return out
    if mc.corners_stable is False:
        out.append(
            f"unstable within {mc.drift.stability_factor:g} times the drift ranges"
            f" ({_corner_text(mc)})"
        )
    if mc.within_fraction < ROBUST_DRAWS_REQUIRED:
        out.append(
            f"only {100 * mc.within_fraction:.0f} % of the rigs drawn within the drift ranges"
            f" stay within the robust spec (+-{100 * mc.robust_spec.magnitude:g} % /"
            f" +-{mc.robust_spec.phase_deg:g} deg; {100 * ROBUST_DRAWS_REQUIRED:.0f} % needed)"
        )
    return out


def refusals(chosen: Candidate, checks: Checks) -> list[str]:
    """What keeps the design from being written without ``force`` whatever lever is
    pulled (empty: nothing): unstable, over-stroke, worse than ``C2 = 1``, a negative
    designed delay, the sensors' noise alone over :data:`NOISE_REFUSE_FRACTION` of a
    limit."""
    out = []
    s = checks.stability
    if not s.stable:
        remedy = (
            "; the predictive form (--form predictive) is stable for any structure"
            if chosen.name == "smith" and not s.filters_stable
            else ""
        )
        out.append("unstable design: " + s.reason() + remedy)
    if checks.stroke is not None and checks.stroke.ok is False:
        out.append(f"{checks.stroke.heading}: " + checks.stroke.describe())
    if checks.worse_than_c2_one is not None:
        hz, by = checks.worse_than_c2_one
        out.append(
            f"the design tracks worse than no compensation (C2 = 1) at {hz:.4g} Hz (by"
            f" {100 * by:.3g} % of the force)"
        )
    if chosen.assessment.designed_delay_s < 0:
        out.append(
            f"the designed delay is negative ({1e3 * chosen.assessment.designed_delay_s:.3g} ms):"
            " the force would have to arrive before it is asked for"
        )
    noise = checks.sensor_noise
    if noise is not None and max(noise.uses().values(), default=0.0) > NOISE_REFUSE_FRACTION:
        out.append(
            f"{noise.describe()}: over {100 * NOISE_REFUSE_FRACTION:.0f} % of a limit before the"
            " test asks for anything (" + noise_remedy(chosen) + ")"
        )
    return out


def noise_remedy(chosen: Candidate) -> str:
    """What lowers the command noise of ``chosen``, in words."""
    if chosen.force_feedback:
        return (
            "without force feedback, --force-feedback off; a quieter load cell; or a stiffer"
            " spring, which turns the load cell's noise into less command"
        )
    return "a quieter x_st sensor, or a lower --max-noise-gain"


def spec_shortfall(attain: Attainability, levers: list[Lever]) -> str:
    """The line saying that the specs are not met, what limits them, and the levers: those
    that meet both specs as ways out ("or ..."), the others with what they would give."""
    text = attain.message()
    for lv in levers:
        if lv.kind == "narrower band":
            continue  # the attainable band is in the message already
        text += f"; or {lv.text}" if lv.meets else f"; not enough either: {lv.text}"
    return text


def refusal(
    refused: list[str],
    attain: Attainability,
    levers: list[Lever],
    checks: Checks,
    loose: Sequence[str] = (),
) -> Refused:
    """The error that refuses the design, in one line: what no lever changes (unstable,
    over a limit, worse than ``C2 = 1``, a negative designed delay), then, where the specs
    are not met, by how much, what limits them and the levers that would meet them (one
    does not hide the other); :class:`SpecNotMet` (with the attainability and the levers)
    when the specs are not met, else :class:`Refused`.  ``loose``: the structure parameters
    identified too loosely to be covered (:func:`coverage_shortfalls`), which a better
    identification, not the design, would change."""
    parts = refused + ([] if attain.met else [spec_shortfall(attain, levers)]) + list(loose)
    over = checks.stroke.refusal() if checks.stroke is not None else None
    details = over.details() if over is not None else None
    if attain.met:
        return Refused("; ".join(parts) + " (use --force to write it anyway)", details=details)
    return SpecNotMet(
        "; ".join(parts) + "; or use --force to write this design", attain, levers, details
    )


def _corner_text(mc: MonteCarlo) -> str:
    u = next((u for u in mc.unstable if u["kind"] == "corner"), None)
    if u is None:
        return "a corner"
    return (
        f"valve bandwidth {100 * u['valve_bandwidth_change']:+.0f} %, transport delay"
        f" {1e3 * u['transport_delay_change_s']:+.3g} ms, loop gain"
        f" {100 * u['loop_gain_change']:+.0f} %, k_st {100 * u['k_st_change']:+.3g} %, c_st"
        f" {100 * u['c_st_change']:+.3g} %"
    )


def design(
    model: IdentifiedModel,
    options: TuneOptions | None = None,
    *,
    rig: Rig | str | os.PathLike | None = None,
    excitation: Multisine | None = None,
    force: bool = False,
    model_source: str | os.PathLike | None = None,
    executor: Any = None,
    find_levers: bool = True,
) -> TuneResult:
    """Design and check a compensator for an identified rig.

    Parameters
    ----------
    model : IdentifiedModel
    options : TuneOptions, optional
        Everything the design takes (default :class:`TuneOptions`'s defaults).
    rig : Rig or str or path-like, optional
        The rig (a bundled rig's name or a rig file): its outer rate, limits, inner rate
        and valve bandwidth (for the drift ranges).  Nothing else is taken from it.
    excitation : Multisine, optional
        Force excitation whose stroke and velocity are checked.
    force : bool
        Return a design that fails a check (with warnings) instead of refusing it.
    model_source : path-like, optional
        Model file, recorded (name and SHA-256) in the coefficient file.
    executor : forcetune.parallel.ExecutorOptions, optional
        Where the Monte Carlo's stability checks run (default this process).
    find_levers : bool
        Where the specs are not met, design with force feedback, on softer springs and
        over the attainable band to name what would meet them (False: do not, e.g. when
        designing for a lever).

    Returns
    -------
    TuneResult

    Raises
    ------
    InputError
        Bad options or a model that cannot be used.
    Refused
        A design that fails a check (:class:`SpecNotMet` when a spec is not met), unless
        ``force``.
    """
    t0 = time.perf_counter()
    options = options or TuneOptions()
    model.validate()
    if excitation is not None and options.peak_force is not None:
        raise InputError("give either a force excitation or a peak force, not both")
    source = str(model_source) if model_source is not None else "model"
    setting = resolve_setting(model, options, rig)
    fs = setting.sample_rate_hz
    grid, notes = design_grid(model, options.band_hz, fs, setting.reference, source)
    warnings = setting.warnings + notes
    drift = drift_of(options, setting, grid.band_hz[1])
    loose = coverage_shortfalls(model, drift)
    warnings += loose
    plants = plant_set(model, grid, drift, inner_loop_check(setting, drift, options))
    req = requirements_of(options)
    band = grid.in_band
    ensemble = None
    if options.mc_draws > 0:
        ensemble = rig_ensemble(model, grid.f_hz[band], grid.inner_loop[band], options.mc_draws,
                                options.seed)  # fmt: skip
        if ensemble is None:
            warnings.append("no usable parameter covariance in the model: no Monte Carlo check")
    cands = candidates(model, grid, plants, options, setting, ensemble)
    chosen, reason = choose(cands, req)
    checks = check(chosen, model, grid, plants, options, setting, ensemble, excitation, executor)
    attain = attainability(chosen, plants, options, searched=options.attainable)
    shortfalls = robustness_shortfalls(checks)
    if shortfalls and attain.met:
        attain = replace(attain, met=False, limiting="robustness", reason="; ".join(shortfalls))
    levers = []
    if not attain.met and find_levers:
        levers = _levers(model, cands, chosen, attain, plants, options, setting, excitation)
    warnings += _warnings(chosen, checks)
    refused = refusals(chosen, checks)
    if refused or not attain.met:
        if not force:
            raise refusal(refused, attain, levers, checks, loose)
        warnings += [f"written despite: {r}" for r in refused]
        if not attain.met:
            warnings.append("written despite: " + spec_shortfall(attain, levers))
    coeffs = _with_record(chosen, model, model_source, grid, attain, checks)
    predictions = {"chosen": prediction("chosen", chosen.description, chosen.assessment, band,
                                        checks.stability.stable)}  # fmt: skip
    for c in cands:
        predictions[c.name] = prediction(c.name, c.description, c.assessment, band, c.stable)
    predictions["c2_one"] = prediction(
        "c2_one", "no compensation (C2 = 1)", checks.c2_one, band, True
    )
    a = chosen.assessment
    return TuneResult(
        coefficients=coeffs,
        baseline=c2_one(model.compliance.k_lc, fs, model_record(model, model_source)),
        chosen=chosen,
        candidates=cands,
        f_hz=grid.f_hz[band],
        inner_loop_measured=grid.inner_loop[band],
        predictions=predictions,
        stability=checks.stability,
        monte_carlo=checks.monte_carlo,
        stroke=checks.stroke,
        attainability=attain,
        levers=levers,
        drift=plants.drift,
        requirements=req,
        conditioning=checks.conditioning,
        costs={
            "command_gain": a.command_gain,
            "x_st_noise_gain": a.x_st_noise_gain,
            "f_noise_gain": a.f_noise_gain,
        },
        sensor_noise=checks.sensor_noise,
        rig=None if setting.rig is None else setting.rig.name,
        lines=int(grid.is_line[band].sum()),
        choice_reason=reason,
        warnings=warnings,
        wall_s=time.perf_counter() - t0,
    )


def _warnings(chosen: Candidate, checks: Checks) -> list[str]:
    out = []
    noise = checks.sensor_noise
    if noise is not None and NOISE_WARN_FRACTION < max(noise.uses().values(), default=0.0) <= (
        NOISE_REFUSE_FRACTION
    ):
        out.append(
            f"{noise.describe()}: the test's own motion has less of the limits left"
            f" ({noise_remedy(chosen)})"
        )
    if checks.conditioning["single"] > SINGLE_PRECISION_WARNING:
        out.append(
            "run the filters in double precision: rounded to single precision the coefficients"
            f" are off by {100 * checks.conditioning['single']:.3g} % over the band"
        )
    mc = checks.monte_carlo
    if mc is not None and checks.stability.stable and mc.stable_fraction < 1.0:
        out.append(
            f"{100 * (1 - mc.stable_fraction):.1f} % of the rigs drawn from the model's"
            " uncertainty and the drift ranges are unstable with this compensator"
        )
    if mc is not None and (mc.rig_unstable_count or mc.rig_unstable_corners):
        out.append(rig_instability_text(mc))
    if chosen.force_feedback:
        out.append(
            "this compensator feeds back the measured force (forcetune.coefficients/2): the"
            " controller must run G_f on the load cell; without force feedback"
            " (--force-feedback off) the drifted rigs would not stay within the robust spec"
        )
    return out


def inner_loop_check(
    setting: Setting, drift: DriftRanges, options: TuneOptions
) -> Callable[[np.ndarray], np.ndarray]:
    """Whether the rig's own position loop (the reference inner-loop model) stays stable
    after each inner-loop drift (:func:`~forcetune.compensator.stability.inner_loop_stays_stable`)."""
    return functools.partial(
        inner_loop_stays_stable, setting.reference, setting.sample_rate_hz, drift.valve_hz,
        delay_method=options.classic.delay_method, delay_order=max(options.classic.delay_order, 1),
    )  # fmt: skip


def rig_instability_text(mc: MonteCarlo) -> str:
    """What the drifts that make the rig's own position loop unstable mean, for people."""
    parts = []
    if mc.rig_unstable_count:
        parts.append(f"{mc.rig_unstable_count} of the {mc.draws} rigs drawn within the drift ranges")
    if mc.rig_unstable_corners:
        u = mc.rig_unstable_corners[0]
        parts.append(
            f"{len(mc.rig_unstable_corners)} of the inner-loop corners within"
            f" {mc.drift.stability_factor:g} times the ranges (e.g. valve bandwidth"
            f" {100 * u['valve_bandwidth_change']:+.0f} %, transport delay"
            f" {1e3 * u['transport_delay_change_s']:+.3g} ms, loop gain"
            f" {100 * u['loop_gain_change']:+.0f} %: a pole at {u['at_hz']:.3g} Hz)"
        )
    return (
        "the rig's own position loop (no outer loop) is unstable on " + " and on ".join(parts)
        + ": the inner loop is lightly damped there and tolerates less drift than the ranges;"
        " no compensator is at fault, and those rigs are left out of the robustness figures"
        " and the design's plant set; retune the position controller, or narrow the ranges"
        " (--delay-range, --valve-range, --gain-range) to the drift the rig really sees"
    )


def _with_record(
    chosen: Candidate,
    model: IdentifiedModel,
    model_source: str | os.PathLike | None,
    grid: DesignGrid,
    attain: Attainability,
    checks: Checks,
) -> Coefficients:
    """The chosen coefficients with the model and the design recorded."""
    record = model_record(model, model_source)
    a = chosen.assessment
    design_record: dict[str, Any] = {
        "form": chosen.name,
        "description": chosen.description,
        "band_hz": list(grid.band_hz),
        "spec_met": attain.met,
        "predicted": a.tracking.to_dict(),
        "robust_fraction": a.robust_fraction,
        "margins": dict(a.margins),
        "drift": checks.drift.to_dict(),
        "costs": {
            "command_gain": a.command_gain,
            "x_st_noise_gain": a.x_st_noise_gain,
            "f_noise_gain": a.f_noise_gain,
        },
    }
    if chosen.classic is not None:
        d = chosen.classic.design
        design_record.update(d.describe())
        design_record["form"] = chosen.name
        if d.equaliser is not None:
            design_record["internal_model"] = d.inner_loop.to_dict()
    elif grid.reference is not None:
        design_record["internal_model"] = grid.reference.to_dict()
    if grid.reference is not None:
        # The identified inner-loop model that fits the measured FRF best: what the
        # design was judged on (verify compares a rig with it).
        design_record["reference_inner_loop"] = grid.reference.to_dict()
    record["design"] = design_record
    delay = dict(chosen.coefficients.delay)
    delay["designed_delay_s"] = a.designed_delay_s
    return replace(chosen.coefficients, model=record, delay=delay)
