"""One name per delay: what identify, tune, the model file and the report call each one.

An inner loop that is not a pure delay has several delays that are all correct and all
different (paper rig, simulated: 6.22 ms, 1.52 ms, 6.02 ms), and a compensator adds two
of its own.  Each has one name, used on the command line, in ``--json``, in the model
file's ``delays`` section and in the report, and is printed with a few words saying
what it is:

=========================  ==================================================================
phase-slope fit delay      the pure delay ``K exp(-s tau)`` fitted by weighted least squares
                           to the measured ``x_p/x_cmd`` over the band (the slope of its
                           phase); model file ``inner_loop.tau_s``
transport delay of the     the ``exp(-s tau)`` factor of the delay-rational model; its poles
model                      and zeros carry the rest of the lag; ``inner_loop.dynamic.tau_s``
low-frequency delay        the inner loop's group delay at 0 Hz: the delay-rational model's
                           transport delay plus the lag of its poles and zeros;
                           ``inner_loop.dynamic.params.low_frequency_delay_s``
actuator loop delay        the transport delay inside the rig's position loop in the
                           actuator model (controller, converters, valve command);
                           ``actuator.params.loop_delay_s``
command-path delay         the delay of the command before the rig's position loop in the
                           actuator model (the hold of the outer rate's command);
                           ``actuator.params.command_delay_s``
internal delay             the delay in the compensator's own model of the inner loop (how
                           far ahead its ``x_st`` predictor looks); coefficient file
                           ``delay.internal_delay_s``
designed delay             how late ``f`` follows ``f_des`` by design; tracking is judged
                           against it; coefficient file ``delay.designed_delay_s``
=========================  ==================================================================
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class DelayName:
    """A delay's name and what it is.

    Attributes
    ----------
    key : str
        Key in the model file's ``delays`` section and in ``--json``.
    name : str
        What the command line and the report call it.
    meaning : str
        A few words saying what it is.
    """

    key: str
    name: str
    meaning: str

    def describe(self, value_s: float, std_s: float | None = None, digits: int = 4) -> str:
        """``phase-slope fit delay 6.2200 +- 0.0020 ms (the pure delay fitted ...)``."""
        pm = "" if std_s is None else f" +- {1e3 * std_s:.{digits}f}"
        return f"{self.name} {1e3 * value_s:.{digits}f}{pm} ms ({self.meaning})"


PHASE_SLOPE_FIT = DelayName(
    "phase_slope_fit",
    "phase-slope fit delay",
    "the pure delay fitted by weighted least squares to the measured x_p/x_cmd over the band",
)
TRANSPORT = DelayName(
    "transport",
    "transport delay of the model",
    "the exp(-s tau) factor of the delay-rational inner-loop model; its poles and zeros"
    " carry the rest of the lag",
)
LOW_FREQUENCY = DelayName(
    "low_frequency",
    "low-frequency delay",
    "the inner loop's group delay at 0 Hz: the model's transport delay plus its poles' and"
    " zeros' lag",
)
ACTUATOR_LOOP = DelayName(
    "actuator_loop",
    "actuator loop delay",
    "the transport delay inside the rig's position loop in the actuator model (controller,"
    " converters, valve command)",
)
COMMAND_PATH = DelayName(
    "command_path",
    "command-path delay",
    "the delay of the command before the rig's position loop in the actuator model (the"
    " hold of the outer rate's command)",
)
INTERNAL = DelayName(
    "internal",
    "internal delay",
    "the delay in the compensator's own inner-loop model: how far ahead its x_st predictor looks",
)
DESIGNED = DelayName(
    "designed",
    "designed delay",
    "how late f follows f_des by design; tracking is judged against it",
)

#: Every delay name, in the order the README's table lists them.
DELAY_NAMES = (
    PHASE_SLOPE_FIT, TRANSPORT, LOW_FREQUENCY, ACTUATOR_LOOP, COMMAND_PATH, INTERNAL, DESIGNED,
)  # fmt: skip


def entry(delay: DelayName, value_s: float, std_s: float | None = None) -> dict[str, Any]:
    """The JSON entry of one delay: ``{"name", "value_s", "std_s", "meaning"}``."""
    return {"name": delay.name, "value_s": value_s, "std_s": std_s, "meaning": delay.meaning}
