"""Today's forms as candidates of a design: the predictive compensator and the Smith predictor.

Before the robust synthesis (:mod:`forcetune.compensator.synthesis`) existed, ``tune`` built
the compensator from a fixed family (:mod:`forcetune.compensator.predictor`): an ``x_st``
predictor standing in for ``exp(+s tau)`` and, where the inner loop is not a delay, the
inner-loop equaliser (:mod:`forcetune.compensator.equaliser`), with the internal model's
delay and gain searched by predicted force tracking (:mod:`forcetune.compensator.tuning`).
They stay candidates: on a rig whose structure is well damped (paper-case2) they track
within the robust spec too, with a low order and a pure-delay internal model a test
engineer can read.  :func:`classic_design` builds the best of them over the band.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from forcetune.compensator.coefficients import MAX_INTERNAL_DELAY_S
from forcetune.compensator.equaliser import Rolloff, relative_degree
from forcetune.compensator.options import ClassicOptions
from forcetune.compensator.prediction import Spec
from forcetune.compensator.predictor import CompensatorDesign, design_compensator, with_delay
from forcetune.compensator.stability import StateSpace
from forcetune.compensator.tuning import Candidate, InternalModelChoice, choose_internal_model
from forcetune.compensator.uncertainty import RigEnsemble
from forcetune.errors import InputError
from forcetune.sysid.model import IdentifiedModel, InnerLoopModel

#: Lowest and highest roll-off corner of the equaliser tried, as multiples of the band's
#: top (above 8 times it the command gain of any inner loop that needs equalising is far
#: over any sensible limit).
ROLLOFF_MIN_FACTOR = 1.25
ROLLOFF_MAX_FACTOR = 8.0


def rolloff_grid(inner_loop: InnerLoopModel, band_top_hz: float, fs: float) -> list[Rolloff]:
    """Roll-offs the equalised candidates try.

    Orders ``r`` and ``r + 1`` (``r`` the relative degree of the inner-loop dynamics);
    corners on a fixed grid of quarter-octave steps (``10 2^(k/4)`` Hz) from
    :data:`ROLLOFF_MIN_FACTOR` to :data:`ROLLOFF_MAX_FACTOR` times the band's top, below
    0.4 times the rate.  The grid's points do not depend on the band.
    """
    rel = max(relative_degree(inner_loop), 1)
    lo, hi = ROLLOFF_MIN_FACTOR * band_top_hz, min(0.4 * fs, ROLLOFF_MAX_FACTOR * band_top_hz)
    k = np.arange(math.ceil(4 * math.log2(lo / 10.0)), math.floor(4 * math.log2(hi / 10.0)) + 1)
    corners = 10.0 * 2.0 ** (k / 4.0)
    return [Rolloff(r, float(fc)) for r in (rel, rel + 1) for fc in corners]


def candidates(
    model: IdentifiedModel,
    form: str,
    options: ClassicOptions,
    internal: InnerLoopModel | None,
    rolloffs: list[Rolloff],
) -> list[Candidate]:
    """The internal models (and roll-offs) the classic search tries."""
    out: list[Candidate] = []
    if options.equalise != "on" or form == "smith":
        if options.inner_loop == "delay-rational":
            if model.inner_loop_dynamic is None:
                raise InputError("the model has no delay-rational inner-loop fit")
            models = [model.inner_loop_dynamic]
        elif options.inner_loop == "delay" or model.inner_loop_dynamic is None:
            models = [model.inner_loop]
        else:
            models = [model.inner_loop, model.inner_loop_dynamic]
        out += [Candidate(m.kind, m) for m in models]
    if options.equalise != "off" and form == "predictive":
        base = internal or model.inner_loop_dynamic or model.inner_loop
        if options.equalise == "on" and options.inner_loop == "delay":
            base = model.inner_loop
        out += [
            Candidate(f"equalised r={r.order} f_R={r.corner_hz:.4g} Hz", base, r, searched=False)
            for r in rolloffs
        ]
    return out


#: The predictor's default corner: this many times the higher of the band's top and
#: :data:`PREDICTOR_RESONANCE_FACTOR` times the structure's resonance on its spring.
PREDICTOR_CORNER_FACTOR = 2.0
#: The force is most sensitive to the ``x_st`` prediction at and above the coupled
#: resonance ``sqrt((k_st + k_lc) / m_st)``: a band that stops below it still needs the
#: predictor to hold there (on lagging-loop over 0.5-2.75 Hz a corner at twice the band's
#: top, 5.5 Hz, predicts 0.70-1.20; at 23 Hz 0.9998-1.0000).
PREDICTOR_RESONANCE_FACTOR = 3.0


def design_options(
    options: ClassicOptions, form: str, band_top_hz: float, fs: float, coupled_hz: float = 0.0
) -> dict:
    """Keyword arguments of :func:`~forcetune.compensator.predictor.design_compensator`.

    ``coupled_hz`` is the structure's resonance on its spring, Hz (see
    :data:`PREDICTOR_RESONANCE_FACTOR`).
    """
    top = max(band_top_hz, PREDICTOR_RESONANCE_FACTOR * coupled_hz)
    corner = (
        PREDICTOR_CORNER_FACTOR * top
        if options.predictor_corner_hz is None
        else options.predictor_corner_hz
    )
    return {
        "form": form,
        "delay_method": options.delay_method,
        "delay_order": options.delay_order,
        "prewarp_hz": options.prewarp_hz,
        "predictor_order": options.predictor_order,
        "predictor_corner_hz": min(corner, 0.45 * fs),
    }


@dataclasses.dataclass(frozen=True, eq=False)
class ClassicDesign:
    """The best of today's forms over a band.

    Attributes
    ----------
    design : CompensatorDesign
    choice : InternalModelChoice or None
        The search (None when the internal delay was given).
    how : str
        How it was chosen, for people.
    """

    design: CompensatorDesign
    choice: InternalModelChoice | None
    how: str


def classic_design(
    model: IdentifiedModel,
    f_hz: np.ndarray,
    inner_loop_measured: np.ndarray,
    form: str,
    options: ClassicOptions,
    sample_rate_hz: float,
    spec: Spec,
    ensemble: RigEnsemble | None,
    max_command_gain: float,
    plant: StateSpace,
    internal: InnerLoopModel | None,
) -> ClassicDesign:
    """The predictive (or Smith) compensator whose internal model tracks best.

    Parameters
    ----------
    model : IdentifiedModel
    f_hz, inner_loop_measured : ndarray
        The band's points and the measured inner loop there.
    form : {"predictive", "smith"}
    options : ClassicOptions
    sample_rate_hz : float
    spec : Spec
    ensemble : RigEnsemble or None
        Rigs drawn from the covariance at ``f_hz`` (the ``robust`` objective).
    max_command_gain : float
        Largest ``|G_r k_lc|`` of the internal-model search.
    plant : StateSpace
        ``x_st / x_cmd`` of the identified rig (unstable candidates are not chosen).
    internal : InnerLoopModel or None
        The inner loop refitted with its load zeros (the equaliser's model).
    """
    fs = float(sample_rate_hz)
    structure, k_lc = model.structure, model.compliance.k_lc
    coupled_hz = math.sqrt((structure.k_st + k_lc) / structure.m_st) / (2 * math.pi)
    opts = design_options(options, form, float(f_hz[-1]), fs, coupled_hz)
    if options.internal_delay_s is not None:
        if not 0 <= options.internal_delay_s <= MAX_INTERNAL_DELAY_S:
            raise InputError(
                f"internal delay must be between 0 and {MAX_INTERNAL_DELAY_S:g} s, got"
                f" {options.internal_delay_s!r} s"
            )
        base = candidates(model, form, dataclasses.replace(options, equalise="off"), None, [])[0]
        d = design_compensator(
            structure, k_lc, with_delay(base.inner_loop, options.internal_delay_s), fs, **opts
        )
        return ClassicDesign(d, None, "given internal delay")
    reference = internal or model.inner_loop_dynamic or model.inner_loop
    rolloffs = (
        [options.rolloff] if options.rolloff is not None else rolloff_grid(reference, f_hz[-1], fs)
    )
    cands = candidates(model, form, options, internal, rolloffs)
    objective = (
        options.objective if ensemble is not None or options.objective != "robust" else "spec"
    )
    choice = choose_internal_model(
        f_hz, inner_loop_measured, structure, k_lc, cands, fs, objective, spec, ensemble,
        max_command_gain, plant, **opts,
    )  # fmt: skip
    return ClassicDesign(choice.design, choice, "internal model chosen by predicted force tracking")
