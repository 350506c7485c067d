"""What a run produced at the outer samples, before the logging sensors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(eq=False)
class Trajectory:
    """What a run produced at the outer samples, before the logging sensors.

    Attributes
    ----------
    x_cmd : ndarray, shape (n,)
        Command into the inner loop, m.
    outputs : dict of str to ndarray, shape (n,)
        True ``x_p, v_p, dp, x_v, x_st, v_st, f``, the valve command ``u`` and, under
        ``meas_<channel>``, what each sensor's ADC sees before noise.
    stopped_at : int or None
        Outer sample at which the stroke interlock tripped (the last one simulated).
    saturation : dict of str to ndarray, optional
        Nonlinear runs, per outer sample: the largest controller output beyond the
        valve-command limit (``valve``, V; clipped there when spool saturation is on) and
        the largest spool demand ``K_v |u|`` of the controller while the valve command drove
        the spool to or beyond its travel (``spool``); 0 where neither happened.
    f_des : ndarray, shape (n,), optional
        Force mode: the desired force the compensator was given each sample, N (the
        drive itself, or what a :class:`~forcetune.simulator.force_command.ForceCommand`
        computed while the run went on).
    """

    x_cmd: np.ndarray
    outputs: dict[str, np.ndarray]
    stopped_at: int | None = None
    saturation: dict[str, np.ndarray] | None = None
    f_des: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Samples simulated."""
        return int(self.x_cmd.size)


OUTPUTS = (
    *("x_p", "v_p", "dp", "x_v", "x_st", "v_st", "f", "u"),
    *(f"meas_{ch}" for ch in ("x_p", "x_st", "f", "dp")),
)


def tripped(x_p_measured: np.ndarray, stroke: float) -> int | None:
    """First sample whose measured displacement is beyond the stroke limit (or not finite)."""
    bad = ~(np.abs(x_p_measured) <= stroke)
    return int(np.argmax(bad)) if bad.any() else None
