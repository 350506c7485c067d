"""The tune stage: compensator coefficients from an identified model, checked before writing.

:func:`design` does the work without touching files: it picks the internal inner-loop
model by predicted force tracking (:mod:`forcetune.compensator.tuning`), builds the
discrete ``G_r``, ``G_y`` (:mod:`forcetune.compensator.predictor`), and checks

1. stability: the filters themselves and the closed loop with the identified model, with
   margins (:mod:`forcetune.compensator.stability`);
2. the predicted ``f/f_des`` over the band from the *measured* inner-loop FRF and the
   identified structure, next to the same design with the least-squares delay, the
   paper's Smith predictor and ``C2 = 1``;
3. its uncertainty: a seeded Monte Carlo over the identified parameters
   ``(tau_s, m_st, c_st, k_st, k_lc)`` drawn from their joint covariance, each draw a rig
   the fixed compensator has to work on;
4. the stroke the force test needs, ``x_p = (1/k_lc + S) f`` (and ``x_cmd``), for a force
   excitation definition or a peak force, against the rig's stroke limit.

An unstable or over-stroke design raises :class:`~forcetune.errors.Refused` unless
``force=True``.  :func:`tune` loads the model file, calls :func:`design` and writes the
coefficient file, the ``C2 = 1`` baseline and the C header, all or none.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from forcetune.compensator import Coefficients, c2_one
from forcetune.compensator.export import c_header
from forcetune.compensator.prediction import (
    Spec,
    TrackingError,
    force_ratio,
    stroke_ratio,
    tracking_error,
)
from forcetune.compensator.predictor import (
    FORMS,
    CompensatorDesign,
    design_compensator,
    with_delay,
)
from forcetune.compensator.stability import (
    LoopStability,
    closed_loop_poles,
    loop_is_stable,
    loop_stability,
    plant_polynomials,
)
from forcetune.compensator.tuning import OBJECTIVES, DelaySearch, choose_internal_model
from forcetune.compensator.uncertainty import RigEnsemble, rig_ensemble
from forcetune.compensator.zpoly import bilinear_constant
from forcetune.errors import InputError, Refused
from forcetune.excitation import Multisine, load_excitation, response_extremes
from forcetune.fileio import check_new, write_outputs
from forcetune.rig import Rig, load_rig
from forcetune.sysid.model import IdentifiedModel, load_model

DEFAULT_SAMPLE_RATE_HZ = 1024.0
DEFAULT_MC_DRAWS = 200
INNER_LOOP_CHOICES = ("auto", "delay", "delay-rational")
#: Direct-form coefficients must reproduce the designed response this well in double.
CONDITIONING_LIMIT = 1e-6


# -- results ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Prediction:
    """A predicted ``f/f_des`` over the band and its score.

    Attributes
    ----------
    name : str
        ``chosen``, ``ls_delay``, ``smith`` or ``c2_one``.
    description : str
    internal_delay_s : float or None
        Internal delay of the compensator (None for ``C2 = 1``), s.
    ratio : ndarray of complex, shape (L,)
    tracking : TrackingError
        Scored against its own minimax delay.
    stable : bool or None
        Whether that compensator is stable (filters and loop), where checked.
    """

    name: str
    description: str
    internal_delay_s: float | None
    ratio: np.ndarray
    tracking: TrackingError
    stable: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        d: dict[str, Any] = {"description": self.description}
        d["internal_delay_s"] = self.internal_delay_s
        d.update(self.tracking.to_dict())
        if self.stable is not None:
            d["stable"] = self.stable
        return d


@dataclass(frozen=True, eq=False)
class MonteCarlo:
    """The predicted tracking of the chosen design over rigs drawn from the model covariance.

    Attributes
    ----------
    draws : int
        Rigs evaluated.
    seed : int
    rejected : int
        Draws discarded as non-physical (non-positive mass, stiffness or delay).
    error_max : ndarray, shape (draws,)
        Worst-case tracking error of each draw against the designed delay.
    magnitude_min, magnitude_max, phase_error_max_deg : ndarray, shape (draws,)
    spec_ratio : ndarray, shape (draws,)
        Fraction of the spec used by each draw.
    magnitude_band, phase_band_deg : ndarray, shape (2, L)
        2.5 and 97.5 percentiles over the draws at each line (phase against the designed
        delay).
    stable_fraction : float
        Fraction of draws whose closed loop with the compensator is stable.
    """

    draws: int
    seed: int
    rejected: int
    error_max: np.ndarray
    magnitude_min: np.ndarray
    magnitude_max: np.ndarray
    phase_error_max_deg: np.ndarray
    spec_ratio: np.ndarray
    magnitude_band: np.ndarray
    phase_band_deg: np.ndarray
    stable_fraction: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (percentiles over the draws)."""
        return {
            "draws": self.draws,
            "seed": self.seed,
            "rejected": self.rejected,
            "error_max_p50": float(np.percentile(self.error_max, 50)),
            "error_max_p95": float(np.percentile(self.error_max, 95)),
            "magnitude_min_p2_5": float(np.percentile(self.magnitude_min, 2.5)),
            "magnitude_max_p97_5": float(np.percentile(self.magnitude_max, 97.5)),
            "phase_error_max_deg_p95": float(np.percentile(self.phase_error_max_deg, 95)),
            "spec_ratio_p50": float(np.percentile(self.spec_ratio, 50)),
            "spec_ratio_p95": float(np.percentile(self.spec_ratio, 95)),
            "spec_met_fraction": float(np.mean(self.spec_ratio <= 1.0)),
            "stable_fraction": self.stable_fraction,
        }


