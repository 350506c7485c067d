"""The outer-loop compensator: coefficient files and their runtime filter.

The design side lives in submodules (imported on demand, so that reading a coefficient
file stays cheap): :mod:`~forcetune.compensator.predictor` (the discrete Smith predictor
and its stable predictive form), :mod:`~forcetune.compensator.fractional_delay`,
:mod:`~forcetune.compensator.prediction` (force tracking and its scores),
:mod:`~forcetune.compensator.stability`, :mod:`~forcetune.compensator.tuning` (the choice
of the internal inner-loop model), :mod:`~forcetune.compensator.uncertainty` and
:mod:`~forcetune.compensator.export` (C header).
"""

from forcetune.compensator.coefficients import (
    DELAY_METHODS,
    Coefficients,
    CompensatorFilter,
    DiscreteTF,
    c2_one,
    load_coefficients,
)

__all__ = [
    "DELAY_METHODS",
    "Coefficients",
    "CompensatorFilter",
    "DiscreteTF",
    "c2_one",
    "load_coefficients",
]
