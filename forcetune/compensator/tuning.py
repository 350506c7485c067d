"""Choosing the inner-loop model used *inside* the compensator.

The paper takes the inner-loop model from the best fit of the inner-loop FRF.  What the
force actually depends on is different: near the structure's resonance the mismatch
``IL_measured / IL_model - 1`` is amplified by about ``|1 + k_lc S|`` (35 on the paper
rig's case 1), elsewhere hardly at all, so the delay that fits the whole band best in
least squares (5.84 ms there) is not the delay that makes the force track best (5.66 ms,
1 % instead of 13 % error).  This module picks the internal model by the *predicted force
tracking* instead: for each candidate kind (``delay``, and ``delay-rational`` when
identification fitted one) the internal delay ``tau`` is searched in 1-D, scoring each
``tau`` with the worst-case complex tracking error of
:mod:`forcetune.compensator.prediction` computed from the measured inner-loop FRF and the
identified structure, and the best candidate wins.  The gain of the internal model is
searched too (coordinate descent: delay, then gain, then delay again): the least-squares
gain of a pure delay is pulled off 1 by the inner loop's ripple (by +0.3 % on the
simulated case-1 rig), and that alone costs about 3 % of force near the resonance.
Scores (``objective``):

``robust``
    The mean, over rigs drawn from the model's covariance
    (:mod:`forcetune.compensator.uncertainty`), of the fraction of the tracking spec each
    rig uses.  Where the nominal worst case is flat in ``tau`` (set by the inner loop's own
    ripple, which no internal delay changes) this still picks the delay that keeps the
    sensitive resonance region in spec on the most rigs.
``spec``
    The fraction of the spec used on the nominal rig (magnitude and phase against the
    designed delay, the way the acceptance test judges it).
``complex``
    The nominal worst-case complex error (:mod:`forcetune.compensator.prediction`).

The search (:func:`search_delay`) is robust rather than clever: a grid over
``tau0 (1 +- span)`` (the objective is a max over lines, not smooth, and can have several
local minima), widened when the best point is at an edge, then a bounded Brent search
between the grid neighbours of the best point.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from forcetune.compensator.costs import command_gain
from forcetune.compensator.equaliser import Rolloff
from forcetune.compensator.prediction import (
    NOMINAL_OBJECTIVES,
    Spec,
    TrackingError,
    force_ratio,
    tracking_error,
)
from forcetune.compensator.predictor import (
    CompensatorDesign,
    design_compensator,
    with_delay,
    with_gain,
)
from forcetune.compensator.stability import StateSpace, loop_is_stable
from forcetune.compensator.uncertainty import RigEnsemble
from forcetune.errors import InputError
from forcetune.sysid.model import InnerLoopModel, StructureModel

OBJECTIVES = ("robust", *NOMINAL_OBJECTIVES)


@dataclass(frozen=True, eq=False)
class DelaySearch:
    """Result of a 1-D search of the internal delay.

    Attributes
    ----------
    tau_s : float
        Best delay, s.
    error : float
        Objective there.
    grid_s, grid_error : ndarray
        The grid evaluated before refining.
    evaluations : int
        Objective evaluations in all.
    at_bound : bool
        The best point lies on the outermost bound the search was allowed (the grid could
        not be widened further, or the smallest delay or gain allowed): the objective
        still falls beyond it.
    """

    tau_s: float
    error: float
    grid_s: np.ndarray
    grid_error: np.ndarray
    evaluations: int
    at_bound: bool = False

    @property
    def x(self) -> float:
        """The best value of the searched variable (a delay in s, or a gain)."""
        return self.tau_s

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (without the grid)."""
        return {
            "tau_s": self.tau_s,
            "error": self.error,
            "grid_lo_s": float(self.grid_s[0]),
            "grid_hi_s": float(self.grid_s[-1]),
            "grid_points": int(self.grid_s.size),
            "evaluations": self.evaluations,
            "at_bound": self.at_bound,
        }


def search_delay(
    objective: Callable[[float], float],
    tau0: float,
    span: float = 0.3,
    points: int = 33,
    widen: int = 3,
    xatol: float = 1e-9,
    tau_min: float = 0.0,
) -> DelaySearch:
    """Minimise ``objective(tau)`` near ``tau0``.

    Parameters
    ----------
    objective : callable
        ``tau`` (s) -> error.
    tau0 : float
        Centre of the first grid, s.
    span : float
        Half-width of the grid as a fraction of ``tau0`` (at least 1 ms).
    points : int
        Grid points.
    widen : int
        How many times the grid may be shifted outwards when its best point is at an edge.
    xatol : float
        Tolerance of the final Brent search, s.
    tau_min : float
        Smallest delay allowed, s.
    """
    return _search(objective, tau0, max(span * tau0, 1e-3), points, widen, xatol, tau_min)


