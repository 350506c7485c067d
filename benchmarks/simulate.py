"""Speed of the rig simulator: real-time factor of a 10-minute position-mode run, and the
time to read its log back into numpy.

Plays the reference multisine (8 s period, 157 lines 0.5-20 Hz, 2 mm peak) for about ten
minutes on a bundled rig at its default rates (inner loop 4096 Hz, outer loop and
logging 1024 Hz), with sensor noise, and prints side by side:

- linear mode (exact, inner loop lifted to the outer rate) against the 60x target;
- nonlinear mode (ETD2, one step per inner sample) against the 20x target;
- the baseline the lifting replaces: the same linear model stepped one inner sample at a
  time in Python (the nonlinear integrator with every nonlinearity switched off);
- force mode with C2 = 1 (linear), for information;
- writing the linear run's log, and reading it back with ``read_log`` (best and median of
  ``--repeat``) against the 0.3 s target.

Wall times are best of ``--repeat`` runs (the machine may be shared).

Run: ``python benchmarks/simulate.py [--minutes 10] [--rig paper-case2] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
import time
from pathlib import Path

from forcetune.excitation import design_multisine
from forcetune.logs import read_log, write_log
from forcetune.rig import DEFAULT_RIG, load_rig
from forcetune.simulator import simulate

TARGETS = {"linear": 60.0, "nonlinear": 20.0}
READ_TARGET_S = 0.3


def best(fn, repeat):
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times), result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rig", default=DEFAULT_RIG)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    rig = load_rig(args.rig)
    periods = max(1, round(args.minutes * 60 / 8.0) - 1)
    ms = design_multisine(period_s=8.0, periods=periods, transient_periods=1, fade_s=2.0, seed=0)
    force_ms = design_multisine(
        period_s=8.0, periods=periods, transient_periods=1, fade_s=2.0, seed=0, kind="force",
        peak=100.0,
    )  # fmt: skip
    plain = dataclasses.replace(
        rig,
        nonlinear=dataclasses.replace(
            rig.nonlinear, orifice=False, spool_saturation=False, friction=False, end_stops=False
        ),
    )
    print(
        f"rig {rig.name}: inner {rig.controller.inner_rate_hz:g} Hz, outer/logging"
        f" {rig.controller.outer_rate_hz:g} Hz; excitation {ms.id}, {ms.duration_s:.1f} s"
        f" ({ms.lines.size} lines, {ms.frequencies_hz[0]:g}-{ms.frequencies_hz[-1]:g} Hz)"
    )
    cases = [
        ("linear (lifted, exact)", "linear", lambda: simulate(rig, ms, seed=1)),
        ("nonlinear (ETD2)", "nonlinear", lambda: simulate(rig, ms, seed=1, nonlinear=True)),
        (
            "baseline: linear, per inner sample",
            None,
            lambda: simulate(plain, ms, seed=1, nonlinear=True),
        ),
        (
            "force mode, C2 = 1 (linear)",
            None,
            lambda: simulate(rig, force_ms, mode="force", seed=1),
        ),
    ]
    header = f"{'case':38s} {'sim s':>8s} {'wall s':>8s} {'median':>8s} {'x real time':>12s} {'target':>8s}"
    print(header)
    print("-" * len(header))
    linear_log = None
    for label, key, fn in cases:
        repeat = args.repeat if key == "linear" else max(1, min(args.repeat, 2))
        t_best, t_med, run = best(fn, repeat)
        if key == "linear":
            linear_log = run.log
        factor = run.duration_s / t_best
        target = TARGETS.get(key)
        verdict = (
            "" if target is None else f"{target:>6.0f}x {'ok' if factor >= target else 'MISSED'}"
        )
        print(
            f"{label:38s} {run.duration_s:8.1f} {t_best:8.2f} {t_med:8.2f} {factor:11.0f}x {verdict}"
        )

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"
        t0 = time.perf_counter()
        write_log(linear_log, path)
        t_write = time.perf_counter() - t0
        read_log(path)  # warm the page cache
        r_best, r_med, log = best(lambda: read_log(path), max(args.repeat, 5))
        size = path.stat().st_size
    n = log.signal("x_p").n
    print()
    print(
        f"log: {len(log.signals)} channels x {n} samples, {size / 1e6:.1f} MB;"
        f" write_log {t_write:.2f} s"
    )
    print(
        f"read_log: best {r_best:.3f} s, median {r_med:.3f} s  (target <= {READ_TARGET_S} s:"
        f" {'ok' if r_best <= READ_TARGET_S else 'MISSED'})"
    )


if __name__ == "__main__":
    main()
