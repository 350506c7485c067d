"""Size and time of the report of a demo-sized test (issues 7 and 14: under 5 MB).

For each bundled rig: a position multisine (8 s period, 157 lines 0.5-20 Hz, 1 + 4
periods) is simulated and identified, the compensator tuned, and the four force runs of a
verify (compensated and C2 = 1, a force multisine of the same grid and a minute of random
force) simulated into a ``forcetune.verify/1`` file (``tests/reportchain.py`` builds it).
The report of the position log + model + coefficients + verify is then written, and its
size printed next to the target, with the share of each section and of the page's parts:
the static SVG figures (print), the interactive charts' data (every time-history sample)
and the scripts (uPlot and charts.js).  The open time in headless Chromium is measured by
``tests/test_report_browser.py`` (it needs the browser and playwright-core).

    python benchmarks/report_size.py [--random-s 60] [--pdf]
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from reportchain import build_chain

from forcetune.pipeline.report import report

TARGET_BYTES = 5e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--random-s", type=float, default=60.0, help="random-force run length, s")
    ap.add_argument("--pdf", action="store_true", help="also print the PDF (needs Chromium)")
    args = ap.parse_args()
    print(f"{'rig':<12} {'size (MB)':>10} {'target':>7} {'figures':>8} {'report (s)':>11}"
          f" {'pdf (MB)':>9}  {'svg / data / scripts (MB)':>26}  largest sections")  # fmt: skip
    for rig in ("paper-case1", "paper-case2"):
        with tempfile.TemporaryDirectory() as tmp:
            c = build_chain(Path(tmp), rig, period_s=8.0, periods=4, random_s=args.random_s)
            t0 = time.perf_counter()
            r = report([c.position], out=Path(tmp) / "report.html", model=c.model,
                       coefficients=c.coeffs, verify=c.verify, pdf=args.pdf)  # fmt: skip
            wall = time.perf_counter() - t0
            text = r.path.read_text()
            sizes = {
                m.group(1): len(m.group(0))
                for m in re.finditer(r'<section id="([^"]+)".*?</section>', text, flags=re.S)
            }
            top = sorted(sizes.items(), key=lambda kv: -kv[1])[:3]
            pdf = f"{r.pdf.stat().st_size / 1e6:9.2f}" if r.pdf else f"{'-':>9}"
            parts = " / ".join(
                f"{r.parts[k] / 1e6:.2f}" for k in ("static_svg", "chart_data", "scripts")
            )
            print(
                f"{rig:<12} {r.size_bytes / 1e6:10.2f} {TARGET_BYTES / 1e6:7.0f} {r.figures:8d}"
                f" {wall:11.2f} {pdf}  {parts:>26}  "
                + ", ".join(f"{k} {v / 1e6:.2f} MB" for k, v in top)
            )


if __name__ == "__main__":
    main()