def search_gain(
    objective: Callable[[float], float], gain0: float, half: float = 0.03, points: int = 13
) -> DelaySearch:
    """Minimise ``objective(gain)`` over ``gain0 +- half`` (grid, then bounded Brent).

    The result's :attr:`DelaySearch.x` is the best gain.
    """
    return _search(objective, gain0, half, points, 2, 1e-7, 0.5)


def _search(
    objective: Callable[[float], float],
    x0: float,
    half: float,
    points: int,
    widen: int,
    xatol: float,
    x_min: float,
) -> DelaySearch:
    """Grid over ``x0 +- half`` (shifted outwards at an edge), then bounded Brent."""
    tau_min = x_min
    lo, hi = max(tau_min, x0 - half), x0 + half
    n_eval = 0
    xs: list[float] = []
    ys: list[float] = []
    for _ in range(widen + 1):
        grid = np.linspace(lo, hi, points)
        vals = [objective(float(t)) for t in grid]
        n_eval += len(grid)
        xs.extend(grid.tolist())
        ys.extend(vals)
        i = int(np.argmin(vals))
        width = hi - lo
        if i == 0 and lo > tau_min:
            lo, hi = max(tau_min, lo - width), lo
        elif i == points - 1:
            lo, hi = hi, hi + width
        else:
            break
    order = np.argsort(xs)
    gx = np.asarray(xs)[order]
    gy = np.asarray(ys)[order]
    j = int(np.argmin(gy))
    a, b = gx[max(j - 1, 0)], gx[min(j + 1, gx.size - 1)]
    counter = {"n": 0}

    def counted(t: float) -> float:
        counter["n"] += 1
        return objective(t)

    res = minimize_scalar(counted, bounds=(a, b), method="bounded", options={"xatol": xatol})
    n_eval += counter["n"]
    x, fx = (float(res.x), float(res.fun)) if res.fun <= gy[j] else (float(gx[j]), float(gy[j]))
    # The best point is on an edge the grid could not move past: the true minimum may lie
    # beyond it (or the objective is flat there).
    width = gx[-1] - gx[0]
    tol = 1e-6 * max(width, abs(x), 1e-12)
    at_bound = (j == 0 and x - gx[0] <= tol) or (j == gx.size - 1 and gx[-1] - x <= tol)
    return DelaySearch(x, fx, gx, gy, n_eval, bool(at_bound))


@dataclass(frozen=True, eq=False)
class Candidate:
    """A compensator the tuner considers.

    Attributes
    ----------
    label : str
        ``delay``, ``delay-rational`` (the internal model, no equaliser) or
        ``equalised r=N f_R=F Hz``.
    inner_loop : InnerLoopModel
        Internal inner-loop model (the starting point when ``searched``).
    rolloff : Rolloff or None
        The equaliser's roll-off (None: no equaliser, ``f/f_des = IL``).
    searched : bool
        Whether the internal delay and gain were searched.
    """

    label: str
    inner_loop: InnerLoopModel
    rolloff: Rolloff | None = None
    searched: bool = True


@dataclass(frozen=True, eq=False)
class ScoredDesign:
    """A candidate's design and what it costs.

    Attributes
    ----------
    candidate : Candidate
    design : CompensatorDesign
        With the searched internal model.
    value : float
        The objective (lower is better; see the module docstring).
    margin : float
        Fraction of the spec used: the mean over the drawn rigs for the ``robust``
        objective, else the nominal worst line.
    tracking : TrackingError
        Nominal prediction over the lines scored.
    command_gain : float
        Peak of ``|G_r k_lc|`` from DC to Nyquist (1 for ``C2 = 1``).
    search : DelaySearch or None
    gain_search : DelaySearch or None
    conditioning : float
        How well the direct-form coefficients reproduce the design in double precision
        (:meth:`~forcetune.compensator.predictor.CompensatorDesign.conditioning`).
    stable : bool or None
        Filters and loop with the identified rig stable (None: not checked).
    """

    candidate: Candidate
    design: CompensatorDesign
    value: float
    margin: float
    tracking: TrackingError
    command_gain: float
    search: DelaySearch | None = None
    gain_search: DelaySearch | None = None
    conditioning: float = 0.0
    stable: bool | None = None

    @property
    def realisable(self) -> bool:
        """The direct form reproduces the design to :data:`REALISABLE_LIMIT`."""
        return self.conditioning <= REALISABLE_LIMIT

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "label": self.candidate.label,
            "objective": self.value,
            "spec_use": self.margin,
            "spec_ratio": self.tracking.spec_ratio,
            "designed_delay_s": self.tracking.designed_delay_s,
            "internal_delay_s": self.design.internal_delay_s,
            "command_gain": self.command_gain,
            "conditioning": self.conditioning,
            "stable": self.stable,
        }


