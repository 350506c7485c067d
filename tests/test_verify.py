"""forcetune verify: closed-loop force tests on the simulator, judged against a spec.

The coefficient files come from ``tune``'s predictive form on the paper rig's true structure
and the simulator's own inner-loop FRF (what a noise-free identification would give,
``tests/designs.py``): known good (within about 0.8 % of the simulator's exact linear
response over 0.5-20 Hz) and detuned by a 10 % wrong internal delay (physics.md: 5 % already
gives +23 % at 3 Hz in case 1); and the robust design with force feedback on case 1
(``forcetune.coefficients/2``: the simulator feeds the measured force to G_f).
Tests run short force tests (4 s periods, 2 + 4 of them, an 8 s random record) to stay fast.
"""

from __future__ import annotations

import dataclasses
import functools
import json

import designs
import linear_rig as lr
import numpy as np
import pytest

from forcetune.compensator import c2_one, load_coefficients
from forcetune.compensator.prediction import Spec
from forcetune.errors import InputError
from forcetune.excitation import design_multisine
from forcetune.fileio import jsonable
from forcetune.logs import read_log
from forcetune.parallel import ExecutorOptions
from forcetune.pipeline.verify import verify
from forcetune.simulator import force_frf, simulate
from forcetune.sysid.model import FRF
from forcetune.verify.perturb import perturbed_rigs
from forcetune.verify.plan import LimitUse, plan_force
from forcetune.verify.result import LOG_FILES
from forcetune.verify.tracking import tracking_indices

SHORT = {"period_s": 4.0, "periods": 4, "transient_periods": 2, "random_period_s": 8.0}
SHORT_CLI = ["--period", "4", "--periods", "4", "--transient-periods", "2", "--random-period", "8"]
TOP_KEYS = ("pass", "band_hz", "magnitude_min", "magnitude_max", "phase_error_max_deg",
            "nrms_error", "peak_error", "delay_ms")  # fmt: skip


#: The robust design with force feedback (case 1), by its name in the parameters.
FORCE_FEEDBACK = "1-force-feedback"


@functools.cache
def coefficients(case: int | str, detuned: bool = False):
    if case == FORCE_FEEDBACK:
        return designs.robust(1).coefficients
    if not detuned:
        return designs.classic(case).coefficients
    plain = designs.classic(case, equalise="off")
    wrong = 1.1 * plain.chosen.classic.design.internal_delay_s
    return designs.classic(case, internal_delay_s=wrong).coefficients


def rig_of(case: int | str):
    return lr.rig(1 if case == FORCE_FEEDBACK else case)


@functools.cache
def verified(case: int | str):
    return verify(coefficients(case), rig_of(case), **SHORT)


@pytest.fixture
def coeff_file(tmp_path):
    def make(case: int, detuned: bool = False, name: str = "coeffs.json"):
        return coefficients(case, detuned).save(tmp_path / name)

    return make


# -- the verdict -----------------------------------------------------------------------
@pytest.mark.parametrize("case", [1, 2, FORCE_FEEDBACK])
def test_known_good_coefficients_pass(case):
    v = verified(case)
    assert v.passed and v.compensated.conclusive and v.reasons() == []
    s = v.summary()
    assert s["pass"] is True and s["band_hz"] == [0.5, 20.0]
    assert s["spec"]["designed_delay_s"] == coefficients(case).delay["designed_delay_s"]
    assert s["spec"]["designed_delay_source"] == "coefficient file"
    # The spec (+-2 %, +-3 deg) holds on the measured lines ...
    assert 0.98 <= s["magnitude_min"] <= s["magnitude_max"] <= 1.02
    assert s["phase_error_max_deg"] <= 3.0
    # ... and the measurement is the simulator's exact linear response plus noise: the
    # largest deviation over 79 lines of complex Gaussian noise is ~2 of its standard
    # deviation; 6 leaves room for the noisy std estimate (3 degrees of freedom) while a
    # wrong line, scale or delay would be off by far more.
    frf = v.compensated.multisine.frf
    exact = force_frf(v.rig, coefficients(case), frf.f_hz)["f"]
    assert np.max(np.abs(frf.h - exact)) < 6 * np.median(frf.std)
    assert s["limit_events"] == 0 and s["baseline"]["limit_events"] == 0


