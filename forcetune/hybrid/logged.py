"""A hybrid test logged by a rig's own controller, made ready to score.

The log (any format forcetune reads, through a channel map) holds ``x_st``, ``f`` and
``f_des``; the numerical side is taken from the log where it was logged (``x_num_<j>``,
``a_g``) and otherwise rebuilt:

- the numerical DOFs (and the interface force) by replaying the integrator the controller
  ran (the exported step, :mod:`forcetune.hybrid.export`) on the logged ``x_st``: a
  deterministic recursion, so a controller that ran it gives the logged ``f_des`` back
  bit for bit, and a mismatch says that the integrator, the record or its start is not
  the one the test ran;
- the ground acceleration from the substructure's record at the log's rate, its first
  sample at the log's first.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from forcetune.errors import InputError
from forcetune.hybrid.command import HybridCommand
from forcetune.hybrid.controller import HybridStep
from forcetune.hybrid.record import ground_acceleration
from forcetune.hybrid.run import HybridSeries, dof_signal
from forcetune.hybrid.substructure import NumericalSubstructure
from forcetune.logs import Log

#: A logged ``f_des`` within this fraction of its peak of the replay's is the replay's.
REPLAY_TOLERANCE = 1e-9


@dataclass(eq=False)
class LoggedSeries:
    """A logged hybrid test's series and how they were obtained.

    Attributes
    ----------
    series : HybridSeries
    replayed : bool
        The numerical DOFs were replayed through the integrator.
    replay_mismatch : float or None
        Largest ``|f_des|`` difference between the log and the integrator's replay, N.
    notes, warnings : list of str
    """

    series: HybridSeries
    replayed: bool
    replay_mismatch: float | None
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def replay(step: HybridStep, x_st: np.ndarray, a_g: np.ndarray) -> dict[str, np.ndarray]:
    """The integrator run on a logged ``x_st``: ``x`` (numerical DOFs), ``f_des``, ``f_int``."""
    cmd = HybridCommand(step, a_g)
    f_des = np.array([cmd(0.0, float(v), 0.0) for v in x_st])
    rec = cmd.take(0, x_st.size)
    return {"x": rec["x"], "f_des": f_des, "f_int": rec["f_int"]}


def interface_force(
    sub: NumericalSubstructure, x_i: np.ndarray, x_st: np.ndarray, a_g: np.ndarray,
    effective_mass: float, sample_rate_hz: float,
) -> np.ndarray:  # fmt: skip
    """The interface force from logged displacements (the dashpot's velocity by central
    differences), N."""
    rel = x_i - x_st
    rate = np.gradient(rel, 1.0 / sample_rate_hz) if rel.size > 1 else np.zeros_like(rel)
    return sub.coupling_stiffness * rel + sub.coupling_damping * rate - effective_mass * a_g


def logged_series(
    log: Log,
    sub: NumericalSubstructure,
    *,
    step: HybridStep | None = None,
    scale: float | None = None,
    duration_s: float | None = None,
    effective_mass: float,
) -> LoggedSeries:
    """The series of a logged hybrid test.

    Parameters
    ----------
    log : Log
    sub : NumericalSubstructure
    step : HybridStep, optional
        The integrator the controller ran (needed when the log lacks the numerical DOFs).
    scale, duration_s : float, optional
        Scale of the record and how much of it was played, for a log without ``a_g``
        (default the substructure file's).
    effective_mass : float
        Mass of the effective force on the physical DOF, kg (for ``f_int`` without a
        replay).

    Raises
    ------
    InputError
        A log without ``x_st``, ``f`` or ``f_des``, with gaps in them, or without numerical
        DOFs and no integrator; an integrator at another rate.
    """
    source = log.name
    missing = [n for n in ("x_st", "f", "f_des") if n not in log.signals]
    if missing:
        raise InputError(
            f"{source}: no {', '.join(missing)} in the log (a hybrid test logs x_st, f and"
            " f_des; map them with --map)"
        )
    dofs = [dof_signal(j) for j in range(sub.n)]
    have_dofs = all(n in log.signals for n in dofs)
    names = ["x_st", "f", "f_des"] + (["a_g"] if "a_g" in log.signals else [])
    names += dofs if have_dofs else []
    fs, _, values = log.aligned(names)
    s = dict(zip(names, values, strict=True))
    if not all(np.all(np.isfinite(s[n])) for n in names):
        raise InputError(f"{source}: the hybrid test's signals have gaps (NaN); it is scored whole")
    m = s["x_st"].size
    if m < 8:
        raise InputError(f"{source}: {m} samples; too short a hybrid test to score")
    notes: list[str] = []
    warnings: list[str] = []
    if "a_g" in s:
        a_g = s["a_g"]
    else:
        rec = ground_acceleration(sub.ground_motion, fs, scale=scale, duration_s=duration_s,
                                  tail_s=0.0)  # fmt: skip
        a_g = np.zeros(m)
        k = min(m, rec.n)
        a_g[:k] = rec.a_g[:k]
        notes.append(
            f"a_g: the substructure's record {rec.source.get('file')} at {fs:g} Hz (scale"
            f" {rec.scale:g}), its first sample at the log's first"
        )
    if step is None and not have_dofs:
        raise InputError(
            f"{source}: no numerical DOFs in the log ({', '.join(dofs)}) and no integrator to"
            " replay them (--integrator integrator.json)"
        )
    replayed, mismatch, f_int = False, None, None
    if step is not None:
        if abs(1.0 / step.dt - fs) > 1e-6 * fs:
            raise InputError(f"the integrator runs at {1.0 / step.dt:g} Hz, the log at {fs:g} Hz")
        rep = replay(step, s["x_st"], a_g)
        mismatch = float(np.max(np.abs(rep["f_des"] - s["f_des"])))
        f_int = rep["f_int"]
        if not have_dofs:
            replayed = True
            s.update({d: rep["x"][:, j] for j, d in enumerate(dofs)})
            notes.append("numerical DOFs replayed through the integrator from the logged x_st")
        peak = max(1.0, float(np.max(np.abs(s["f_des"]))))
        if mismatch > REPLAY_TOLERANCE * peak:
            warnings.append(
                f"the logged f_des differs from the integrator's replay by up to {mismatch:.4g} N:"
                " the controller did not run this step on this record from this sample (check"
                " the integrator, the record's start and the channel map)"
            )
    if f_int is None:
        f_int = interface_force(sub, s[dofs[sub.interface]], s["x_st"], a_g, effective_mass, fs)
    series = HybridSeries(fs, s["x_st"], s["f"], s["f_des"], f_int, a_g,
                          np.column_stack([s[d] for d in dofs]))  # fmt: skip
    return LoggedSeries(series, replayed, mismatch, notes, warnings)
