"""The numerical substructure and the whole structure it forms with the physical one.

A hybrid test splits a structure at an interface: the *physical* substructure is the
rig's structure behind the spring (one DOF, ``m_st, c_st, k_st``: physics.md section 2),
the *numerical* one (``n`` DOFs, :class:`NumericalSubstructure`) is coupled to it at one
of its DOFs (the interface DOF ``i``) through a spring ``k_c`` and a dashpot ``c_c``.
All displacements are relative to the ground; a ground acceleration ``a_g`` loads every
numerical mass through its influence ``r`` and the physical mass as the effective force
``-m_st a_g`` (physics.md section 7).

With the physical displacement ``x_st`` prescribed (what the test measures), the
numerical substructure obeys::

    M a + C_i v + K_i x = k_c e_i x_st + c_c e_i v_st - M r a_g,
    C_i = C + c_c e_i e_i^T,   K_i = K + k_c e_i e_i^T

(``C``, ``K``: its own matrices, the coupling not included; ``C_i``, ``K_i``: with the
interface held, what its integrator steps), and exerts on the physical mass the
interface force ``k_c (x_i - x_st) + c_c (v_i - v_st)``.  The force the actuator must
apply is that plus the effective force of the ground motion on the physical mass::

    f_des = k_c (x_i - x_st) + c_c (v_i - v_st) - m_st a_g.

:meth:`NumericalSubstructure.whole` assembles the whole structure (the physical DOF
first) for the reference solution and the modes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from forcetune.errors import InputError

#: Most numerical DOFs a substructure may have (the real-time step grows as n^2).
MAX_DOFS = 50


@dataclass(frozen=True)
class GroundMotion:
    """Where a substructure's ground acceleration comes from.

    Attributes
    ----------
    record : str
        A PEER ``.AT2`` file, a CSV/NPZ/MAT table of time and acceleration, or the
        bundled record's name (``kanai-tajimi``); a relative path is relative to the
        substructure file.
    scale : float
        Factor on the record's accelerations.
    baseline : str
        Baseline correction (:data:`forcetune.history.BASELINES`).
    taper_s : float
        Raised-cosine taper at each end, s.
    duration_s : float, optional
        Play only the record's first ``duration_s`` seconds (tapered again at its end).
    columns : dict of str to str
        Columns and units of a table (``time_column``, ``value_column``, ``time_unit``,
        ``value_unit``), as ``forcetune drive`` takes them.
    """

    record: str = "kanai-tajimi"
    scale: float = 1.0
    baseline: str = "linear"
    taper_s: float = 0.5
    duration_s: float | None = None
    columns: dict[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "record": self.record,
            "scale": self.scale,
            "baseline": self.baseline,
            "taper_s": self.taper_s,
            "duration_s": self.duration_s,
            **self.columns,
        }


@dataclass(frozen=True, eq=False)
class WholeStructure:
    """The whole structure: the physical DOF (index 0) and the numerical DOFs after it.

    Attributes
    ----------
    mass, damping, stiffness : ndarray, shape (n + 1, n + 1)
        kg, N s/m, N/m.
    influence : ndarray, shape (n + 1,)
        Ground-motion influence of each DOF (the physical one: 1).
    labels : tuple of str
        Name of each DOF (``physical`` first).
    """

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    influence: np.ndarray
    labels: tuple[str, ...]

    @property
    def n(self) -> int:
        """DOFs."""
        return int(self.mass.shape[0])

    def modes(self) -> tuple[np.ndarray, np.ndarray]:
        """Undamped natural frequencies (Hz, ascending) and mass-normalised mode shapes
        (columns)."""
        return undamped_modes(self.mass, self.stiffness)

    def modal_damping(self) -> np.ndarray:
        """Damping ratio of each undamped mode, ``phi^T C phi / (2 w)`` (the diagonal
        of the modal damping matrix; exact for classical damping)."""
        f, phi = self.modes()
        c = np.einsum("ij,ik,kj->j", phi, self.damping, phi)
        return c / (2 * (2 * math.pi * f))

    def state_space(self) -> tuple[np.ndarray, np.ndarray]:
        """``ds/dt = a s + b a_g`` with ``s = [x, v]`` (m, m/s).

        Returns
        -------
        a : ndarray, shape (2 (n + 1), 2 (n + 1))
        b : ndarray, shape (2 (n + 1),)
        """
        m_inv = np.linalg.inv(self.mass)
        n = self.n
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = -m_inv @ self.stiffness
        a[n:, n:] = -m_inv @ self.damping
        b = np.concatenate([np.zeros(n), -self.influence])
        return a, b


def undamped_modes(mass: np.ndarray, stiffness: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies (Hz, ascending) and mass-normalised mode shapes of ``(M, K)``."""
    from scipy.linalg import eigh

    w2, phi = eigh(stiffness, mass)
    return np.sqrt(np.clip(w2, 0.0, None)) / (2 * math.pi), phi


