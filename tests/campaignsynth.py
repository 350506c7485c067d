"""A synthetic test campaign built with the simulator (tests and ``benchmarks/campaign.py``).

A slowly softening structure on the paper rig: over the campaign ``f_n`` falls by 8 %
(``k_st`` by 15.4 %, the mass unchanged) and the damping ratio doubles, both linearly in
the run's place; at one run the inner-loop delay steps up: the inner loop's P gain drops
by 10 % (a re-tuned controller, or a valve whose flow gain fell), which lengthens the
identified delay by 0.61 ms on the paper rig.  (A step of the transport delay would not
do: the loop's delay is mostly its own lag, and one more inner sample of transport delay
shows as 0.04 ms.)  Every identification run is a position multisine logged as the
simulator logs it; the first is identified and tuned on, and the compensator registered
for the runs after it; force multisines with that compensator follow every
``force_every``-th identification run, on the rig as it is then.

:func:`build_campaign` writes the logs and the coefficient file and registers them in a
campaign directory in the order they were made; :meth:`SyntheticCampaign.truth` gives the
true parameters of each identification run.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from forcetune.campaign.directory import parse_time
from forcetune.excitation import Multisine, design_multisine
from forcetune.logs import write_log
from forcetune.rig import Rig, load_rig
from forcetune.simulator import simulate


@dataclass(frozen=True)
class SyntheticCampaign:
    """The campaign's design.

    Attributes
    ----------
    runs : int
        Identification runs.
    rig : str
        The bundled rig it starts from.
    period_s, periods, transient_periods : float, int, int
        The identification multisine (1024 Hz, 0.5-20 Hz, Schroeder phases).
    f_n_drop : float
        Fall of ``f_n`` from the first run to the last (fraction).
    zeta_factor : float
        The damping ratio of the last run over the first's.
    step_run : int
        The identification run (1-based) from which the inner loop's gain is lower.
    step_gain : float
        The P gain from then on over the rig's.
    force_every : int
        A force run after every this-many identification runs (0: none).
    force_period_s, force_periods : float, int
        The force multisine (2 transient periods before the measured ones).
    spacing_s : float
        Time between runs, s.
    start : str
        Time of the first run (UTC).
    seed : int
    """

    runs: int = 200
    rig: str = "paper-case1"
    period_s: float = 8.0
    periods: int = 12
    transient_periods: int = 3
    f_n_drop: float = 0.08
    zeta_factor: float = 2.0
    step_run: int = 140
    step_gain: float = 0.9
    force_every: int = 25
    force_period_s: float = 8.0
    force_periods: int = 4
    spacing_s: float = 1800.0
    start: str = "2026-03-02T08:00:00Z"
    seed: int = 0

    def fraction(self, i: int) -> float:
        """How far into the campaign identification run ``i`` (0-based) is: 0 ... 1."""
        return i / (self.runs - 1) if self.runs > 1 else 0.0

    def rig_of(self, i: int) -> Rig:
        """The true rig of identification run ``i`` (0-based)."""
        rig = load_rig(self.rig)
        st = rig.structure
        a = self.fraction(i)
        k = st.k_st * (1 - self.f_n_drop * a) ** 2
        zeta = st.zeta * (1 + (self.zeta_factor - 1) * a)
        c = 2 * zeta * math.sqrt(k * st.m_st)
        structure = dataclasses.replace(st, k_st=k, c_st=c)
        controller = rig.controller
        if i + 1 >= self.step_run:
            controller = dataclasses.replace(controller, kp=controller.kp * self.step_gain)
        return dataclasses.replace(rig, structure=structure, controller=controller)

    def truth(self, i: int) -> dict[str, float]:
        """True ``f_n``, ``zeta``, ``k_st``, ``m_st``, ``k_lc`` and P gain of run ``i``."""
        r = self.rig_of(i)
        return {
            "f_n": r.structure.f_n_hz,
            "zeta": r.structure.zeta,
            "k_st": r.structure.k_st,
            "m_st": r.structure.m_st,
            "k_lc": r.compliance.k_lc,
            "kp": r.controller.kp,
        }

    def excitation(self) -> Multisine:
        return design_multisine(
            sample_rate_hz=1024.0,
            period_s=self.period_s,
            band_hz=(0.5, 20.0),
            periods=self.periods,
            transient_periods=self.transient_periods,
            phase_method="schroeder",
        )

    def time_ns(self, slot: int) -> int:
        return parse_time(self.start) + round(slot * self.spacing_s * 1e9)


@dataclass(frozen=True)
class LogJob:
    """One log to simulate and write (a work item of :func:`forcetune.parallel.run_map`)."""

    rig: Rig
    excitation: Multisine
    path: str
    seed: int
    time_ns: int
    mode: str = "position"
    coefficients: object = None


def write_run(job: LogJob) -> str:
    """Simulate one run and write its log; its path."""
    sim = simulate(
        job.rig, job.excitation, mode=job.mode, coefficients=job.coefficients, seed=job.seed,
        start_time_ns=job.time_ns,
    )  # fmt: skip
    write_log(sim.log, job.path)
    return job.path


@dataclass(frozen=True)
class BuiltCampaign:
    """What :func:`build_campaign` made.

    Attributes
    ----------
    directory : Path
        The campaign directory.
    design : SyntheticCampaign
    identification : list of Path
        The identification logs, in order.
    force : list of (Path, int)
        The force logs with the number of identification runs before each.
    coefficients : Path
    """

    directory: Path
    design: SyntheticCampaign
    identification: list[Path]
    force: list[tuple[Path, int]]
    coefficients: Path


def build_campaign(
    design: SyntheticCampaign, directory: Path, logs: Path, executor=None, mc_draws: int = 0
) -> BuiltCampaign:
    """Simulate the campaign's logs into ``logs`` and register them in ``directory``.

    The first identification run is identified and tuned on (``tune``'s design with the
    rig's limits; ``mc_draws`` Monte-Carlo draws); the coefficient file is registered in
    force after that run.
    """
    from forcetune.parallel import run_map
    from forcetune.pipeline.campaign import add_to_campaign
    from forcetune.pipeline.identify import identify
    from forcetune.pipeline.tune import TuneOptions
    from forcetune.pipeline.tune import design as tune_design
    from forcetune.verify.plan import LIMIT_FRACTION, limit_uses, plan_force
    from forcetune.verify.signals import force_multisine, scaled

    logs.mkdir(parents=True, exist_ok=True)
    ms = design.excitation()
    slot = 0
    jobs, order = [], []
    first = LogJob(design.rig_of(0), ms, str(logs / "id-0001.mcap"), design.seed, design.time_ns(0))
    write_run(first)
    # Today's predictive form: quick, and what the campaign checks does not depend on it.
    coeffs = tune_design(
        identify([first.path]).model,
        TuneOptions(form="predictive", mc_draws=mc_draws),
        rig=load_rig(design.rig),
        force=True,
    ).coefficients
    coeffs_path = logs / "coeffs.json"
    coeffs.save(coeffs_path, force=True)
    force_ms = None
    if design.force_every:
        fms = force_multisine(
            1024.0, (0.5, 20.0), period_s=design.force_period_s, periods=design.force_periods
        )
        uses = limit_uses(load_rig(design.rig), coeffs, fms, "compensated")
        force_ms = scaled(fms, plan_force(uses, None, LIMIT_FRACTION).peak_force)
    order.append(("identification", Path(first.path), 1))
    for i in range(1, design.runs):
        slot += 1
        path = logs / f"id-{i + 1:04d}.mcap"
        jobs.append(LogJob(design.rig_of(i), ms, str(path), design.seed + i, design.time_ns(slot)))
        order.append(("identification", path, i + 1))
        if force_ms is not None and (i + 1) % design.force_every == 0:
            slot += 1
            path = logs / f"force-{i + 1:04d}.mcap"
            jobs.append(
                LogJob(design.rig_of(i), force_ms, str(path), 10_000 + design.seed + i,
                       design.time_ns(slot), "force", coeffs)
            )  # fmt: skip
            order.append(("force", path, i + 1))
    result = run_map(write_run, jobs, executor=executor, step="simulate")
    failed = [o.error for o in result.failures]
    assert not failed, failed
    add_to_campaign(directory, [first.path], name="synthetic softening structure")
    add_to_campaign(directory, coefficients=coeffs_path, label="tuned on the first run")
    add_to_campaign(directory, [p for _, p, _ in order[1:]])
    return BuiltCampaign(
        directory, design,
        [p for k, p, _ in order if k == "identification"],
        [(p, n) for k, p, n in order if k == "force"],
        coeffs_path,
    )  # fmt: skip


def true_changes(design: SyntheticCampaign, coefficients, f_hz) -> dict[str, list[float]]:
    """Per identification run, the true change of each followed parameter against the first
    run (relative; ``tau_s`` in s: the least-squares delay of the simulator's own inner
    loop over ``f_hz``) and the compensator's true predicted fraction of its spec
    (``tracking``: its filters on the simulator's inner loop, structure and ``k_lc``)."""
    from forcetune.campaign.work import design_spec
    from forcetune.compensator.prediction import force_ratio, tracking_error
    from forcetune.simulator.response import inner_loop_frf, true_parameters
    from forcetune.sysid.model import StructureModel
    from forcetune.verify.band import designed_delay

    base = design.truth(0)
    tau0 = true_parameters(design.rig_of(0), f_hz)["tau_s"]
    out: dict[str, list[float]] = {
        k: [] for k in ("f_n", "zeta", "k_st", "m_st", "k_lc", "tau_s", "tracking")
    }
    fs = coefficients.sample_rate_hz
    g_r = coefficients.g_r.frequency_response(f_hz, fs)
    g_y = coefficients.g_y.frequency_response(f_hz, fs)
    for i in range(design.runs):
        t, rig = design.truth(i), design.rig_of(i)
        for k in ("f_n", "zeta", "k_st", "m_st", "k_lc"):
            out[k].append(t[k] / base[k] - 1.0)
        out["tau_s"].append(true_parameters(rig, f_hz)["tau_s"] - tau0)
        st = rig.structure
        s = StructureModel(st.m_st, st.c_st, st.k_st, [[0.0] * 3] * 3, (0.5, 20.0))
        ratio = force_ratio(
            g_r, g_y, s.compliance(f_hz), rig.compliance.k_lc, inner_loop_frf(rig, f_hz)
        )
        te = tracking_error(f_hz, ratio, designed_delay(coefficients), design_spec(coefficients))
        out["tracking"].append(te.spec_ratio)
    return out


def expected_windows(
    truth: dict[str, list[float]], drift: dict, coverage: float = 2.0
) -> dict[str, tuple[int, int] | None]:
    """Where each change must be flagged: ``(first, last)`` identification run (1-based),
    or None where it must not be.

    ``first`` is the first run whose true change exceeds the threshold the campaign used;
    ``last`` the first whose true change exceeds it by ``coverage`` standard deviations of
    the change as reported at that run (a change within the noise cannot be told from
    none; for the predicted tracking, by 10 % of the spec).  A step has ``first == last``.
    """
    points = drift["points"]
    out: dict[str, tuple[int, int] | None] = {}
    for name, values in truth.items():
        first = last = None
        for i, v in enumerate(values[1:], start=1):
            pt = points[i]  # the identification runs, in order
            if name == "tracking":
                thr, margin = 1.0, 0.1
                size = v
            else:
                c = pt["changes"][name]
                thr, margin = c["threshold"], coverage * c["change_std"]
                size = abs(v)
            if first is None and size > thr:
                first = i + 1
            if size > thr + margin:
                last = i + 1
                break
        out[name] = None if first is None else (first, last or len(values))
    return out


#: The tests' campaign: 8 short identification runs (4 s periods, 2 + 4 of them) and a
#: force run after every third; f_n crosses its 1.5 % threshold at run 3, zeta its 50 % at
#: run 5, the inner loop's gain drops at run 6.
SMALL = SyntheticCampaign(
    runs=8, period_s=4.0, periods=4, transient_periods=2, step_run=6, force_every=3,
    force_period_s=4.0, force_periods=4,
)  # fmt: skip
