"""How far double-precision evaluations of a compensator filter are from its exact response.

A robust design's ``G_r`` has poles close to ``z = 1`` (``|z| = 0.9995`` on the
peaking-loop rig): evaluated from its coefficients near DC, the polynomials' values are
far smaller than their terms, so any double-precision evaluation loses digits to
cancellation.  This script designs on the peaking-loop rig (as the README's API example
does, on arrays) and evaluates each filter of the design at a few frequencies three ways,
side by side in one run:

* **forcetune**: :meth:`forcetune.compensator.coefficients.DiscreteTF.frequency_response`
  (Horner in ``z^-1``);
* **python-control**: ``control.frequency_response`` of ``to_control()`` (Horner in
  ``z``);
* **exact**: the same coefficients and the same point ``z^-1 = exp(-j 2 pi f / fs)`` (the
  double nearest it) in exact rational arithmetic (:class:`fractions.Fraction`).

It prints, per filter, the smallest pole distance ``1 - |z|``, and the largest relative
error of forcetune and of python-control against the exact value, and of one against the
other.  The two double-precision evaluations round apart by about what each is off: the
difference is the evaluation's rounding, not a difference between the filters.

Run: ``python benchmarks/filter_conditioning.py [--periods 4] [--starts 40] [--mc-draws N] [--form auto]``
(the defaults are the README example's: ``design_excitation``'s and ``TuneOptions``'s).
"""

from __future__ import annotations

import argparse
from fractions import Fraction

import control
import numpy as np

import forcetune as ft

F_HZ = np.array([0.5, 1.0, 2.0, 5.0, 12.0, 20.0])


def exact_response(num: np.ndarray, den: np.ndarray, zi: complex) -> complex:
    """``num(zi) / den(zi)`` in exact rational arithmetic, rounded once at the end."""
    re, im = Fraction(zi.real), Fraction(zi.imag)

    def horner(c: np.ndarray) -> tuple[Fraction, Fraction]:
        pr, pi = Fraction(0), Fraction(0)
        for a in c[::-1]:
            pr, pi = pr * re - pi * im + Fraction(float(a)), pr * im + pi * re
        return pr, pi

    nr, ni = horner(num)
    dr, di = horner(den)
    d2 = dr * dr + di * di
    return complex(float((nr * dr + ni * di) / d2), float((ni * dr - nr * di) / d2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mc-draws", type=int, default=ft.TuneOptions().mc_draws)
    parser.add_argument("--periods", type=int, default=4)
    parser.add_argument("--starts", type=int, default=40)
    parser.add_argument("--form", default="auto", help="TuneOptions.form")
    args = parser.parse_args()
    exc = ft.design_excitation(band_hz=(0.5, 20.0), peak=0.002, periods=args.periods,
                               starts=args.starts)  # fmt: skip
    run = ft.simulate("peaking-loop", exc, seed=1)
    x = {k: run.log.signal(k).values for k in ("x_cmd", "x_p", "f", "x_st")}
    model = ft.identify(ft.log_from_arrays(1024.0, **x), excitation=exc)
    tuned = ft.tune(model, ft.TuneOptions(mc_draws=args.mc_draws, form=args.form), rig="peaking-loop",
                    force=True)
    c = tuned.coefficients
    print(f"design: {tuned.chosen.name}; frequencies {', '.join(f'{f:g}' for f in F_HZ)} Hz")
    print(f"{'filter':7s} {'order':>5s} {'1-|p| min':>10s} {'forcetune':>10s} {'control':>10s}"
          f" {'ft vs ctl':>10s}")  # fmt: skip
    for name, tf in c.filters().items():
        zi = np.exp(-2j * np.pi * F_HZ / c.sample_rate_hz)
        exact = np.array([exact_response(tf.num, tf.den, z) for z in zi])
        ours = tf.frequency_response(F_HZ)
        theirs = control.frequency_response(tf.to_control(), 2 * np.pi * F_HZ).complex
        gap = 1 - np.abs(tf.poles()).max() if tf.den.size > 1 else float("nan")
        print(
            f"{name:7s} {tf.den.size - 1:5d} {gap:10.2e} {np.max(np.abs(ours / exact - 1)):10.2e}"
            f" {np.max(np.abs(theirs / exact - 1)):10.2e} {np.max(np.abs(theirs / ours - 1)):10.2e}"
        )


if __name__ == "__main__":
    main()