@dataclass(frozen=True, eq=False)
class NumericalSubstructure:
    """A linear MDOF numerical substructure coupled to the physical one at one DOF.

    Attributes
    ----------
    mass : ndarray, shape (n, n)
        Mass matrix, kg (symmetric positive definite).
    damping : ndarray, shape (n, n)
        Damping matrix with the interface held (``C_i`` of the module docstring), N s/m.
    stiffness : ndarray, shape (n, n)
        Stiffness matrix with the interface held (``K_i``), N/m.
    interface : int
        Index of the interface DOF (0-based; the file counts from 1).
    coupling_stiffness : float
        ``k_c``, N/m.
    coupling_damping : float
        ``c_c``, N s/m.
    influence : ndarray, shape (n,)
        Ground-motion influence of each DOF.
    labels : tuple of str
        Name of each DOF (``storey 2``, ``dof 1``, ...).
    ground_motion : GroundMotion
    damping_model : str
        How the damping was given, for people.
    name, description, source : str
    text : str
        The file as read (attached to logs).
    storeys : bool
        Given as storeys (a shear frame above the physical storey).
    """

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    interface: int
    coupling_stiffness: float
    coupling_damping: float
    influence: np.ndarray
    labels: tuple[str, ...]
    ground_motion: GroundMotion = field(default_factory=GroundMotion)
    damping_model: str = ""
    name: str = "substructure"
    description: str = ""
    source: str = "substructure"
    text: str = ""
    storeys: bool = False

    def __post_init__(self) -> None:
        check_matrices(self.mass, self.damping, self.stiffness, self.source)
        n = self.n
        if not (isinstance(self.interface, int) and 0 <= self.interface < n):
            raise InputError(
                f"{self.source}: interface dof = {self.interface + 1}: the substructure has"
                f" DOFs 1 to {n}"
            )
        for name in ("coupling_stiffness", "coupling_damping"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"{self.source}: interface {name} = {v!r}: must be 0 or more")
        if self.coupling_stiffness <= 0:
            raise InputError(
                f"{self.source}: the interface stiffness must be positive (the numerical"
                " substructure acts on the physical one through it)"
            )
        r = np.asarray(self.influence, dtype=float)
        if r.shape != (n,) or not np.all(np.isfinite(r)):
            raise InputError(f"{self.source}: influence must be {n} finite numbers")
        object.__setattr__(self, "influence", r)

    @property
    def n(self) -> int:
        """Numerical DOFs."""
        return int(self.mass.shape[0])

    def free_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """``C`` and ``K`` without the coupling (the interface's spring and dashpot
        taken off the interface DOF's diagonal)."""
        c, k = self.damping.copy(), self.stiffness.copy()
        i = self.interface
        c[i, i] -= self.coupling_damping
        k[i, i] -= self.coupling_stiffness
        return c, k

    def whole(self, m_st: float, c_st: float, k_st: float) -> WholeStructure:
        """The whole structure with a physical DOF of mass ``m_st`` (kg), damping ``c_st``
        (N s/m) and stiffness ``k_st`` (N/m), first."""
        n, i = self.n, self.interface
        kc, cc = self.coupling_stiffness, self.coupling_damping
        mass = np.zeros((n + 1, n + 1))
        damping = np.zeros((n + 1, n + 1))
        stiffness = np.zeros((n + 1, n + 1))
        mass[0, 0] = m_st
        mass[1:, 1:] = self.mass
        damping[0, 0] = c_st + cc
        damping[1:, 1:] = self.damping
        damping[0, 1 + i] = damping[1 + i, 0] = -cc
        stiffness[0, 0] = k_st + kc
        stiffness[1:, 1:] = self.stiffness
        stiffness[0, 1 + i] = stiffness[1 + i, 0] = -kc
        influence = np.concatenate([[1.0], self.influence])
        return WholeStructure(mass, damping, stiffness, influence, ("physical", *self.labels))

    def held_modes(self) -> tuple[np.ndarray, np.ndarray]:
        """Natural frequencies (Hz) and mode shapes of the substructure with the
        interface held (``x_st = 0``): what its integrator steps."""
        return undamped_modes(self.mass, self.stiffness)

    def summary(self) -> dict[str, Any]:
        """JSON-ready description (matrices included)."""
        f, _ = self.held_modes()
        return {
            "name": self.name,
            "description": self.description,
            "source": self.source,
            "dofs": self.n,
            "labels": list(self.labels),
            "interface_dof": self.interface + 1,
            "interface_label": self.labels[self.interface],
            "coupling_stiffness_N_per_m": self.coupling_stiffness,
            "coupling_damping_N_s_per_m": self.coupling_damping,
            "damping_model": self.damping_model,
            "mass_kg": self.mass.tolist(),
            "damping_N_s_per_m": self.damping.tolist(),
            "stiffness_N_per_m": self.stiffness.tolist(),
            "influence": self.influence.tolist(),
            "held_modes_hz": f.tolist(),
            "ground_motion": self.ground_motion.to_dict(),
        }


