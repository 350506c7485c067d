"""The robust design's cone programs: Clarabel called directly against the same programs
through cvxpy.

Why :mod:`forcetune.compensator.conic` writes its programs in Clarabel's own form instead
of through a modelling layer: a design solves a few dozen programs of a few dozen
variables and a few thousand cone rows, and the question is what building each program
costs next to solving it.  This script designs on a bundled rig's identified model (as
``tune`` would), records every program the synthesis solves, and then solves each again
two ways, side by side in the same run:

* **direct**: :meth:`forcetune.compensator.conic.ConicProgram.solve` (Clarabel with the
  rows scaled, the settings ``tune`` uses);
* **cvxpy**: the same variables, rows and cones written as cvxpy constraints
  (``A x + s = b``: ``b - A x >= 0`` for the linear rows, ``cvxpy.SOC`` for each cone) and
  solved by the same Clarabel with the same tolerances, timing the build, cvxpy's
  compilation and the solve.

It prints, per program and in total, the wall time of both, cvxpy's compilation alone,
and the difference of the optimal costs, direct minus cvxpy, relative to the optimum (or
absolute where the optimum is below 1): both should reach the same optimum, and where
cvxpy warns that its solution may be inaccurate the direct solve is the lower.
cvxpy is not a dependency of forcetune: ``pip install cvxpy`` to run the comparison.

Run: ``python benchmarks/conic_direct.py [--rig paper-case1] [--programs 12]``
(the model is identified first from the rig's simulated log, as the demo does).
"""

from __future__ import annotations

import argparse
import copy
import tempfile
import time
from pathlib import Path

import numpy as np

from forcetune.compensator import conic
from forcetune.compensator.design import design
from forcetune.compensator.options import TuneOptions
from forcetune.pipeline.excite import excite
from forcetune.pipeline.identify import identify, read_logs
from forcetune.pipeline.simulate import simulate_to_log
from forcetune.rig import load_rig


def recorded_programs(rig_name: str) -> list[tuple[conic.ConicProgram, np.ndarray]]:
    """Every cone program (and its cost) of ``tune``'s design on the rig's identified model."""
    rig = load_rig(rig_name)
    with tempfile.TemporaryDirectory() as tmp:
        ex = excite(Path(tmp) / "x", rig=rig, formats=("csv",), transient_periods=6).excitation
        log = simulate_to_log(Path(tmp) / "p.mcap", rig=rig, excitation=ex, seed=1)
        model = identify(read_logs([log.path])).model
    programs = []
    solve = conic.ConicProgram.solve

    def recording(self, cost, max_iterations=100):
        programs.append((copy.deepcopy(self), np.array(cost, dtype=float)))
        return solve(self, cost, max_iterations)

    conic.ConicProgram.solve = recording
    try:
        t0 = time.perf_counter()
        design(model, TuneOptions(), rig=rig, force=True, find_levers=False)
        print(f"design on {rig_name}: {time.perf_counter() - t0:.1f} s, {len(programs)} programs")
    finally:
        conic.ConicProgram.solve = solve
    return programs


def solve_cvxpy(program: conic.ConicProgram, cost: np.ndarray) -> tuple[float, float, float]:
    """(cost, seconds in all, seconds of cvxpy's compilation) of one program via cvxpy
    (``Problem.compilation_time``: its reduction to Clarabel's form)."""
    import cvxpy as cp

    t0 = time.perf_counter()
    x = cp.Variable(program.n)
    constraints = []
    for a, b, (kind, m, d) in zip(program._a, program._b, program._cones, strict=True):
        if kind == "nonnegative":
            constraints.append(b - a @ x >= 0)
        else:
            s = b.reshape(m, d)
            g = a.reshape(m, d, program.n)
            t = s[:, 0] - g[:, 0, :] @ x
            rest = s[:, 1:].T - cp.vstack([g[:, k, :] @ x for k in range(1, d)])
            constraints.append(cp.SOC(t, rest, axis=0))
    problem = cp.Problem(cp.Minimize(cost @ x), constraints)
    problem.solve(
        solver=cp.CLARABEL, tol_gap_rel=1e-6, tol_gap_abs=1e-9, tol_feas=1e-8, max_iter=100
    )
    return float(problem.value), time.perf_counter() - t0, float(problem.compilation_time)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rig", default="paper-case1")
    ap.add_argument("--programs", type=int, default=12, help="programs compared (spread)")
    args = ap.parse_args()
    try:
        import cvxpy  # noqa: F401
    except ImportError:
        raise SystemExit("cvxpy is not installed (pip install cvxpy): nothing to compare") from None
    programs = recorded_programs(args.rig)
    pick = np.unique(np.linspace(0, len(programs) - 1, args.programs).round().astype(int))
    print(f"{'program':>8} {'vars':>5} {'rows':>6} {'direct s':>9} {'status':>14}"
          f" {'cvxpy s':>8} {'compile s':>9} {'cost: direct - cvxpy':>21}")  # fmt: skip
    tot_d = tot_c = tot_compile = 0.0
    for i in pick:
        prog, cost = programs[i]
        t0 = time.perf_counter()
        sol = prog.solve(cost)
        direct_s = time.perf_counter() - t0
        value, cvx_s, compile_s = solve_cvxpy(prog, cost)
        diff = (float(cost @ sol.x) - value) / max(abs(value), 1.0)
        tot_d, tot_c, tot_compile = tot_d + direct_s, tot_c + cvx_s, tot_compile + compile_s
        print(f"{i:8d} {prog.n:5d} {prog.rows:6d} {direct_s:9.3f} {sol.status:>14}"
              f" {cvx_s:8.3f} {compile_s:9.3f} {diff:+21.2e}")  # fmt: skip
    print(
        f"total over {len(pick)} programs: direct {tot_d:.2f} s, cvxpy {tot_c:.2f} s"
        f" (its compilation {tot_compile:.2f} s); cvxpy / direct {tot_c / tot_d:.2f}"
    )


if __name__ == "__main__":
    main()
