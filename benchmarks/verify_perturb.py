"""``verify --perturb 200``: the local default (a process pool) against serial, in one run.

The compensator is tuned as the demo tunes it on paper-case1 (a position multisine of
8 s periods, 6 transient + 4 measured, simulated with sensor noise, identified, tuned with
the rig's limits), written to ``benchmarks/.cache/verify-perturb/coeffs.json`` once.  Then
``forcetune.pipeline.verify.verify`` with ``perturb=200`` (the default force multisine:
2 + 16 periods of 8 s; no random-force record), once in this process one rig after the
other (``--serial``) and once on the local process pool (the default), timing the whole
verification and its perturbed-rig step (the part spread over the workers); the two
ensembles are compared bit for bit (a noise seed per rig, not per worker).  Target: the
local default at least 1.8x faster than serial on this 2-core machine.

Run: ``python benchmarks/verify_perturb.py [--perturb 200]`` (load average printed).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from forcetune.excitation import design_multisine
from forcetune.parallel import ExecutorOptions
from forcetune.pipeline.identify import identify
from forcetune.pipeline.tune import design
from forcetune.pipeline.verify import verify
from forcetune.rig import load_rig
from forcetune.simulator import simulate

CACHE = Path(__file__).resolve().parent / ".cache" / "verify-perturb"
RIG = "paper-case1"


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def coefficients() -> Path:
    path = CACHE / "coeffs.json"
    if not path.exists():
        rig = load_rig(RIG)
        ms = design_multisine(
            sample_rate_hz=1024.0, period_s=8.0, band_hz=(0.5, 20.0), periods=4,
            transient_periods=6, seed=0,
        )  # fmt: skip
        model = identify([simulate(rig, ms, seed=1).log]).model
        CACHE.mkdir(parents=True, exist_ok=True)
        design(model, rig=rig).coefficients.save(path)
    return path


def timed(coeffs: Path, n: int, executor: ExecutorOptions):
    marks = {}

    def progress(step: str, event: str) -> None:
        if step == "perturbed" and event in ("start", "done"):
            marks[event] = time.perf_counter()

    t = time.perf_counter()
    result = verify(
        coeffs, RIG, perturb=n, random_period_s=0.0, executor=executor, progress=progress
    )
    return result, time.perf_counter() - t, marks["done"] - marks["start"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--perturb", type=int, default=200, help="perturbed rigs")
    args = parser.parse_args()
    coeffs = coefficients()
    print(f"verify {coeffs} on {RIG}, --perturb {args.perturb} (load average before: {load()})")
    out = {}
    for name, ex in (("serial", ExecutorOptions(backend="serial")), ("local", ExecutorOptions())):
        result, wall, step = timed(coeffs, args.perturb, ex)
        out[name] = (result, wall, step)
        print(
            f"  {name:7} {ex.describe(args.perturb):28} verify {wall:7.1f} s, of which the"
            f" perturbed rigs {step:7.1f} s ({args.perturb / step:.2f} rigs/s); load {load()}"
        )
    (rs, ws, ss), (rl, wl, sl) = out["serial"], out["local"]
    same = json.dumps(rs.summary()["perturb"]) == json.dumps(rl.summary()["perturb"])
    print(
        f"local default vs serial: {ss / sl:.2f}x on the perturbed rigs, {ws / wl:.2f}x on the"
        f" whole verify (target 1.8x); ensembles equal bit for bit: {same};"
        f" {rl.ensemble.to_dict()['passed']} of {args.perturb} rigs pass"
    )


if __name__ == "__main__":
    main()
