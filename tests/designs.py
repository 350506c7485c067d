"""Compensator designs shared by the tests, each made once per test session.

Most tests only need *some* coefficients of the paper rig: they use today's predictive
form (:func:`classic`, 1-5 s), with ``force`` where the design's checks refuse it (a
classic design on the lightly damped paper-case1 misses the robust spec: physics.md
section 6).  The robust synthesis takes 6-40 s a design, so it is made for two rigs only
(:func:`robust`) and every test that needs it reads the same result:

* paper-case1 (zeta 0.01, ``k_lc / (c_st w_n) = 35``): force feedback is needed, and the
  design is a ``forcetune.coefficients/2`` file, the v2 path through the simulator, verify
  and the report;
* paper-case2 (zeta 0.17) against the issue's target spec (+-1 %, 2 deg).

The models are :func:`linear_rig.identified_model` with the simulator's own inner-loop
FRF (4096 Hz PID, transport delay, hold from 1024 Hz): what a noise-free identification
on the simulated rig hands to tune, so that the designs track on the simulated rig as
predicted.  Their provenance names the bundled rig they describe.
"""

from __future__ import annotations

import dataclasses
import functools

import linear_rig as lr

from forcetune.compensator.design import TuneResult, design
from forcetune.compensator.options import ClassicOptions, TuneOptions
from forcetune.compensator.prediction import Spec
from forcetune.simulator.response import inner_loop_frf
from forcetune.sysid.model import IdentifiedModel

#: Rigs drawn for the Monte Carlo check of the robust designs (the default is 200; the
#: 95 % rule is judged on these).
ROBUST_MC_DRAWS = 100
#: The issue's targets (issue 6): +-2 %, 3 deg on case 1, +-1 %, 2 deg on case 2.
TARGET_SPEC = {1: Spec(0.02, 3.0), 2: Spec(0.01, 2.0)}


@functools.cache
def simulated_model(case: int) -> IdentifiedModel:
    """The paper rig of a damping case as a noise-free identification on the simulator
    would see it (true structure and spring, the simulator's inner-loop FRF)."""
    rig = lr.rig(case)
    model = lr.identified_model(case, inner_loop_h=inner_loop_frf(rig, lr.LINES_HZ))
    return dataclasses.replace(model, provenance={**model.provenance, "rig": rig.name})


def classic_options(form: str = "predictive", mc_draws: int = 0, **classic) -> TuneOptions:
    """Options of today's form alone (no robust synthesis)."""
    return TuneOptions(form=form, mc_draws=mc_draws, classic=ClassicOptions(**classic))


@functools.cache
def classic(case: int, form: str = "predictive", simulated: bool = True, **classic) -> TuneResult:
    """Today's predictive (or Smith) design of a paper rig, written whatever the checks say.

    ``simulated``: designed on :func:`simulated_model` (else on
    :func:`linear_rig.identified_model`, the continuous inner loop of physics.md's anchors).
    ``classic``: :class:`~forcetune.compensator.options.ClassicOptions` fields.
    """
    model = simulated_model(case) if simulated else lr.identified_model(case)
    return design(model, classic_options(form, **classic), rig=lr.rig(case), force=True)


@functools.cache
def robust(case: int) -> TuneResult:
    """The default design (``form auto``: robust synthesis, with force feedback where it is
    needed, against today's predictive form) of a paper rig against its target spec, with
    the Monte Carlo check; returned even where a check fails (the tests read its warnings:
    ``written despite: ...`` is what a design without ``force`` would have refused)."""
    options = TuneOptions(spec=TARGET_SPEC[case], mc_draws=ROBUST_MC_DRAWS)
    return design(simulated_model(case), options, rig=lr.rig(case), force=True)


def refusals(result: TuneResult) -> list[str]:
    """What would have kept ``result`` from being written without ``force``."""
    return [w for w in result.warnings if w.startswith("written despite")]
