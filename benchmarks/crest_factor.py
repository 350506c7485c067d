"""Crest factor of forcetune's multisines against the classical phase choices.

For each grid of the excitation issue, prints side by side: random phases (median of
100 draws), Schroeder phases, Van der Ouderaa clipping after 1000 iterations (started
from Schroeder), and forcetune's optimised phases with the wall time of the whole
design.  All crest factors are inter-sample (16x oversampled reconstruction).

Run: ``python benchmarks/crest_factor.py [--seeds N]`` (``--seeds`` repeats forcetune's
design for seeds 0..N-1 and prints the spread).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from forcetune.excitation import (
    clipping_phases,
    crest_factor,
    design_multisine,
    periodic_signal,
    random_phases,
    schroeder_phases,
)

CASES = {
    "reference (157 lines, 0.5-20 Hz)": dict(band_hz=(0.5, 20.0), grid="full", target=1.39),
    "quasi-log (22 lines, 0.125-30 Hz)": dict(
        band_hz=(0.125, 30.0), grid="quasi-log", ratio=1.25, target=1.95
    ),
    "random-odd (0.5-20 Hz)": dict(band_hz=(0.5, 20.0), grid="random-odd", target=1.50),
}
GRID = dict(sample_rate_hz=1024.0, period_s=8.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=1, help="forcetune seeds to try (0..N-1)")
    args = parser.parse_args()
    header = (
        f"{'case':36s} {'lines':>5s} {'random':>7s} {'Schroeder':>9s} {'clipping':>8s}"
        f" {'forcetune':>9s} {'wall_s':>6s} {'target':>6s}"
    )
    print(header)
    print("-" * len(header))
    for name, case in CASES.items():
        case = dict(case)
        target = case.pop("target")
        t0 = time.perf_counter()
        ms = design_multisine(**GRID, **case, seed=0)
        wall = time.perf_counter() - t0
        k, a, n = ms.lines, ms.amplitudes, 16 * ms.period_samples

        def cf(phases, k=k, a=a, n=n):
            return crest_factor(periodic_signal(k, a, phases, n))

        rng = np.random.default_rng(12345)
        rand = float(np.median([cf(random_phases(k.size, rng)) for _ in range(100)]))
        schroeder = schroeder_phases(a)
        clip = cf(clipping_phases(k, a, schroeder, iterations=1000))
        ours = ms.crest_factor_intersample
        verdict = "ok" if ours <= target else "MISSED"
        print(
            f"{name:36s} {k.size:5d} {rand:7.3f} {cf(schroeder):9.3f} {clip:8.3f}"
            f" {ours:9.4f} {wall:6.2f} {target:6.2f} {verdict}"
        )
        if args.seeds > 1:
            spread = []
            for seed in range(args.seeds):
                t0 = time.perf_counter()
                spread.append(design_multisine(**GRID, **case, seed=seed).crest_factor_intersample)
                spread_wall = time.perf_counter() - t0
            s = np.array(spread)
            print(
                f"{'':36s} seeds 0..{args.seeds - 1}: min {s.min():.4f} median {np.median(s):.4f}"
                f" max {s.max():.4f}; {np.mean(s <= target) * 100:.0f} % within target"
                f" (last wall {spread_wall:.2f} s)"
            )


if __name__ == "__main__":
    main()
