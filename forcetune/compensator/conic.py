"""A second-order-cone program built block by block and solved by Clarabel.

The robust design (:mod:`forcetune.compensator.synthesis`) solves a sequence of convex
programs with a few dozen to a hundred variables (the filters' coefficients) and a few
thousand constraints (frequencies times plants).  They are written here in the form
Clarabel takes directly, ``A x + s = b`` with ``s`` in a product of cones, rather than
through cvxpy: at this size cvxpy's compilation alone took 0.4-0.9 s per program on this
machine, longer than Clarabel's solve, and the design solves dozens of them.

Two kinds of block, both vectorised over frequencies:

* :meth:`ConicProgram.nonnegative`: ``G x + h >= 0`` row by row;
* :meth:`ConicProgram.second_order`: for each column ``j``,
  ``G[0, j] x + h[0, j] >= || (G[1:, j] x + h[1:, j]) ||``.

Every row (and every cone as a whole) is scaled to unit size before the solve, which keeps
Clarabel's interior-point steps well conditioned when the rows of one program differ by
orders of magnitude (a lightly damped resonance next to a roll-off).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Solver outcomes whose point is used (after the caller has checked it).
USABLE = ("Solved", "AlmostSolved", "MaxIterations", "NumericalError", "InsufficientProgress")


@dataclass(frozen=True, eq=False)
class ConicSolution:
    """What one solve returned.

    Attributes
    ----------
    x : ndarray, shape (n,)
        The point (meaningful when :attr:`usable`).
    status : str
        Clarabel's status, e.g. ``Solved``, ``AlmostSolved``, ``PrimalInfeasible``.
    rows : int
        Constraint rows of the program.
    iterations : int
        Interior-point iterations.
    """

    x: np.ndarray
    status: str
    rows: int
    iterations: int

    @property
    def usable(self) -> bool:
        """The solver returned a finite point worth checking."""
        return self.status in USABLE and bool(np.all(np.isfinite(self.x)))


@dataclass(eq=False)
class ConicProgram:
    """Minimise ``cost @ x`` subject to the blocks added.

    Parameters
    ----------
    n : int
        Number of variables.
    """

    n: int
    _a: list[np.ndarray] = field(default_factory=list)
    _b: list[np.ndarray] = field(default_factory=list)
    _cones: list[tuple[str, int, int]] = field(default_factory=list)

    def nonnegative(self, g: np.ndarray, h: np.ndarray) -> None:
        """Add ``g @ x + h >= 0``; ``g`` of shape (m, n), ``h`` of shape (m,)."""
        g = np.atleast_2d(np.asarray(g, dtype=float))
        h = np.atleast_1d(np.asarray(h, dtype=float))
        if g.shape[0] == 0:
            return
        scale = 1.0 / np.maximum(np.max(np.abs(g), axis=1), np.abs(h)).clip(1e-300)
        self._a.append(-g * scale[:, None])
        self._b.append(h * scale)
        self._cones.append(("nonnegative", g.shape[0], 1))

    def second_order(self, g: np.ndarray, h: np.ndarray) -> None:
        """Add ``m`` cones of dimension ``d``; ``g`` of shape (d, m, n), ``h`` of shape (d, m)."""
        g = np.asarray(g, dtype=float)
        h = np.asarray(h, dtype=float)
        d, m, n = g.shape
        if m == 0:
            return
        size = np.maximum(np.max(np.abs(g), axis=(0, 2)), np.max(np.abs(h), axis=0))
        scale = 1.0 / size.clip(1e-300)
        g = g * scale[None, :, None]
        h = h * scale[None, :]
        self._a.append(-np.transpose(g, (1, 0, 2)).reshape(m * d, n))
        self._b.append(h.T.reshape(m * d))
        self._cones.append(("second_order", m, d))

    @property
    def rows(self) -> int:
        """Constraint rows added so far."""
        return int(sum(a.shape[0] for a in self._a))

    def solve(self, cost: np.ndarray, max_iterations: int = 100) -> ConicSolution:
        """Solve with Clarabel (tolerances suited to a design, not to certification).

        The rows are scaled already, so Clarabel's own equilibration and iterative
        refinement are off: measured on the robust design's programs, the same optimum in
        18 instead of 28 iterations and a third of the time.  A solve that fails that way
        is repeated with Clarabel's defaults.
        """
        fast = self._solve(cost, max_iterations, fast=True)
        if fast.status in ("Solved", "AlmostSolved"):
            return fast
        return self._solve(cost, max_iterations, fast=False)

    def _solve(self, cost: np.ndarray, max_iterations: int, fast: bool) -> ConicSolution:
        import clarabel
        from scipy import sparse

        cones = []
        for kind, m, d in self._cones:
            if kind == "nonnegative":
                cones.append(clarabel.NonnegativeConeT(m))
            else:
                cones += [clarabel.SecondOrderConeT(d)] * m
        a = sparse.csc_matrix(np.vstack(self._a))
        b = np.concatenate(self._b)
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.max_iter = int(max_iterations)
        settings.tol_gap_rel = 1e-6
        settings.tol_gap_abs = 1e-9
        settings.tol_feas = 1e-8
        settings.max_threads = 1
        if fast:
            settings.equilibrate_enable = False
            settings.iterative_refinement_enable = False
        p = sparse.csc_matrix((self.n, self.n))
        sol = clarabel.DefaultSolver(p, np.asarray(cost, dtype=float), a, b, cones, settings)
        out = sol.solve()
        return ConicSolution(
            np.asarray(out.x, dtype=float), str(out.status), a.shape[0], int(out.iterations)
        )