@dataclass(frozen=True)
class StrokeCheck:
    """The stroke a force test will need against the rig's limit.

    Attributes
    ----------
    source : str
        What was checked (an excitation id, or a peak force).
    x_p_peak_m, x_cmd_peak_m : float
        Largest piston displacement and position command, m (from mid-stroke).
    required_m : float
        The larger of the two, m.
    limit_m : float or None
        The rig's stroke limit (displacement from mid-stroke), m.
    worst_hz : float or None
        For a peak force: the line where a sine of that peak needs the most stroke.
    """

    source: str
    x_p_peak_m: float
    x_cmd_peak_m: float
    required_m: float
    limit_m: float | None
    worst_hz: float | None = None

    @property
    def ok(self) -> bool | None:
        """Within the limit (None when no limit was given)."""
        return None if self.limit_m is None else self.required_m <= self.limit_m

    def describe(self) -> str:
        """One line for messages."""
        s = f"{self.source} needs {1e3 * self.required_m:.4g} mm of stroke"
        if self.limit_m is not None:
            s += f" against a limit of {1e3 * self.limit_m:.4g} mm"
        return s

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        d = dataclasses.asdict(self)
        d["ok"] = self.ok
        return d


@dataclass(frozen=True, eq=False)
class TuneResult:
    """Everything :func:`design` found.

    Attributes
    ----------
    design : CompensatorDesign
        The chosen compensator.
    coefficients : Coefficients
        Its coefficient file content.
    baseline : Coefficients
        The ``C2 = 1`` coefficient file content.
    f_hz : ndarray, shape (L,)
        Frequencies of the prediction, Hz: the measured lines of the band plus points
        between them around the structure's resonances.
    inner_loop_measured : ndarray of complex, shape (L,)
        The inner-loop FRF the prediction used (measured at the lines, interpolated
        between them).
    predictions : dict of str to Prediction
        ``chosen``, ``ls_delay``, ``c2_one`` and (for the predictive form) ``smith``.
    searches : dict of str to DelaySearch
        Internal-delay searches by inner-loop model kind (empty if the delay was given).
    stability : LoopStability
    monte_carlo : MonteCarlo or None
    stroke : StrokeCheck or None
    delay_error : dict
        Error of the fractional-delay element over the band.
    conditioning : dict
        Direct-form accuracy of the coefficients (double and single precision).
    noise_gain : float
        RMS of ``G_y`` over the whole frequency axis: ``x_cmd`` RMS per RMS of white
        noise on the ``x_st`` sensor (before the loop).
    ls_delay_s : float
        The least-squares inner-loop delay of the identified model, s.
    objective : str
        What the internal-model search minimised.
    rig : str or None
        Name of the rig whose limits and rate were used.
    lines : int
        Measured lines of the band.
    warnings : list of str
    files : list of Path
    wall_s : float
    """

    design: CompensatorDesign
    coefficients: Coefficients
    baseline: Coefficients
    f_hz: np.ndarray
    inner_loop_measured: np.ndarray
    predictions: dict[str, Prediction]
    searches: dict[str, DelaySearch]
    stability: LoopStability
    monte_carlo: MonteCarlo | None
    stroke: StrokeCheck | None
    delay_error: dict[str, Any]
    conditioning: dict[str, float]
    noise_gain: float
    ls_delay_s: float
    objective: str = "spec"
    rig: str | None = None
    lines: int = 0
    warnings: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def chosen(self) -> Prediction:
        """The prediction of the design written."""
        return self.predictions["chosen"]

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the keys of ``forcetune tune --json``)."""
        d = self.design
        chosen = self.chosen.tracking
        mc = self.monte_carlo
        resp: dict[str, Any] = {
            "f_hz": self.f_hz,
            "magnitude": np.abs(self.chosen.ratio),
            "phase_error_deg": np.degrees(
                np.angle(
                    self.chosen.ratio * np.exp(2j * np.pi * self.f_hz * chosen.designed_delay_s)
                )
            ),
            "c2_one_magnitude": np.abs(self.predictions["c2_one"].ratio),
            "ls_delay_magnitude": np.abs(self.predictions["ls_delay"].ratio),
        }
        if mc is not None:
            resp.update(
                magnitude_p2_5=mc.magnitude_band[0],
                magnitude_p97_5=mc.magnitude_band[1],
                phase_error_deg_p2_5=mc.phase_band_deg[0],
                phase_error_deg_p97_5=mc.phase_band_deg[1],
            )
        return {
            "form": d.form,
            "rig": self.rig,
            "sample_rate_hz": d.sample_rate_hz,
            "band_hz": [float(self.f_hz[0]), float(self.f_hz[-1])],
            "lines": self.lines,
            "points": int(self.f_hz.size),
            "inner_loop_kind": d.inner_loop.kind,
            "internal_delay_s": d.internal_delay_s,
            "ls_delay_s": self.ls_delay_s,
            "designed_delay_s": chosen.designed_delay_s,
            "objective": self.objective,
            "spec": {"magnitude": chosen.spec.magnitude, "phase_deg": chosen.spec.phase_deg},
            "spec_ratio": chosen.spec_ratio,
            "error_max": chosen.error_max,
            "magnitude_min": chosen.magnitude_min,
            "magnitude_max": chosen.magnitude_max,
            "phase_error_max_deg": chosen.phase_error_max_deg,
            "delay": {**d.delay.to_dict(), "error": self.delay_error},
            "design": d.describe(),
            "stability": self.stability.to_dict(),
            "predicted": {k: v.to_dict() for k, v in self.predictions.items()},
            "searches": {k: v.to_dict() for k, v in self.searches.items()},
            "monte_carlo": None if mc is None else mc.to_dict(),
            "stroke": None if self.stroke is None else self.stroke.to_dict(),
            "conditioning": self.conditioning,
            "x_st_noise_gain": self.noise_gain,
            "response": resp,
            "warnings": list(self.warnings),
            "files": [str(f) for f in self.files],
            "wall_s": self.wall_s,
        }


# -- pieces ----------------------------------------------------------------------------
def _band_lines(
    model: IdentifiedModel, band_hz: tuple[float, float] | None, fs: float, source: str
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Lines of the band and the inner-loop FRF there (measured, or the model's)."""
    notes: list[str] = []
    frf = model.frf.get("inner_loop")
    if frf is not None and frf.f_hz.size:
        lo, hi = float(frf.f_hz.min()), float(frf.f_hz.max())
    else:
        lo, hi = (float(v) for v in model.inner_loop.band_hz)
    if band_hz is None:
        band_hz = (lo, hi)
    f_lo, f_hi = (float(v) for v in band_hz)
    if not (math.isfinite(f_lo) and math.isfinite(f_hi) and 0 <= f_lo < f_hi):
        raise InputError(f"band {f_lo:g}-{f_hi:g} Hz is not an increasing pair of frequencies")
    tol = 1e-9 * max(1.0, hi)
    if f_lo < lo - tol or f_hi > hi + tol:
        raise InputError(
            f"band {f_lo:g}-{f_hi:g} Hz is outside the model's band {lo:g}-{hi:g} Hz ({source})"
        )
    if f_hi >= fs / 2:
        raise InputError(f"band top {f_hi:g} Hz is not below Nyquist ({fs / 2:g} Hz)")
    if frf is not None and frf.f_hz.size:
        keep = (frf.f_hz >= f_lo - tol) & (frf.f_hz <= f_hi + tol)
        f, il = frf.f_hz[keep], frf.h[keep]
        if not np.all(np.isfinite(il)) or np.any(np.abs(il) == 0):
            raise InputError(f"{source}: the measured inner-loop FRF has non-finite or zero values")
    else:
        f = np.linspace(f_lo, f_hi, 157)
        il = model.inner_loop.response(f)
        notes.append(
            "the model has no measured inner-loop FRF: the prediction assumes the fitted"
            " inner-loop model is exact, so the internal delay cannot be optimised against it"
        )
    if f.size < 3:
        raise InputError(f"band {f_lo:g}-{f_hi:g} Hz holds {f.size} measured lines; need 3")
    order = np.argsort(f)
    return f[order], il[order], notes


