"""Do the inner-loop models fit the data?  This code against a baseline checkout, same logs.

For every bundled rig and the varied rigs of ``tests/inner_loop_rigs.py`` (slow valve,
long delay, heavy and light structures, low damping, other springs, PI and PID
controllers, an LVDT filter), one
position-mode log of the reference multisine (0.5-20 Hz, 8 s period, 2 transient + 4
measured periods, default sensor noise, seed 0) is simulated and identified

* by this checkout (in this process), and
* by ``--baseline DIR`` (another forcetune checkout, e.g. ``/work/main``: ``identify`` run
  in a subprocess with ``PYTHONPATH=DIR``), on the same log file.

Both model files are read here and judged the same way: the delay-rational model against
the measured inner-loop FRF and its standard deviation smoothed across lines
(:func:`forcetune.sysid.frf_fit.frf_noise_std`): ``chi2`` (mean of ``|H - H_model|^2 /
sigma^2``), the line where it misfits most in standard deviations, and its relative error
there.  Then the error of each model against the simulator's own noise-free inner loop.
And the process time of each ``identify`` (the log already read; each in its own process,
one after the other).

Run: ``python benchmarks/inner_loop_fits.py [--baseline /work/main] [--rigs NAME ...]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import inner_loop_rigs

from forcetune import simulator
from forcetune.logs import read_log, write_log
from forcetune.pipeline.identify import identify
from forcetune.simulator.response import inner_loop_frf
from forcetune.sysid.frf_fit import frf_noise_std
from forcetune.sysid.model import load_model

BASELINE_SCRIPT = (
    "import sys, time; from forcetune.pipeline.identify import identify;"
    " from forcetune.logs import read_log; log = read_log(sys.argv[1]); t = time.process_time();"
    " identify([log], out=sys.argv[2], force=True); print(time.process_time() - t)"
)


def judged(model, rig) -> dict:
    """The delay-rational model against the measured FRF and against the simulator."""
    frf = model.frf["inner_loop"]
    dyn = model.inner_loop_dynamic
    sigma = frf_noise_std(frf)
    h_model = dyn.response(frf.f_hz)
    z = np.abs(frf.h - h_model) / sigma
    i = int(np.argmax(z))
    true = inner_loop_frf(rig, frf.f_hz)
    names = dyn.factors or tuple(sorted({k.split(".")[0] for k in dyn.params} - {"low_frequency_delay_s"}))
    return {
        "factors": "+".join(names),
        "chi2": float(np.mean(z**2)),
        "f_hz": float(frf.f_hz[i]),
        "sigma": float(z[i]),
        "error": float(abs(frf.h[i] / h_model[i] - 1)),
        "vs_true": float(np.max(np.abs(h_model / true - 1))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="another forcetune checkout to compare with")
    parser.add_argument("--rigs", nargs="*", help="rig names (default: all)")
    args = parser.parse_args()
    ms = inner_loop_rigs.reference_excitation()
    print(f"load average {os.getloadavg()[0]:.1f}; baseline: {args.baseline or '-'}")
    head = f"{'rig':30s} {'code':8s} {'model':24s} {'chi2':>8s}  worst line            vs simulator  identify"
    print(head)
    with tempfile.TemporaryDirectory() as tmp:
        for name, rig in inner_loop_rigs.all_rigs(args.rigs).items():
            path = Path(tmp) / f"{name}.mcap"
            write_log(simulator.simulate(rig, ms, seed=0).log, path)
            log = read_log(path)
            t0 = time.process_time()
            ours = identify([log]).model
            wall = time.process_time() - t0
            rows = [("this", judged(ours, rig), f"{wall:.2f} s")]
            if args.baseline:
                out = Path(tmp) / f"{name}-baseline.json"
                env = {**os.environ, "PYTHONPATH": args.baseline}
                run = subprocess.run([sys.executable, "-c", BASELINE_SCRIPT, str(path), str(out)],
                                     env=env, cwd=tmp, check=True, capture_output=True, text=True)  # fmt: skip
                base_s = float(run.stdout.split()[-1])
                rows.append(("baseline", judged(load_model(out), rig), f"{base_s:.2f} s"))
            for code, j, t in rows:
                print(
                    f"{rig.name:30s} {code:8s} {j['factors']:24s} {j['chi2']:8.3g}  "
                    f"{100 * j['error']:6.3g} % @ {j['f_hz']:6.3g} Hz ({j['sigma']:5.3g} sd)"
                    f"  {100 * j['vs_true']:7.3g} %   {t}"
                )
            q = ours.inner_loop_dynamic.quality
            print(f"{'':30s} recorded: fits_data {q.fits_data}, chi2 {q.chi2:.3g};"
                  f" actuator chi2 {ours.actuator.quality.chi2:.3g}")  # fmt: skip
    print(json.dumps({"done": True}))


if __name__ == "__main__":
    main()