@pytest.mark.parametrize(("case", "spec", "worst"), [(1, None, 0.3), (2, Spec(0.01, 2.0), 0.012)])
def test_detuned_coefficients_fail(case, spec, worst):
    """A 10 % internal-delay error: +63 % at the resonance in case 1, +1.6 % in case 2 (ten
    times less sensitive, physics.md), judged against each case's target spec."""
    v = verify(coefficients(case, detuned=True), lr.rig(case), spec=spec, **SHORT)
    assert not v.passed and v.compensated.conclusive
    assert "outside the spec" in v.reasons()[0]
    assert v.summary()["magnitude_error_max"] > worst
    assert v.summary()["magnitude_max_hz"] == 3.0


def test_an_unstable_compensator_fails_even_when_a_short_test_tracks():
    """The paper's Smith predictor (Fig. 12) on case 1: G_r holds the lightly damped
    structure's poles and, discretised, a pair lands just outside the unit circle (radius
    1.0006 at 3.9 Hz).  The force hardly shows it in a short test (the loop's zeros nearly
    cancel it); the command and the stroke grow in a longer one (benchmarks/tune.py).  The
    verdict does not depend on the test being long enough to see it."""
    smith = designs.classic(1, form="smith").coefficients
    v = verify(smith, lr.rig(1), **SHORT)
    assert not v.passed and v.reasons()[0].startswith("G_r itself is unstable")
    assert v.exact["stable"] is False and v.exact["max_pole_radius"] > 1.0


def test_an_unstable_loop_trips_the_interlock(cli, tmp_path):
    """x_st fed back with gain 5: 5 k_lc / (k_lc + k_st) = 2.1 > 1 at low frequency."""
    c = c2_one(lr.K_LC, 1024.0)
    d = c.to_dict()
    d["G_y"]["num"] = [5.0]
    (tmp_path / "unstable.json").write_text(json.dumps(d))
    r = cli("verify", tmp_path / "unstable.json", "--rig", "paper-case2", "--json", *SHORT_CLI)
    assert r.code == 1, r.err
    out = r.json()
    assert out["pass"] is False and out["exact_linear"]["stable"] is False
    assert "closed force loop on rig paper-case2 is unstable" in out["failures"][0]
    assert any("stroke interlock" in f for f in out["failures"])


def test_a_tighter_spec_turns_a_pass_into_a_fail():
    v = verify(coefficients(2), lr.rig(2), spec=Spec(0.002, 0.2), **SHORT)
    assert not v.passed and v.summary()["spec"]["magnitude_tolerance"] == 0.002


@pytest.mark.parametrize(("case", "anchor"), [(1, 0.2007), (2, 0.8074)])
def test_c2_one_baseline_reproduces_the_anchors(case, anchor):
    """physics.md: about 0.21 and 0.82 at 3 Hz; the simulator's discrete loop gives 0.201 and
    0.807 (0.37 ms more delay)."""
    v = verified(case)
    assert v.exact["baseline"]["magnitude_min_hz"] == 3.0
    assert v.exact["baseline"]["magnitude_min"] == pytest.approx(anchor, abs=1e-4)
    base = v.baseline.multisine.frf
    i = int(np.argmin(np.abs(base.f_hz - 3.0)))
    # Measured: noise (std ~0.3 % here) and, in case 1, the structure's start-up transient
    # (5.3 s time constant, 8 s lead-in) leave it within 1.5 % of the exact value.
    assert abs(base.h[i]) == pytest.approx(anchor, rel=0.015)
    b = v.summary()["baseline"]
    assert b["pass"] is False and b["magnitude_min_hz"] == 3.0


