"""Rigs whose inner loops identification has to model.

The bundled rigs (among them ``rths-benchmark``, the large-delay transfer system with its
specimen's interaction), the lab-style variants of :mod:`varied_rigs` (a slow valve, a
longer transport delay, a structure heavy or light against the spring, low damping,
other springs), and what those do not vary: the controller (PI, PID(F) with a filtered
derivative) and a conditioning filter on the LVDT (:func:`varied`).  Each variant is
named ``<base>+<variant>`` and passes the rig file's validation.

Used by ``tests/test_inner_loop_models.py``, ``tests/test_actuator.py``,
``benchmarks/inner_loop_fits.py`` and ``benchmarks/spring_prediction.py``.
"""

from __future__ import annotations

import dataclasses
import math

from varied_rigs import varied_rig

from forcetune.rig import Rig, dumps_rig, load_rig, parse_rig


def varied(rig: Rig | str, name: str, **changes: float) -> Rig:
    """``rig`` with its controller or LVDT changed, validated as a rig file.

    Changes (each optional): ``integral_hz`` (PI: ki = kp w_i), ``derivative_hz`` (PID:
    kd = kp / w_d, with a filter ten times faster), ``lvdt_filter_hz`` (conditioning
    filter on x_p).
    """
    r = rig if isinstance(rig, Rig) else load_rig(rig)
    c, sens = r.controller, r.sensors
    if "integral_hz" in changes:
        c = dataclasses.replace(c, ki=c.kp * 2 * math.pi * changes["integral_hz"])
    if "derivative_hz" in changes:
        w_d = 2 * math.pi * changes["derivative_hz"]
        c = dataclasses.replace(c, kd=c.kp / w_d, derivative_filter_s=0.1 / w_d)
    if "lvdt_filter_hz" in changes:
        sens = dataclasses.replace(
            sens, x_p=dataclasses.replace(sens.x_p, filter_hz=changes["lvdt_filter_hz"])
        )
    out = dataclasses.replace(
        r, name=name, description=f"{r.name} with {changes}", controller=c, sensors=sens,
        source=None, text=None,
    )  # fmt: skip
    return parse_rig(dumps_rig(out), name)


def with_spring(rig: Rig, k_lc: float) -> Rig:
    """``rig`` on another spring (N/m), nothing else changed."""
    return dataclasses.replace(rig, compliance=dataclasses.replace(rig.compliance, k_lc=k_lc))


#: The variants by the name of the varied rig: (base rig, a :data:`varied_rigs.VARIANTS`
#: name or :func:`varied`'s changes).
VARIANTS: dict[str, tuple[str, str | dict[str, float]]] = {
    f"{base}+{what}": (base, change)
    for base, what, change in (
        ("paper-case1", "slow-valve", "slow-valve"),
        ("paper-case2", "long-delay", "long-delay"),
        ("peaking-loop", "heavy-structure", "heavy-structure"),
        ("paper-case1", "light-structure", "light-structure"),
        ("lagging-loop", "low-damping", "low-damping"),
        ("paper-case2", "stiff-spring", "stiff-spring"),
        ("peaking-loop", "soft-spring", "soft-spring"),
        ("paper-case1", "pi-controller", {"integral_hz": 2.0}),
        ("lagging-loop", "pid-controller", {"derivative_hz": 15.0, "integral_hz": 1.0}),
        ("paper-case2", "lvdt-filter", {"lvdt_filter_hz": 150.0}),
    )
}


def variant(name: str) -> Rig:
    """A rig of :data:`VARIANTS` (``<base>+<variant>``), or a bundled rig or rig file."""
    if name not in VARIANTS:
        return load_rig(name)
    base, change = VARIANTS[name]
    if isinstance(change, str):
        return varied_rig(base, change)
    return varied(base, name, **change)


def all_rigs(names: list[str] | None = None) -> dict[str, Rig]:
    """Rigs by name (:func:`variant`); default every bundled rig and every variant."""
    from forcetune.rig import bundled_rig_names

    names = names or [*bundled_rig_names(), *VARIANTS]
    return {n: variant(n) for n in names}


def reference_excitation():
    """The reference multisine of the benchmarks on these rigs: 0.5-20 Hz at 1024 Hz, 8 s
    period, 2 transient + 4 measured periods, Schroeder phases, 2 mm peak."""
    from forcetune.excitation import design_multisine

    return design_multisine(
        sample_rate_hz=1024.0, period_s=8.0, band_hz=(0.5, 20.0), periods=4,
        transient_periods=2, phase_method="schroeder", peak=2e-3,
    )  # fmt: skip
