"""The effective force of a ground motion: ``f_des = -m a_g``.

In effective force testing the structure stands on a fixed base and the actuator pushes
its mass with the inertia force the ground acceleration ``a_g`` would have caused, so
that the structure's displacement relative to the ground is the one of the earthquake
(for a structure whose mass is lumped where the actuator acts).
"""

from __future__ import annotations

import math

import numpy as np

from forcetune.errors import InputError


def effective_force(accel_m_s2: np.ndarray, mass_kg: float) -> np.ndarray:
    """``-m a_g``, N.

    Parameters
    ----------
    accel_m_s2 : ndarray, shape (n,)
        Ground acceleration, m/s^2.
    mass_kg : float
        The mass the force acts on, kg.

    Raises
    ------
    InputError
        A mass that is not a positive finite number.
    """
    if not (isinstance(mass_kg, (int, float)) and math.isfinite(mass_kg) and mass_kg > 0):
        raise InputError(f"the effective-force mass must be positive, got {mass_kg!r} kg")
    return -float(mass_kg) * np.asarray(accel_m_s2, dtype=float)
