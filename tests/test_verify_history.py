"""A force history as verify's test signal: the compensator, C2 = 1 and the drives."""

from __future__ import annotations

import functools
import json

import designs
import drivesynth as ds
import numpy as np
import pytest

from forcetune.compensator import c2_one
from forcetune.compensator.design import design
from forcetune.errors import InputError
from forcetune.logs import METHOD_METADATA, read_log
from forcetune.rig import load_rig
from forcetune.verify.history import check_history


@functools.cache
def checked(nonlinear: bool = False, iterations: int = 0):
    rig = load_rig("paper-case1")
    model = ds.rig_model("paper-case1")
    # Today's predictive form (cheap; forced: on case 1 it misses the robust spec on the
    # drifted rigs, which these tests of the history's scoring do not need).
    tuned = design(model, designs.classic_options(), rig=rig, force=True).coefficients
    pairs = {"tuned": tuned, "C2 = 1": c2_one(model.compliance.k_lc, 1024.0)}
    hist = ds.band_limited_force(seconds=12.0, rms=40.0)
    return tuned, check_history(
        rig, hist, pairs, model=model, iterations=iterations, nonlinear=nonlinear, seed=3
    )


def test_every_method_is_scored_over_the_record():
    tuned, h = checked()
    assert [r.method for r in h.runs] == ["tuned", "C2 = 1", "zero-delay drive"]
    t, c2, z = (h.run(m).error.indices for m in ("tuned", "C2 = 1", "zero-delay drive"))
    # The compensator delivers the force its designed delay late; the drive on time.
    designed_ms = 1e3 * tuned.delay["designed_delay_s"]
    assert t.delay_ms == pytest.approx(designed_ms, abs=0.2)
    assert abs(z.delay_ms) < 0.2
    # Aligned, the compensator tracks far better than C2 = 1 (which misses the 3 Hz dip).
    assert t.nrms_error_aligned < 0.3 * c2.nrms_error_aligned
    # The drive: the load cell's 1 N noise on a 40 N RMS force is 2.5 %; in the band it is
    # at the noise floor, and it beats the compensator's raw error (the delay) by far.
    e = h.run("zero-delay drive").error
    assert e.in_band < 2 * e.noise_floor_in_band + 0.003
    assert z.nrms_error < 0.2 * t.nrms_error
    assert h.verdict is not None


def test_drive_logs_carry_the_target_and_their_method():
    _, h = checked()
    for r in h.runs:
        log = r.log
        assert {"f", "f_des"} <= set(log.signals) and log.metadata[METHOD_METADATA] == r.method
    drive = h.run("zero-delay drive")
    assert drive.log.mode == "position" and drive.iteration == 0
    assert np.max(np.abs(drive.log.signal("f_des").values)) == pytest.approx(
        np.max(np.abs(h.history.f_des)), rel=1e-12
    )


def test_iterated_drive_on_the_nonlinear_rig_is_no_worse_in_the_band():
    _, h = checked(nonlinear=True, iterations=2)
    zero = h.run("zero-delay drive").error
    it = h.run("iterated drive")
    assert len(h.iterations) >= 2 or "noise" in h.verdict
    if it is not None:
        assert it.iteration >= 1
        noise = zero.noise_floor_in_band or 0.0
        assert it.error.in_band**2 <= zero.in_band**2 + noise**2


def test_bad_history_options():
    rig = load_rig("paper-case1")
    hist = ds.band_limited_force(seconds=4.0)
    pairs = {"C2 = 1": c2_one(19440.0, 1024.0)}
    with pytest.raises(InputError, match="needs the identified model"):
        check_history(rig, hist, pairs, iterations=2)
    slow = type(hist)(hist.f_des, 512.0, hist.source)
    with pytest.raises(InputError, match="outer rate"):
        check_history(rig, slow, pairs)


def test_verify_cli_history_writes_logs_json_and_the_report_reads_them(cli, tmp_path):
    model = ds.rig_model("paper-case1")
    mpath = model.save(tmp_path / "model.json")
    cpath = checked()[0].save(tmp_path / "coeffs.json")  # the same design, made once
    hist = ds.band_limited_force(seconds=8.0, rms=40.0)
    csv = tmp_path / "f.csv"
    t = np.arange(hist.n) / hist.sample_rate_hz
    csv.write_text(
        "time_s,f_des_N\n"
        + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, hist.f_des, strict=True))
    )
    out = tmp_path / "v"
    r = cli("verify", cpath, "--rig", "paper-case1", "--history", csv, "--model", mpath,
            "--periods", "2", "--random-period", "0", "--out", out, "--json")  # fmt: skip
    assert r.code == 0, r.err
    d = json.loads((out / "verify.json").read_text())
    runs = d["history"]["runs"]
    assert set(runs) == {"tuned", "C2 = 1", "zero-delay drive"}
    assert abs(runs["zero-delay drive"]["J1_delay_ms"]) < 0.2
    assert d["logs"]["history_zero_delay_drive"] == "history-drive.mcap"
    assert read_log(out / "history-drive.mcap").metadata[METHOD_METADATA] == "zero-delay drive"
    rep = cli("report", out / "history-drive.mcap", "--verify", out / "verify.json",
              "--out", tmp_path / "r.html", "--json")  # fmt: skip
    assert rep.code == 0, rep.err
    assert "zero-delay drive" in (tmp_path / "r.html").read_text(), rep.err + rep.out
