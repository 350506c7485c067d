"""``forcetune simulate`` end to end: the MCAP log, JSON keys, interlock, overwrites, bad input."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from forcetune.compensator import c2_one
from forcetune.excitation import design_multisine, write_excitation
from forcetune.logs import COEFFICIENTS_ATTACHMENT, EXCITATION_ATTACHMENT, RIG_ATTACHMENT, read_log
from forcetune.rig import load_rig
from forcetune.simulator import simulate

KEYS = ("log", "mode", "rig", "duration_s", "wall_s", "realtime_factor", "events")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    short = dict(period_s=1.0, band_hz=(1.0, 20.0), periods=2, phase_method="schroeder", fade_s=0.5)
    position = design_multisine(**short)
    force = design_multisine(kind="force", peak=100.0, **short)
    at_2k = design_multisine(sample_rate_hz=2048.0, **short)
    write_excitation(position, d / "position", formats=())
    write_excitation(force, d / "force", formats=())
    write_excitation(at_2k, d / "at2k", formats=())
    c2_one(19440.0, 1024.0).save(d / "c2.json")
    c2_one(19440.0, 2048.0).save(d / "c2-2k.json")
    (d / "broken.json").write_text("{not json")
    (d / "model.json").write_text(json.dumps({"format": "forcetune.model/1"}))
    return d


def test_position_run_writes_the_log_a_rig_would(cli, files, tmp_path):
    out = tmp_path / "run.mcap"
    r = cli("simulate", "--rig", "paper-case1", "-e", files / "position.json", "--seed", "4",
            "--out", out, "--json")  # fmt: skip
    assert r.code == 0, r.err
    s = r.json()
    assert list(s)[: len(KEYS)] == list(KEYS)
    assert s["log"] == str(out) and s["mode"] == "position" and s["rig"] == "paper-case1"
    assert s["events"] == [] and s["realtime_factor"] > 1 and not s["stopped"]
    log = read_log(out)
    assert sorted(log.signals) == sorted(["x_cmd", "x_p", "f", "x_st", "u", "dp"])
    assert s["duration_s"] == pytest.approx(log.signal("x_p").duration_s)
    # the file holds exactly what the simulator computed
    ms = design_multisine(
        period_s=1.0, band_hz=(1.0, 20.0), periods=2, phase_method="schroeder", fade_s=0.5
    )
    again = simulate("paper-case1", ms, seed=4).log
    for name in log.signals:
        np.testing.assert_array_equal(log.signal(name).values, again.signal(name).values)
        assert log.signal(name).unit == again.signal(name).unit
    md = log.metadata
    assert (md["mode"], md["rig"], md["excitation_id"], md["seed"]) == (
        "position",
        "paper-case1",
        ms.id,
        "4",
    )
    assert log.attachments[RIG_ATTACHMENT].decode() == load_rig("paper-case1").text
    assert log.excitation().id == ms.id and EXCITATION_ATTACHMENT in log.attachments
    r = cli("simulate", "--rig", "paper-case1", "-e", files / "position.json", "--out", out)
    assert r.code == 2 and "already exists" in r.err
    assert read_log(out).metadata["seed"] == "4"
    r = cli(
        "simulate", "--rig", "paper-case1", "-e", files / "position.json", "--out", out, "--force"
    )
    assert r.code == 0 and "wrote" in r.out and read_log(out).metadata["seed"] == "0"


def test_force_run_with_and_without_a_coefficient_file(cli, files, tmp_path):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    r = cli(
        "simulate",
        "-e",
        files / "force.json",
        "--mode",
        "force",
        "--out",
        a,
        "--no-noise",
        "--json",
    )
    assert r.code == 0, r.err
    r = cli("simulate", "-e", files / "force.json", "--mode", "force", "--coeffs", files / "c2.json",
            "--out", b, "--no-noise", "--json")  # fmt: skip
    assert r.code == 0, r.err
    la, lb = read_log(a), read_log(b)
    assert la.mode == "force" and la.metadata["noise"] == "false"
    np.testing.assert_array_equal(la.signal("f").values, lb.signal("f").values)
    np.testing.assert_array_equal(la.signal("f_des").values, lb.signal("f_des").values)
    assert (
        json.loads(lb.attachments[COEFFICIENTS_ATTACHMENT])["format"] == "forcetune.coefficients/1"
    )


def test_nonlinear_run_and_its_events(cli, files, tmp_path):
    out = tmp_path / "nl.mcap"
    lab = tmp_path / "lab.toml"
    lab.write_text(load_rig("paper-case2").text.replace("force_n = 9000.0", "force_n = 20.0"))
    r = cli(
        "simulate",
        "--rig",
        lab,
        "-e",
        files / "position.json",
        "--nonlinear",
        "--out",
        out,
        "--json",
    )
    assert r.code == 0, r.err
    s = r.json()
    assert s["model"] == "nonlinear" and s["rig"] == "paper-case2"
    assert s["events"] and {e["kind"] for e in s["events"]} == {"force"}
    assert all(e["limit"] == 20.0 and e["time_s"] >= 0 for e in s["events"])
    log = read_log(out)
    assert [e.to_dict() for e in log.events] == [
        {k: v for k, v in e.items() if k != "time_s"} for e in s["events"]
    ]
    r = cli("simulate", "--rig", lab, "-e", files / "position.json", "--out", tmp_path / "h.mcap")
    assert r.code == 0 and "force" in r.out and "beyond the limit 20 N" in r.out


def test_over_limit_excitation_is_refused_and_the_interlock_still_stops_a_run(cli, tmp_path):
    big = design_multisine(
        period_s=1.0, band_hz=(1.0, 5.0), periods=2, phase_method="schroeder", fade_s=0.5, peak=0.06
    )
    write_excitation(big, tmp_path / "big", formats=())
    out = tmp_path / "trip.mcap"
    r = cli("simulate", "-e", tmp_path / "big.json", "--out", out, "--json")
    assert r.code == 2 and r.err.count("\n") == 1
    doc = json.loads(r.out)
    assert doc["error"] == r.err.strip() and doc["exit_status"] == 2
    assert "exceeds the rig's limits" in r.err and "stroke" in r.err
    # the limit refusal's keys, as excite's (forcetune.rig.limits.LimitRefusal)
    assert "stroke" in {e["quantity"] for e in doc["limits_exceeded"]}
    assert doc["largest_passing_peak"] == pytest.approx(doc["scale_factor"] * 0.06, rel=1e-3)
    assert doc["largest_passing_peak"] <= doc["scale_factor"] * 0.06  # rounded down
    assert not out.exists()
    # What gets past the check (here the library call, which does not check) meets the
    # interlock: the run stops and the log says so.
    run = simulate(load_rig("paper-case1"), big)
    assert run.interlock is not None and "stroke interlock" in run.interlock.message
    assert run.log.signal("x_p").n < big.n_samples
    assert run.log.metadata["stopped"] == run.interlock.message
    assert [e.kind for e in run.log.events][-1] == "interlock"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-e", "{d}/missing.json"], "excitation file .*missing.json does not exist"),
        (["-e", "{d}/broken.json"], "not readable JSON"),
        (["-e", "{d}/model.json"], "not a forcetune.excitation/1 definition"),
        (
            ["-e", "{d}/at2k.json"],
            "sampled at 2048 Hz but rig paper-case1 runs its outer loop at 1024 Hz",
        ),
        (["-e", "{d}/force.json"], "is a force excitation"),
        (
            ["-e", "{d}/force.json", "--mode", "force", "--coeffs", "{d}/model.json"],
            r"not a forcetune.coefficients/1 \(or forcetune.coefficients/2\) file",
        ),
        (
            ["-e", "{d}/force.json", "--mode", "force", "--coeffs", "{d}/c2-2k.json"],
            "coefficients run at 2048 Hz",
        ),
        (
            ["-e", "{d}/force.json", "--mode", "force", "--coeffs", "{d}/nothing.json"],
            "coefficient file .* does not exist",
        ),
        (["-e", "{d}/position.json", "--coeffs", "{d}/c2.json"], "only applies to force mode"),
        (["-e", "{d}/position.json", "--rig", "paper-case7"], "unknown rig 'paper-case7'"),
        (["-e", "{d}/position.json", "--rig", "{d}/broken.json"], r"broken.json: not valid TOML"),
        (["-e", "{d}/position.json", "--mode", "torque"], "unknown mode 'torque'"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_no_file(cli, files, tmp_path, args, message):
    out = tmp_path / "never.mcap"
    r = cli("simulate", *[a.format(d=files) for a in args], "--out", out)
    assert r.code == 2, r.out
    assert r.err.startswith("forcetune: error: ") and r.err.count("\n") == 1
    assert re.search(message, r.err), r.err
    assert not out.exists() and not list(tmp_path.glob(".never.mcap*"))


def test_a_failed_run_keeps_the_old_log(cli, files, tmp_path):
    out = tmp_path / "keep.mcap"
    assert cli("simulate", "-e", files / "position.json", "--out", out).code == 0
    before = out.read_bytes()
    r = cli("simulate", "-e", files / "at2k.json", "--out", out, "--force")
    assert r.code == 2 and out.read_bytes() == before
