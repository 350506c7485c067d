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

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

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
    """

    tau_s: float
    error: float
    grid_s: np.ndarray
    grid_error: np.ndarray
    evaluations: int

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
    if res.fun <= gy[j]:
        return DelaySearch(float(res.x), float(res.fun), gx, gy, n_eval)
    return DelaySearch(float(gx[j]), float(gy[j]), gx, gy, n_eval)


@dataclass(frozen=True, eq=False)
class InternalModelChoice:
    """The internal inner-loop model chosen by predicted force tracking.

    Attributes
    ----------
    design : CompensatorDesign
        The compensator with the chosen internal model.
    tracking : TrackingError
        Its predicted tracking over the band.
    searches : dict of str to DelaySearch
        The delay search of each candidate kind.
    errors : dict of str to float
        Best predicted error of each candidate kind.
    """

    design: CompensatorDesign
    tracking: TrackingError
    searches: dict[str, DelaySearch] = field(default_factory=dict)
    errors: dict[str, float] = field(default_factory=dict)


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
    candidates: list[InnerLoopModel],
    sample_rate_hz: float,
    objective: str = "spec",
    spec: Spec | None = None,
    ensemble: RigEnsemble | None = None,
    **design: Any,
) -> InternalModelChoice:
    """Search the internal delay of each candidate model and keep the best.

    Parameters
    ----------
    f_hz : ndarray, shape (L,)
        Lines of the band, Hz.
    inner_loop_measured : ndarray of complex, shape (L,)
        Measured inner-loop FRF ``x_p / x_cmd`` at the lines.
    structure : StructureModel
        Identified structure (used inside the compensator *and* as the rig's structure in
        the prediction).
    k_lc : float
        Identified added-compliance stiffness, N/m.
    candidates : list of InnerLoopModel
        Starting models (their ``tau_s`` centres the search); kinds must differ.
    sample_rate_hz : float
        Compensator rate, Hz.
    objective : {"robust", "spec", "complex"}
        What is minimised (see the module docstring).
    spec : Spec, optional
        The spec of the ``robust`` and ``spec`` objectives (default +-2 %, +-3 degrees).
    ensemble : RigEnsemble, optional
        The drawn rigs of the ``robust`` objective (required for it).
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

    def score(d: CompensatorDesign) -> tuple[float, TrackingError]:
        t = predicted_tracking(d, f_hz, inner_loop_measured, compliance, k_lc, None, spec, nominal)[
            1
        ]
        if objective != "robust":
            return t.score(objective), t
        g_r, g_y = d.response(f_hz)
        return float(np.mean(ensemble.spec_ratios(g_r, g_y, t.designed_delay_s, spec))), t

    best: tuple[float, InternalModelChoice] | None = None
    searches: dict[str, DelaySearch] = {}
    errors: dict[str, float] = {}

    def scorer(vary: Callable[[InnerLoopModel, float], InnerLoopModel], model: InnerLoopModel):
        def fn(x: float) -> float:
            d = design_compensator(structure, k_lc, vary(model, x), sample_rate_hz, **design)
            return score(d)[0]

        return fn

    for cand in candidates:
        search = search_delay(scorer(with_delay, cand), cand.tau_s)
        cand = with_delay(cand, search.tau_s)
        gain = search_gain(scorer(with_gain, cand), cand.gain)
        if gain.error < search.error:
            cand = with_gain(cand, gain.x)
            search = search_delay(scorer(with_delay, cand), cand.tau_s, span=0.05)
            cand = with_delay(cand, search.tau_s)
        searches[cand.kind] = search
        errors[cand.kind] = search.error
        d = design_compensator(structure, k_lc, cand, sample_rate_hz, **design)
        value, tracking = score(d)
        if best is None or value < best[0]:
            best = (value, InternalModelChoice(d, tracking))
    assert best is not None
    return InternalModelChoice(best[1].design, best[1].tracking, searches, errors)
