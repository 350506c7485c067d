"""The outer-loop compensator: coefficient files and their runtime filter, the discrete
Smith predictor and its stable predictive form, fractional delays, predictions of force
tracking, stability checks and the choice of the internal inner-loop model."""

from forcetune.compensator.coefficients import (
    DELAY_METHODS,
    Coefficients,
    CompensatorFilter,
    DiscreteTF,
    c2_one,
    load_coefficients,
)
from forcetune.compensator.export import c_header
from forcetune.compensator.fractional_delay import FractionalDelay, fractional_delay
from forcetune.compensator.prediction import (
    Spec,
    TrackingError,
    force_ratio,
    tracking_error,
)
from forcetune.compensator.predictor import FORMS, CompensatorDesign, design_compensator
from forcetune.compensator.stability import LoopStability, loop_stability
from forcetune.compensator.tuning import OBJECTIVES, choose_internal_model, search_delay
from forcetune.compensator.uncertainty import RigEnsemble, rig_ensemble

__all__ = [
    "DELAY_METHODS",
    "FORMS",
    "OBJECTIVES",
    "Coefficients",
    "CompensatorDesign",
    "CompensatorFilter",
    "DiscreteTF",
    "FractionalDelay",
    "LoopStability",
    "RigEnsemble",
    "Spec",
    "TrackingError",
    "c2_one",
    "c_header",
    "choose_internal_model",
    "design_compensator",
    "force_ratio",
    "fractional_delay",
    "load_coefficients",
    "loop_stability",
    "rig_ensemble",
    "search_delay",
    "tracking_error",
]
