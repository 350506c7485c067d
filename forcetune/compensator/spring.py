"""The spring as a design variable: which added compliance to fit.

Near a lightly damped resonance the force's sensitivity to any error of the inner loop
is about ``k_lc / (c_st w_n)`` (``physics.md`` section 6): a softer spring makes force
control more robust, and costs stroke (the piston moves ``f / k_lc`` more) and velocity.
The seed paper names the added compliance a design parameter traded against stroke; this
module makes the trade-off a table.

For each ``k_lc`` of a sweep the identified model is carried to that spring
(:func:`respring`): the measured inner loop with the actuator model's prediction of how
its load pair moves (:meth:`forcetune.sysid.actuator.ActuatorModel.predict_frf`: the
measurement times ``(1 + H_l Z_L(k_lc)) / (1 + H_l Z_L(k_lc'))``), the structure as
identified, ``k_lc`` replaced; then the design is made on it as ``tune`` would
(:func:`forcetune.compensator.design.design`, checks included) and the force test's stroke,
velocity and load-cell range are read off.  The recommended spring is the stiffest one
(least stroke) whose design meets both specs within the rig's limits.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.compensator.options import TuneOptions
from forcetune.errors import InputError, Refused
from forcetune.excitation import Multisine
from forcetune.rig import Rig, load_rig
from forcetune.sysid.model import IdentifiedModel

#: The springs of a default sweep, as factors on the identified ``k_lc``.
DEFAULT_FACTORS = (0.25, 0.35, 0.5, 0.7, 1.0, 1.4, 2.0)


def respring(model: IdentifiedModel, k_lc: float) -> IdentifiedModel:
    """``model`` as it would be identified with the spring ``k_lc`` (N/m).

    The measured inner-loop FRF is carried by the actuator model; the inner-loop fits of
    the old spring (whose load pair sat elsewhere) are dropped, so that a design takes its
    reference model from the carried FRF (the refit with the load zeros of the new spring).

    Raises
    ------
    InputError
        A model without an actuator model (identify fits it from the inner loop), or a
        spring that is not a positive stiffness.
    """
    if not (math.isfinite(k_lc) and k_lc > 0):
        raise InputError(f"k_lc must be a positive stiffness, got {k_lc!r} N/m")
    actuator = getattr(model, "actuator", None)
    if actuator is None:
        raise InputError(
            "the model has no actuator model, so the inner loop on another spring cannot be"
            " predicted; identify the log again (identify fits it with the inner loop)"
        )
    frf = dict(model.frf)
    if frf.get("inner_loop") is None:
        raise InputError("the model has no measured inner-loop FRF to carry to another spring")
    frf["inner_loop"] = actuator.predict_frf(frf["inner_loop"], model.structure, k_lc)
    scale = k_lc / model.compliance.k_lc
    compliance = dataclasses.replace(
        model.compliance, k_lc=float(k_lc), k_lc_std=model.compliance.k_lc_std * scale
    )
    cov = np.array(model.covariance, dtype=float)
    cov[4, :] *= scale
    cov[:, 4] *= scale
    return dataclasses.replace(
        model, compliance=compliance, frf=frf, covariance=cov, inner_loop_dynamic=None
    )


@dataclass(frozen=True)
class SpringOption:
    """One spring of a sweep.

    Attributes
    ----------
    k_lc : float
        N/m.
    sensitivity : float
        ``k_lc / (c_st w_n)``: how much an inner-loop error is amplified in the force at
        the structure's resonance by a design that cancels it.
    design : str
        The design ``tune`` would write (its form), or why none.
    meets : bool
        Its design meets the nominal and the robust spec, stable within twice the drift
        (the stroke and velocity are judged apart, in ``stroke_ok``).
    nominal_fraction, robust_fraction : float
        Of the spec and of the robust spec.
    force_feedback : bool
    stroke_m, velocity_m_per_s : float or None
        What the force test needs (its excitation or peak force).
    stroke_ok : bool or None
        Within the rig's stroke and velocity limits (None without limits or a force).
    peak_force_n : float or None
        The force the load cell sees (the excitation's peak).
    """

    k_lc: float
    sensitivity: float
    design: str
    meets: bool
    nominal_fraction: float
    robust_fraction: float
    force_feedback: bool
    stroke_m: float | None
    velocity_m_per_s: float | None
    stroke_ok: bool | None
    peak_force_n: float | None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SpringSweep:
    """A sweep of springs and the recommendation.

    Attributes
    ----------
    options : list of SpringOption
        Stiffest first.
    recommended : SpringOption or None
        The stiffest spring whose design meets both specs within the limits.
    reason : str
    identified_k_lc : float
    """

    options: list[SpringOption]
    recommended: SpringOption | None
    reason: str
    identified_k_lc: float
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (what ``forcetune spring --json`` prints)."""
        return {
            "identified_k_lc": self.identified_k_lc,
            "recommended": None if self.recommended is None else self.recommended.to_dict(),
            "reason": self.reason,
            "options": [o.to_dict() for o in self.options],
            "notes": list(self.notes),
        }


def sensitivity(model: IdentifiedModel, k_lc: float) -> float:
    """``k_lc / (c_st w_n)`` of the identified structure on the spring ``k_lc``."""
    st = model.structure
    return float(k_lc / (st.c_st * 2 * math.pi * st.f_n_hz))


def spring_option(
    model: IdentifiedModel,
    k_lc: float,
    options: TuneOptions,
    rig: Rig | None,
    excitation: Multisine | None,
) -> SpringOption:
    """The design on the spring ``k_lc`` and what it needs of the rig."""
    from forcetune.compensator.design import design

    m = respring(model, k_lc)
    try:
        r = design(m, options, rig=rig, excitation=excitation, force=True)
    except Refused as exc:  # raised only where no design at all can be made
        return SpringOption(k_lc, sensitivity(model, k_lc), f"none: {exc}", False,
                            math.inf, math.inf, False, None, None, None, None)  # fmt: skip
    a = r.chosen.assessment
    st = r.stroke
    peak = None
    if excitation is not None:
        peak = float(excitation.peak_intersample)
    elif options.peak_force is not None:
        peak = float(options.peak_force)
    return SpringOption(
        k_lc=float(k_lc),
        sensitivity=sensitivity(model, k_lc),
        design=r.chosen.name,
        meets=r.control_met,
        nominal_fraction=a.nominal_fraction,
        robust_fraction=a.robust_fraction,
        force_feedback=r.chosen.force_feedback,
        stroke_m=None if st is None else st.required_m,
        velocity_m_per_s=None if st is None else st.velocity_peak_m_per_s,
        stroke_ok=None if st is None else st.ok,
        peak_force_n=peak,
    )


def spring_sweep(
    model: IdentifiedModel,
    k_values: list[float] | None = None,
    options: TuneOptions | None = None,
    *,
    rig: Rig | str | os.PathLike | None = None,
    excitation: Multisine | None = None,
    progress=None,
) -> SpringSweep:
    """Designs over a range of springs and the one to fit.

    Parameters
    ----------
    model : IdentifiedModel
        With its actuator model (``identify`` fits it).
    k_values : list of float, optional
        Springs, N/m (default :data:`DEFAULT_FACTORS` times the identified one).
    options : TuneOptions, optional
        The design's options (as for ``tune``).
    rig : Rig or str or path-like, optional
        The rig's limits and rate.
    excitation : Multisine, optional
        The force test whose stroke, velocity and peak force are judged.
    progress : callable, optional
        ``progress(i, n)`` after each spring.
    """
    options = options or TuneOptions()
    rig = load_rig(rig) if rig is not None and not isinstance(rig, Rig) else rig
    k0 = model.compliance.k_lc
    ks = sorted({float(k) for k in (k_values or [f * k0 for f in DEFAULT_FACTORS])}, reverse=True)
    for k in ks:
        if not (math.isfinite(k) and k > 0):
            raise InputError(f"spring stiffness must be positive, got {k!r} N/m")
    out = []
    for i, k in enumerate(ks):
        out.append(spring_option(model, k, options, rig, excitation))
        if progress is not None:
            progress(i + 1, len(ks))
    good = [o for o in out if o.meets and o.stroke_ok is not False]
    notes = []
    if excitation is None and options.peak_force is None:
        notes.append(
            "no force excitation or peak force was given: the stroke each spring needs is not"
            " judged (--excitation FORCE.json or --peak-force N)"
        )
    if good:
        best = good[0]  # stiffest first
        reason = (
            "the stiffest spring whose design meets both specs"
            + (" within the rig's stroke and velocity" if best.stroke_ok else "")
            + f": k_LC = {best.k_lc:.4g} N/m (sensitivity k_LC/(c_st w_n) = {best.sensitivity:.3g})"
        )
        return SpringSweep(out, best, reason, k0, notes)
    reason = "no spring of the sweep meets both specs within the limits"
    return SpringSweep(out, None, reason, k0, notes)
