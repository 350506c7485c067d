"""Error of the fractional-delay elements over the band, side by side with rounding.

For the paper rig's internal delay (5.66 ms = 5.80 samples at 1024 Hz) and the band
0.5-20 Hz, prints for each method and order: the largest magnitude error, phase error
(degrees) and group-delay error (samples) against the ideal ``exp(-j w tau)``, and the
resulting worst-case error of ``|f/f_des|`` of the paper rig's case 1 (the inner-loop
mismatch is amplified by ``|1 + k_lc S|``, about 35, at the structure's resonance).  The
baseline is order 0, the delay rounded to whole samples.

Run: ``python benchmarks/fractional_delay.py [--delay-ms 5.66] [--fs 1024]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import linear_rig as lr

from forcetune.compensator.fractional_delay import METHODS, fractional_delay
from forcetune.compensator.prediction import force_ratio
from forcetune.compensator.predictor import design_compensator
from forcetune.sysid.model import InnerLoopModel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--delay-ms", type=float, default=5.66)
    parser.add_argument("--fs", type=float, default=1024.0)
    args = parser.parse_args()
    fs, tau = args.fs, args.delay_ms * 1e-3
    f = lr.LINES_HZ
    model = lr.identified_model(1)
    il_model = InnerLoopModel("delay", tau, 0.0, 1.0, 0.0, (0.5, 20.0), 0.0)
    s = model.structure.compliance(f)
    # The same rig with an exact delay inside: the reference f/f_des of each design is the
    # one with an ideal delay element, so the difference is the element's alone.
    il_rig = np.exp(-2j * np.pi * f * tau)
    header = (
        f"{'method':9s} {'order':>5s} {'n+d_f':>11s} {'|mag| err':>10s} {'phase deg':>10s}"
        f" {'gd samples':>10s} {'|f/f_des| effect':>16s}"
    )
    print(f"delay {args.delay_ms:g} ms = {tau * fs:.4f} samples at {fs:g} Hz, band 0.5-20 Hz")
    print(header)
    print("-" * len(header))
    for method in METHODS:
        for order in range(6):
            fd = fractional_delay(tau * fs, method, order)
            e = fd.error(f, fs)
            d = design_compensator(
                model.structure,
                lr.K_LC,
                il_model,
                fs,
                form="smith",
                delay_method=method,
                delay_order=order,
            )
            g_r, g_y = d.response(f)
            c_r, c_y = d.continuous_response(f, warp=True)
            effect = np.max(
                np.abs(
                    np.abs(force_ratio(g_r, g_y, s, lr.K_LC, il_rig))
                    - np.abs(force_ratio(c_r, c_y, s, lr.K_LC, il_rig))
                )
            )
            split = f"{fd.integer_samples}+{fd.element_delay_samples:.3f}"
            print(
                f"{method:9s} {fd.order:5d} {split:>11s} {e['magnitude_error_max']:10.2e}"
                f" {e['phase_error_max_deg']:10.2e} {e['group_delay_error_max_samples']:10.2e}"
                f" {effect:16.2e}"
            )


if __name__ == "__main__":
    main()