def test_time_domain_indices():
    s = verified(2).summary()
    tau_ms = 1e3 * s["spec"]["designed_delay_s"]
    # J1 finds the designed delay (the inner loop is not exactly a delay: 0.1 ms slack).
    assert s["delay_ms"] == pytest.approx(tau_ms, abs=0.1)
    # Raw J2/J3 are dominated by that delay over a 20 Hz band: a flat spectrum delayed by
    # tau has J2 = sqrt(mean |1 - exp(-j w tau)|^2) over the band.
    f = np.linspace(0.5, 20.0, 2001)
    j2_delay = np.sqrt(np.mean(np.abs(1 - np.exp(-2j * np.pi * f * tau_ms * 1e-3)) ** 2))
    assert s["nrms_error"] == pytest.approx(j2_delay, rel=0.2)
    assert 0.5 * j2_delay < s["peak_error"] < 2.0 * j2_delay
    # Once aligned, what is left is the load-cell noise (1 N on ~40 N RMS) and the <1 %
    # tracking error; C2 = 1 misses its 20 % dip at 3 Hz.
    assert s["nrms_error_aligned"] < 0.04
    assert s["baseline"]["nrms_error_aligned"] > 1.5 * s["nrms_error_aligned"]


# -- the test signals ------------------------------------------------------------------
def test_planned_force_uses_half_of_the_binding_limit():
    v = verified(1)
    plan = v.plan.to_dict()
    assert plan["planned"] and plan["limits"][plan["binding"]]["used"] == pytest.approx(0.5)
    assert all(u["used"] <= 0.5 + 1e-9 for u in plan["limits"].values())
    ms = v.compensated.multisine.excitation
    assert ms.peak == pytest.approx(v.plan.peak_force, rel=1e-12)
    # The plan's linear prediction holds on the run: measured stroke within 5 % (noise and
    # the start-up transient) of the planned peak, which is the larger of x_p and x_cmd.
    x_p = np.max(np.abs(v.compensated.multisine.log.signal("x_p").values))
    assert x_p <= 1.05 * plan["limits"]["stroke"]["peak"]


def test_plan_force_rules():
    uses = [
        LimitUse("stroke", 5e-5, 0.045, "m", "rig", "compensated"),
        LimitUse("velocity", 2e-3, 1.0, "m/s", "rig", "baseline"),
    ]
    plan = plan_force(uses)
    assert plan.binding is uses[1] and plan.peak_force == pytest.approx(250.0)
    given = plan_force(uses, peak_force=400.0)  # over half, within the limits: allowed
    assert not given.planned and given.binding is uses[1]
    with pytest.raises(InputError, match="piston velocity on rig rig, C2 = 1") as err:
        plan_force(uses, peak_force=600.0)
    # Issue 23 item 2: only the limits exceeded (velocity at 1.2 m/s, not the stroke at
    # 30 mm of 45 mm), value, limit, margin, and the largest force that meets them all.
    msg = str(err.value)
    assert ("1200 mm/s of piston velocity on rig rig, C2 = 1 against its limit 1000 mm/s"
            " (margin -20.0 %)") in msg  # fmt: skip
    assert "stroke" not in msg
    assert "scale the test's force by at most 0.8333 (peak force 499.9 N) to pass every limit" in msg
    assert "(--peak-force 499.9)" in msg  # the exact 500 N meets the limit to the last bit only
    d = err.value.details
    assert [(e["quantity"], e["compensator"]) for e in d["limits_exceeded"]] == [("velocity", "baseline")]
    assert d["limits_exceeded"][0]["value"] == pytest.approx(1.2)
    assert d["limits_exceeded"][0]["margin"] == pytest.approx(-0.2)
    assert d["largest_passing_peak"] == pytest.approx(500.0, rel=1e-3) and d["peak_unit"] == "N"
    with pytest.raises(InputError) as err:
        plan_force(uses, peak_force=1000.0)
    assert str(err.value).count("against its limit") == 2  # both exceeded, worst first
    assert str(err.value).index("velocity") < str(err.value).index("stroke")
    # A perturbed rig lowers the planned force, but does not forbid a given one.
    perturbed = [*uses, LimitUse("stroke", 3e-4, 0.045, "m", "rig~1", "compensated")]
    assert plan_force(perturbed).peak_force == pytest.approx(75.0)
    assert plan_force(perturbed, peak_force=200.0).binding is perturbed[2]


