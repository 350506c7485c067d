"""What ``tune`` is asked for: the options of a design, as typed dataclasses.

:class:`TuneOptions` gathers everything :func:`forcetune.compensator.design.design` takes
besides the model: the rate and band, which designs compete (:attr:`TuneOptions.form`), the
specs, the rig drift the design must survive (:class:`~forcetune.compensator.drift.DriftRanges`,
whose valve bandwidth and transport-delay range default to the rig's), the modulus margins
and the command and noise limits (:class:`~forcetune.compensator.synthesis.Requirements`),
force feedback, the stroke and velocity limits, the Monte Carlo check, and the options of
today's predictive and Smith forms (:class:`ClassicOptions`).  Each is checked where it is
made: a value that is not finite or outside its physical range raises
:class:`~forcetune.errors.InputError` naming the option.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from forcetune.compensator.coefficients import DELAY_METHODS, MAX_DELAY_ORDER
from forcetune.compensator.drift import DriftRanges
from forcetune.compensator.equaliser import Rolloff
from forcetune.compensator.prediction import Spec
from forcetune.compensator.synthesis import Margins
from forcetune.errors import InputError

#: Designs that compete: the robust synthesis and today's forms (``auto``), or one of them.
FORMS = ("auto", "robust", "predictive", "smith")
FORCE_FEEDBACK = ("auto", "on", "off")
INNER_LOOP_CHOICES = ("auto", "delay", "delay-rational")
EQUALISE_CHOICES = ("auto", "on", "off")
CLASSIC_OBJECTIVES = ("robust", "spec", "complex")
DEFAULT_MC_DRAWS = 200
#: Most Monte Carlo draws a design checks (each is a state-space stability check).
MAX_MC_DRAWS = 10_000
#: Default limit of the closed-loop command gain above the band (12 dB over C2 = 1).
DEFAULT_MAX_COMMAND_GAIN = 4.0
DEFAULT_MAX_NOISE_GAIN = 10.0


def _finite(name: str, value: Any, low: float | None = None, high: float | None = None) -> None:
    """Refuse a value that is not a finite number within ``[low, high]``."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and low is not None and value < low:
        ok = False
    if ok and high is not None and value > high:
        ok = False
    if not ok:
        rng = ""
        if low is not None and high is not None:
            rng = f" between {low:g} and {high:g}"
        elif low is not None:
            rng = f" of at least {low:g}"
        raise InputError(f"{name} must be a finite number{rng}, got {value!r}")


def _choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise InputError(f"unknown {name} {value!r}; choose {', '.join(choices)}")


@dataclass(frozen=True)
class ClassicOptions:
    """Today's forms: the predictive compensator (with the inner-loop equaliser) and the
    paper's Smith predictor, their internal model searched by predicted tracking
    (:mod:`forcetune.compensator.tuning`).

    Attributes
    ----------
    inner_loop : {"auto", "delay", "delay-rational"}
        Internal inner-loop model of the unequalised designs.
    equalise : {"auto", "on", "off"}
        Candidates with the inner-loop equaliser.
    rolloff : Rolloff, optional
        The equaliser's roll-off instead of a grid.
    internal_delay_s : float, optional
        Use this internal delay (no search), s.
    predictor_order : int
    predictor_corner_hz : float, optional
        Default twice the band's top.
    prewarp_hz : float, optional
        Bilinear prewarping frequency.
    objective : {"robust", "spec", "complex"}
        What the internal-delay search minimises.
    delay_method : {"thiran", "lagrange", "pade"}
    delay_order : int
        The fractional-delay element of the internal model.
    """

    inner_loop: str = "auto"
    equalise: str = "auto"
    rolloff: Rolloff | None = None
    internal_delay_s: float | None = None
    predictor_order: int = 3
    predictor_corner_hz: float | None = None
    prewarp_hz: float | None = None
    objective: str = "robust"
    delay_method: str = "thiran"
    delay_order: int = 3

    def __post_init__(self) -> None:
        _choice("inner-loop model", self.inner_loop, INNER_LOOP_CHOICES)
        _choice("equalise option", self.equalise, EQUALISE_CHOICES)
        _choice("objective", self.objective, CLASSIC_OBJECTIVES)
        _choice("delay method", self.delay_method, DELAY_METHODS)
        if not (isinstance(self.delay_order, int) and 0 <= self.delay_order <= MAX_DELAY_ORDER):
            raise InputError(
                f"delay order must be an integer from 0 to {MAX_DELAY_ORDER}, got"
                f" {self.delay_order!r}"
            )
        if not (isinstance(self.predictor_order, int) and 1 <= self.predictor_order <= 8):
            raise InputError(
                f"predictor order must be an integer from 1 to 8, got {self.predictor_order!r}"
            )
        if self.internal_delay_s is not None:
            _finite("internal delay (s)", self.internal_delay_s, 0.0, 0.25)
        for name in ("predictor_corner_hz", "prewarp_hz"):
            v = getattr(self, name)
            if v is not None:
                _finite(name.replace("_", " ").replace(" hz", " (Hz)"), v, 1e-6)