def check_matrices(
    mass: np.ndarray, damping: np.ndarray, stiffness: np.ndarray, source: str
) -> None:
    """Refuse matrices that are not a structure: of other shapes, not finite, not
    symmetric, a mass that is not positive definite (singular or negative), a stiffness
    with the interface held that is not positive definite (a mechanism), a damping that
    is negative.

    Raises
    ------
    InputError
        One line naming the matrix and what is wrong with it.
    """
    mats = {"mass": mass, "damping": damping, "stiffness": stiffness}
    n = None
    for name, a in mats.items():
        if not isinstance(a, np.ndarray) or a.ndim != 2 or a.shape[0] != a.shape[1]:
            raise InputError(f"{source}: the {name} matrix must be square")
        if n is None:
            n = a.shape[0]
        if a.shape[0] != n:
            raise InputError(
                f"{source}: the {name} matrix is {a.shape[0]}x{a.shape[0]}, the mass matrix {n}x{n}"
            )
        if not np.all(np.isfinite(a)):
            raise InputError(f"{source}: the {name} matrix holds a number that is not finite")
        scale = float(np.max(np.abs(a))) if a.size else 0.0
        if np.max(np.abs(a - a.T), initial=0.0) > 1e-12 * scale:
            raise InputError(f"{source}: the {name} matrix is not symmetric")
    if n == 0:
        raise InputError(f"{source}: the substructure has no DOF")
    if n > MAX_DOFS:
        raise InputError(f"{source}: {n} DOFs; a real-time substructure has at most {MAX_DOFS}")
    for name, a, strict in (("mass", mass, True), ("stiffness", stiffness, True),
                            ("damping", damping, False)):  # fmt: skip
        ev = np.linalg.eigvalsh(a)
        scale = max(float(np.max(np.abs(ev))), 1e-300)
        low = float(ev[0])
        if strict and not low > 1e-12 * scale:
            what = {
                "mass": "singular or not positive definite (every DOF needs a positive mass)",
                "stiffness": "not positive definite with the interface held (a mechanism:"
                " some DOF is not restrained)",
            }[name]
            raise InputError(
                f"{source}: the {name} matrix is {what}; its smallest eigenvalue is {low:.3g}"
            )
        if not strict and low < -1e-9 * scale:
            raise InputError(
                f"{source}: the damping matrix is not positive semi-definite (it would feed"
                f" energy in); its smallest eigenvalue is {low:.3g}"
            )
