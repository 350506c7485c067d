"""Frequency responses of the linear simulated rig, as its logs measure them.

These are the simulator's own transfer functions at the outer (logging) rate, computed
from the exact lifted model; a multisine run in linear mode without noise reproduces them
at the excited lines.
"""

from __future__ import annotations

import numpy as np

from forcetune.rig import Rig, load_rig
from forcetune.simulator.inner_loop import lifted_loop


def position_frf(rig: Rig | str, f_hz: np.ndarray, output: str = "x_p") -> np.ndarray:
    """Response of a logged channel to ``x_cmd`` in position mode, noise and ADC aside.

    Parameters
    ----------
    rig : Rig or str
    f_hz : ndarray
        Frequencies, Hz, below half the outer rate.
    output : str
        ``x_p``, ``x_st`` (m/m), ``f`` (N/m), ``dp`` (Pa/m), ``u`` (V/m), or
        ``meas_<channel>`` (after the conditioning filter).

    Returns
    -------
    ndarray of complex, same shape as ``f_hz``
    """
    rig = rig if isinstance(rig, Rig) else load_rig(rig)
    f_hz = np.asarray(f_hz, dtype=float)
    if np.any(f_hz < 0) or np.any(f_hz >= rig.controller.outer_rate_hz / 2):
        raise ValueError("frequencies must lie between 0 and half the outer rate")
    lifted = lifted_loop(rig)
    return lifted.frequency_response(f_hz, output, rig.controller.outer_rate_hz).reshape(f_hz.shape)


def inner_loop_frf(rig: Rig | str, f_hz: np.ndarray) -> np.ndarray:
    """The inner loop ``x_p / x_cmd`` (measured channel, structure attached) at ``f_hz``."""
    return position_frf(rig, f_hz, "meas_x_p")