#: Half-width of the dense grid around each resonance, in half-power bandwidths, and its
#: step in bandwidths.
RESONANCE_SPAN = 8.0
RESONANCE_STEP = 1.0 / 6.0


def _between_lines(
    model: IdentifiedModel, f: np.ndarray, il: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Add frequencies between the measured lines where the force response is sharp.

    A lightly damped structure's resonances (``sqrt(k_st/m_st)``, where ``|1 + k_lc S|``
    amplifies every model error, and ``sqrt((k_st + k_lc)/m_st)``, where the structure on
    its spring loads the inner loop) are narrower than the line spacing of a usual period
    (half-power bandwidth 0.06 Hz on case 1 against 0.125 Hz lines), so the worst tracking
    error falls between the lines.  There the inner loop is the identified model times the
    measured-over-model ratio, interpolated (cubic in frequency; the ratio is smooth once
    the model carries the resonance).

    Returns
    -------
    f_hz, inner_loop : ndarray
        The measured lines plus the added frequencies, sorted.
    """
    from scipy.interpolate import CubicSpline

    st, k_lc = model.structure, model.compliance.k_lc
    il_model = model.inner_loop_dynamic or model.inner_loop
    extra = []
    for k in (st.k_st, st.k_st + k_lc):
        f_r = math.sqrt(k / st.m_st) / (2 * math.pi)
        bw = max(st.c_st / (2 * math.pi * st.m_st), 1e-3)  # 2 zeta f_r, Hz
        grid = f_r + bw * np.arange(-RESONANCE_SPAN, RESONANCE_SPAN + 1e-9, RESONANCE_STEP)
        extra.append(grid[(grid > f[0]) & (grid < f[-1])])
    added = np.setdiff1d(np.concatenate(extra), f)
    if added.size == 0 or f.size < 4:
        return f, il
    ratio = il / il_model.response(f)
    interp = CubicSpline(f, np.column_stack([ratio.real, ratio.imag]))(added)
    il_added = il_model.response(added) * (interp[:, 0] + 1j * interp[:, 1])
    order = np.argsort(np.concatenate([f, added]))
    return np.concatenate([f, added])[order], np.concatenate([il, il_added])[order]


def monte_carlo(
    design: CompensatorDesign,
    model: IdentifiedModel,
    ensemble: RigEnsemble,
    designed_delay_s: float,
    spec: Spec | None = None,
) -> MonteCarlo:
    """Predicted tracking of a fixed compensator on rigs drawn from the model covariance.

    Each rig's closed loop with the compensator is also checked for stability, with the
    discretised plant of the draw (its structure, compliance and delay).
    """
    spec = spec or Spec()
    f_hz = ensemble.f_hz
    w = 2 * np.pi * f_hz
    g_r, g_y = design.response(f_hz)
    ratio = ensemble.force_ratio(g_r, g_y)
    rel = ratio * np.exp(1j * w[None, :] * designed_delay_s)
    mag = np.abs(ratio)
    phase = np.degrees(np.angle(rel))
    stable = 0
    if design.is_stable():
        for t, mm, cc, kk, kl in ensemble.parameters:
            pn, pd = plant_polynomials(
                mm,
                cc,
                kk,
                kl,
                with_delay(model.inner_loop, t),
                design.sample_rate_hz,
                design.delay.method,
                max(design.delay.order, 1),
            )
            poles = closed_loop_poles(design.g_y, pn, pd)
            stable += bool(poles.size == 0 or np.max(np.abs(poles)) < 1.0)
    return MonteCarlo(
        draws=ensemble.size,
        seed=ensemble.seed,
        rejected=ensemble.rejected,
        error_max=np.max(np.abs(rel - 1.0), axis=1),
        magnitude_min=mag.min(axis=1),
        magnitude_max=mag.max(axis=1),
        phase_error_max_deg=np.max(np.abs(phase), axis=1),
        spec_ratio=ensemble.spec_ratios(g_r, g_y, designed_delay_s, spec),
        magnitude_band=np.percentile(mag, [2.5, 97.5], axis=0),
        phase_band_deg=np.percentile(phase, [2.5, 97.5], axis=0),
        stable_fraction=stable / ensemble.size,
    )


def _command_ratios(
    design: CompensatorDesign, model: IdentifiedModel, f_hz: np.ndarray, il: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``x_p / f_des`` and ``x_cmd / f_des`` predicted at ``f_hz`` (m/N)."""
    k = model.compliance.k_lc
    sc = model.structure.compliance(f_hz)
    g_r, g_y = design.response(f_hz)
    ratio = force_ratio(g_r, g_y, sc, k, il)
    x_p = stroke_ratio(sc, k, ratio)
    return x_p, x_p / il


