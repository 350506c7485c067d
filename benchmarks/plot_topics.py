"""Cost of the per-sample plot topics (Foxglove / PlotJuggler) on a 10-minute log.

A 10-minute, 6-channel, 1024 Hz simulated run (paper-case2) is written without plot
topics and with them at ``plot_decimate`` 1, 4 and 16; printed: write time, file size,
plot messages, forcetune's read-back of the block topics (values checked bit-identical),
and the per-sample reader's read of ``/plot/signals`` through a channel map.

Run: ``python benchmarks/plot_topics.py``.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from forcetune import simulator
from forcetune.excitation import design_multisine
from forcetune.logs import open_log, write_log
from forcetune.logs.mcap.plot_topics import plot_channel_map
from forcetune.rig import load_rig


def main() -> None:
    ms = design_multisine(
        sample_rate_hz=1024.0, period_s=60.0, band_hz=(0.5, 20.0), periods=9,
        transient_periods=1, phase_method="schroeder", kind="position", peak=2e-3,
    )  # fmt: skip
    log = simulator.simulate(load_rig("paper-case2"), ms, seed=3).log
    n = log.signals["x_p"].n
    print(f"{len(log.signals)} signals x {n} samples ({n / 1024:.0f} s at 1024 Hz)")
    with tempfile.TemporaryDirectory() as tmp:
        mp = Path(tmp) / "map.toml"
        mp.write_text(plot_channel_map({"x_p": "m", "f": "N"}))
        for dec in (None, 16, 4, 1):
            p = Path(tmp) / f"log-{dec}.mcap"
            t = time.perf_counter()
            write_log(log, p, plot_decimate=dec)
            w = time.perf_counter() - t
            t = time.perf_counter()
            back = open_log(p)
            r = time.perf_counter() - t
            same = all(
                np.array_equal(back.signals[k].values, log.signals[k].values) for k in log.signals
            )
            line = (
                f"plot_decimate {dec!s:>4}: write {w:6.2f} s, {os.path.getsize(p) / 1e6:6.1f} MB,"
                f" forcetune read {r:5.2f} s (bit-identical: {same})"
            )
            if dec is not None:
                t = time.perf_counter()
                ps = open_log(p, mp)
                rp = time.perf_counter() - t
                ok = np.array_equal(ps.signals["x_p"].values, log.signals["x_p"].values[::dec])
                line += f", {-(-n // dec)} plot messages read back by map in {rp:5.2f} s ({ok})"
            print(line)


if __name__ == "__main__":
    main()
