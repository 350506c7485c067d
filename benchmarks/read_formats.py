"""Reading the lab's own formats with ``open_log``: RPC III, TDMS and HDF5 against the
0.5 s target.

Writes a synthetic 10-minute, 6-channel, 1024 Hz log (``tests/logsynth.py``) as RPC III
(``FLOATING_POINT`` and ``SHORT_INTEGER``), TDMS and HDF5 to a temporary folder, reads each
once to warm the page cache, then times ``open_log`` (best and median of ``--repeat``
runs; SHA-256 of the file, unit checks and NaN scan included) and checks the values:
bit-identical for TDMS and HDF5 (float64), equal to the float32 of each value for RPC III
float, within half a step (``SCALE / 2``) for RPC III 16-bit.  If the ``rpc3-file``
package is importable (it is not a dependency), the RPC III files are also read with it
and compared, as an independent reader of the format.

Run: ``python benchmarks/read_formats.py [--minutes 10] [--fs 1024] [--repeat 7]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from logsynth import synthetic_log

from forcetune.logs import open_log
from forcetune.logs.formats.rpc3 import INT_FULL_SCALE, write_log_rpc3
from forcetune.logs.formats.save import save_log

TARGET_S = 0.5


def _check(name: str, log, back) -> str:
    worst = 0.0
    for k, s in log.signals.items():
        v = back.signals[k].values
        if name == "rpc3-float":
            ok = np.array_equal(v, s.values.astype(np.float32).astype(np.float64))
        elif name == "rpc3-int16":
            lsb = np.max(np.abs(s.values)) / INT_FULL_SCALE
            worst = max(worst, float(np.max(np.abs(v - s.values)) / lsb))
            ok = worst <= 0.5 * (1 + 1e-9)
        else:
            ok = v.tobytes() == s.values.tobytes()
        if not ok or back.signals[k].sample_rate_hz != s.sample_rate_hz:
            raise SystemExit(f"{name}: {k} differs from what was written")
    if name == "rpc3-int16":
        return f"within {worst:.3f} LSB"
    return "float32-exact" if name == "rpc3-float" else "bit-identical"


def _independent(path: Path, back) -> str:
    try:
        import rpc3
    except ImportError:
        return ""
    chans, _ = rpc3.read(str(path))
    worst = max(
        float(np.max(np.abs(c.data - back.signals[c.name].values)) / np.max(np.abs(c.data)))
        for c in chans
    )
    return f"; rpc3-file reads the same (max rel diff {worst:.1e})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--fs", type=float, default=1024.0)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    log = synthetic_log(args.minutes * 60, args.fs)
    n = next(iter(log.signals.values())).n
    print(f"{len(log.signals)} channels x {n} samples ({args.minutes:g} min at {args.fs:g} Hz)")
    with tempfile.TemporaryDirectory() as d:
        files = {
            "rpc3-float": write_log_rpc3(log, Path(d) / "run.rsp"),
            "rpc3-int16": write_log_rpc3(log, Path(d) / "run16.rsp", data_type="int16"),
            "tdms": save_log(log, Path(d) / "run.tdms"),
            "hdf5": save_log(log, Path(d) / "run.h5"),
        }
        worst = 0.0
        for name, path in files.items():
            back = open_log(path)  # warm the page cache
            times = []
            for _ in range(args.repeat):
                t = time.perf_counter()
                back = open_log(path)
                times.append(time.perf_counter() - t)
            verdict = _check(name, log, back)
            extra = _independent(path, back) if name.startswith("rpc3") else ""
            best, med = min(times), statistics.median(times)
            worst = max(worst, med)
            size = path.stat().st_size / 1e6
            print(
                f"{name:11s} {size:6.1f} MB  open_log best {best:.3f} s, median {med:.3f} s"
                f"  ({verdict}{extra})"
            )
    print(f"target {TARGET_S} s: {'met' if worst < TARGET_S else 'NOT met'} (worst median {worst:.3f} s)")


if __name__ == "__main__":
    main()