def stroke_check(
    design: CompensatorDesign,
    model: IdentifiedModel,
    f_hz: np.ndarray,
    inner_loop_measured: np.ndarray,
    *,
    excitation: Multisine | None = None,
    peak_force: float | None = None,
    limit_m: float | None = None,
) -> StrokeCheck | None:
    """The stroke a force test needs with this compensator.

    For an ``excitation`` (a force multisine) the steady-state piston displacement and
    command are built line by line from the predicted ``x_p / f_des`` and
    ``x_cmd / f_des`` (the inner loop from the identified model at the excitation's
    lines) and their peaks taken on the 16x oversampled reconstruction with the fades
    (:func:`~forcetune.excitation.response_extremes`).  For a ``peak_force`` it is the stroke
    of a steady sine of that amplitude at the measured line that needs the most (on a
    lightly damped structure, the resonance): a broadband force of the same peak spreads
    its power over the band and needs much less, which ``excitation`` checks exactly.

    Returns None when neither is given.
    """
    if excitation is not None:
        if excitation.kind != "force":
            raise InputError(
                f"excitation {excitation.id} drives {excitation.signal_name}; the stroke check"
                " needs a force excitation (kind force, f_des)"
            )
        fe = excitation.frequencies_hz
        il = (model.inner_loop_dynamic or model.inner_loop).response(fe)
        peaks = [
            response_extremes(excitation, x)["value"]
            for x in _command_ratios(design, model, fe, il)
        ]
        source = f"force excitation {excitation.id} (peak {excitation.peak_intersample:.4g} N)"
        return StrokeCheck(source, peaks[0], peaks[1], max(peaks), limit_m)
    if peak_force is not None:
        if not (math.isfinite(peak_force) and peak_force > 0):
            raise InputError(f"peak force must be positive, got {peak_force!r} N")
        x_p, x_cmd = _command_ratios(design, model, f_hz, inner_loop_measured)
        worst = np.maximum(np.abs(x_p), np.abs(x_cmd))
        i = int(np.argmax(worst))
        return StrokeCheck(
            f"a {peak_force:g} N sine at {f_hz[i]:g} Hz (the line of the band needing most stroke)",
            float(peak_force * np.abs(x_p[i])),
            float(peak_force * np.abs(x_cmd[i])),
            float(peak_force * worst[i]),
            limit_m,
            float(f_hz[i]),
        )
    return None


