"""``identify`` on logs cut at random bytes: refusals, and how far accepted models are.

For ``paper-case1`` and ``paper-case2`` (seeds 0..S-1), a position run of the reference
multisine (0.5-20 Hz, 8 s period, 1 transient + 4 measured periods, 2 s fades) is written
as forcetune's native MCAP (64 kB chunks) and as a controller CSV export (';', mm and kN,
read through a channel map), identified intact, then cut at N random places per kind:
the native log at any byte, the CSV after a whole line (``head -n``) and at any byte.
Each cut is read (``open_log``) and identified with the excitation given (the native
log's attachment may be lost with its end) and counted as refused (one-line InputError,
by reason) or accepted; for accepted models the largest ``|p - p_intact| / std`` over
``tau_s, m_st, c_st, k_st, k_lc`` is printed with the model's own standard deviations
(the claim it makes; the test's criterion is 3) and with the intact model's, and, for
models from fewer periods than the intact log's (a subset of its data), the difference in
units of its own standard deviation ``sqrt(std^2 - std_intact^2)``, which honest
standard deviations make standard normal (for the parameters whose standard deviation
grows as periods are dropped: not ``tau_s``, whose standard deviation is the pure delay's
misfit, scaled by ``sqrt(chi2)``).

Run: ``python benchmarks/identify_truncated.py [--cuts 20] [--seeds 10]`` (cuts per seed and kind).
"""

from __future__ import annotations

import argparse
import collections
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import damage

from forcetune.errors import InputError
from forcetune.excitation import design_multisine
from forcetune.logs import open_log, write_log
from forcetune.pipeline.identify import identify
from forcetune.rig import load_rig
from forcetune.simulator import simulate


def reason(message: str) -> str:
    """A refusal's kind: its message without file names and numbers."""
    text = message.split(": ", 1)[-1]
    return re.sub(r"[-+]?\d[\d.e+-]*", "#", text)[:70]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cuts", type=int, default=20, help="random cuts per log and kind")
    ap.add_argument("--seeds", type=int, default=10, help="simulated runs per rig")
    args = ap.parse_args()
    ms = design_multisine(
        period_s=8.0, band_hz=(0.5, 20.0), periods=4, fade_s=2.0, phase_method="schroeder"
    )
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "map.toml").write_text(damage.CONTROLLER_MAP)
        for rig_name in ("paper-case1", "paper-case2"):
            rig = load_rig(rig_name)
            for cut in ("mcap", "csv-lines", "csv-bytes"):
                fmt = cut.split("-")[0]
                refused: collections.Counter[str] = collections.Counter()
                z_own, z_intact, z_nested, periods = [], [], [], collections.Counter()
                n_cuts, t_id = 0, 0.0
                for seed in range(args.seeds):
                    log = simulate(rig, ms, seed=seed).log
                    if fmt == "mcap":
                        blob = write_log(log, d / "intact.mcap", chunk_size=1 << 16, force=True)
                        blob = blob.read_bytes()
                    else:
                        blob = damage.controller_csv(log)
                    cmap = d / "map.toml" if fmt == "csv" else None
                    path = d / f"cut.{fmt}"
                    path.write_bytes(blob)
                    p0, s0 = damage.parameter_arrays(
                        identify([open_log(path, cmap)], excitation=ms, dynamic=False).model
                    )
                    for keep in rng.integers(0, len(blob) + 1, size=args.cuts):
                        if cut == "csv-lines":  # `head -n`: whole lines
                            keep = blob.rfind(b"\n", 0, keep) + 1
                        path.write_bytes(blob[:keep])
                        t0 = time.perf_counter()
                        try:
                            m = identify([open_log(path, cmap)], excitation=ms, dynamic=False).model
                        except InputError as exc:
                            refused[reason(str(exc))] += 1
                            continue
                        finally:
                            t_id += time.perf_counter() - t0
                            n_cuts += 1
                        p, s = damage.parameter_arrays(m)
                        z_own.append(np.max(np.abs(p - p0) / s))
                        z_intact.append(np.max(np.abs(p - p0) / s0))
                        # Nested (a subset of the intact data): where the std is the
                        # noise's (it grows as periods are dropped; tau's is the pure
                        # delay's misfit and does not), the difference has std
                        # sqrt(std^2 - std_intact^2).
                        grew = s > 1.05 * s0
                        if m.provenance["periods"][0] < ms.periods and grew.any():
                            z_nested += list((p - p0)[grew] / np.sqrt(s**2 - s0**2)[grew])
                        periods[m.provenance["periods"][0]] += 1
                n_ok = len(z_own)
                print(
                    f"{rig_name} {cut}: {n_cuts} cuts, {n_ok} models"
                    f" (periods used: {dict(sorted(periods.items()))}), {n_cuts - n_ok} refused;"
                    f" {1e3 * t_id / max(n_cuts, 1):.0f} ms per read + identify"
                )
                if n_ok:
                    print(
                        f"  max |p - p_intact| / std: {max(z_own):.2f} (own std),"
                        f" {max(z_intact):.2f} (intact model's std); models beyond 3 own std:"
                        f" {sum(z > 3 for z in z_own)}"
                    )
                if z_nested:
                    zn = np.abs(np.array(z_nested))
                    print(
                        f"  nested (p - p_intact) / sqrt(std^2 - std_intact^2) (honest std: N(0, 1)):"
                        f" RMS {np.sqrt(np.mean(zn**2)):.2f}, beyond 3 in {100 * np.mean(zn > 3):.2f} %"
                        f" of {zn.size} values (N(0, 1): 0.27 %)"
                    )
                for why, count in refused.most_common(6):
                    print(f"  refused {count:4d}: {why}")


if __name__ == "__main__":
    main()
