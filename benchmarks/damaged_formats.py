"""Damaged RPC III, TDMS and HDF5 files written by forcetune against the damage rule.

For each format (RPC III float and 16-bit, TDMS, HDF5), writes a 3-channel, 3000-sample
log, then reads ``--trials`` copies truncated at a random byte and ``--trials`` copies
with one random bit flipped.  The rule (as ``tests/damage.py`` states it for the other
readers): what ``open_log`` returns is the intact file's values at their instants (a
shorter signal is allowed only with a warning saying so), or a one-line
:class:`~forcetune.errors.InputError`; any other exception, or any other value, is a
violation.  Prints the tally per format and damage.

Run: ``python benchmarks/damaged_formats.py [--trials 400] [--seed 1]``
"""

from __future__ import annotations

import argparse
import random
import tempfile
from pathlib import Path

import numpy as np

from forcetune.errors import InputError
from forcetune.logs import Log, Signal, open_log
from forcetune.logs.formats.rpc3 import write_rpc3
from forcetune.logs.formats.save import save_log

N = 3000
FS = 1000.0


def _files(d: Path, log: Log) -> dict[str, Path]:
    chans = [(k, s.values, s.unit) for k, s in log.signals.items()]
    return {
        "rpc3-float": write_rpc3(d / "a.rsp", chans, FS, pts_per_frame=128),
        "rpc3-int16": write_rpc3(d / "b.rsp", chans, FS, pts_per_frame=128, data_type="int16"),
        "tdms": save_log(log, d / "a.tdms"),
        "hdf5": save_log(log, d / "a.h5"),
    }


def _verdict(path: Path, intact: dict[str, np.ndarray]) -> str:
    try:
        r = open_log(path)
    except InputError as exc:
        return "refused" if "\n" not in str(exc) else "VIOLATION (multi-line error)"
    except Exception as exc:  # any other exception is what is counted
        return f"VIOLATION ({type(exc).__name__})"
    for k, ref in intact.items():
        s = r.signals.get(k)
        if s is None or s.n < ref.size:
            if not r.warnings:
                return "VIOLATION (loss not stated)"
            if s is None:
                continue
        if s.n > ref.size or s.sample_rate_hz != FS:
            return "VIOLATION (other samples)"
        if not np.array_equal(s.values, ref[: s.n]):
            return "VIOLATION (other values)"
    return "read, loss stated" if r.warnings else "read, intact values"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=400)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    spec = [("x_cmd", "m"), ("x_p", "m"), ("f", "N")]
    log = Log({k: Signal(k, rng.standard_normal(N), FS, 0, u) for k, u in spec})
    pick = random.Random(args.seed)
    violations = 0
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        for name, path in _files(d, log).items():
            data = path.read_bytes()
            intact = {k: s.values for k, s in open_log(path).signals.items()}
            for damage in ("truncated", "bit flip"):
                tally: dict[str, int] = {}
                for _ in range(args.trials):
                    if damage == "truncated":
                        bad = data[: pick.randrange(len(data))]
                    else:
                        b = bytearray(data)
                        b[pick.randrange(len(b))] ^= 1 << pick.randrange(8)
                        bad = bytes(b)
                    (d / f"t{path.suffix}").write_bytes(bad)
                    v = _verdict(d / f"t{path.suffix}", intact)
                    tally[v] = tally.get(v, 0) + 1
                    violations += v.startswith("VIOLATION")
                shown = ", ".join(f"{k} {n}" for k, n in sorted(tally.items()))
                print(f"{name:11s} {damage:9s} x{args.trials}: {shown}")
    print(f"violations: {violations}")


if __name__ == "__main__":
    main()