def noise_gain(design: CompensatorDesign, points: int = 4096) -> float:
    """RMS gain of ``G_y`` for white noise on ``x_st`` (mean of ``|G_y|^2`` to Nyquist)."""
    fs = design.sample_rate_hz
    f = (np.arange(points) + 0.5) * (fs / 2) / points
    return float(np.sqrt(np.mean(np.abs(design.g_y.frequency_response(f, fs)) ** 2)))


def _predict(
    name: str,
    description: str,
    g_r: np.ndarray,
    g_y: np.ndarray,
    f_hz: np.ndarray,
    il: np.ndarray,
    model: IdentifiedModel,
    internal_delay_s: float | None,
    stable: bool | None,
    spec: Spec,
    objective: str,
) -> Prediction:
    ratio = force_ratio(g_r, g_y, model.structure.compliance(f_hz), model.compliance.k_lc, il)
    tracking = tracking_error(f_hz, ratio, spec=spec, objective=objective)
    return Prediction(name, description, internal_delay_s, ratio, tracking, stable)


def _candidates(model: IdentifiedModel, inner_loop: str) -> list:
    if inner_loop not in INNER_LOOP_CHOICES:
        raise InputError(
            f"unknown inner-loop model {inner_loop!r}; choose {', '.join(INNER_LOOP_CHOICES)}"
        )
    if inner_loop == "delay-rational":
        if model.inner_loop_dynamic is None:
            raise InputError("the model has no delay-rational inner-loop fit")
        return [model.inner_loop_dynamic]
    if inner_loop == "delay" or model.inner_loop_dynamic is None:
        return [model.inner_loop]
    return [model.inner_loop, model.inner_loop_dynamic]


def model_record(model: IdentifiedModel, source: str | os.PathLike | None = None) -> dict:
    """What a coefficient file records under ``model``: the model without its FRF arrays."""
    d = model.summary()
    if source is not None:
        p = Path(source)
        d["source"] = {"file": p.name}
        if p.is_file():
            d["source"]["sha256"] = hashlib.sha256(p.read_bytes()).hexdigest()
    return d


# -- the stage -------------------------------------------------------------------------
#: Largest internal-model delay accepted, s (the delay line grows with it).
MAX_INTERNAL_DELAY_S = 0.25


