"""Reading forcetune's own MCAP logs back into numpy: ``read_log`` against the 0.3 s target
and against the official Python path (``mcap``'s ``iter_decoded_messages`` with
``mcap-protobuf-support``).

For each rate, writes a synthetic 10-minute, 6-channel log (0.5 s blocks, zstd chunks)
to a temporary folder, reads it once to warm the page cache, then times ``read_log``
(best and median of ``--repeat`` runs; SHA-256, CRC checks and gap detection included)
and the baseline (best of ``--baseline-repeat``), checks both give identical arrays, and
prints the figures side by side.

Run: ``python benchmarks/read_native.py [--minutes 10] [--rates 1024 2048] [--repeat 7]``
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

from forcetune.logs import read_log, write_log

TARGET_S = 0.3


def baseline(path: Path) -> dict[str, np.ndarray]:
    """The official Python path: every message decoded to a protobuf object."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    pieces: dict[str, list[np.ndarray]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        topics = [
            c.topic
            for c in reader.get_summary().channels.values()
            if c.message_encoding == "protobuf"
        ]
        for _, channel, _, block in reader.iter_decoded_messages(topics=topics):
            pieces.setdefault(channel.topic, []).append(np.array(block.values))
    return {t.removeprefix("/rig/"): np.concatenate(p) for t, p in pieces.items()}


def best_of(fn, n: int) -> tuple[float, float, object]:
    times, result = [], None
    for _ in range(n):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--rates", type=float, nargs="+", default=[1024.0, 2048.0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--baseline-repeat", type=int, default=2)
    args = parser.parse_args()

    header = (
        f"{'rate_hz':>7s} {'samples':>9s} {'file_MB':>7s} {'messages':>8s}"
        f" {'read_log_best_s':>15s} {'median_s':>8s} {'target_s':>8s}"
        f" {'mcap+protobuf_s':>15s} {'speedup':>7s}"
    )
    print(f"{args.minutes:g}-minute, 6-channel logs, 0.5 s blocks")
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory() as tmp:
        for fs in args.rates:
            log = synthetic_log(args.minutes * 60.0, fs)
            path = write_log(log, Path(tmp) / f"log-{fs:g}.mcap")
            back = read_log(path)  # warm the page cache
            best, median, back = best_of(lambda p=path: read_log(p), args.repeat)
            base, _, ref = best_of(lambda p=path: baseline(p), args.baseline_repeat)
            for name, sig in log.signals.items():
                assert np.array_equal(back.signals[name].values, sig.values)
                assert np.array_equal(ref[name], sig.values)
            n = next(iter(log.signals.values())).n
            messages = sum(-(-s.n // round(0.5 * fs)) for s in log.signals.values())
            print(
                f"{fs:7g} {n:9d} {path.stat().st_size / 1e6:7.1f} {messages:8d}"
                f" {best:15.3f} {median:8.3f} {TARGET_S:8.2f} {base:15.3f} {base / best:6.1f}x"
            )
            path.unlink()


if __name__ == "__main__":
    main()
