"""The CR integration algorithm: explicit and unconditionally stable, for real time.

Chen and Ricles' algorithm (C. Chen, J. M. Ricles, "Development of direct integration
algorithms for structural dynamics using discrete control theory", Journal of
Engineering Mechanics 134(8), 676-683, 2008; used for real-time hybrid simulation in
C. Chen, J. M. Ricles, T. M. Marullo, O. Mercan, "Real-time hybrid testing using the
unconditionally stable explicit CR integration algorithm", Earthquake Engineering and
Structural Dynamics 38(1), 23-44, 2009) advances ``M a + C v + K x = F`` over a step
``dt`` as::

    v[k+1] = v[k] + dt alpha a[k]
    x[k+1] = x[k] + dt v[k] + dt^2 alpha a[k]
    a[k+1] = M^-1 (F[k+1] - C v[k+1] - K x[k+1])

    alpha = 4 (4 M + 2 dt C + dt^2 K)^-1 M

(its two integration matrices equal, ``alpha_1 = alpha_2``).  Displacement and velocity
of the next step are explicit: they need nothing of that step, so a sample of a real-time
loop is one matrix-vector pass with no iteration and no equation solved (``alpha`` is
computed once).

Properties for linear systems (what the numerical substructure is), from its
characteristic equation, which is that of the trapezoidal rule (Newmark's average
acceleration method) -- the algorithm was designed by placing its poles there:

- unconditionally stable: every pole on or inside the unit circle for any ``dt``
  (:func:`spectral_radius`: 1 for an undamped mode whatever ``w dt``);
- second-order accurate, no numerical damping of an undamped mode;
- period elongation ``(w dt)^2 / 12`` to first order (:func:`period_elongation`): 1.1e-4
  for a 6 Hz mode at 1024 Hz, 0.24 % at 30 Hz.

Here the numerical substructure is stepped with its interface held (``C_i``, ``K_i`` of
:mod:`forcetune.hybrid.substructure`) and the measured structure displacement as the
interface's prescribed motion in ``F``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CITATION = (
    "Chen & Ricles (2008), J. Eng. Mech. 134(8) 676-683; Chen, Ricles, Marullo & Mercan"
    " (2009), Earthq. Eng. Struct. Dyn. 38(1) 23-44"
)


@dataclass(frozen=True, eq=False)
class CRIntegrator:
    """The CR algorithm's matrices for ``M a + C v + K x = F`` at a step ``dt``.

    Attributes
    ----------
    dt : float
        Step, s.
    alpha : ndarray, shape (n, n)
        ``4 (4 M + 2 dt C + dt^2 K)^-1 M``.
    m_inv : ndarray, shape (n, n)
        ``M^-1``, kg^-1.
    damping, stiffness : ndarray, shape (n, n)
        ``C`` (N s/m) and ``K`` (N/m).
    """

    dt: float
    alpha: np.ndarray
    m_inv: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray

    @classmethod
    def of(cls, mass: np.ndarray, damping: np.ndarray, stiffness: np.ndarray, dt: float):
        """The integrator of ``(M, C, K)`` at step ``dt`` (s)."""
        lhs = 4 * mass + 2 * dt * damping + dt * dt * stiffness
        alpha = 4 * np.linalg.solve(lhs, mass)
        return cls(
            float(dt), alpha, np.linalg.inv(mass), np.asarray(damping), np.asarray(stiffness)
        )

    @property
    def velocity_gain(self) -> np.ndarray:
        """``dt alpha``: ``v[k+1] = v[k] + (dt alpha) a[k]``."""
        return self.dt * self.alpha

    @property
    def displacement_gain(self) -> np.ndarray:
        """``dt^2 alpha``: ``x[k+1] = x[k] + dt v[k] + (dt^2 alpha) a[k]``."""
        return self.dt * self.dt * self.alpha

    def amplification(self) -> np.ndarray:
        """The free recursion's matrix on ``[x, v]`` (with ``F = 0``), shape (2n, 2n)."""
        n = self.alpha.shape[0]
        acc = -self.m_inv @ np.hstack([self.stiffness, self.damping])  # a = acc @ [x, v]
        a = np.zeros((2 * n, 2 * n))
        a[:n, :n] = np.eye(n)
        a[:n, n:] = self.dt * np.eye(n)
        a[:n] += self.displacement_gain @ acc
        a[n:, n:] = np.eye(n)
        a[n:] += self.velocity_gain @ acc
        return a


def spectral_radius(omega_dt: float, zeta: float = 0.0) -> float:
    """Largest ``|pole|`` of the CR recursion of one mode at ``w dt`` with damping ``zeta``."""
    m, c, k = 1.0, 2 * zeta, 1.0
    integ = CRIntegrator.of(np.array([[m]]), np.array([[c]]), np.array([[k]]), omega_dt)
    return float(np.max(np.abs(np.linalg.eigvals(integ.amplification()))))


def period_elongation(omega_dt: float) -> float:
    """Relative period error of an undamped mode, ``T_CR / T - 1``."""
    integ = CRIntegrator.of(np.array([[1.0]]), np.array([[0.0]]), np.array([[1.0]]), omega_dt)
    poles = np.linalg.eigvals(integ.amplification())
    w_cr = float(np.max(np.abs(np.angle(poles)))) / omega_dt
    return 1.0 / w_cr - 1.0 if w_cr > 0 else math.inf
