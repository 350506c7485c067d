"""``forcetune drive`` and ``forcetune iterate`` on the command line: files, exit codes, messages."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from drivesynth import band_limited_force, rig_model

from forcetune.drive import load_drive
from forcetune.logs import write_log
from forcetune.simulator import simulate


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("drivecli")
    model = rig_model().save(d / "model.json")
    h = band_limited_force(8.0, 40.0, seed=4)
    csv = d / "history.csv"
    rows = "\n".join(f"{t:.10g},{v:.12g}" for t, v in zip(h.time(), h.f_des, strict=True))
    csv.write_text("time_s,f_des_N\n" + rows + "\n")
    return {"dir": d, "model": model, "history": csv, "f_des": h.f_des}


def _drive(cli, files, out, *extra):
    return cli("drive", files["history"], "--model", files["model"], "--rig", "paper-case1",
               "--out", out, "--taper", "0", "--tail", "4", *extra)  # fmt: skip


def test_drive_writes_and_never_overwrites(cli, files, tmp_path):
    r = _drive(cli, files, tmp_path / "d", "--json")
    assert r.code == 0, r.err
    s = r.json()
    assert s["kind"] == "position" and s["signal"] == "x_cmd"
    assert s["predicted"]["J2_in_band"] < 1e-4 and all(p["ok"] for p in s["limits"])
    assert [step["name"] for step in s["history"]["conditioning"]] == ["baseline", "taper"]
    d = load_drive(tmp_path / "d")
    assert np.allclose(d.record, files["f_des"], atol=1e-9)
    before = (tmp_path / "d" / "drive.csv").read_bytes()
    r = _drive(cli, files, tmp_path / "d")
    assert r.code == 2 and "already exists (use --force" in r.err
    assert (tmp_path / "d" / "drive.csv").read_bytes() == before
    # an output naming an input is refused even with --force
    r = cli("drive", tmp_path / "d" / "drive.csv", "--model", files["model"], "--out",
            tmp_path / "d", "--force", "--value-column", "x_cmd_m", "--value-unit", "N")  # fmt: skip
    assert r.code == 2 and "is an input" in r.err


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--scale", "40"], r"exceeds the rig's limits: .* at t = .* over by"),
        (["--mass", "10"], "takes no mass"),
        (["--scale", "1_0"], "'1_0' is not a number"),
        (["--no-resample", "--rig", "tests/none.toml"], "none.toml"),
    ],
)
def test_drive_refusals_are_one_line(cli, files, tmp_path, extra, message):
    r = _drive(cli, files, tmp_path / "d", *extra)
    assert r.code == 2 and len(r.err.strip().splitlines()) == 1
    assert __import__("re").search(message, r.err), r.err
    assert not (tmp_path / "d").exists()


def test_drive_refuses_a_damaged_history(cli, files, tmp_path):
    lines = files["history"].read_text().splitlines()
    lines[100] = (
        lines[100].split(",")[0] + ",\u0664\u0662"
    )  # Arabic-Indic digits: float() takes them
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    r = cli("drive", bad, "--model", files["model"], "--out", tmp_path / "d")
    assert r.code == 2 and "line 101, column 'f_des_N'" in r.err and "is not a number" in r.err


def test_iterate_a_logged_run(cli, files, tmp_path):
    assert _drive(cli, files, tmp_path / "d").code == 0
    d = load_drive(tmp_path / "d")
    log = write_log(simulate("paper-case1", d.signal, seed=3).log, tmp_path / "run.mcap")
    r = cli("iterate", tmp_path / "d", log, "--json")
    assert r.code == 0, r.err
    s = r.json()
    assert s["iteration"] == 0 and s["verdict"]["action"] in ("continue", "stop")
    assert s["run"]["noise_floor"] == pytest.approx(1.0 / 40.0, rel=0.1)  # 1 N on 40 N
    if s["verdict"]["action"] == "continue":
        assert (
            s["directory"] == str(tmp_path / "d-1") and load_drive(tmp_path / "d-1").iteration == 1
        )
    other = write_log(
        simulate("paper-case1", d.signal[::-1].copy(), seed=3).log, tmp_path / "o.mcap"
    )
    r = cli("iterate", tmp_path / "d", other, "--out", tmp_path / "x")
    assert r.code == 2 and "does not contain the drive" in r.err and not (tmp_path / "x").exists()
    r = cli("iterate", tmp_path / "d")
    assert r.code == 2 and "LOG" in r.err


def test_iterate_on_the_simulator(cli, files, tmp_path):
    out = tmp_path / "it"
    r = cli("iterate", files["history"], "--rig", "paper-case1", "--runs", "2", "--model",
            files["model"], "--out", out, "--taper", "0", "--tail", "4", "--json")  # fmt: skip
    assert r.code == 0, r.err
    s = r.json()
    assert len(s["runs"]) >= 1 and (out / "iteration-0" / "run.mcap").is_file()
    assert json.loads((out / "iterate.json").read_text())["verdict"] == s["verdict"]
    for run in s["runs"]:
        assert abs(run["run"]["J1_delay_ms"]) < 0.05
    r = cli("iterate", files["history"], "--rig", "paper-case1", "--runs", "2", "--model",
            files["model"], "--out", out)  # fmt: skip
    assert r.code == 2 and "already exists" in r.err


def test_help_documents_exit_codes(cli):
    for cmd in ("drive", "iterate"):
        r = cli(cmd, "--help")
        assert r.code == 0 and "Exit status" in r.out


def test_next_drive_directory_names():
    from forcetune.pipeline.iterate import default_next_directory as nxt

    assert [str(nxt(d, k)) for d, k in (("drive", 1), ("drive-1", 2), ("run-3", 2))] == [
        "drive-1",
        "drive-2",
        "run-3-2",
    ]
    assert nxt(".", 1).name.endswith("-1")


@pytest.mark.parametrize("command", ["drive", "iterate"])
def test_a_limit_refusal_names_the_one_limit_exceeded_in_the_line_and_the_json(
    cli, files, tmp_path, command
):
    """Issue 23 item 2: over the velocity limit only (stroke and acceleration to spare),
    drive and iterate refuse (exit 2) naming the velocity alone (each signal over it) with
    value, limit and margin, and say unambiguously what passes: the factor to multiply the
    history by, its peak force then, and the --scale that asks for it (here twice the
    factor: the history was loaded with --scale 2)."""
    from limit_refusal import only_limit_exceeded, rig_with_limits

    rig = rig_with_limits(tmp_path, velocity_m_per_s=0.05, acceleration_m_per_s2=1000.0)
    args = [files["history"], "--model", files["model"], "--rig", rig, "--out", tmp_path / "d",
            "--taper", "0", "--tail", "4", "--scale", "2", "--json"]  # fmt: skip
    r = cli(command, *args, *(["--runs", "1"] if command == "iterate" else []))
    doc = only_limit_exceeded(r, "velocity", 2, "the history")
    assert {e["signal"] for e in doc["limits_exceeded"]} <= {"x_cmd", "x_p"}
    assert all(e["limit"] == 0.05 and "time_s" in e for e in doc["limits_exceeded"])
    k = doc["scale_factor"]
    assert doc["peak"] == pytest.approx(2 * np.max(np.abs(files["f_des"])), rel=1e-6)
    assert f"(peak force {doc['largest_passing_peak']:.4g} N)" in r.err
    passing = re.search(r"\(--scale ([0-9.e-]+) multiplies the file's values by that\)", r.err)[1]
    assert float(passing) == pytest.approx(2 * k, rel=1e-3) and float(passing) <= 2 * k
    assert "scaled by at most" not in r.err and not (tmp_path / "d").exists()
    # the --scale it names passes (iterate's first drive is drive's: checked once)
    if command == "drive":
        args[args.index("--scale") + 1] = passing  # as printed
        assert cli("drive", *args).code == 0
