"""Command-line start-up and the excitation design on a shared machine (issue 15 targets).

Prints, in one run:

1. CPU time (user + system, of the child process) of ``forcetune --version``, ``--help``,
   ``rigs``, ``rigs --json`` and ``info`` of a small log, next to the baseline the issue
   names: every command's module imported up front, as the command line did before it
   loaded commands on use (``eager import``).  Targets: ``--version`` under 0.3 s,
   ``rigs`` under 0.5 s.
2. The reference-grid design (157 lines, 0.5-20 Hz, 8 s at 1024 Hz, seed 0) alone and
   with a CPU-bound process beside it that this script starts itself, at forcetune's
   default of one BLAS thread and at the libraries' own default thread count (the
   issue's baseline).  Wall time and the design's own CPU time; targets 2 s on one quiet
   core (the CPU time alone is that figure on a loaded machine) and at most 1.3x with
   the competitor.

Run: ``python benchmarks/startup_and_threads.py [--repeat N]``.  The machine load
(``os.getloadavg``) is printed before and after: quote it with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

FORCETUNE = [sys.executable, "-m", "forcetune"]
EAGER = (
    "import forcetune.cli.app as a\n"
    "for name in a.COMMANDS: a.command_function(name)\n"
)
DESIGN = """
import json, sys, time
from forcetune.threads import thread_limit
limit = json.loads(sys.argv[1])
def run():
    from forcetune.excitation import design_multisine
    t0, c0 = time.perf_counter(), time.process_time()
    ms = design_multisine(sample_rate_hz=1024.0, period_s=8.0, band_hz=(0.5, 20.0),
                          grid="full", seed=0)
    return time.perf_counter() - t0, time.process_time() - c0, ms.crest_factor_intersample
if limit is None:
    out = run()
else:
    with thread_limit(limit):
        out = run()
print(json.dumps(out))
"""
BUSY = "while True:\n    pass\n"


def _cpu(argv: list[str], env: dict | None = None) -> float:
    """CPU seconds (user + system) of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(argv, capture_output=True, check=True, env=env)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _small_log(directory: Path) -> Path:
    from forcetune.logs import Log, Signal, write_log

    log = Log({"x_p": Signal("x_p", np.zeros(1024), 1024.0, 0, "m")}, metadata={"mode": "position"})
    return write_log(log, directory / "small.mcap")


def startup(repeat: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        log = _small_log(Path(tmp))
        cases = {
            "--version": [*FORCETUNE, "--version"],
            "--help": [*FORCETUNE, "--help"],
            "rigs": [*FORCETUNE, "rigs"],
            "rigs --json": [*FORCETUNE, "rigs", "--json"],
            "info (small log)": [*FORCETUNE, "info", str(log)],
            "baseline: eager import": [sys.executable, "-c", EAGER],
        }
        print(f"{'command':26s} {'CPU s (median)':>14s} {'min':>6s} {'max':>6s}")
        for name, argv in cases.items():
            t = [_cpu(argv) for _ in range(repeat)]
            print(f"{name:26s} {np.median(t):14.3f} {min(t):6.3f} {max(t):6.3f}")


def _design(limit: int | None) -> tuple[float, float, float]:
    from forcetune.threads import ENV, LIBRARY_ENV

    # The libraries' own default: none of the thread variables set.
    env = {k: v for k, v in os.environ.items() if k not in (*LIBRARY_ENV, ENV)}
    out = subprocess.run(
        [sys.executable, "-c", DESIGN, json.dumps(limit)], capture_output=True, text=True,
        check=True, env=env,
    )  # fmt: skip
    return tuple(json.loads(out.stdout))


def design(repeat: int) -> None:
    print(f"\n{'reference-grid design':52s} {'wall s':>7s} {'CPU s':>6s} {'crest':>7s}")
    rows = {}
    for limit, label in ((1, "1 thread (forcetune's default)"), (None, "library default threads")):
        for competing in (False, True):
            busy = subprocess.Popen([sys.executable, "-c", BUSY]) if competing else None
            try:
                if busy is not None:
                    time.sleep(0.5)
                runs = [_design(limit) for _ in range(repeat)]
            finally:
                if busy is not None:
                    busy.kill()
                    busy.wait()
            wall = float(np.median([r[0] for r in runs]))
            cpu = float(np.median([r[1] for r in runs]))
            crest = runs[0][2]
            rows[(limit, competing)] = wall
            name = f"{label}, {'with a CPU-bound process' if competing else 'alone'}"
            print(f"{name:52s} {wall:7.2f} {cpu:6.2f} {crest:7.4f}")
    print(
        f"slowdown beside a CPU-bound process: {rows[(1, True)] / rows[(1, False)]:.2f}x at 1"
        f" thread, {rows[(None, True)] / rows[(1, False)]:.2f}x at the library default"
        " (vs 1 thread alone)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per figure (median shown)")
    args = parser.parse_args()
    print("load average before: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    startup(max(1, args.repeat))
    design(max(1, args.repeat))
    print("load average after:  {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))


if __name__ == "__main__":
    main()
