"""Drifts that make the rig's own position loop unstable, and the drift on the simulator's rig.

The RTHS benchmark's transfer system has an oil column at 68.6 Hz close to its inner
loop's crossover: with two inner samples less transport delay it goes unstable with no
outer loop at all.  tune must count such rigs apart (no compensator is at fault) rather
than refuse a design for them, and the check it uses (the identified inner-loop model
changed inside its loop) must agree with the simulator's own rig where the simulator is
clear.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from forcetune.compensator.drift import DriftRanges
from forcetune.compensator.robustness import MonteCarlo
from forcetune.compensator.stability import inner_loop_stays_stable
from forcetune.errors import InputError
from forcetune.rig import load_rig
from forcetune.simulator.inner_loop import lifted_loop
from forcetune.sysid.model import InnerLoopModel
from forcetune.verify.perturb import DEFAULT_RANGES, parse_ranges, perturbed_rigs

#: A delay-rational model identify fitted to a simulated position log of the
#: rths-benchmark rig (chi2 1.19 against the measurement's own noise): a lag at 7.5 Hz, the
#: oil column's pair at 68.4 Hz (zeta 0.0063, beyond the band, as the measured loop peaks
#: there), the structure's load pair at 4.59 Hz.
RTHS_INNER_LOOP = InnerLoopModel(
    kind="delay-rational",
    tau_s=0.0046359076275228,
    tau_std_s=6.35e-06,
    gain=0.999772270938076,
    gain_std=1.14e-05,
    band_hz=(0.5, 20.0),
    residual=1.6e-4,
    num=(0.001202127150465324, 0.0012112974886425473, 1.0),
    den=(
        1.3833600434318434e-10,
        7.398002101207795e-09,
        2.5701749245895713e-05,
        0.001234036286657373,
        0.022467171658975237,
        1.0,
    ),
)
OUTER_HZ, INNER_HZ, VALVE_HZ = 1024.0, 4096.0, 190.0
SAMPLE = 1.0 / INNER_HZ


def _own_loop_stable(rig) -> bool:
    return bool(np.max(np.abs(np.linalg.eigvals(lifted_loop(rig).a))) < 1.0)


def test_less_delay_destabilises_the_benchmark_rig_by_itself_and_the_model_says_so():
    rig = load_rig("rths-benchmark")
    ctl = rig.controller
    shifted = {
        d: dataclasses.replace(
            rig, controller=dataclasses.replace(ctl, transport_delay_samples=13 + d)
        )
        for d in (-3, 0, 2)
    }
    # The simulator's own rig: three samples less delay is unstable, the nominal and two
    # samples more are stable.
    assert not _own_loop_stable(shifted[-3])
    assert _own_loop_stable(shifted[0]) and _own_loop_stable(shifted[2])
    # The identified model changed inside its loop agrees, whatever the valve and gain do
    # within twice tune's ranges.
    less = [(dv, -3 * SAMPLE, g) for dv in (-0.2, 0.0, 0.2) for g in (-0.06, 0.06)]
    more = [(dv, 2 * SAMPLE, g) for dv in (-0.2, 0.0, 0.2) for g in (-0.06, 0.06)]
    nominal = [(0.0, 0.0, 0.0), (0.2, 0.0, 0.06), (-0.2, 0.0, -0.06)]
    check = lambda ch: inner_loop_stays_stable(RTHS_INNER_LOOP, OUTER_HZ, VALVE_HZ, np.array(ch))  # noqa: E731
    assert not np.any(check(less))
    assert np.all(check(more)) and np.all(check(nominal))


def _monte_carlo(robust_ratio, rig_unstable) -> MonteCarlo:
    n = len(robust_ratio)
    z = np.zeros(n)
    return MonteCarlo(
        draws=n, seed=0, rejected=0, error_max=z, magnitude_min=z + 1, magnitude_max=z + 1,
        phase_error_max_deg=z, spec_ratio=z, magnitude_band=np.ones((2, 3)),
        phase_band_deg=np.zeros((2, 3)), stable_fraction=1.0, drift=DriftRanges(),
        robust_ratio=np.asarray(robust_ratio, dtype=float),
        rig_unstable=np.asarray(rig_unstable, dtype=bool),
    )  # fmt: skip


def test_rigs_unstable_by_themselves_are_left_out_of_the_fraction_within_the_robust_spec():
    mc = _monte_carlo([0.5, 2.0, np.nan, np.nan, 0.9], [False, False, True, True, False])
    assert mc.within_fraction == pytest.approx(2 / 3)
    assert mc.rig_unstable_count == 2
    assert mc.to_dict()["rig_unstable_draws"] == 2
    # Without any such rig every draw counts (an unstable draw's ratio is infinite).
    assert _monte_carlo([0.5, np.inf], [False, False]).within_fraction == 0.5


def test_perturbed_rigs_cover_the_loop_gain_and_whole_samples_of_delay():
    rig = load_rig("rths-benchmark")
    plain = perturbed_rigs(rig, 20, seed=3)
    drifted = perturbed_rigs(
        rig, 20, seed=3, ranges={"loop_gain": 0.06, "transport_delay_samples": 2}
    )
    shifts, gains = set(), []
    for a, b in zip(plain, drifted, strict=True):
        # The other parameters are drawn as before: the same rigs but for the controller.
        assert {k: b.factors[k] for k in a.factors} == a.factors
        assert b.rig.structure == a.rig.structure and b.rig.servovalve == a.rig.servovalve
        shift = b.rig.controller.transport_delay_samples - rig.controller.transport_delay_samples
        assert shift == b.factors["transport_delay_samples"] and abs(shift) <= 2
        gain = b.rig.controller.kp / rig.controller.kp
        assert gain == pytest.approx(b.factors["loop_gain"]) and abs(gain - 1) <= 0.06
        shifts.add(shift)
        gains.append(gain)
    assert shifts == {-2, -1, 0, 1, 2}
    assert min(gains) < 0.98 and max(gains) > 1.02
    # Not asked, not varied (verify --perturb keeps its defaults).
    assert all(p.rig.controller == rig.controller for p in plain)
    assert set(DEFAULT_RANGES) <= set(parse_ranges(None))


@pytest.mark.parametrize(
    "item, message",
    [
        ("transport_delay_samples=100", "between 0 and 64 inner samples"),
        ("transport_delay_samples=-1", "between 0 and 64 inner samples"),
        ("loop_gain=1.5", "fraction in [0, 1)"),
    ],
)
def test_controller_perturbation_ranges_are_checked(item, message):
    with pytest.raises(InputError, match=message.replace("[", r"\[").replace(")", r"\)")):
        parse_ranges([item])
