"""The runs of one verification: options checked, what is played where, and what the verdict notes.

Every run is the compensator (or ``C2 = 1``) in the simulated force loop, measured by
:mod:`forcetune.verify.check`; the noise seed of each run is fixed by its place in the
verification, so a verification repeats exactly.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from forcetune.compensator import Coefficients
from forcetune.compensator.prediction import Spec
from forcetune.errors import InputError
from forcetune.excitation import Multisine
from forcetune.rig import Rig
from forcetune.verify.check import (
    ForceCheck,
    ForceRun,
    loop_instability,
    measure_multisine,
    measure_random,
    run_force_test,
)
from forcetune.verify.perturb import PerturbedRun, check_count


def check_options(
    periods: int,
    transient_periods: int,
    perturb: int,
    perturb_pass: float | None,
    random_period_s: float,
) -> None:
    for name, v, lo in (("periods", periods, 2), ("transient periods", transient_periods, 1)):
        if int(v) != v or v < lo:
            raise InputError(f"{name} must be a whole number of at least {lo}, got {v!r}")
    check_count(perturb)
    if perturb_pass is not None and not (0.0 < perturb_pass <= 1.0):
        raise InputError(f"--perturb-pass must be a fraction in (0, 1], got {perturb_pass!r}")
    if perturb_pass is not None and perturb == 0:
        raise InputError("--perturb-pass needs perturbed rigs (--perturb N)")
    if not (math.isfinite(random_period_s) and random_period_s >= 0):
        raise InputError(f"random-force period must be non-negative, got {random_period_s!r} s")


@dataclass(frozen=True, eq=False)
class VerificationRuns:
    """The runs of one verification: what is played, where, and their noise seeds.

    Run ``k`` gets the noise seed ``SeedSequence([seed, k])``: nominal linear runs 0-3,
    nonlinear 4-7, perturbed rig ``i`` 100 + i.
    """

    rig: Rig
    pairs: dict[str, Coefficients]
    multisine: Multisine
    random: Multisine | None
    band: tuple[float, float]
    spec: Spec
    seed: int
    noise: bool

    def _seed(self, k: int) -> int:
        return int(np.random.SeedSequence([self.seed, k]).generate_state(1)[0])

    def checks(
        self, nonlinear: bool, tau_file: float | None
    ) -> tuple[ForceCheck, ForceCheck, float | None]:
        """Compensated and ``C2 = 1`` checks on the nominal rig, and the delay judged against."""
        prefix = "nonlinear " if nonlinear else ""
        k = 4 if nonlinear else 0
        sims = {}
        for label, c in self.pairs.items():
            for kind, exc in (("multisine", self.multisine), ("random", self.random)):
                if exc is not None:
                    sims[label, kind] = run_force_test(
                        self.rig, exc, c, seed=self._seed(k), noise=self.noise,
                        nonlinear=nonlinear,
                    )  # fmt: skip
                    k += 1
        comp = measure_multisine(
            f"{prefix}compensated_multisine",
            sims["compensated", "multisine"],
            self.multisine,
            self.band,
            tau_file,
            self.spec,
        )
        # C2 = 1 is judged against the same delay (its own fit if the compensated run
        # could not be measured and the file records none).
        tau = comp.tracking.designed_delay_s if comp.tracking is not None else tau_file
        base = measure_multisine(
            f"{prefix}baseline_multisine",
            sims["baseline", "multisine"],
            self.multisine,
            self.band,
            tau,
            self.spec,
        )
        out = []
        for label, m in (("compensated", comp), ("baseline", base)):
            r = None
            if self.random is not None:
                r = measure_random(f"{prefix}{label}_random", sims[label, "random"], self.random)
            out.append(ForceCheck(label, m, r, loop_instability(self.rig, self.pairs[label])))
        return out[0], out[1], tau

    def perturbed(self, rig: Rig, i: int, tau: float | None) -> ForceRun:
        """The compensated multisine on perturbed rig ``i`` (its noise seed: ``100 + i``)."""
        c = self.pairs["compensated"]
        sim = run_force_test(rig, self.multisine, c, seed=self._seed(100 + i), noise=self.noise)
        run = measure_multisine(
            f"perturbed rig {rig.name}", sim, self.multisine, self.band, tau, self.spec
        )
        unstable = loop_instability(rig, c)
        return dataclasses.replace(run, failure=unstable) if unstable else run


@dataclass(frozen=True, eq=False)
class PerturbedItem:
    """One perturbed rig's run, as a work item of :func:`forcetune.parallel.run_map`.

    Attributes
    ----------
    runs : VerificationRuns
        What is played, and the seeds (the item's own seed comes from ``index``).
    rig : Rig
        The perturbed rig.
    index : int
        Its place in the ensemble.
    designed_delay_s : float or None
        The delay the phase is judged against.
    """

    runs: VerificationRuns
    rig: Rig
    index: int
    designed_delay_s: float | None


def measure_perturbed(item: PerturbedItem) -> PerturbedRun:
    """The compensated multisine on one perturbed rig, measured (its log dropped)."""
    return PerturbedRun.of(item.runs.perturbed(item.rig, item.index, item.designed_delay_s))


def verdict_notes(compensated: ForceCheck, others: list[ForceCheck], exact: dict) -> list[str]:
    """Warnings: the runs' own, a verdict within the noise, the spec left between lines."""
    out = [n for check in (compensated, *others) for r in check.runs for n in r.notes]
    if not compensated.conclusive:
        lo, hi = compensated.spec_ratio_bounds
        ratio = compensated.multisine.tracking.spec_ratio
        out.append(
            "the verdict is within the measurement noise: with every line moved by two"
            f" standard deviations the compensated run uses {lo:.2f} to {hi:.2f} of the spec"
            f" (measured {ratio:.2f}); " + _settle_remedy(compensated, lo, hi, ratio)
        )
    between, at_lines = exact["between_lines"], exact["compensated"]
    if between["spec_ratio"] > 1.0 >= at_lines["spec_ratio"]:
        period = compensated.multisine.excitation.period_s
        out.append(
            "between the measured lines the rig's exact linear response leaves the spec"
            f" (|f/f_des| {between['magnitude_min']:.4f}-{between['magnitude_max']:.4f}, phase"
            f" error {between['phase_error_max_deg']:.3g} deg): a longer period would put"
            f" lines there (--period {2 * period:g}: lines every {1 / (2 * period):g} Hz)"
        )
    return out


#: How much more than just enough the settling remedy asks for.
SETTLE_MARGIN = 1.25


def _settle_remedy(compensated: ForceCheck, lo: float, hi: float, ratio: float) -> str:
    """The peak force, or the periods, that narrow the noise band off the verdict's edge:
    the band's excursion towards 1 (the spec's edge) falls with the force and with the
    square root of the periods, and must fall below the measured distance from 1; with
    :data:`SETTLE_MARGIN` to spare (the band is a two-standard-deviation estimate)."""
    excursion = hi - ratio if ratio < 1.0 else ratio - lo
    margin = abs(ratio - 1.0)
    k = SETTLE_MARGIN * excursion / margin if margin > 0 else 2.0
    k = max(k, SETTLE_MARGIN)  # inconclusive means the band reaches 1: k > 1 by construction
    ms = compensated.multisine.excitation
    return (
        f"a peak force {k:.3g} times larger (--peak-force {k * ms.peak:.4g} N) or"
        f" {k * k:.3g} times the measured periods (--periods {math.ceil(k * k * ms.periods)})"
        " would settle it"
    )
