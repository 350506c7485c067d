"""``forcetune info``: the human table and the --json keys."""

from __future__ import annotations

import json

import numpy as np
from logsynth import T0_NS, synthetic_log

from forcetune.logs import Signal, write_log
from forcetune.logs.describe import describe


def test_info_json(cli, tmp_path):
    log = synthetic_log(2.0, 1024.0)
    s = log.signals["f"]
    keep = np.r_[0:300, 400 : s.n]  # 100 samples lost from sample 300
    stamps = s.t0_ns + np.round(np.arange(s.n) * 1e9 / 1024.0).astype(np.int64)
    log.signals["f"] = Signal("f", s.values[keep], 1024.0, s.t0_ns, "N", timestamps_ns=stamps[keep])
    path = write_log(log, tmp_path / "run.mcap")
    r = cli("info", path, "--json")
    assert r.code == 0, r.err
    d = r.json()
    assert d["file"] == str(path)
    assert d["size_bytes"] == path.stat().st_size
    assert len(d["sha256"]) == 64
    assert d["start_ns"] == T0_NS and d["duration_s"] == 2.0
    assert d["start_utc"] == "2023-11-14T22:13:20Z"
    chans = {c["signal"]: c for c in d["channels"]}
    assert [c["signal"] for c in d["channels"]] == ["x_cmd", "x_p", "f", "x_st", "u", "dp"]
    x = chans["x_p"]
    assert (x["topic"], x["unit"], x["sample_rate_hz"], x["samples"]) == (
        "/rig/x_p",
        "m",
        1024.0,
        2048,
    )
    assert (x["start_s"], x["end_s"], x["duration_s"], x["gaps"]) == (0.0, 2.0, 2.0, [])
    f = chans["f"]
    assert f["nan_samples"] == 100
    (g,) = f["gaps"]
    assert (g["kind"], g["index"], g["samples"]) == ("gap", 300, 100)
    assert g["t_s"] == round(300 * 1e9 / 1024) * 1e-9
    assert d["gaps"] == [g]
    assert d["metadata"]["mode"] == "position"
    assert {a["name"]: (a["size_bytes"], a["media_type"]) for a in d["attachments"]} == {
        "rig.toml": (len(log.attachments["rig.toml"]), "application/toml"),
        "excitation.json": (len(log.attachments["excitation.json"]), "application/json"),
    }
    assert [(e["kind"], e["t_s"]) for e in d["events"]] == [
        ("stroke", 0.75),
        ("spool_saturation", 1.5),
    ]
    assert len(d["warnings"]) == 1 and "100 samples" in d["warnings"][0]


def test_info_table(cli, tmp_path):
    path = write_log(synthetic_log(1.0, 2048.0), tmp_path / "run.mcap")
    r = cli("info", path)
    assert r.code == 0, r.err
    lines = r.out.splitlines()
    assert lines[0].startswith(f"{path}  ") and "sha256" in lines[0]
    row = next(line for line in lines if line.startswith("x_st "))
    assert row.split() == ["x_st", "/rig/x_st", "m", "2048", "2048", "1.000", "0.000", "1.000", "0"]
    assert "application/toml" in r.out
    assert "spool_saturation" in r.out
    assert "gaps: 0" in r.out and "warnings: 0" in r.out


def test_info_bad_input(cli, tmp_path):
    (tmp_path / "x.mcap").write_text("not a log")
    for path, text in [
        (tmp_path / "x.mcap", "not an MCAP file"),
        (tmp_path / "none.mcap", "no such file"),
    ]:
        r = cli("info", path, "--json")
        assert r.code == 2
        assert r.err.count("\n") == 1 and text in r.err
        # --json: the error is a JSON object on stdout as well (issue 15)
        assert json.loads(r.out) == {"error": r.err.strip(), "exit_status": 2}


def test_describe_without_file():
    d = describe(synthetic_log(1.0, t0_ns=0))
    assert d["file"] is None and d["size_bytes"] is None and d["start_utc"] is None