def design(
    model: IdentifiedModel,
    *,
    sample_rate_hz: float | None = None,
    band_hz: tuple[float, float] | None = None,
    form: str = "predictive",
    delay_method: str = "thiran",
    delay_order: int = 3,
    prewarp_hz: float | None = None,
    internal_delay_s: float | None = None,
    inner_loop: str = "auto",
    predictor_order: int = 3,
    predictor_corner_hz: float | None = None,
    excitation: Multisine | None = None,
    peak_force: float | None = None,
    stroke: float | None = None,
    rig: Rig | str | os.PathLike | None = None,
    objective: str = "robust",
    spec: Spec | None = None,
    mc_draws: int = DEFAULT_MC_DRAWS,
    seed: int = 0,
    force: bool = False,
    model_source: str | os.PathLike | None = None,
) -> TuneResult:
    """Design and check a compensator for an identified rig.

    Parameters
    ----------
    model : IdentifiedModel
    sample_rate_hz : float, optional
        Compensator (outer-loop) rate, Hz; default the rate the model's logs were taken at,
        else 1024 Hz.
    band_hz : (float, float), optional
        Band of the prediction and the delay search, Hz; default the model's band.  Must
        lie within it.
    form : {"predictive", "smith"}
        See :mod:`forcetune.compensator.predictor`.
    delay_method : {"thiran", "lagrange", "pade"}
    delay_order : int
    prewarp_hz : float, optional
    internal_delay_s : float, optional
        Use this internal delay instead of searching it, s.
    inner_loop : {"auto", "delay", "delay-rational"}
        Candidate internal inner-loop models (``auto``: both where identified).
    predictor_order : int
    predictor_corner_hz : float, optional
        Roll-off of the predictor (``predictive`` form); default twice the band's top.
    excitation : Multisine, optional
        Force excitation whose stroke is checked.
    peak_force : float, optional
        Peak force whose worst-case stroke is checked (if no excitation), N.
    stroke : float, optional
        Rig stroke limit, m from mid-stroke (default the rig's, if a rig is given).
    rig : Rig or str or path-like, optional
        The rig (a bundled rig's name or a rig file): its stroke limit, and its outer rate
        as the compensator rate.  Nothing else is taken from it.
    objective : {"robust", "spec", "complex"}
        What the internal-model search minimises (:mod:`forcetune.compensator.tuning`);
        ``robust`` needs the model covariance and ``mc_draws > 0``, else ``spec`` is used.
    spec : Spec, optional
        Tracking spec of the ``spec`` objective and of every ``spec_ratio`` reported
        (default +-2 %, +-3 degrees).
    mc_draws : int
        Rigs drawn from the model covariance for the uncertainty band and the ``robust``
        objective (0: none).
    seed : int
        Seed of the Monte Carlo.
    force : bool
        Return an unstable or over-stroke design (with warnings) instead of refusing it.
    model_source : path-like, optional
        Model file, recorded (name and SHA-256) in the coefficient file.

    Returns
    -------
    TuneResult

    Raises
    ------
    InputError
        Bad options or a model that cannot be used.
    Refused
        An unstable or over-stroke design, unless ``force``.
    """
    t0 = time.perf_counter()
    model.validate()
    source = str(model_source) if model_source is not None else "model"
    fs = sample_rate_hz
    warnings: list[str] = []
    model_fs = model.provenance.get("sample_rate_hz")
    if rig is not None:
        rig = load_rig(rig)
        rig_fs = rig.controller.outer_rate_hz
        if fs is not None and abs(float(fs) - rig_fs) > 1e-9 * rig_fs:
            raise InputError(
                f"--fs {float(fs):g} Hz differs from rig {rig.name}'s outer rate {rig_fs:g} Hz"
            )
        fs = rig_fs
        if stroke is None:
            stroke = rig.limits.stroke
    if fs is None:
        fs = float(model_fs) if model_fs else DEFAULT_SAMPLE_RATE_HZ
    fs = float(fs)
    if not (math.isfinite(fs) and fs > 0):
        raise InputError(f"sample rate must be positive, got {sample_rate_hz!r}")
    if model_fs and abs(float(model_fs) - fs) > 1e-9 * fs:
        warnings.append(
            f"the model's FRFs were measured at {float(model_fs):g} Hz but the compensator"
            f" runs at {fs:g} Hz: the sample-and-hold inside the measured inner loop differs"
        )
    if form not in FORMS:
        raise InputError(f"unknown compensator form {form!r}; choose {', '.join(FORMS)}")
    if stroke is not None and not (math.isfinite(stroke) and stroke > 0):
        raise InputError(f"stroke limit must be positive, got {stroke!r} m")
    if excitation is not None and peak_force is not None:
        raise InputError("give either an excitation or a peak force, not both")
    if mc_draws < 0:
        raise InputError(f"Monte Carlo draws must be non-negative, got {mc_draws}")
    if objective not in OBJECTIVES:
        raise InputError(f"unknown objective {objective!r}; choose {', '.join(OBJECTIVES)}")
    spec = spec or Spec()
    f, il_meas, notes = _band_lines(model, band_hz, fs, source)
    warnings += notes
    lines = int(f.size)
    if model.frf.get("inner_loop") is not None:  # measured: predict between its lines too
        f, il_meas = _between_lines(model, f, il_meas)
    corner = 2.0 * float(f[-1]) if predictor_corner_hz is None else float(predictor_corner_hz)
    corner = min(corner, 0.45 * fs)
    opts: dict[str, Any] = {
        "form": form,
        "delay_method": delay_method,
        "delay_order": delay_order,
        "prewarp_hz": prewarp_hz,
        "predictor_order": predictor_order,
        "predictor_corner_hz": corner,
    }
    if prewarp_hz is not None:
        try:
            bilinear_constant(fs, prewarp_hz)
        except ValueError as exc:
            raise InputError(str(exc)) from None
    structure, k_lc = model.structure, model.compliance.k_lc
    ensemble = rig_ensemble(model, f, il_meas, mc_draws, seed) if mc_draws > 0 else None
    if mc_draws > 0 and ensemble is None:
        warnings.append("no usable parameter covariance in the model: no uncertainty band")
    if objective == "robust" and ensemble is None:
        objective = "spec"
        warnings.append("the robust objective needs the model covariance: used spec instead")
    candidates = _candidates(model, inner_loop)
    searches: dict[str, DelaySearch] = {}
    if internal_delay_s is not None:
        if not (math.isfinite(internal_delay_s) and 0 <= internal_delay_s <= MAX_INTERNAL_DELAY_S):
            raise InputError(
                f"internal delay must be between 0 and {MAX_INTERNAL_DELAY_S:g} s, got"
                f" {internal_delay_s!r} s (an inner loop's delay is a few ms)"
            )
        chosen = design_compensator(
            structure, k_lc, with_delay(candidates[0], internal_delay_s), fs, **opts
        )
        how = "given internal delay"
    else:
        choice = choose_internal_model(
            f, il_meas, structure, k_lc, candidates, fs, objective, spec, ensemble, **opts
        )
        chosen, searches = choice.design, choice.searches
        how = "internal model chosen by predicted force tracking"
    # Plant for the stability check: the best identified inner-loop model.
    plant_il = model.inner_loop_dynamic or model.inner_loop
    pn, pd = plant_polynomials(
        structure.m_st,
        structure.c_st,
        structure.k_st,
        k_lc,
        plant_il,
        fs,
        chosen.delay.method,
        max(chosen.delay.order, 1),
    )
    stab = loop_stability(chosen.g_r, chosen.g_y, pn, pd, fs)

    fit = "complex" if objective == "complex" else "spec"  # how tau_d is fitted

    def predict(name: str, text: str, d: CompensatorDesign | None) -> Prediction:
        if d is None:  # C2 = 1
            base = c2_one(k_lc, fs)
            resp = (base.g_r.frequency_response(f, fs), base.g_y.frequency_response(f, fs))
            return _predict(name, text, *resp, f, il_meas, model, None, True, spec, fit)
        stable = stab.stable if d is chosen else loop_is_stable(d.g_r, d.g_y, pn, pd)
        return _predict(
            name,
            text,
            *d.response(f),
            f,
            il_meas,
            model,
            d.internal_delay_s,
            stable,
            spec,
            fit,
        )

    predictions = {"chosen": predict("chosen", f"{chosen.form}, {how}", chosen)}
    ls = design_compensator(structure, k_lc, model.inner_loop, fs, **opts)
    predictions["ls_delay"] = predict("ls_delay", f"{ls.form}, least-squares inner-loop delay", ls)
    if chosen.form != "smith":
        sm = design_compensator(structure, k_lc, chosen.inner_loop, fs, **{**opts, "form": "smith"})
        predictions["smith"] = predict(
            "smith", "paper's Smith predictor with the same internal model", sm
        )
    predictions["c2_one"] = predict("c2_one", "no compensation (C2 = 1)", None)
    tau_d = predictions["chosen"].tracking.designed_delay_s
    mc = None if ensemble is None else monte_carlo(chosen, model, ensemble, tau_d, spec)
    st = stroke_check(
        chosen, model, f, il_meas, excitation=excitation, peak_force=peak_force, limit_m=stroke
    )
    if stroke is not None and st is None:
        warnings.append(
            f"the stroke limit ({1e3 * stroke:.4g} mm) was not checked: no force excitation"
            " or peak force was given"
        )
    cond = chosen.conditioning(f)
    if cond["double"] > CONDITIONING_LIMIT:
        warnings.append(
            f"the direct-form coefficients reproduce the design only to {cond['double']:.2g}"
            " (relative) in double precision"
        )
    if cond["single"] > 1e-3:
        warnings.append(
            f"run the filters in double precision: rounded to single precision the"
            f" coefficients are off by {100 * cond['single']:.3g} % over the band"
        )
    refusals = []
    if not stab.stable:
        refusals.append("unstable design: " + stab.reason())
    if st is not None and st.ok is False:
        refusals.append("over-stroke: " + st.describe())
    if refusals:
        if not force:
            hint = (
                "; the predictive form (--form predictive) is stable for any structure"
                if chosen.form == "smith" and not stab.filters_stable
                else ""
            )
            raise Refused("; ".join(refusals) + hint + " (use --force to write it anyway)")
        warnings += [f"written despite: {r}" for r in refusals]
    delay_error = chosen.delay.error(f, fs)
    extra = {"designed_delay_s": tau_d}
    record = model_record(model, model_source)
    record["design"] = {
        **chosen.describe(),
        "band_hz": [float(f[0]), float(f[-1])],
        "predicted": predictions["chosen"].tracking.to_dict(),
    }
    coeffs = chosen.coefficients(record, extra)
    baseline = c2_one(k_lc, fs, model_record(model, model_source))
    return TuneResult(
        design=chosen,
        coefficients=coeffs,
        baseline=baseline,
        f_hz=f,
        lines=lines,
        inner_loop_measured=il_meas,
        predictions=predictions,
        searches=searches,
        stability=stab,
        monte_carlo=mc,
        stroke=st,
        delay_error=delay_error,
        conditioning=cond,
        noise_gain=noise_gain(chosen),
        ls_delay_s=model.inner_loop.tau_s,
        objective=objective,
        rig=None if rig is None else rig.name,
        warnings=warnings,
        wall_s=time.perf_counter() - t0,
    )


