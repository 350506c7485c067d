"""A hybrid test on the simulated rig, played a piece at a time, and its evaluation.

:class:`HybridRun` puts the plan's real-time step into the simulator's force loop
(:class:`~forcetune.hybrid.command.HybridCommand` as the run's force command), so the
physical substructure is the simulator's own structure behind its spring and hydraulics,
measured with its sensors; the numerical side is logged next to the rig's signals
(:data:`NUMERICAL_SIGNALS`, one ``x_num_<j>`` per numerical DOF).  :func:`evaluate`
scores what was run against each reference (:mod:`forcetune.hybrid.criteria`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.errors import InputError
from forcetune.hybrid.command import HybridCommand
from forcetune.hybrid.criteria import HybridScores, score
from forcetune.hybrid.plan import HybridPlan
from forcetune.hybrid.reference import Reference
from forcetune.simulator.run import RunPiece, SimulationRun

#: The numerical side's signals besides one displacement per DOF: name -> (unit, meaning).
NUMERICAL_SIGNALS = {
    "f_int": ("N", "interface force the numerical substructure exerts at the sample"),
    "a_g": ("m/s^2", "ground acceleration"),
}


def dof_signal(j: int) -> str:
    """The log's name of numerical DOF ``j`` (0-based): ``x_num_<j+1>``."""
    return f"x_num_{j + 1}"


@dataclass(eq=False)
class HybridSeries:
    """What a hybrid test produced, sample by sample (from a run or a log).

    Attributes
    ----------
    sample_rate_hz : float
    x_st, f, f_des, f_int, a_g : ndarray, shape (m,)
        m, N, N, N, m/s^2.
    x_num : ndarray, shape (m, n)
        Numerical DOF displacements, m.
    stopped_at_s : float or None
        Where the interlock stopped the test, s.
    """

    sample_rate_hz: float
    x_st: np.ndarray
    f: np.ndarray
    f_des: np.ndarray
    f_int: np.ndarray
    a_g: np.ndarray
    x_num: np.ndarray
    stopped_at_s: float | None = None

    @property
    def n(self) -> int:
        """Samples."""
        return int(self.x_st.size)

    def displacements(self) -> np.ndarray:
        """Every storey's displacement, the physical one (measured ``x_st``) first."""
        return np.column_stack([self.x_st, self.x_num])


class HybridRun:
    """A hybrid test on the simulated rig.

    Parameters
    ----------
    plan : HybridPlan
    seed : int or None
        Seed of the sensor noise.
    noise : bool
    nonlinear : bool
        The rig's nonlinear hydraulics.
    start_time_ns : int, optional

    Attributes
    ----------
    run : SimulationRun
        The simulator's run (its drive is the ground acceleration; its force command the
        hybrid step).
    command : HybridCommand
    """

    def __init__(
        self,
        plan: HybridPlan,
        *,
        seed: int | None = 0,
        noise: bool = True,
        nonlinear: bool = False,
        start_time_ns: int | None = None,
    ):
        self.plan = plan
        self.command = HybridCommand(plan.step, plan.record.a_g)
        self.run = SimulationRun(
            plan.rig, plan.record.a_g, mode="force", coefficients=plan.coefficients, seed=seed,
            noise=noise, nonlinear=nonlinear, start_time_ns=start_time_ns,
            force_command=self.command,
        )  # fmt: skip
        self._kept: dict[str, list[np.ndarray]] = {"x_st": [], "f": [], "f_des": []}

    @property
    def units(self) -> dict[str, str]:
        """The numerical side's signals and units, in channel order."""
        out = {dof_signal(j): "m" for j in range(self.plan.step.n)}
        out.update({k: v[0] for k, v in NUMERICAL_SIGNALS.items()})
        return out

    def numerical_values(self, piece: RunPiece) -> dict[str, np.ndarray]:
        """The numerical side's samples over ``piece``."""
        rec = self.command.take(piece.start, piece.start + piece.n)
        out = {dof_signal(j): rec["x"][:, j] for j in range(self.plan.step.n)}
        out["f_int"] = rec["f_int"]
        out["a_g"] = rec["a_g"]
        return out

    def keep(self, piece: RunPiece) -> None:
        """Keep what the evaluation needs of ``piece``."""
        for name, parts in self._kept.items():
            parts.append(piece.values[name])

    def pieces(self):
        """Play the run (:meth:`SimulationRun.pieces`), keeping what the evaluation needs."""
        for piece in self.run.pieces():
            self.keep(piece)
            yield piece

    def series(self) -> HybridSeries:
        """What the test produced (once played)."""
        m = self.run.samples
        if m == 0:
            raise InputError("the hybrid test has not been run")
        rec = self.command.take(0, m)
        kept = {k: np.concatenate(v) if v else np.zeros(0) for k, v in self._kept.items()}
        stop = self.run.interlock
        t0 = self.run.start_time_ns
        return HybridSeries(
            self.run.sample_rate_hz, kept["x_st"], kept["f"], kept["f_des"], rec["f_int"],
            rec["a_g"], rec["x"],
            None if stop is None else (stop.time_ns - t0) * 1e-9,
        )  # fmt: skip


@dataclass(frozen=True, eq=False)
class HybridEvaluation:
    """A hybrid test scored against each reference.

    Attributes
    ----------
    scores : dict of str to HybridScores
        By reference (``identified``, ``truth``).
    stopped_at_s : float or None
    samples, planned : int
        Samples run, and of the plan.
    labels : tuple of str
    """

    scores: dict[str, HybridScores]
    stopped_at_s: float | None
    samples: int
    planned: int
    labels: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "stopped_at_s": self.stopped_at_s,
            "samples": self.samples,
            "planned_samples": self.planned,
            "labels": list(self.labels),
            **{name: s.to_dict() for name, s in self.scores.items()},
        }


def evaluate_series(
    series: HybridSeries,
    references: dict[str, Reference],
    labels: tuple[str, ...],
    planned: int | None = None,
) -> HybridEvaluation:
    """Score a hybrid test against each reference (labels: the storeys, physical first)."""
    scores = {
        name: score(
            f=series.f,
            f_des=series.f_des,
            f_int=series.f_int,
            displacements=series.displacements(),
            reference=ref.displacement,
            labels=labels,
            sample_rate_hz=series.sample_rate_hz,
            reference_label=name,
        )
        for name, ref in references.items()
    }
    return HybridEvaluation(scores, series.stopped_at_s, series.n,
                            series.n if planned is None else planned, labels)  # fmt: skip


def evaluate(plan: HybridPlan, series: HybridSeries) -> HybridEvaluation:
    """Score a hybrid test against every reference of its plan."""
    labels = ("physical", *plan.substructure.labels)
    return evaluate_series(series, plan.references, labels, plan.record.n)