@dataclass(frozen=True)
class TuneOptions:
    """Everything a design takes besides the model.

    Attributes
    ----------
    sample_rate_hz : float, optional
        Compensator rate, Hz (default the rig's outer rate, else the model's logging rate,
        else 1024).
    band_hz : (float, float), optional
        Tracking band, Hz (default the model's).
    form : {"auto", "robust", "predictive", "smith"}
        ``auto``: the robust synthesis and today's predictive compensator compete, and the
        one that meets the specs with the most robustness is written; or one form alone.
    force_feedback : {"auto", "on", "off"}
        Feed back the measured force (``forcetune.coefficients/2``): ``auto`` where the
        robust spec cannot be met without it.
    spec : Spec
        Nominal tracking spec (default +-2 %, +-3 degrees).
    robust_spec : Spec
        Tracking spec on the drifted rigs (default +-5 %, +-5 degrees).
    drift : DriftRanges
        Rig drift to survive (its ``transport_delay_s`` and ``valve_hz`` default to the
        rig's inner sample and valve, see :func:`~forcetune.compensator.drift.resolve_drift`).
    margins : Margins
        Least distance of the loop to -1 asked of the nominal, the stated-range and the
        stability-range rigs.
    max_command_gain : float
        Largest closed-loop ``|k_lc x_cmd / f_des|`` above the band (C2 = 1: 1).
    max_noise_gain : float
        Largest closed-loop gain from the ``x_st`` and load-cell noise to ``x_cmd`` above
        the band (``x_st`` in m/m, the load cell in units of ``1/k_lc``).
    peak_force : float, optional
        Peak force of the stroke check (a sine at the worst line), N.
    stroke, velocity : float, optional
        Rig stroke (m from mid-stroke) and piston velocity (m/s) limits (default the rig's).
    mc_draws : int
        Rigs drawn for the check within the stated ranges (0: none).
    seed : int
        Seed of the draws.
    attainable : bool
        Where the spec is not met over the band, find the widest band that meets it.
    classic : ClassicOptions
        Today's forms.
    """

    sample_rate_hz: float | None = None
    band_hz: tuple[float, float] | None = None
    form: str = "auto"
    force_feedback: str = "auto"
    spec: Spec = field(default_factory=Spec)
    robust_spec: Spec = field(default_factory=lambda: Spec(0.05, 5.0))
    drift: DriftRanges = field(default_factory=DriftRanges)
    margins: Margins = field(default_factory=Margins)
    max_command_gain: float = DEFAULT_MAX_COMMAND_GAIN
    max_noise_gain: float = DEFAULT_MAX_NOISE_GAIN
    peak_force: float | None = None
    stroke: float | None = None
    velocity: float | None = None
    mc_draws: int = DEFAULT_MC_DRAWS
    seed: int = 0
    attainable: bool = True
    classic: ClassicOptions = field(default_factory=ClassicOptions)

    def __post_init__(self) -> None:
        for name, kind in (("drift", DriftRanges), ("margins", Margins), ("spec", Spec),
                           ("robust_spec", Spec), ("classic", ClassicOptions)):  # fmt: skip
            if not isinstance(getattr(self, name), kind):
                raise InputError(
                    f"{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}"
                )
        _choice("form", self.form, FORMS)
        _choice("force-feedback option", self.force_feedback, FORCE_FEEDBACK)
        if self.sample_rate_hz is not None:
            _finite("sample rate (Hz)", self.sample_rate_hz, 1.0, 1e6)
        if self.band_hz is not None:
            try:
                lo, hi = (float(v) for v in self.band_hz)
            except (TypeError, ValueError):
                raise InputError(
                    f"band must be two frequencies in Hz, got {self.band_hz!r}"
                ) from None
            _finite("band's lower frequency (Hz)", lo, 0.0)
            _finite("band's upper frequency (Hz)", hi, 0.0)
            if not lo < hi:
                raise InputError(f"band {lo:g}-{hi:g} Hz is not an increasing pair of frequencies")
        _finite("command-gain limit", self.max_command_gain, 1.0, 1e4)
        _finite("noise-gain limit", self.max_noise_gain, 1.0, 1e4)
        for name, unit in (("peak_force", "N"), ("stroke", "m"), ("velocity", "m/s")):
            v = getattr(self, name)
            if v is not None:
                _finite(f"{name.replace('_', ' ')} ({unit})", v, 1e-12)
        if not (isinstance(self.mc_draws, int) and 0 <= self.mc_draws <= MAX_MC_DRAWS):
            raise InputError(
                f"Monte Carlo draws must be an integer from 0 to {MAX_MC_DRAWS}, got"
                f" {self.mc_draws!r}"
            )
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise InputError(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.robust_spec.magnitude < self.spec.magnitude or (
            self.robust_spec.phase_deg < self.spec.phase_deg
        ):
            raise InputError(
                "the robust spec (drifted rigs) must be at least as wide as the spec: got"
                f" +-{100 * self.robust_spec.magnitude:g} % / +-{self.robust_spec.phase_deg:g}"
                f" deg against +-{100 * self.spec.magnitude:g} % / +-{self.spec.phase_deg:g} deg"
            )

    def replace(self, **changes: Any) -> TuneOptions:
        """A copy with ``changes`` (validated again)."""
        return dataclasses.replace(self, **changes)
