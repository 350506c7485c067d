"""What the rig does with a drive: force, piston and command per unit of drive.

With ``IL`` the inner loop, ``S = 1 / (m s^2 + c s + k_st)`` the structure and ``k_lc``
the added compliance (physics.md section 4):

* a **position** drive is ``x_cmd`` itself: ``x_p = IL x_cmd``, ``x_st = P x_p`` with
  ``P = k_lc S / (1 + k_lc S)``, and ``f = k_lc (x_p - x_st)``, so

      f / x_cmd = k_lc IL / (1 + k_lc S),      x_p / x_cmd = IL;

* a **force** drive is the ``f_des`` a rig running the real-time compensator
  ``x_cmd = G_r f_des + G_y x_st`` is given: ``f / f_des = T`` is the closed outer loop
  (:func:`forcetune.compensator.prediction.force_ratio`), ``x_p = (1/k_lc + S) f`` and
  ``x_cmd = G_r f_des + G_y S f``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forcetune.compensator import Coefficients
from forcetune.compensator.prediction import force_ratio

KINDS = ("position", "force")
#: The drive's signal and unit by kind.
SIGNAL = {"position": ("x_cmd", "m"), "force": ("f_des", "N")}


@dataclass(frozen=True, eq=False)
class DriveResponse:
    """Responses per unit of drive on a frequency grid.

    Attributes
    ----------
    kind : {"position", "force"}
    force : ndarray of complex, shape (K,)
        ``f / drive`` (N/m for a position drive, N/N for a force drive).
    piston : ndarray of complex, shape (K,)
        ``x_p / drive``.
    command : ndarray of complex, shape (K,)
        ``x_cmd / drive`` (1 for a position drive).
    """

    kind: str
    force: np.ndarray
    piston: np.ndarray
    command: np.ndarray


def drive_response(
    f_hz: np.ndarray,
    inner_loop: np.ndarray,
    compliance: np.ndarray,
    k_lc: float,
    coefficients: Coefficients | None = None,
) -> DriveResponse:
    """The responses of a position drive (no coefficients) or a force drive.

    Parameters
    ----------
    f_hz : ndarray, shape (K,)
    inner_loop : ndarray of complex, shape (K,)
        ``IL`` at ``f_hz``.
    compliance : ndarray of complex, shape (K,)
        ``S`` at ``f_hz``, m/N.
    k_lc : float
        N/m.
    coefficients : Coefficients, optional
        The real-time compensator the rig runs (force drive).
    """
    if coefficients is None:
        force = k_lc * inner_loop / (1 + k_lc * compliance)
        return DriveResponse("position", force, inner_loop, np.ones_like(force))
    g_r, g_y, g_f = coefficients.response(f_hz)
    t = force_ratio(g_r, g_y, compliance, k_lc, inner_loop, g_f)
    return DriveResponse(
        "force", t, (1 / k_lc + compliance) * t, g_r + (g_y * compliance + g_f) * t
    )
