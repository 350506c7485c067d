"""``forcetune excite`` end to end: files, JSON summary, errors and overwrites."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from scipy.io import loadmat

from forcetune import __version__
from forcetune.excitation import load_excitation

FAST = ["--fs", "256", "--period", "4", "--band", "1", "20", "--starts", "2", "--periods", "2"]


def test_version_and_module_entry_point():
    out = subprocess.run(
        [sys.executable, "-m", "forcetune", "--version"], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == f"forcetune {__version__}"


def test_json_summary_and_files(cli, tmp_path):
    stem = tmp_path / "exc"
    r = cli("excite", *FAST, "--out", stem, "--plot", "--json", "--stroke", "0.05")
    assert r.code == 0, r.err
    s = r.json()
    for key in (
        "crest_factor",
        "crest_factor_intersample",
        "lines",
        "f_lo_hz",
        "f_hi_hz",
        "duration_s",
        "peak",
        "rms",
        "files",
    ):
        assert key in s
    assert s["lines"] == 77 and s["f_lo_hz"] == 1.0 and s["f_hi_hz"] == 20.0
    assert s["peak"] == pytest.approx(0.002)
    assert s["limits"]["stroke"]["ok"] and s["limits"]["stroke"]["margin"] == pytest.approx(
        0.96, abs=1e-3
    )
    assert sorted(p.rsplit(".", 1)[1] for p in s["files"]) == ["csv", "json", "mat", "npz", "png"]

    ms = load_excitation(stem.with_suffix(".json"))
    x = ms.signal()
    assert ms.id == s["id"] and ms.limits["stroke"]["limit"] == 0.05
    csv = np.loadtxt(stem.with_suffix(".csv"), delimiter=",", skiprows=1)
    assert open(stem.with_suffix(".csv")).readline().strip() == "time_s,x_cmd_m"
    np.testing.assert_allclose(csv[:, 1], x, rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(csv[:, 0], ms.time(), rtol=1e-9)
    npz = np.load(stem.with_suffix(".npz"))
    np.testing.assert_array_equal(npz["x_cmd"], x)
    assert json.loads(str(npz["definition"]))["id"] == ms.id
    mat = loadmat(stem.with_suffix(".mat"))
    np.testing.assert_array_equal(mat["x_cmd"][:, 0], x)
    assert mat["sample_rate_hz"].item() == 256.0
    assert stem.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_existing_output_is_not_replaced_without_force(cli, tmp_path):
    stem = tmp_path / "exc"
    assert cli("excite", *FAST, "--out", stem).code == 0
    before = stem.with_suffix(".csv").read_bytes()
    r = cli("excite", *FAST, "--peak", "0.001", "--out", stem)
    assert r.code == 2
    assert "already exists" in r.err and "--force" in r.err
    assert len(r.err.strip().splitlines()) == 1
    assert stem.with_suffix(".csv").read_bytes() == before
    r = cli("excite", *FAST, "--peak", "0.001", "--out", stem, "--force", "--json")
    assert r.code == 0 and r.json()["peak"] == pytest.approx(0.001)
    assert stem.with_suffix(".csv").read_bytes() != before


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--band", "1", "200"], "Nyquist"),
        (["--band", "3.1", "3.2"], "no line"),
        (["--period", "0.5"], "below the first line"),
        (["--grid", "odd", "--band", "2", "2.2"], "no line left"),
        (["--grid", "spiral"], "unknown grid"),
        (["--peak", "-1"], "must be a signal level above 0"),
        (["--stroke", "0.001"], "exceeds the rig's limits: stroke"),
        (["--max-velocity", "0.01"], "velocity"),
        (["--kind", "force", "--max-force", "100"], "vs limit 100 N"),
        (["--format", "xlsx"], "unknown signal format"),
        (["--rig", "paper-case1", "--stroke", "1.0"], "beyond rig paper-case1's 0.045"),
        (["--seed", "-1"], "'--seed': Input should be greater than or equal to 0"),
    ],
)
def test_bad_input_one_line_exit_2(cli, tmp_path, args, message):
    stem = tmp_path / "bad"
    r = cli("excite", *FAST, "--out", stem, *args)
    assert r.code == 2
    assert message in r.err
    assert len(r.err.strip().splitlines()) == 1 and "Traceback" not in r.err
    assert list(tmp_path.iterdir()) == []


def test_user_amplitude_file(cli, tmp_path):
    table = tmp_path / "amps.csv"
    table.write_text("frequency_hz,amplitude\n1,1\n20,0.5\n")
    r = cli("excite", *FAST, "--amplitudes", table, "--out", tmp_path / "e", "--json")
    assert r.code == 0, r.err
    ms = load_excitation(tmp_path / "e.json")
    assert ms.amplitudes[-1] / ms.amplitudes[0] == pytest.approx(0.5)
    table.write_text("frequency_hz,amplitude\n1,1\n20,abc\n")
    r = cli("excite", *FAST, "--amplitudes", table, "--out", tmp_path / "f")
    assert r.code == 2 and "line 3" in r.err
    # the amplitude file is an input: an output of the same name is refused, even with --force
    table.write_text("frequency_hz,amplitude\n1,1\n20,0.5\n")
    r = cli("excite", *FAST, "--amplitudes", table, "--out", tmp_path / "amps", "--force")
    assert r.code == 2 and "is an input of this command" in r.err
    assert table.read_text() == "frequency_hz,amplitude\n1,1\n20,0.5\n"


def test_a_limit_refusal_names_the_one_limit_exceeded_in_the_line_and_the_json(cli, tmp_path):
    """Issue 23 item 2: a rig whose velocity limit alone is exceeded (stroke and
    acceleration to spare): the line and the --json document name the velocity only,
    with value, limit and margin, and the largest factor (and peak) that passes."""
    from limit_refusal import only_limit_exceeded, rig_with_limits

    rig = rig_with_limits(tmp_path, velocity_m_per_s=0.05, acceleration_m_per_s2=1000.0)
    r = cli("excite", *FAST, "--rig", rig, "--peak", "0.002", "--out", tmp_path / "e", "--json")
    doc = only_limit_exceeded(r, "velocity", 2, "the signal")
    [v] = doc["limits_exceeded"]
    assert v["limit"] == 0.05 and v["unit"] == "m/s" and doc["peak"] == 0.002
    assert doc["peak_unit"] == "m" and f"(--peak {doc['largest_passing_peak']:.4g})" in r.err
    assert not list(tmp_path.glob("e*"))
    # at the largest peak it names, as printed (rounded down), the same signal passes
    passing = re.search(r"\(--peak ([0-9.e-]+)\)", r.err)[1]
    r = cli("excite", *FAST, "--rig", rig, "--peak", passing, "--out", tmp_path / "e")
    assert r.code == 0, r.err
