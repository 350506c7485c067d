"""What sets the desired force of a force-mode run, one outer sample at a time.

A force test plays an ``f_des`` known in advance (a multisine, a force history).  A
real-time hybrid simulation computes it while the test runs: each outer sample a
numerical model is advanced from the measured structure displacement, and its interface
force is what the compensator is asked to apply (:mod:`forcetune.hybrid`).  Both go
through one loop of the simulator (:func:`forcetune.simulator.linear.force_pieces`,
:class:`forcetune.simulator.nonlinear.NonlinearRun`), which asks a :class:`ForceCommand`
for ``f_des[k]`` once the sample's ``x_st`` (and ``f``) are measured and before the
compensator runs::

    x_st[k], f[k] measured  ->  f_des[k] = command(drive[k], x_st[k], f[k])
                            ->  x_cmd[k] = G_r f_des[k] + G_y x_st[k] (+ G_f f[k])

:data:`GIVEN_FORCE` returns the drive sample itself, so a run of a given ``f_des`` is
the run it always was, bit for bit.
"""

from __future__ import annotations

from typing import Protocol


class ForceCommand(Protocol):
    """Sets ``f_des`` each outer sample of a force-mode run.

    Attributes
    ----------
    uses_force : bool
        The command reads the measured force (else it is passed 0.0 and the simulator
        does not measure it for the command).
    """

    uses_force: bool

    def __call__(self, drive: float, x_st: float, f: float) -> float:
        """``f_des`` (N) of this sample from the drive sample (what the run plays: a
        given force, or the ground acceleration of a hybrid test), the measured
        structure displacement ``x_st`` (m) and the measured force ``f`` (N)."""
        ...


class GivenForce:
    """The desired force given in advance: ``f_des[k]`` is the drive sample."""

    uses_force = False

    def __call__(self, drive: float, x_st: float, f: float) -> float:
        return drive


#: The command of a force test whose ``f_des`` is known before it runs.
GIVEN_FORCE = GivenForce()
