"""The hybrid test as the simulator's force command: the step run each outer sample.

:class:`HybridCommand` is a :class:`~forcetune.simulator.force_command.ForceCommand`:
the simulator measures ``x_st`` and asks it for ``f_des``; it advances the numerical
substructure (:class:`~forcetune.hybrid.controller.HybridStep`) from the measured
``x_st`` and the ground acceleration of its record, and keeps what the log records of
the numerical side: each numerical DOF's displacement at the sample, the interface force
of the sample and the ground acceleration.
"""

from __future__ import annotations

import numpy as np

from forcetune.hybrid.controller import HybridStep


class HybridCommand:
    """Runs a :class:`HybridStep` inside the simulator's force loop.

    Parameters
    ----------
    step : HybridStep
    a_g : ndarray, shape (n,)
        The ground acceleration the run plays, m/s^2 (read ahead as the step needs;
        zero after its end).

    Attributes
    ----------
    state : list of float
        The step's state.
    samples : int
        Samples stepped.
    """

    uses_force = False

    def __init__(self, step: HybridStep, a_g: np.ndarray):
        self.hybrid = step
        self.lookahead = step.lookahead
        self._a_g = [float(v) for v in a_g] + [0.0] * (self.lookahead + 1)
        self.state = step.new_state()
        self.samples = 0
        self._x: list[tuple[float, ...]] = []
        self._f_int: list[float] = []
        self._step = step.step
        self._n = step.n

    def __call__(self, drive: float, x_st: float, f: float) -> float:
        k = self.samples
        self._x.append(tuple(self.state[: self._n]))
        f_des, f_int = self._step(self.state, x_st, self._a_g[k : k + self.lookahead + 1])
        self._f_int.append(f_int)
        self.samples = k + 1
        return f_des

    def take(self, start: int, stop: int) -> dict[str, np.ndarray]:
        """What the numerical side recorded for samples ``start .. stop - 1``:
        ``x`` (shape (m, n), m), ``f_int`` (N) and ``a_g`` (m/s^2)."""
        x = np.array(self._x[start:stop], dtype=float).reshape(-1, self._n)
        return {
            "x": x,
            "f_int": np.array(self._f_int[start:stop], dtype=float),
            "a_g": np.array(self._a_g[start : start + x.shape[0]], dtype=float),
        }
