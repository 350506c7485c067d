"""Excitation design: crest-factor-minimised multisines a rig can play.

The main entry points are :func:`design_multisine` (lines, amplitudes, phases, fades),
:func:`check_limits` / :func:`enforce_limits` (the rig-limit check) and
:func:`write_excitation` (JSON definition plus CSV, NPZ, MATLAB and PNG files).
"""

from forcetune.excitation.crest import (
    CrestResult,
    clipping_phases,
    crest_factor,
    minimise_crest_factor,
    periodic_signal,
    random_phases,
    schroeder_phases,
)
from forcetune.excitation.export import SIGNAL_FORMATS, plot_excitation, write_excitation
from forcetune.excitation.grid import GRIDS, detection_lines, line_bins
from forcetune.excitation.limits import (
    LimitCheck,
    RigLimits,
    check_limits,
    enforce_limits,
    response_extremes,
    signal_extremes,
)
from forcetune.excitation.multisine import (
    DEFAULT_PEAK,
    KINDS,
    Multisine,
    design_multisine,
    load_excitation,
)
from forcetune.excitation.spectrum import SHAPES, relative_amplitudes

__all__ = [
    "DEFAULT_PEAK",
    "GRIDS",
    "KINDS",
    "SHAPES",
    "SIGNAL_FORMATS",
    "CrestResult",
    "LimitCheck",
    "Multisine",
    "RigLimits",
    "check_limits",
    "clipping_phases",
    "crest_factor",
    "design_multisine",
    "detection_lines",
    "enforce_limits",
    "line_bins",
    "load_excitation",
    "minimise_crest_factor",
    "periodic_signal",
    "plot_excitation",
    "random_phases",
    "relative_amplitudes",
    "response_extremes",
    "schroeder_phases",
    "signal_extremes",
    "write_excitation",
]
