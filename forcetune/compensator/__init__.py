"""The outer-loop compensator: coefficient files, their runtime filter, and (by tune) the
discrete Smith predictor."""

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