def default_outputs(out: str | os.PathLike) -> tuple[Path, Path, Path]:
    """Default baseline and header names next to the coefficient file ``out``.

    ``coeffs.json`` -> ``coeffs.json``, ``coeffs-c2one.json``, ``coeffs.h``.
    """
    out = Path(out)
    stem = out.name[: -len(out.suffix)] if out.suffix else out.name
    return out, out.with_name(f"{stem}-c2one.json"), out.with_name(f"{stem}.h")


def tune(
    model_path: str | os.PathLike,
    out: str | os.PathLike = "coefficients.json",
    *,
    baseline_out: str | os.PathLike | None = None,
    header: str | os.PathLike | None = None,
    excitation_path: str | os.PathLike | None = None,
    force: bool = False,
    **options: Any,
) -> TuneResult:
    """Load a model, design and check the compensator, write its files (all or none).

    Parameters
    ----------
    model_path : path-like
        ``forcetune.model/1`` file.
    out : path-like
        Coefficient file (``forcetune.coefficients/1``).
    baseline_out, header : path-like, optional
        ``C2 = 1`` coefficient file and C header; default ``STEM-c2one.json`` and
        ``STEM.h`` next to ``out``.
    excitation_path : path-like, optional
        Force excitation definition whose stroke is checked.
    force : bool
        Replace existing files, and write an unstable or over-stroke design.
    **options
        Keyword arguments of :func:`design`.
    """
    t0 = time.perf_counter()
    out, default_base, default_header = default_outputs(out)
    baseline_out = Path(baseline_out) if baseline_out is not None else default_base
    header = Path(header) if header is not None else default_header
    # Refuse before any work if an output exists.
    check_new([out, baseline_out, header], force, inputs=[model_path, excitation_path])
    model = load_model(model_path)
    excitation = load_excitation(excitation_path) if excitation_path is not None else None
    result = design(model, excitation=excitation, force=force, model_source=model_path, **options)
    text = result.coefficients.to_json().encode()
    base_text = result.baseline.to_json().encode()
    h_text = c_header(result.coefficients, prefix=_prefix(out), source=out.name).encode()
    files = write_outputs(
        {
            out: lambda fh: fh.write(text),
            baseline_out: lambda fh: fh.write(base_text),
            header: lambda fh: fh.write(h_text),
        },
        force=force,
    )
    return dataclasses.replace(result, files=files, wall_s=time.perf_counter() - t0)


def _prefix(out: Path) -> str:
    stem = out.name[: -len(out.suffix)] if out.suffix else out.name
    return f"forcetune_{stem}"