@dataclass(frozen=True, eq=False)
class InternalModelChoice:
    """The compensator chosen by predicted force tracking.

    Attributes
    ----------
    design : CompensatorDesign
        The chosen compensator.
    tracking : TrackingError
        Its predicted tracking over the lines scored.
    searches : dict of str to DelaySearch
        The delay search of each searched candidate, by label.
    errors : dict of str to float
        Objective of each candidate, by label.
    scored : list of ScoredDesign
        Every candidate evaluated.
    chosen : ScoredDesign or None
    reason : str
        Why this one (for people).
    """

    design: CompensatorDesign
    tracking: TrackingError
    searches: dict[str, DelaySearch] = field(default_factory=dict)
    errors: dict[str, float] = field(default_factory=dict)
    scored: list[ScoredDesign] = field(default_factory=list)
    chosen: ScoredDesign | None = None
    reason: str = ""


#: Added to the objective of a design whose loop with the identified rig is unstable.
UNSTABLE = 1e3
#: A design whose direct form reproduces it worse than this (relative, double precision)
#: cannot be run as the coefficient file's single filters: it is not chosen.
REALISABLE_LIMIT = 1e-4
#: Fraction of the spec a design may use and still count as "with margin" when the tuner
#: prefers the one with the least designed delay.
MARGIN = 0.5


def predicted_tracking(
    design: CompensatorDesign,
    f_hz: np.ndarray,
    inner_loop: np.ndarray,
    compliance: np.ndarray,
    k_lc: float,
    designed_delay_s: float | None = None,
    spec: Spec | None = None,
    objective: str = "spec",
) -> tuple[np.ndarray, TrackingError]:
    """``f/f_des`` of ``design`` on a rig with the given inner loop and structure, scored."""
    g_r, g_y = design.response(f_hz)
    ratio = force_ratio(g_r, g_y, compliance, k_lc, inner_loop)
    return ratio, tracking_error(f_hz, ratio, designed_delay_s, spec, objective)