def test_plan_lines_name_quantities_and_units_a_test_engineer_reads():
    """Issue 23 item 12 (outside pass): ``verify`` printed "50 % of 1 1" for the spool and
    internal keys such as ``adc_x_st``."""
    spool = LimitUse("spool", 0.01, 1.0, "1", "paper-case1", "compensated")
    line = plan_force([spool]).describe()
    assert line == ("peak 50 N (planned from the spool travel limit of 100 % (of full"
                    " opening) on paper-case1, compensated: 50 % of it)")  # fmt: skip
    adc = LimitUse("adc_x_st", 1e-4, 0.05, "m", "paper-case1", "baseline")
    line = plan_force([adc], peak_force=100.0).describe()
    assert "structure displacement ADC input limit of 50 mm" in line and "adc_" not in line
    assert "given" in line and "20 % of it" in line


def test_tracking_indices_on_a_known_delay():
    rng = np.random.default_rng(0)
    fs, n = 1024.0, 8192
    spec = np.zeros(n // 2 + 1, dtype=complex)
    k = np.arange(4, 161)
    spec[k] = rng.normal(size=k.size) + 1j * rng.normal(size=k.size)
    f_des = np.fft.irfft(spec, n)
    tau = 6.3e-3  # 6.45 samples: J1 must find the fraction
    f = 0.9 * np.fft.irfft(spec * np.exp(-2j * np.pi * np.arange(spec.size) * tau * fs / n), n)
    ix = tracking_indices(f, f_des, fs)
    assert ix.delay_ms == pytest.approx(6.3, abs=1e-5)
    assert ix.nrms_error_aligned == pytest.approx(0.1, rel=1e-6)  # the 10 % gain error
    # (the peak of the shifted samples differs from the unshifted by a sub-sample shift)
    assert ix.peak_error_aligned == pytest.approx(0.1, rel=1e-3)
    assert ix.nrms_error > 0.4
    with pytest.raises(InputError):
        tracking_indices(f[:-1], f_des, fs)


@pytest.mark.parametrize(
    ("case", "channels", "transient_periods"),
    [
        (1, ("f",), 6),
        (2, ("f", "x_p", "x_cmd", "u"), 6),
        # G_r and G_f hold the structure's own poles (|z| = 0.99982, 5.3 s): x_cmd carries
        # their start-up transient, exp(-24 s / 5.3 s) = 1 % after 6 periods, and x_cmd is
        # small near the load pair (5e-6 m/N at 4 Hz); after 12 periods it is 1e-4.
        (FORCE_FEEDBACK, ("f", "x_cmd"), 12),
    ],
)
def test_force_frf_is_what_a_noise_free_run_measures(case, channels, transient_periods):
    """The simulated force run is the exact linear response of the coefficients on the
    rig (with force feedback: G_f fed with the measured force)."""
    rig = rig_of(case)
    c = coefficients(case)
    ms = design_multisine(
        kind="force", peak=50.0, period_s=4.0, periods=1, transient_periods=transient_periods,
        phase_method="schroeder",
    )  # fmt: skip
    sim = simulate(rig, ms, mode="force", coefficients=c, noise=False)
    a, b = ms.measured_start, ms.measured_stop
    exact = force_frf(rig, c, ms.frequencies_hz, channels)
    d = np.fft.rfft(sim.log.signal("f_des").values[a:b])[ms.lines]
    for ch in channels:
        y = np.fft.rfft(sim.log.signal(ch).values[a:b])[ms.lines]
        # 16-bit ADCs (0.31 N, 1.5 um steps) and what is left of the start-up transient
        # after 24 s (case 1: the force hardly sees the structure's 5.3 s decay; x_p would).
        assert np.max(np.abs(y / d / exact[ch] - 1)) < 0.01, ch


# -- perturbed rigs ----------------------------------------------------------------------
def test_perturbation_is_reproducible_and_judged_by_its_rule():
    kw = dict(SHORT, perturb=2, seed=3, perturb_pass=1.0, random_period_s=0.0)
    a = verify(coefficients(1), lr.rig(1), **kw)  # the local process pool
    # In this process, one rig after the other: the same, bit for bit (a seed per rig).
    b = verify(coefficients(1), lr.rig(1), **kw, executor=ExecutorOptions(backend="serial"))
    da, db = a.summary()["perturb"], b.summary()["perturb"]
    assert da["n"] == 2 and da == db
    assert [r["factors"] for r in da["rigs"]] == [r["factors"] for r in db["rigs"]]
    assert da["percentiles"]["50"] <= da["percentiles"]["95"]
    assert np.max(da["worst_magnitude_error"]) == pytest.approx(da["percentiles"]["95"], rel=0.1)
    # Each perturbed rig was simulated: its measured worst error is that of its own exact
    # linear response (not the nominal one's), to within the noise (std ~0.25 % per line).
    nominal = a.exact["compensated"]
    runs = zip(a.ensemble.rigs, a.ensemble.runs, da["worst_magnitude_error"], strict=True)
    for pr, run, worst in runs:
        h = force_frf(pr.rig, coefficients(1), run.frf.f_hz)["f"]
        exact_worst = np.max(np.abs(np.abs(h) - 1))
        assert worst == pytest.approx(exact_worst, abs=4 * np.median(run.frf.std))
        assert exact_worst != pytest.approx(
            max(1 - nominal["magnitude_min"], nominal["magnitude_max"] - 1), rel=0.01
        )
    if da["pass_fraction"] < 1.0:
        assert not a.passed and any("perturbed rigs" in r for r in a.reasons())
    # The rigs are drawn from the seed: another seed, other rigs.
    assert [pr.factors for pr in a.ensemble.rigs] == [
        pr.factors for pr in perturbed_rigs(lr.rig(1), 2, seed=3)
    ]
    assert perturbed_rigs(lr.rig(1), 1, seed=4)[0].factors != da["rigs"][0]["factors"]


def test_perturbation_ranges():
    rig = lr.rig(2)
    rigs = perturbed_rigs(rig, 50, seed=1, ranges=["c_st=0", "k_lc=0.05"])
    f = np.array([[r.factors.get(k, 1.0) for k in ("m_st", "c_st", "k_lc")] for r in rigs])
    assert np.all(np.abs(f[:, 0] - 1) <= 0.03) and np.ptp(f[:, 0]) > 0.03
    assert np.all(f[:, 1] == 1.0) and "c_st" not in rigs[0].factors
    assert np.all(np.abs(f[:, 2] - 1) <= 0.05) and np.ptp(f[:, 2]) > 0.05
    assert rigs[0].rig.compliance.k_lc == pytest.approx(rig.compliance.k_lc * f[0, 2])
    assert rigs[0].rig.structure.c_st == rig.structure.c_st
    for bad in (["mass=0.1"], ["m_st=1.5"], ["m_st"], ["m_st=x"]):
        with pytest.raises(InputError):
            perturbed_rigs(rig, 1, ranges=bad)


# -- other coefficient files and simulators ------------------------------------------------
def test_a_file_without_designed_delay_is_judged_against_the_fitted_one():
    v = verify(c2_one(lr.K_LC, 1024.0), lr.rig(2), **SHORT)
    assert v.delay_source == "fitted" and not v.passed
    assert any("records no designed delay" in w for w in v.warnings)
    assert v.summary()["magnitude_min"] == pytest.approx(0.8074, rel=0.015)


def test_nonlinear_simulator_too(cli, coeff_file, tmp_path):
    out = tmp_path / "v"
    r = cli("verify", coeff_file(2), "--rig", "paper-case2", "--nonlinear", "--out", out,
            *SHORT_CLI)  # fmt: skip
    assert r.code in (0, 1), r.err
    assert "nonlinear simulator, compensated" in r.out and "nonlinear simulator, C2 = 1" in r.out
    d = json.loads((out / "verify.json").read_text())
    nl = d["nonlinear"]
    assert set(TOP_KEYS) <= set(nl) and set(TOP_KEYS) <= set(nl["baseline"])
    # Orifice flow and friction at half the valve's range: the compensated loop still
    # tracks within a few percent, and C2 = 1 still shows its resonance dip.
    assert 0.9 < nl["magnitude_min"] and nl["magnitude_max"] < 1.1
    assert nl["baseline"]["magnitude_min"] < 0.85
    assert d["pass"] == (d["magnitude_max"] <= 1.02 and d["magnitude_min"] >= 0.98
                         and nl["pass"])  # fmt: skip
    assert (r.code == 0) == d["pass"]
    logs = d["logs"]
    assert len(logs) == 8
    log = read_log(out / logs["nonlinear_compensated_multisine"])
    assert log.metadata["model"] == "nonlinear"
    assert set(d["frf"]) == {"compensated", "baseline", "nonlinear_compensated",
                             "nonlinear_baseline"}  # fmt: skip


# -- command line ----------------------------------------------------------------------------
def test_cli_json_keys_and_exit_codes(cli, coeff_file):
    # --json prints the result's summary (the command line adds nothing): its keys from the
    # pass of case 2 above, the exit statuses from the command line (0 pass: the
    # nonlinear test; 1 fail: here).
    d = json.loads(json.dumps(jsonable(verified(2).summary())))
    for key in TOP_KEYS:
        assert key in d and key in d["baseline"], key
    assert d["pass"] is True and d["baseline"]["pass"] is False
    assert "frf" not in d and d["format"] == "forcetune.verify/1" and d["logs"] is None
    bad = coeff_file(2, detuned=True, name="detuned.json")
    r = cli("verify", bad, "--rig", "paper-case2", "--magnitude-tol", "0.01", "--perturb", "1",
            *SHORT_CLI)  # fmt: skip
    assert r.code == 1 and "FAIL: f/f_des outside the spec" in r.out
    assert "perturbed rigs (m_st +-3 %, k_st +-3 %, c_st +-50 %, valve_bandwidth +-10 %" in r.out
    assert "compensated" in r.out and "C2 = 1" in r.out and "J2 after J1 delay" in r.out


def test_cli_writes_the_result_and_logs_atomically(cli, coeff_file, tmp_path):
    good = coeff_file(1)
    out = tmp_path / "verify"
    r = cli("verify", good, "--rig", "paper-case1", "--out", out, *SHORT_CLI)
    assert r.code == 0, r.err + r.out
    d = json.loads((out / "verify.json").read_text())
    assert d["format"] == "forcetune.verify/1" and d["logs"] == LOG_FILES
    assert d["coefficients"]["file"] == "coeffs.json" and len(d["coefficients"]["sha256"]) == 64
    assert d["rig"]["name"] == "paper-case1" and d["perturb"] is None
    frf = FRF.from_dict(d["frf"]["compensated"])
    assert frf.input == "f_des" and frf.output == "f" and frf.periods == 4
    assert np.min(np.abs(frf.h)) == pytest.approx(d["magnitude_min"], rel=1e-12)
    for name in LOG_FILES.values():
        log = read_log(out / name)
        assert log.mode == "force" and log.excitation() is not None
    before = (out / "verify.json").read_bytes()
    r = cli("verify", good, "--rig", "paper-case1", "--out", out, *SHORT_CLI)
    assert r.code == 2 and "already exists" in r.err
    assert (out / "verify.json").read_bytes() == before
    assert sorted(p.name for p in out.iterdir()) == sorted(["verify.json", *LOG_FILES.values()])
    r = cli("verify", good, "--rig", "paper-case1", "--out", out, "--force", "--seed", "1",
            *SHORT_CLI)  # fmt: skip
    assert r.code == 0 and (out / "verify.json").read_bytes() != before


def test_cli_bad_input(cli, coeff_file, tmp_path):
    good = coeff_file(2)
    fast = [*SHORT_CLI, "--random-period", "0"]
    cases = {
        "unknown rig": (["--rig", "no-such-rig"], "unknown rig"),
        "band": (["--rig", "paper-case2", "--band", "0.2", "20"], "outside the band of the model"),
        "nyquist": (["--rig", "paper-case2", "--band", "1", "600"], "Nyquist"),
        "range": (["--rig", "paper-case2", "--perturb", "1", "--perturb-range", "x=1"],
                  "unknown perturbation parameter"),
        "rule": (["--rig", "paper-case2", "--perturb-pass", "0.9"], "needs perturbed rigs"),
        "peak": (["--rig", "paper-case2", "--peak-force", "1e4"], "against its limit"),
        "spec": (["--rig", "paper-case2", "--magnitude-tol", "0"], "must be positive"),
        "nan": (["--rig", "paper-case2", "--magnitude-tol", "nan"], "is not a number"),
    }  # fmt: skip
    for name, (args, msg) in cases.items():
        r = cli("verify", good, *args, *fast)
        assert r.code == 2, name
        assert msg in r.err and len(r.err.strip().splitlines()) == 1, (name, r.err)
    d = json.loads(good.read_text())
    d["sample_rate_hz"] = 2048.0
    (tmp_path / "rate.json").write_text(json.dumps(d))
    r = cli("verify", tmp_path / "rate.json", "--rig", "paper-case2")
    assert r.code == 2 and "runs at 2048 Hz but rig paper-case2" in r.err
    (tmp_path / "junk.json").write_text("{not json")
    r = cli("verify", tmp_path / "junk.json", "--rig", "paper-case2")
    assert r.code == 2 and "not readable JSON" in r.err
    r = cli("verify", tmp_path / "missing.json", "--rig", "paper-case2")
    assert r.code == 2 and "does not exist" in r.err
    assert load_coefficients(good).sample_rate_hz == 1024.0  # untouched


def test_library_bad_input():
    with pytest.raises(InputError, match="periods must be a whole number of at least 2"):
        verify(coefficients(2), lr.rig(2), periods=1)
    with pytest.raises(InputError, match="--perturb-pass must be a fraction"):
        verify(coefficients(2), lr.rig(2), perturb=1, perturb_pass=1.5)


def test_a_rig_other_than_the_model_is_named():
    """verify simulates the rig it is given: where that is not the rig the coefficients
    were designed for (beyond the model's uncertainty), the verdict is about another rig."""
    from forcetune.verify.model_match import rig_model_mismatch

    own = rig_model_mismatch(lr.rig(1), coefficients(1).model, (0.5, 20.0), "c1.json")
    assert own == []
    other = rig_model_mismatch(lr.rig(2), coefficients(1).model, (0.5, 20.0), "c1.json")
    assert len(other) == 1 and "c_st 493.45 N s/m against 29.027 N s/m" in other[0]
    assert "inner loop" in other[0]  # case 2's damping flattens the load pair at 3.9 Hz
    heavier = dataclasses.replace(
        lr.rig(1), structure=dataclasses.replace(lr.rig(1).structure, m_st=1.02 * lr.M_ST)
    )
    w = rig_model_mismatch(heavier, coefficients(1).model, (0.5, 20.0), "c1.json")
    assert len(w) == 1 and "m_st 78.642 kg against 77.1 kg" in w[0]
    assert rig_model_mismatch(lr.rig(1), {}, (0.5, 20.0)) == []


def test_perturbed_rigs_on_a_scheduler_that_cannot_be_reached(cli, tmp_path):
    """One line, exit 2, before any run (the nominal ones included)."""
    path = tmp_path / "c2.json"
    c2_one(19440.0, 1024.0).save(path)
    r = cli("verify", path, "--rig", "paper-case2", "--perturb", "2", "--scheduler",
            "tcp://127.0.0.1:9", "--connect-timeout", "1", "--json")  # fmt: skip
    assert r.code == 2 and len(r.err.strip().splitlines()) == 1
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in r.err
    assert r.json()["exit_status"] == 2


def test_a_limit_refusal_names_the_one_limit_exceeded_in_the_line_and_the_json(cli, coeff_file, tmp_path):
    """Issue 23 item 2: a --peak-force over the velocity limit only (the stroke, valve and
    the rest to spare) is refused (exit 2) naming the velocity alone, on each compensator
    that exceeds it, with value, limit and margin, and the largest peak force that passes
    (--peak-force), in the line and as the --json document's keys."""
    from limit_refusal import only_limit_exceeded, rig_with_limits

    rig = rig_with_limits(tmp_path, "paper-case2", velocity_m_per_s=0.05)
    r = cli("verify", coeff_file(2), "--rig", rig, "--peak-force", "10", *SHORT_CLI,
            "--random-period", "0", "--json")  # fmt: skip
    doc = only_limit_exceeded(r, "velocity", 2, "the test's force")
    assert {e["compensator"] for e in doc["limits_exceeded"]} <= {"compensated", "baseline"}
    assert all(e["rig"] == "paper-case2" and e["unit"] == "m/s" for e in doc["limits_exceeded"])
    assert doc["peak"] == 10.0 and doc["peak_unit"] == "N"
    assert f"(--peak-force {doc['largest_passing_peak']:.4g})" in r.err
    assert "against its limit 50 mm/s (margin -" in r.err
