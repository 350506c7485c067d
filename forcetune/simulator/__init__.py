"""The rig simulator: the hydraulics of ``physics.md`` behind the rig's own controller.

:func:`simulate` plays an excitation on a :class:`~forcetune.rig.Rig` in position or
force mode and returns a :class:`~forcetune.logs.Log` with the signals a rig logger
records, the run's metadata, the files needed to reproduce it and its limit events.

- :mod:`~forcetune.simulator.plant`: the six-state plant (plus sensor filters), exactly
  discretised;
- :mod:`~forcetune.simulator.inner_loop`: the discrete PID(F) with transport delay, closed
  around the plant and lifted to the outer rate;
- :mod:`~forcetune.simulator.linear`: linear runs (exact);
- :mod:`~forcetune.simulator.nonlinear`: nonlinear runs (orifice law, spool saturation,
  seal friction, end stops), exponential Adams-Bashforth 2;
- :mod:`~forcetune.simulator.sensors`: noise and ADCs;
- :mod:`~forcetune.simulator.events`: limit events and the stroke interlock.
"""

from forcetune.simulator.inner_loop import LiftedLoop, lifted_loop
from forcetune.simulator.plant import PlantModel, plant_model
from forcetune.simulator.response import (
    force_frf,
    force_loop_poles,
    inner_loop_frf,
    position_frf,
    true_parameters,
)
from forcetune.simulator.run import MODES, SimulationResult, simulate

__all__ = [
    "MODES",
    "LiftedLoop",
    "PlantModel",
    "SimulationResult",
    "force_frf",
    "force_loop_poles",
    "inner_loop_frf",
    "lifted_loop",
    "plant_model",
    "position_frf",
    "simulate",
    "true_parameters",
]