def choose_internal_model(
    f_hz: np.ndarray,
    inner_loop_measured: np.ndarray,
    structure: StructureModel,
    k_lc: float,
    candidates: list[InnerLoopModel | Candidate],
    sample_rate_hz: float,
    objective: str = "spec",
    spec: Spec | None = None,
    ensemble: RigEnsemble | None = None,
    max_command_gain: float = math.inf,
    plant: StateSpace | None = None,
    **design: Any,
) -> InternalModelChoice:
    """Evaluate every candidate compensator and keep the best.

    For a candidate with ``searched`` the internal delay is searched in 1-D, then the gain,
    then the delay again near the result (see the module docstring); every other
    candidate is designed as given.  The choice: of the candidates within
    ``max_command_gain``, the one with the least designed delay among those that use at
    most :data:`MARGIN` of the spec (``margin``), else the one with the best objective;
    if none is within the gain limit, the one needing the least gain.  (For the
    equaliser's roll-off this is the highest corner the gain limit allows: the least
    delay and the flattest band.)

    Parameters
    ----------
    f_hz : ndarray, shape (L,)
        Lines of the band scored, Hz.
    inner_loop_measured : ndarray of complex, shape (L,)
        Measured inner-loop FRF ``x_p / x_cmd`` at the lines.
    structure : StructureModel
        Identified structure (used inside the compensator *and* as the rig's structure in
        the prediction).
    k_lc : float
        Identified added-compliance stiffness, N/m.
    candidates : list of Candidate or InnerLoopModel
        An ``InnerLoopModel`` is a searched candidate without equaliser.
    sample_rate_hz : float
        Compensator rate, Hz.
    objective : {"robust", "spec", "complex"}
        What is minimised (see the module docstring).
    spec : Spec, optional
        The spec of the ``robust`` and ``spec`` objectives (default +-2 %, +-3 degrees).
    ensemble : RigEnsemble, optional
        The drawn rigs of the ``robust`` objective (required for it), at ``f_hz``.
    max_command_gain : float
        Largest peak of ``|G_r k_lc|`` accepted.
    plant : StateSpace, optional
        ``x_st / x_cmd`` of the identified rig
        (:func:`~forcetune.compensator.stability.rig_plant`): candidates whose loop with it
        is unstable are not chosen (unless every one is).
    **design
        Keyword arguments of :func:`~forcetune.compensator.predictor.design_compensator`.
    """
    if objective not in OBJECTIVES:
        raise InputError(f"unknown objective {objective!r}; choose {', '.join(OBJECTIVES)}")
    if objective == "robust" and ensemble is None:
        raise InputError("the robust objective needs drawn rigs (a model covariance)")
    spec = spec or Spec()
    nominal = "spec" if objective == "robust" else objective
    compliance = structure.compliance(f_hz)

    def score(d: CompensatorDesign) -> tuple[float, float, TrackingError]:
        t = predicted_tracking(d, f_hz, inner_loop_measured, compliance, k_lc, None, spec, nominal)[
            1
        ]
        # An unstable loop tracks nothing: the search must not settle there.
        penalty = 0.0 if plant is None or loop_is_stable(d.g_r, d.g_y, plant) else UNSTABLE
        if objective != "robust":
            return t.score(objective) + penalty, t.spec_ratio, t
        g_r, g_y = d.response(f_hz)
        mean = float(np.mean(ensemble.spec_ratios(g_r, g_y, t.designed_delay_s, spec)))
        return mean + penalty, mean, t

    def build(model: InnerLoopModel, rolloff: Rolloff | None) -> CompensatorDesign:
        return design_compensator(structure, k_lc, model, sample_rate_hz, **design, rolloff=rolloff)

    def scorer(
        vary: Callable[[InnerLoopModel, float], InnerLoopModel],
        model: InnerLoopModel,
        rolloff: Rolloff | None,
    ):
        def fn(x: float) -> float:
            return score(build(vary(model, x), rolloff))[0]

        return fn

    scored: list[ScoredDesign] = []
    searches: dict[str, DelaySearch] = {}
    for cand in candidates:
        if isinstance(cand, InnerLoopModel):
            cand = Candidate(cand.kind, cand)
        model, search, gain = cand.inner_loop, None, None
        if cand.searched:
            search = search_delay(scorer(with_delay, model, cand.rolloff), model.tau_s)
            model = with_delay(model, search.tau_s)
            gain = search_gain(scorer(with_gain, model, cand.rolloff), model.gain)
            if gain.error < search.error:
                model = with_gain(model, gain.x)
                search = search_delay(
                    scorer(with_delay, model, cand.rolloff), model.tau_s, span=0.05
                )
                model = with_delay(model, search.tau_s)
            searches[cand.label] = search
        d = build(model, cand.rolloff)
        value, margin, tracking = score(d)
        gain_peak = command_gain(d.g_r, k_lc, sample_rate_hz, f_hz)
        cond = d.conditioning(f_hz)["double"]
        stable = None if plant is None else loop_is_stable(d.g_r, d.g_y, plant)
        scored.append(
            ScoredDesign(cand, d, value, margin, tracking, gain_peak, search, gain, cond, stable)
        )
    chosen, reason = _select(scored, max_command_gain)
    errors = {s.candidate.label: s.value for s in scored}
    return InternalModelChoice(
        chosen.design, chosen.tracking, searches, errors, scored, chosen, reason
    )


def _select(scored: list[ScoredDesign], max_command_gain: float) -> tuple[ScoredDesign, str]:
    """The rule of :func:`choose_internal_model`."""
    if not scored:
        raise InputError("no candidate compensator to choose from")
    scored = [s for s in scored if s.realisable] or scored
    scored = [s for s in scored if s.stable is not False] or scored
    feasible = [s for s in scored if s.command_gain <= max_command_gain * (1 + 1e-9)]
    if not feasible:
        best = min(scored, key=lambda s: s.command_gain)
        return best, (
            f"no candidate within the command-gain limit {max_command_gain:g}: the one needing"
            f" the least ({best.command_gain:.3g})"
        )
    good = [s for s in feasible if s.margin <= MARGIN]
    if good:
        best = min(good, key=lambda s: (round(s.tracking.designed_delay_s, 7), s.value))
        return best, (
            f"the least designed delay ({1e3 * best.tracking.designed_delay_s:.3g} ms) of the"
            f" candidates within the command-gain limit that use at most {MARGIN:g} of the spec"
        )
    best = min(feasible, key=lambda s: s.value)
    return best, "the best predicted tracking within the command-gain limit"
