"""Reading per-sample logs of other loggers: forcetune's readers against the official path.

Writes (once, cached in ``benchmarks/.cache/``) a 10-minute, 6-channel, 2 kHz log with one
message per sample (1.2 M messages) in JSON (``mcap``'s Writer) and in protobuf
(``mcap-protobuf-support``), plus the same data in forcetune's block layout; then prints,
in one run:

- the baseline: ``mcap``'s ``iter_decoded_messages`` (JSON: ``json.loads``; protobuf:
  ``mcap-protobuf-support``'s decoder) with the six values and the stamp appended to
  lists, into numpy;
- ``forcetune.logs.open_log`` with the channel map (SHA-256, CRC checks, time-base fit
  and gap detection included), best of ``--repeat``, and its peak Python heap
  (tracemalloc: numpy arrays included) against the size of the decoded arrays;
- the block layout read (``open_log`` -> ``read_log``) of the same data.

Both readers' numbers are checked equal.  Targets (issue 4): per-sample <= 3 s each (>= 7x
the baseline), peak memory < 3x the decoded arrays, block layout <= 0.3 s.

Run: ``python benchmarks/read_logs.py [--minutes 10] [--repeat 3] [--no-baseline]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import foreignsynth as fs

from forcetune.logs import open_log, write_log
from forcetune.logs.channel_map import parse_channel_map

CACHE = Path(__file__).resolve().parent / ".cache"
FIELDS = [
    ("position", 0),
    ("position", 1),
    ("position", 2),
    ("load", "force"),
    ("valve", None),
    ("dp_raw", None),
]


def baseline(path: Path, enc: str) -> dict[str, np.ndarray]:
    from mcap.decoder import DecoderFactory
    from mcap.reader import make_reader

    if enc == "json":

        class Json(DecoderFactory):
            def decoder_for(self, message_encoding, schema):
                return json.loads if message_encoding == "json" else None

        factory = Json()
    else:
        from mcap_protobuf.decoder import DecoderFactory as PbFactory

        factory = PbFactory()
    cols = [[] for _ in range(7)]
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[factory])
        for _, _, _, d in reader.iter_decoded_messages():
            if enc == "json":
                cols[0].append(d["position"][0])
                cols[1].append(d["position"][1])
                cols[2].append(d["position"][2])
                cols[3].append(d["load"]["force"])
                cols[4].append(d["valve"])
                cols[5].append(d["dp_raw"])
                s = d["header"]["stamp"]
                cols[6].append(s["sec"] * 1_000_000_000 + s["nanosec"])
            else:
                cols[0].append(d.position[0])
                cols[1].append(d.position[1])
                cols[2].append(d.position[2])
                cols[3].append(d.load.force)
                cols[4].append(d.valve)
                cols[5].append(d.dp_raw)
                cols[6].append(d.header.stamp.seconds * 1_000_000_000 + d.header.stamp.nanos)
    return {"x_p": np.array(cols[1]), "stamps": np.array(cols[6], dtype=np.int64)}


def timed(fn, n):
    best, out = float("inf"), None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def peak(fn):
    tracemalloc.start()
    fn()
    _, top = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return top


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-baseline", action="store_true")
    args = ap.parse_args()
    CACHE.mkdir(exist_ok=True)
    log = fs.rig_log(args.minutes * 60.0, 2000.0)
    n = log.signals["f"].n
    cmap = parse_channel_map(tomllib.loads(fs.CHANNEL_MAP), "map")
    decoded_mb = (6 * n * 8 + n * 8) / 1e6  # six float64 signals + their stamps
    print(
        f"{args.minutes:g} min, 6 channels, 2 kHz: {n} messages; decoded arrays {decoded_mb:.1f} MB"
    )
    head = f"{'layout':10s} {'file_MB':>7s} {'baseline_s':>10s} {'forcetune_s':>11s} {'target_s':>8s} {'speedup':>7s} {'peak_MB':>7s} {'peak/arrays':>11s}"
    print(head)
    print("-" * len(head))
    for enc, writer in (("json", fs.write_json), ("protobuf", fs.write_protobuf)):
        path = CACHE / f"per-sample-{enc}-{args.minutes:g}min.mcap"
        if not path.exists():
            writer(path.with_suffix(".tmp"), log)
            path.with_suffix(".tmp").rename(path)
        open_log(path, cmap)  # warm the page cache
        best, back = timed(lambda p=path: open_log(p, cmap), args.repeat)
        top = peak(lambda p=path: open_log(p, cmap)) / 1e6
        for k in ("x_cmd", "x_p", "x_st", "f", "u", "dp"):
            assert np.array_equal(back.signals[k].values, fs.expected(log, k)), k
        base = float("nan")
        if not args.no_baseline:
            base, ref = timed(lambda p=path, e=enc: baseline(p, e), 1)
            assert np.array_equal(ref["x_p"] * 0.001, back.signals["x_p"].values)
            assert np.array_equal(ref["stamps"], back.signals["x_p"].timestamps_ns)
        print(
            f"{enc:10s} {path.stat().st_size / 1e6:7.1f} {base:10.2f} {best:11.3f} {3.0:8.2f}"
            f" {base / best:6.1f}x {top:7.1f} {top / decoded_mb:10.2f}x"
        )
    block = CACHE / f"block-{args.minutes:g}min.mcap"
    if not block.exists():
        write_log(log, block)
    open_log(block)
    best, back = timed(lambda: open_log(block), max(args.repeat, 5))
    assert np.array_equal(back.signals["f"].values, log.signals["f"].values)
    print(f"{'block':10s} {block.stat().st_size / 1e6:7.1f} {'':>10s} {best:11.3f} {0.3:8.2f}")


if __name__ == "__main__":
    main()
